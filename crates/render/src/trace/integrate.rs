//! Interval integration between two samples: the cells' boundaries placed by
//! interpolating the value (the root search of `roots`), each piece
//! shaded and composited.

use super::*;

impl Tracer<'_> {
    /// Integrate between samples `a` and `b` of one cell with nothing in between.
    #[inline]
    pub(super) fn interval(&mut self, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(a.cell);
        if ci.sigma > 0.0 && self.ps.allowed(ci.material, self.mask(), 0) {
            if vol.pre.is_some() {
                let (c, sigma, alpha) = self.preintegrated(ci, a, b);
                self.absorb(c, sigma, alpha, a.t, b.t);
                return;
            }
            let c = (self.color(a, a.cell) + self.color(b, b.cell)) * 0.5;
            let e = mean(a.emph, b.emph, 0.5);
            let ci = self.tf_cell(ci, a, b, 0.5);
            let (sigma, alpha) = Self::opacity(ci, e, b.t - a.t, !self.has_tf());
            self.absorb(c, sigma, alpha, a.t, b.t);
        }
    }

    /// Integrate the ray between samples `a` and `b`.
    pub(super) fn integrate(&mut self, a: &mut Sample, b: &mut Sample, xs: &mut Vec<(f32, u32)>) {
        let (ta, tb) = (a.t, b.t);
        self.cuts_to(ta);
        if a.cell == b.cell && self.next_hit() >= tb && self.next_cut_change() >= tb {
            // The common case: one material, nothing in between.
            self.interval(a, b);
            return;
        }
        self.crossings(a, b, xs);
        let mut t = ta;
        let mut cell = a.cell;
        let mut xi = 0;
        loop {
            let t_mat = xs.get(xi).map_or(f32::INFINITY, |x| x.0);
            let t_hit = self.next_hit();
            let t_next = t_mat.min(t_hit).min(self.next_cut_change()).min(tb).max(t);
            if t_next > t {
                self.segment(t, t_next, cell, a, b);
                if self.done() {
                    return;
                }
            }
            t = t_next;
            self.cuts_to(t);
            while xi < xs.len() && xs[xi].0 <= t {
                cell = xs[xi].1;
                xi += 1;
            }
            while let Some(h) = self.cur.hits.get(self.cur.hi).copied() {
                if h.t > t || h.t >= tb {
                    break;
                }
                self.surface(h);
                self.cur.hi += 1;
                if self.done() {
                    return;
                }
            }
            if t >= tb {
                return;
            }
        }
    }

    /// Material boundaries between two samples, as (t, cell after).
    fn crossings(&self, a: &Sample, b: &Sample, out: &mut Vec<(f32, u32)>) {
        out.clear();
        if a.cell == b.cell {
            return;
        }
        let vol = self.vol.expect("volume");
        let dt = b.t - a.t;
        if vol.midpoint_boundaries() {
            out.push((a.t + 0.5 * dt, b.cell));
            return;
        }
        let edges = vol.class.edges();
        let (va, vb) = (a.value, b.value);
        if b.cell > a.cell {
            for i in a.cell..b.cell {
                let u = ((edges[i as usize] - va) / (vb - va)).clamp(0.0, 1.0);
                out.push((a.t + u * dt, i + 1));
            }
        } else {
            for i in (b.cell..a.cell).rev() {
                let u = ((va - edges[i as usize]) / (va - vb)).clamp(0.0, 1.0);
                out.push((a.t + u * dt, i));
            }
        }
    }

    /// Composite the volume between `t0` and `t1`, all of material cell `cell`: a piece
    /// of an interval split by a boundary, shaded at its own midpoint with the normal
    /// interpolated between the two samples' normals, so the result does not depend on
    /// where the samples happened to fall (no "wood grain") and needs no voxel access.
    pub(super) fn segment(&mut self, t0: f32, t1: f32, cell: u32, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(cell);
        if ci.sigma <= 0.0 || !self.ps.allowed(ci.material, self.mask(), 0) {
            return;
        }
        let len = t1 - t0;
        if let (Some(pre), Some(tab)) = (&vol.pre, &vol.tf) {
            let (c, sigma, alpha) = if len == b.t - a.t {
                self.preintegrated(ci, a, b)
            } else {
                // The piece's own slab: from the value at its front to the value at its
                // back, lit at its midpoint as plain sampling lights a piece.
                let span = b.t - a.t;
                let (u0, u1) = ((t0 - a.t) / span, (t1 - a.t) / span);
                let at = |u: f32| a.value + (b.value - a.value) * u;
                let sl = pre.slab_of(tab, at(u0), at(u1));
                let mid = 0.5 * (t0 + t1);
                let u = (mid - a.t) / span;
                let sigma = mean(a.emph, b.emph, u).map_or(sl.tau, |e| sl.tau * e);
                let n = lerp_normal(a.normal, b.normal, u);
                let c = self.shade_at(ci.material, Some(sl.albedo), n, mid, None, true);
                (c, sigma, 1.0 - exp(-sigma * len))
            };
            self.absorb(c, sigma, alpha, t0, t1);
            return;
        }
        let (c, (sigma, alpha)) = if len == b.t - a.t {
            let ci = self.tf_cell(ci, a, b, 0.5);
            (
                (self.color(a, cell) + self.color(b, cell)) * 0.5,
                Self::opacity(ci, mean(a.emph, b.emph, 0.5), len, !self.has_tf()),
            )
        } else {
            let mid = 0.5 * (t0 + t1);
            let u = (mid - a.t) / (b.t - a.t);
            let n = lerp_normal(a.normal, b.normal, u);
            // A transfer function is read at the piece's own value.
            let (ci, albedo) = match &vol.tf {
                Some(t) => {
                    let (sigma, c) = t.lookup(a.value + (b.value - a.value) * u);
                    (
                        crate::prepare::CellInfo {
                            sigma,
                            alpha_step: 0.0,
                            ..ci
                        },
                        Some(c),
                    )
                }
                None => (ci, None),
            };
            let c = self.shade_at(ci.material, albedo, n, mid, None, true);
            (c, Self::opacity(ci, mean(a.emph, b.emph, u), len, false))
        };
        self.absorb(c, sigma, alpha, t0, t1);
    }
}

impl Tracer<'_> {
    /// The pre-integrated slab from sample `a` to `b` of transfer-function cell `ci`:
    /// its colour (the slab's albedo lit by the trapezoid rule over its two halves: a
    /// quarter each of the two samples' lighting, half of its middle's,
    /// [`Self::lighting_between`]), extinction and opacity. The lean loop works out the
    /// same, lane by lane, in the same operations.
    #[inline]
    pub(super) fn preintegrated(
        &self,
        ci: crate::prepare::CellInfo,
        a: &mut Sample,
        b: &mut Sample,
    ) -> (Vec3, f32, f32) {
        let vol = self.vol.expect("volume");
        let (pre, tab) = (vol.pre.as_ref().expect("pre"), vol.tf.as_ref().expect("tf"));
        let sl = pre.slab_of(tab, a.value, b.value);
        let sigma = mean(a.emph, b.emph, 0.5).map_or(sl.tau, |e| sl.tau * e);
        let ends = self
            .lighting(a, ci.material)
            .mean(self.lighting(b, ci.material));
        let middle = self.lighting_between(a, b, ci.material);
        let c = ends.mean(middle).apply(sl.albedo.into()).into();
        (c, sigma, 1.0 - exp(-sigma * (b.t - a.t)))
    }

    /// The lights' effect halfway between samples `a` and `b` of material `mat`, with
    /// the normal of the mean of their gradients (no voxel is read): with the ends', the
    /// trapezoid rule over the slab's two halves. Lit with the ends alone, a slab's
    /// lighting misses how the normal turns between them, which the rings of
    /// equidistant sampling show as much as the transfer function does.
    #[inline]
    pub(super) fn lighting_between(&self, a: &Sample, b: &Sample, mat: MaterialId) -> Lighting {
        let vol = self.vol.expect("volume");
        let g = match (a.grad, b.grad) {
            (Some(ga), Some(gb)) => Some((ga + gb) * 0.5),
            (ga, gb) => ga.or(gb),
        };
        let mut mid = Sample::bare(0.5 * (a.t + b.t), a.q, None, b.cell);
        mid.normal = g.and_then(|g| normal_from_gradient(g, vol.normal_scale));
        self.lighting(&mut mid, mat)
    }

    /// The lights' effect at sample `s` of material `mat` ([`Lighting`]: its normal,
    /// each light's visibility, depth cueing), worked out once per sample.
    #[inline]
    pub(super) fn lighting(&self, s: &mut Sample, mat: MaterialId) -> Lighting {
        // (Kept for the sample's own cell's material, as `color` keeps its colour.)
        let own = self.vol.is_some_and(|v| v.cell(s.cell).material == mat);
        if let (true, Some(l)) = (own, s.light) {
            return l;
        }
        let m = &self.ps.materials[mat as usize];
        let p = self.ray.at(s.t);
        let [l] = light_lanes(
            m,
            [s.normal.unwrap_or(Vec3::ZERO).into()],
            [s.normal.is_some()],
            self.ray.dir,
            |_| p,
            &self.ps.lights,
            true,
            |_, l, d| self.visibility(l, p, d, false),
        );
        let l = match &self.ps.depth_cue {
            Some(d) => l.scaled(d.factor(s.t - self.cur.t_min)),
            None => l,
        };
        if own {
            s.light = Some(l);
        }
        l
    }
}

/// The unit normal a fraction `u` of the way from `a`'s to `b`'s (whichever is known
/// where one is not; `b`'s where they cancel).
#[inline]
pub(super) fn lerp_normal(a: Option<Vec3>, b: Option<Vec3>, u: f32) -> Option<Vec3> {
    match (a, b) {
        (Some(na), Some(nb)) => (na + (nb - na) * u).try_normalize().or(Some(nb)),
        (na, nb) => na.or(nb),
    }
}

/// `a + (b − a) · u` where both are known, else whichever is.
#[inline]
fn mean(a: Option<f32>, b: Option<f32>, u: f32) -> Option<f32> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a + (b - a) * u),
        (a, b) => a.or(b),
    }
}
