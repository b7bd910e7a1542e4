//! The lean loop for a pre-integrated transfer function ([`crate::preint`]): eight
//! samples at a time as in `lean`, but each slab between two samples composited from
//! its pre-integrated extinction and albedo, lit by the trapezoid rule over its halves
//! (its ends' lighting and its middle's) — lane by lane the operations of
//! [`Tracer::preintegrated`], so the pixel does not depend on which loop took a slab.

use super::lanes::{Batch, Run};
use super::*;
use crate::preint::{PreIntegral, TfTable};
use crate::prepare::CellInfo;

impl Tracer<'_> {
    /// [`Self::march_lean_in`]'s visible-cell loop where the volume is pre-integrated:
    /// from sample `a` (taken, in visible cell `ci`) on sample `k`, while the samples stay
    /// in the run's cell; returns the sample after the last one taken and the sample of
    /// another cell it stopped at, if that is why it stopped. Leaves the last sample taken
    /// in `a`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn march_lean_pre<const FAST: bool>(
        &mut self,
        a: &mut Sample,
        run: &Run<FAST>,
        ci: CellInfo,
        pre: &PreIntegral,
        tab: &TfTable,
        mut k: f32,
    ) -> (f32, Option<(f32, Vec4)>) {
        let ps = self.ps;
        let vol = run.vol;
        let m = ps.materials[ci.material as usize];
        let lit = m.phong && !ps.lights.is_empty();
        let soa = self.blk.directional;
        let min_t = ps.min_transmittance;
        let (ray, window) = (self.ray, self.blk.window);
        // The previous sample: its time, value, lighting and gradient; the packed blend
        // and normal of the last sample taken, once one is.
        let (mut ta, mut va) = (a.t, a.value);
        let mut la = self.lighting(a, ci.material);
        // (A previous sample without a gradient: the first slab's middle takes its back's,
        // as `lighting_between` does — the mean of a gradient with itself is itself.)
        let mut ga = a.grad.map(Vec3A::from);
        // Where the previous sample's value lies in the transfer function's table.
        let mut loc_a = pre.locate4(Vec4::splat(va));
        // The integral functions of the previous quad's backs, where it needed them.
        let mut ints_a = None;
        let (mut r_a, mut n_a) = (None, None);
        let k0 = k;
        let mut next = None;
        let mut b = Batch::default();
        let lc = LightCtx {
            ps,
            vol,
            window,
            ray,
            m: &m,
            lit,
            soa,
        };
        let entry = &mut self.cur.entry;
        loop {
            if entry.transmittance < min_t {
                break;
            }
            let n = run.gather(k, &mut b);
            if n == 0 {
                next = b.next;
                break;
            }
            let ts = b.t;
            // Each sample's normal and lighting, and each slab's middle's (from the mean
            // of its ends' gradients), four lanes to a register where the lights allow
            // it, as `finish_into`, `lighting` and `lighting_between` work them out; then
            // each slab from the sample before (lane `i − 1`, `a` for lane 0) to lane `i`:
            // its pre-integrated albedo lit by the trapezoid rule over its halves.
            let mut normals = [(Vec3x4::ZERO, [false; 4]); QUADS];
            let mut lights = [(Vec3x4::ZERO, Vec3x4::ZERO); QUADS];
            let mut grads = [Vec3x4::ZERO; QUADS];
            let mut cols = [Vec3A::ZERO; LANES];
            let mut opacity = [(0.0f32, 0.0f32); LANES];
            let mut arg = [0.0f32; LANES];
            let (mut v_front, mut l_front, mut g_front) = (va, la, ga);
            let mut loc_front = loc_a;
            let mut ints_front = ints_a;
            let half = Vec4::splat(0.5);
            for h in 0..QUADS {
                if 4 * h >= n {
                    break;
                }
                // (Lanes past the batch are not lit where a light asks for visibility.)
                let live = |t: [f32; 4]| -> [f32; 4] {
                    std::array::from_fn(|i| if 4 * h + i < n { t[i] } else { ts[4 * h] })
                };
                let t_at = live(std::array::from_fn(|i| ts[4 * h + i]));
                let t_before = Vec4::new(
                    if h == 0 { ta } else { ts[4 * h - 1] },
                    t_at[0],
                    t_at[1],
                    t_at[2],
                );
                let t_mid = live(((t_before + Vec4::from_array(t_at)) * half).to_array());
                let (_, g) = Vec3x4::from_wxyz(b.quad(h));
                let g = g.scale(half);
                let (nrm, (d, sp)) = light4(&lc, g, &t_at);
                let gm = g.after(g_front.unwrap_or(g.lane(0))).add(g).scale(half);
                let (_, (md, ms)) = light4(&lc, gm, &t_mid);
                (normals[h], lights[h], grads[h]) = (nrm, (d, sp), g);
                let vb = Vec4::from_array(std::array::from_fn(|i| b.r[4 * h + i].x));
                let loc_b = pre.locate4(vb);
                let va4 = Vec4::new(v_front, vb.x, vb.y, vb.z);
                let (tau, albedo) = pre.slabs_carried(
                    tab,
                    va4,
                    vb,
                    &loc_b.after(&loc_front),
                    &loc_b,
                    &mut ints_front,
                );
                loc_front = loc_b;
                // (`Lighting::mean` of the ends, its `mean` with the middle, `apply`.)
                let ends_d = d.after(l_front.diffuse).add(d).scale(half);
                let ends_s = sp.after(l_front.specular).add(sp).scale(half);
                let (ld, ls) = (ends_d.add(md).scale(half), ends_s.add(ms).scale(half));
                let c = albedo.times(ld).add(ls).lanes();
                for j in 0..4 {
                    let i = 4 * h + j;
                    let t0 = if i == 0 { ta } else { ts[i - 1] };
                    cols[i] = c[j];
                    (opacity[i].0, arg[i]) = (tau[j], -tau[j] * (ts[i] - t0));
                }
                (v_front, g_front) = (vb.w, Some(g.lane(3)));
                l_front = Lighting {
                    diffuse: d.lane(3),
                    specular: sp.lane(3),
                };
            }
            let e = exp_lanes(arg);
            for i in 0..LANES {
                opacity[i].1 = 1.0 - e[i];
            }
            let taken = entry.absorb_lanes(n, min_t, &cols, &opacity, ta, &ts);
            if taken > 0 {
                let l = taken - 1;
                let (q, j) = (l / 4, l % 4);
                let (nq, ok) = normals[q];
                la = Lighting {
                    diffuse: lights[q].0.lane(j),
                    specular: lights[q].1.lane(j),
                };
                (ta, va, ga) = (ts[l], b.r[l].x, Some(grads[q].lane(j)));
                // (Only a whole batch goes on to the next, whose front is lane 7.)
                loc_a = loc_front;
                ints_a = ints_front;
                (r_a, n_a) = (Some(b.r[l]), ok[j].then(|| nq.lane(j).into()));
                k += taken as f32;
            }
            if taken < LANES {
                if taken == n {
                    next = b.next;
                }
                break;
            }
        }
        if let Some(r) = r_a {
            // The last sample taken becomes the previous one, as `finish_into` leaves it.
            *a = Sample {
                t: ta,
                q: run.at(ta).into(),
                value: r.x,
                valued: true,
                cell: a.cell,
                color: None,
                normal: n_a,
                emph: None,
                tf: None,
                light: Some(la),
                grad: ga.filter(|_| lit).map(Vec3::from),
            };
            self.counters.volume_samples += (k - k0) as u64;
        }
        (k, next)
    }
}

/// What [`light4`] lights with.
struct LightCtx<'a> {
    ps: &'a PreparedScene,
    vol: &'a PreparedVolume,
    window: Option<&'a Window>,
    ray: &'a Ray,
    m: &'a crate::prepare::MaterialInfo,
    lit: bool,
    /// The lights are [`crate::shade::directional`]: four lanes to a register.
    soa: bool,
}

/// The normals of four index-space gradients and the lighting at ray times `at` (a
/// function, not a closure, so that the lean loop's x86-64-v3 copy inlines it with its
/// features).
#[inline(always)]
fn light4(c: &LightCtx, g: Vec3x4, at: &[f32; 4]) -> ((Vec3x4, [bool; 4]), (Vec3x4, Vec3x4)) {
    if !c.lit {
        return (
            (Vec3x4::ZERO, [false; 4]),
            (Vec3x4::splat(Vec3::ONE), Vec3x4::ZERO),
        );
    }
    let (nq, ok) = if c.soa {
        let (nq, ok) = normals_x4(g, c.vol.normal_scale);
        (nq, std::array::from_fn(|i| ok.test(i)))
    } else {
        let (nq, ok) = normals_from_gradients(g.lanes(), c.vol.normal_scale);
        (Vec3x4::from_lanes(nq), ok)
    };
    let dir = c.ray.dir;
    let lq = if c.soa {
        light_x4(c.m, nq, BVec4A::from_array(ok), dir, &c.ps.lights)
    } else {
        let lq = light_lanes(
            c.m,
            nq.lanes(),
            ok,
            dir,
            |i| c.ray.at(at[i]),
            &c.ps.lights,
            true,
            |i, l, d| visibility(c.ps, Some(c.vol), c.window, l, c.ray.at(at[i]), d, false),
        );
        (
            Vec3x4::from_lanes(lq.map(|l| l.diffuse)),
            Vec3x4::from_lanes(lq.map(|l| l.specular)),
        )
    };
    ((nq, ok), lq)
}
