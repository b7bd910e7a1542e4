//! Shading a point and compositing into the pixel's z-buffer entry: lights and their
//! shadows, opacity per length, transfer-function colour, the record of what was
//! composited where (deep shadow probes).

use super::*;

impl Tracer<'_> {
    /// The colour of material `mat` at ray distance `t` with normal `n`: its texture (at
    /// `uv`, surfaces only), each light scaled by the light's visibility, depth cueing.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn shade_at(
        &self,
        mat: MaterialId,
        albedo: Option<Vec3>,
        n: Option<Vec3>,
        t: f32,
        uv: Option<Vec2>,
        two_sided: bool,
    ) -> Vec3 {
        let m = &self.ps.materials[mat as usize];
        let p = self.ray.at(t);
        let base = match (albedo, uv, &self.ps.textures[mat as usize]) {
            (Some(a), _, _) => a,
            (None, Some(uv), Some(tex)) => tex.color(m.color, uv.x, uv.y),
            _ => m.color,
        };
        let c = shade(
            m,
            base,
            n,
            self.ray.dir,
            p,
            &self.ps.lights,
            two_sided,
            |l, ldir| self.visibility(l, p, ldir, uv.is_some()),
        );
        match &self.ps.depth_cue {
            Some(d) => c * d.factor(t - self.cur.t_min),
            None => c,
        }
    }

    /// The fraction of light `l` that reaches `p` (arriving from direction `ldir`) at a
    /// surface or inside the volume.
    #[inline]
    pub(super) fn visibility(&self, l: &PreparedLight, p: Vec3, ldir: Vec3, surface: bool) -> f32 {
        visibility(self.ps, self.vol, self.blk.window, l, p, ldir, surface)
    }

    /// Fill the probe's depth bins up to a composite at `[t0, t1]` of extinction `sigma`
    /// (a surface: `t0 = t1`), from the transmittance before it.
    #[inline]
    pub(super) fn record(&mut self, t0: f32, t1: f32, sigma: f32) {
        let Some(b) = self.ps.probe else {
            return;
        };
        b.record(
            &mut self.cur.deep,
            self.cur.entry.transmittance,
            t0,
            t1,
            sigma,
        );
    }

    /// Composite a volume segment (recording it for the probe).
    #[inline]
    pub(super) fn absorb(&mut self, c: Vec3, sigma: f32, alpha: f32, t0: f32, t1: f32) {
        self.record(t0, t1, sigma);
        self.cur.entry.absorb(c, sigma, alpha, t0, t1);
    }

    /// True when a transfer function gives each sample its own extinction and colour.
    #[inline]
    pub(super) fn has_tf(&self) -> bool {
        self.vol.is_some_and(|v| v.tf.is_some())
    }

    /// The cell `ci` with a transfer function's extinction between samples `a` and `b`
    /// (their mean at `u = ½`); `alpha_step` 0 marks it as not precomputed.
    #[inline]
    pub(super) fn tf_cell(
        &self,
        ci: crate::prepare::CellInfo,
        a: &Sample,
        b: &Sample,
        u: f32,
    ) -> crate::prepare::CellInfo {
        match self.vol.and_then(|v| v.tf.as_ref()) {
            Some(t) => {
                let sa = a.tf.unwrap_or_else(|| t.lookup(a.value)).0;
                let sb = b.tf.unwrap_or_else(|| t.lookup(b.value)).0;
                crate::prepare::CellInfo {
                    sigma: sa + (sb - sa) * u,
                    alpha_step: 0.0,
                    ..ci
                }
            }
            None => ci,
        }
    }

    /// Extinction and opacity of material cell `ci` over `len`, with the boundary
    /// emphasis `e` if there is one.
    #[inline]
    pub(super) fn opacity(
        ci: crate::prepare::CellInfo,
        e: Option<f32>,
        len: f32,
        full: bool,
    ) -> (f32, f32) {
        match e {
            Some(e) => {
                let sigma = ci.sigma * e;
                (sigma, 1.0 - exp(-sigma * len))
            }
            None if full => (ci.sigma, ci.alpha_step),
            None => (ci.sigma, 1.0 - exp(-ci.sigma * len)),
        }
    }

    /// The colour of material `cell` shaded with sample `s`'s normal.
    pub(super) fn color(&self, s: &mut Sample, cell: u32) -> Vec3 {
        let vol = self.vol.expect("volume");
        let own = cell == s.cell;
        if own {
            if let Some(c) = s.color {
                return c;
            }
        }
        let albedo = vol
            .tf
            .as_ref()
            .map(|t| s.tf.unwrap_or_else(|| t.lookup(s.value)).1);
        let c = self.shade_at(vol.cell(cell).material, albedo, s.normal, s.t, None, true);
        if own {
            s.color = Some(c);
        }
        c
    }
}

/// The fraction of light `l` that reaches `p` (arriving from direction `ldir`) at a
/// surface or inside the volume: its shadow map's transmittance, or an exact shadow ray's
/// through the resident volume `window`. (A function of the scene rather than of the
/// tracer, so that the lean loop can call it while it composites into the tracer's entry.)
#[inline]
pub(super) fn visibility(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    window: Option<&Window>,
    l: &PreparedLight,
    p: Vec3,
    ldir: Vec3,
    surface: bool,
) -> f32 {
    match &l.shadow {
        LightShadow::None => 1.0,
        LightShadow::Map(m) => m.transmittance(p, surface),
        LightShadow::Rays => match (&ps.exact, vol.and(window)) {
            (Some(x), w) => exact_transmittance(x, vol, w, l, p, ldir),
            (None, _) => 1.0,
        },
    }
}
