//! The lean loop: eight samples at a time through a block's packed voxels, shaded and
//! composited together, for the stretches where nothing but one cell's voxels is met.

use super::lanes::{Batch, Run, Stride};
use super::*;

impl Tracer<'_> {
    /// [`Self::march_lean`]'s body, for the x86-64-v3 copy (`FAST`) or the portable one.
    #[inline(always)]
    pub(super) fn march_lean_in<const FAST: bool>(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
        stop: f32,
        slab: Slab,
    ) -> Option<Option<(f32, Vec4)>> {
        let ci = vol.cell(a.cell);
        let cell = a.cell;
        let (step, k_end) = (self.ps.step, self.cur.k_end);
        let (q0, dq) = (self.q0, self.dq);
        let (bsp, dims) = (self.blk.bsp, vol.info.dims);
        let run = Run::<FAST> {
            vol,
            p,
            w,
            stride: Stride {
                q0: q0.into(),
                dq: dq.into(),
                step,
                k_end,
                stop,
                slab,
            },
            next_row: self.next_row,
            bsp,
            dims,
            cell,
            bounds: vol.class.bounds(cell).filter(|_| w.labels.is_none()),
            pairs: if FAST { vol.half_pairs(p) } else { None },
        };
        let mut b = Batch::default();
        let mut k = self.cur.k_next;
        if ci.sigma <= 0.0 {
            // An invisible cell: its samples need no normal, colour or composite
            // (`finish_into` leaves them bare, `interval` adds nothing); only their values
            // and cells are read, to find where the cell ends.
            if self.done() {
                return Some(None);
            }
            let (k0, mut last) = (k, None);
            let mask = bsp.and_then(|t| t.invisible_corners(cell));
            let (read, next) = match mask {
                Some(mask) => {
                    let (end, read, next) = run.skim(k, mask, &mut last);
                    k = end;
                    (read, next)
                }
                None => {
                    loop {
                        let n = run.gather(k, &mut b);
                        if n > 0 {
                            last = Some((b.t[n - 1], Some(b.r[n - 1].x)));
                            k += n as f32;
                        }
                        if n < LANES {
                            break;
                        }
                    }
                    ((k - k0) as u64, b.next)
                }
            };
            if let Some((t, v)) = last {
                *a = Sample::bare(t, run.at(t).into(), v, cell);
                self.counters.volume_samples += read;
                self.counters.samples_skipped += (k - k0) as u64 - read;
            }
            self.cur.k_next = k;
            return Some(next);
        }
        if !self.ps.allowed(ci.material, self.mask(), 0) {
            return None;
        }
        if let (Some(pre), Some(tab)) = (&vol.pre, &vol.tf) {
            let (k, next) = self.march_lean_pre(a, &run, ci, pre, tab, k);
            self.cur.k_next = k;
            return Some(next);
        }
        let ps = self.ps;
        let m = ps.materials[ci.material as usize];
        let lit = m.phong && !ps.lights.is_empty();
        let soa = self.blk.directional;
        let tf = vol.tf.as_ref();
        let (dir, min_t) = (self.ray.dir, ps.min_transmittance);
        let (ray, window) = (self.ray, self.blk.window);
        // The previous sample: its time, colour (cached, as `color` leaves it) and
        // extinction; the packed blend of the last sample taken, once one is.
        let mut ta = a.t;
        let mut col_a = Vec3A::from(self.color(a, a.cell));
        let mut sig_a = tf.map(|t| a.tf.unwrap_or_else(|| t.lookup(a.value)).0);
        let mut r_a = None;
        let k0 = k;
        // The sample of another cell the loop stopped at, if it stopped there.
        let mut next = None;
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
            // Their transfer-function values, normals, colours and opacities, lane by
            // lane as `finish_into`, `color` and `interval` would work them out: four
            // lanes to a register (where the lights allow it), and only the quads that
            // hold samples.
            let ts = b.t;
            let mut cols = [Vec3A::ZERO; LANES];
            let mut sig = [ci.sigma; LANES];
            for h in 0..QUADS {
                if 4 * h >= n {
                    break;
                }
                let (values, g) = Vec3x4::from_wxyz(b.quad(h));
                let base = match tf {
                    Some(tab) => {
                        let (s4, c4) = tab.lookup_x4(values);
                        sig[4 * h..4 * h + 4].copy_from_slice(&s4.to_array());
                        c4
                    }
                    None => Vec3x4::splat(m.color),
                };
                let g = g.scale(Vec4::splat(0.5));
                let (normals, has_n) = if !lit {
                    (Vec3x4::ZERO, BVec4A::FALSE)
                } else if soa {
                    normals_x4(g, vol.normal_scale)
                } else {
                    let (n, ok) = normals_from_gradients(g.lanes(), vol.normal_scale);
                    (Vec3x4::from_lanes(n), BVec4A::from_array(ok))
                };
                let c = if soa {
                    shade_x4(&m, base, normals, has_n, dir, &ps.lights).lanes()
                } else {
                    shade_lanes(
                        &m,
                        base.lanes(),
                        normals.lanes(),
                        std::array::from_fn(|i| has_n.test(i)),
                        dir,
                        |i| ray.at(ts[4 * h + i]),
                        &ps.lights,
                        true,
                        // (Asked only for lights that cast shadows, as `shade_at` asks, and
                        // not for the quad's lanes past the batch.)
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
                    )
                };
                cols[4 * h..4 * h + 4].copy_from_slice(&c);
            }
            let mut opacity = [(ci.sigma, ci.alpha_step); LANES];
            if let Some(sa) = sig_a {
                let mut arg = [0.0f32; LANES];
                for i in 0..LANES {
                    let (sa, ta) = if i == 0 {
                        (sa, ta)
                    } else {
                        (sig[i - 1], ts[i - 1])
                    };
                    let s = sa + (sig[i] - sa) * 0.5;
                    (opacity[i].0, arg[i]) = (s, -s * (ts[i] - ta));
                }
                let e = exp_lanes(arg);
                for i in 0..LANES {
                    opacity[i].1 = 1.0 - e[i];
                }
            }
            // Composite them in order.
            let c: [Vec3A; LANES] =
                std::array::from_fn(|i| (if i == 0 { col_a } else { cols[i - 1] } + cols[i]) * 0.5);
            let taken = entry.absorb_lanes(n, min_t, &c, &opacity, ta, &ts);
            if taken > 0 {
                (ta, col_a) = (ts[taken - 1], cols[taken - 1]);
            }
            if taken > 0 {
                sig_a = tf.map(|_| sig[taken - 1]);
                r_a = Some(b.r[taken - 1]);
                k += taken as f32;
            }
            if taken < LANES {
                // (Where every sample gathered was taken, the gathering's stop is next.)
                if taken == n {
                    next = b.next;
                }
                break;
            }
        }
        if let Some(r) = r_a {
            // The last sample taken becomes the previous one, as `finish_into` and
            // `color` leave it: its normal and transfer-function values from its blend
            // by the one-sample functions (the same bits as its lane's).
            let (value, g) = (r.x, Vec3::new(r.y, r.z, r.w) * 0.5);
            *a = Sample {
                t: ta,
                q: run.at(ta).into(),
                value,
                valued: true,
                cell,
                color: Some(col_a.into()),
                normal: lit
                    .then(|| normal_from_gradient(g, vol.normal_scale))
                    .flatten(),
                emph: None,
                tf: tf.map(|t| t.lookup(value)),
                light: None,
                grad: lit.then_some(g),
            };
            self.counters.volume_samples += (k - k0) as u64;
        }
        self.cur.k_next = k;
        Some(next)
    }
}
