//! Projections — maximum, minimum and average intensity along the ray (MIP, MinIP,
//! average; `set("blend", …)`): the volume's samples are not composited but reduced to
//! one value, shown at the end through the classification's colour and opacity of that
//! value. Surfaces composite as they do otherwise, so opaque geometry in front of the
//! volume hides it (hybrid MIP), and the projected value is placed where it lies along
//! the ray: surfaces in front of it cover it, it covers those behind.
//!
//! Every sample inside the volume counts (classification decides only how the result
//! looks), except where cutting objects remove the volume. For the maximum and minimum,
//! a sample whose BSP cell cannot hold a value beyond the one found so far is not read
//! (the cell's range bounds every trilinear or nearest value in it).

use super::*;
use brewster_scene::{Blend, Interpolation};

/// A ray's projection so far.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Projection {
    /// The samples taken and the sum of their values (the average).
    count: u64,
    sum: f64,
    /// The value chosen so far (the largest or smallest; the first, for the average)
    /// and the ray distance of its sample.
    best: Option<(f32, f32)>,
    /// The entry's colour and transmittance just before that sample: what the surfaces
    /// in front of it left.
    before: (Vec3, f32),
}

impl Projection {
    /// Take sample value `v` at `t`, where the entry stands at `entry`.
    #[inline]
    fn take(&mut self, blend: Blend, v: f32, t: f32, entry: &Entry) {
        if v.is_nan() {
            return;
        }
        let better = match (blend, self.best) {
            (_, None) => true,
            (Blend::Maximum, Some((b, _))) => v > b,
            (Blend::Minimum, Some((b, _))) => v < b,
            _ => false,
        };
        if better {
            self.best = Some((v, t));
            self.before = (entry.color, entry.transmittance);
        }
        self.count += 1;
        self.sum += v as f64;
    }
}

impl Tracer<'_> {
    /// The projection's walk through this block: every sample it owns, surfaces before
    /// each composited first, until the ray is opaque or leaves the block.
    pub(super) fn project(&mut self) {
        let (Some(vol), Some(_)) = (self.vol, self.blk.window) else {
            return;
        };
        let (blend, step, dims) = (self.ps.blend, self.ps.step, vol.info.dims);
        // (A cubic B-spline reads beyond a BSP cell's corners: no skipping there.)
        let bsp = self.blk.bsp.filter(|_| vol.interp != Interpolation::Cubic);
        while !self.done() && self.cur.k_next <= self.cur.k_end {
            let t = self.cur.k_next * step;
            let q = self.q0 + self.dq * t;
            if !self.blk.slab.owns(q.z) {
                break;
            }
            self.hits_before(t, true);
            if self.done() {
                break;
            }
            self.cuts_to(t);
            self.cur.k_next += 1.0;
            if self.cut_away() {
                self.counters.samples_skipped += 1;
                continue;
            }
            if let (Some((best, _)), Some([lo, hi])) = (
                self.cur.proj.best,
                bsp.and_then(|b| b.range_at(q.x, q.y, dims)),
            ) {
                let skip = match blend {
                    Blend::Maximum => hi <= best,
                    Blend::Minimum => lo >= best,
                    _ => false,
                };
                if skip {
                    self.counters.samples_skipped += 1;
                    continue;
                }
            }
            let v = self.read_value(q).0;
            self.counters.volume_samples += 1;
            self.cur.proj.take(blend, v, t, &self.cur.entry);
        }
    }
}

impl Cursor {
    /// Place the projected value into the entry once the ray is done: its colour and
    /// opacity ([`PreparedVolume::projected`]) behind what the surfaces in front of its
    /// sample left and in front of what those behind added. Nothing without a projection.
    pub(crate) fn finish_projection(&mut self, blend: Blend, vol: Option<&PreparedVolume>) {
        let proj = std::mem::take(&mut self.proj);
        let (Some((v, t)), Some(vol)) = (proj.best, vol) else {
            return;
        };
        let value = match blend {
            Blend::Average => (proj.sum / proj.count as f64) as f32,
            _ => v,
        };
        let (color, alpha) = vol.projected(value);
        let (c0, t0) = proj.before;
        let behind = self.entry.color - c0;
        self.entry.color = c0 + color * (alpha * t0) + behind * (1.0 - alpha);
        self.entry.transmittance *= 1.0 - alpha;
        if self.entry.depth >= t && t0 * (1.0 - alpha) <= crate::zbuffer::DEPTH_THRESHOLD {
            self.entry.depth = t;
        }
    }
}
