//! The lean loop for a pre-integrated transfer function ([`crate::preint`]): eight
//! samples at a time as in `lean`, but each slab between two samples composited from
//! its pre-integrated extinction and albedo, lit with the mean of its two samples'
//! lighting — lane by lane the
//! operations of [`Tracer::preintegrated`], so the pixel does not depend on which loop
//! took a slab.

use super::lanes::{Batch, Run};
use super::*;
use crate::preint::PreIntegral;
use crate::prepare::{CellInfo, TfTable};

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
        let (dir, min_t) = (self.ray.dir, ps.min_transmittance);
        let (ray, window) = (self.ray, self.blk.window);
        // The previous sample: its time, value, integral functions and lighting; the
        // packed blend and normal of the last sample taken, once one is.
        let (mut ta, mut va) = (a.t, a.value);
        let mut la = self.lighting(a, ci.material);
        let (mut r_a, mut n_a) = (None, None);
        let k0 = k;
        let mut next = None;
        let mut b = Batch::default();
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
            // Each sample's normal and lighting, four lanes to a register (where the
            // lights allow it), as `finish_into` and `lighting` work them out; then each
            // slab from the sample before (lane `i − 1`, `a` for lane 0) to lane `i`: its
            // pre-integrated albedo lit with the mean of its ends' lighting.
            let mut normals = [(Vec3x4::ZERO, [false; 4]); QUADS];
            let mut lights = [(Vec3x4::ZERO, Vec3x4::ZERO); QUADS];
            let mut cols = [Vec3A::ZERO; LANES];
            let mut opacity = [(0.0f32, 0.0f32); LANES];
            let mut arg = [0.0f32; LANES];
            let (mut v_front, mut l_front) = (va, la);
            for h in 0..QUADS {
                if 4 * h >= n {
                    break;
                }
                let (nq, ok) = if !lit {
                    (Vec3x4::ZERO, [false; 4])
                } else {
                    let (_, g) = Vec3x4::from_wxyz(b.quad(h));
                    let g = g.scale(Vec4::splat(0.5));
                    if soa {
                        let (nq, ok) = normals_x4(g, vol.normal_scale);
                        (nq, std::array::from_fn(|i| ok.test(i)))
                    } else {
                        let (nq, ok) = normals_from_gradients(g.lanes(), vol.normal_scale);
                        (Vec3x4::from_lanes(nq), ok)
                    }
                };
                let (d, sp) = if soa {
                    light_x4(&m, nq, BVec4A::from_array(ok), dir, &ps.lights)
                } else {
                    let lq = light_lanes(
                        &m,
                        nq.lanes(),
                        ok,
                        dir,
                        |i| ray.at(ts[4 * h + i]),
                        &ps.lights,
                        true,
                        |i, l, d| {
                            if 4 * h + i < n {
                                visibility(
                                    ps,
                                    Some(vol),
                                    window,
                                    l,
                                    ray.at(ts[4 * h + i]),
                                    d,
                                    false,
                                )
                            } else {
                                1.0
                            }
                        },
                    );
                    (
                        Vec3x4::from_lanes(lq.map(|l| l.diffuse)),
                        Vec3x4::from_lanes(lq.map(|l| l.specular)),
                    )
                };
                (normals[h], lights[h]) = ((nq, ok), (d, sp));
                let vb = Vec4::from_array(std::array::from_fn(|i| b.r[4 * h + i].x));
                let (tau, albedo) = pre.slabs(tab, Vec4::new(v_front, vb.x, vb.y, vb.z), vb);
                // (`Lighting::mean` and `apply`, four lanes at a time.)
                let half = Vec4::splat(0.5);
                let mean_d = d.after(l_front.diffuse).add(d).scale(half);
                let mean_s = sp.after(l_front.specular).add(sp).scale(half);
                let c = albedo.times(mean_d).add(mean_s).lanes();
                for j in 0..4 {
                    let i = 4 * h + j;
                    let t0 = if i == 0 { ta } else { ts[i - 1] };
                    cols[i] = c[j];
                    (opacity[i].0, arg[i]) = (tau[j], -tau[j] * (ts[i] - t0));
                }
                (v_front, l_front) = (
                    vb.w,
                    Lighting {
                        diffuse: d.lane(3),
                        specular: sp.lane(3),
                    },
                );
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
                (ta, va) = (ts[l], b.r[l].x);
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
                tf: Some(tab.lookup(r.x)),
                light: Some(la),
            };
            self.counters.volume_samples += (k - k0) as u64;
        }
        (k, next)
    }
}
