//! Cutting: where the cut mask removes the volume along a ray, and skipping past it.

use super::*;

impl Tracer<'_> {
    /// The last sample index in this block at or before `stop`, from the next sample on;
    /// `None` when the next sample already lies past `stop`, the block or the ray.
    pub(super) fn last_cut_away(&self, stop: f32) -> Option<f32> {
        let (step, slab) = (self.ps.step, self.blk.slab);
        let owned = |k: f32| {
            let (t, qz) = (k * step, self.q0.z + self.dq.z * (k * step));
            t <= stop && slab.contains(qz)
        };
        let first = self.cur.k_next;
        if first > self.cur.k_end || !owned(first) {
            return None;
        }
        let t_exit = stop.min(slab.exit(self.q0.z, self.dq.z));
        Some(last_inside_near(
            first,
            self.cur.k_end,
            t_exit / step,
            owned,
        ))
    }

    /// [`Self::run`]'s way through a clip plane's far side: where cutting objects remove
    /// every visible material from the previous sample (at a ray's first sample in the
    /// block, from `t`, once the surfaces before it are composited) to beyond `t`, the
    /// next sample, jump as [`Self::march`] would after taking that sample, without the
    /// empty runs and samples on the way (which change nothing there: they were most of a
    /// side view's work through a sagittal clip plane). Returns whether it jumped.
    pub(super) fn skip_cut_away(&mut self, t: f32) -> bool {
        if self.cur.cuts.is_empty() {
            return false;
        }
        let from = match &self.cur.prev {
            Some(p) => p.t,
            None => {
                self.hits_before(t, true);
                t
            }
        };
        if self.done() {
            // (An opaque surface before the first sample ended the ray.)
            return true;
        }
        self.cuts_to(from);
        if !self.cut_away() {
            return false;
        }
        let stop = self.cut_away_until();
        if t >= stop {
            return false;
        }
        let Some(last) = self.last_cut_away(stop) else {
            return false;
        };
        // Surfaces on the way are composited in order as the intervals between the
        // samples skipped would have composited them (those at the last sample's own
        // distance come after it, in the next interval).
        self.hits_before(last * self.ps.step, true);
        if self.done() {
            return true;
        }
        let after = last + 1.0;
        if after > self.cur.k_end || after * self.ps.step <= stop {
            // The block ends before the cut does (or the ray's samples end): the samples
            // after this stretch are removed too, or there are none, so no interval from
            // it will composite anything but surfaces, which are composited by their own
            // times. Leave no previous sample, as at a ray's start (and read no voxel),
            // and go on from the last sample the cut removes (the first the ray takes
            // again, in a later block; the blocks between find the ray idle unless they
            // hold objects or crossings it has not met, which they then composite).
            let step = self.ps.step;
            let resume = if after > self.cur.k_end {
                after
            } else {
                last_inside_near(after, self.cur.k_end, stop / step, |k| k * step <= stop)
            };
            self.counters.samples_skipped += (resume - self.cur.k_next) as u64;
            self.cur.prev = None;
            self.cur.k_next = resume;
            return true;
        }
        self.cur.prev = Some(self.land(last));
        true
    }

    /// True when the cutting objects in force allow none of the volume's visible
    /// materials (inside a clip plane's removed half-space).
    #[inline]
    pub(super) fn cut_away(&self) -> bool {
        self.cut_away_under(self.mask())
    }

    /// [`Self::cut_away`] under cut mask `mask`.
    #[inline]
    fn cut_away_under(&self, mask: u64) -> bool {
        mask != 0
            && self.vol.is_some_and(|v| {
                !v.cells
                    .iter()
                    .any(|c| c.sigma > 0.0 && self.ps.allowed(c.material, mask, 0))
            })
    }

    /// Where the cut boundaries ahead first leave a mask under which some visible
    /// material is allowed (∞ if none does): from the current cut-away position up to
    /// there, the volume stays removed, whichever cutting objects remove it (a cutting
    /// sphere's boundaries inside a clip plane's far side change nothing).
    pub(super) fn cut_away_until(&self) -> f32 {
        let (mut mask, cuts) = (self.mask(), &self.cur.cuts[self.cur.ci..]);
        for (i, e) in cuts.iter().enumerate() {
            mask = e.apply(mask);
            // (Boundaries at one distance all apply before the next sample.)
            if cuts.get(i + 1).is_none_or(|n| n.t > e.t) && !self.cut_away_under(mask) {
                return e.t;
            }
        }
        f32::INFINITY
    }
}
