//! The general march from sample to sample, and the choice of the lean loop's copy
//! (x86-64-v3 or portable, [`crate::isa`]).

use super::*;

impl Tracer<'_> {
    /// The sample loop's common case, run tight: from sample `a` on, while the next
    /// sample lies in this block, outside empty space, in `a`'s cell, with no surface or
    /// cut boundary before it, take it and integrate up to it — exactly what [`Self::run`]
    /// and [`Self::integrate`] would do with it, without their per-sample bookkeeping
    /// (only blocks with packed voxels). Where the lean loop stops at a sample of another
    /// cell (a material boundary), that sample is taken and integrated here as `run`
    /// would, and the march goes on from it. Leaves the last sample taken in `a`; a
    /// sample that fails another condition is left for the general loop.
    pub(super) fn march(&mut self, a: &mut Sample, xs: &mut Vec<(f32, u32)>) {
        let (Some(vol), Some(p), Some(w)) = (self.vol, self.blk.packed, self.blk.window) else {
            return;
        };
        let step = self.ps.step;
        loop {
            let Some((t, r)) = self.march_once(a, vol, p, w) else {
                return;
            };
            // The lean loop stopped at a sample of another cell: take it as `run` would
            // (the same sample, the same integration), from the blend already read, and
            // march on from it.
            if self.done() {
                return;
            }
            debug_assert_eq!(t, self.cur.k_next * step);
            let q = self.q0 + self.dq * t;
            let (value, g) = (r.x, (Vec3A::new(r.y, r.z, r.w) * 0.5).into());
            let cell = vol.cell_at(w, q, value);
            self.counters.volume_samples += 1;
            let mut s = self.finish_sample(t, q, value, cell, Some(g));
            debug_assert_ne!(a.cell, s.cell);
            self.ensure_value(a);
            self.integrate(a, &mut s, xs);
            self.cur.k_next += 1.0;
            *a = s;
            if self.done() || self.cur.k_next > self.cur.k_end {
                return;
            }
        }
    }

    /// One stretch of [`Self::march`]: from sample `a` while the samples stay in its
    /// cell; returns the sample of another cell the lean loop stopped at, if it did.
    #[inline]
    fn march_once(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
    ) -> Option<(f32, Vec4)> {
        let step = self.ps.step;
        self.cuts_to(a.t);
        if self.cut_away() {
            // Cutting objects remove every visible material from here until the cut-away
            // state ends or a surface comes: no sample before that can change the pixel.
            // Jump to the last one in this block and take it as the previous sample,
            // exactly as stepping through would have left it.
            let stop = self.next_hit().min(self.cut_away_until());
            if let Some(last) = self.last_cut_away(stop) {
                *a = self.land(last);
            }
            return None;
        }
        let stop = self.next_hit().min(self.next_cut_change());
        let slab = self.blk.slab;
        if self.blk.lean {
            if let Some(next) = self.march_lean(a, vol, p, w, stop, slab) {
                return next;
            }
        }
        // The previous and the next sample alternate between two slots (no copy per
        // sample); `prev` is the one holding the previous.
        let mut slots = [*a, *a];
        let mut prev = 0;
        while !self.done() && self.cur.k_next <= self.cur.k_end {
            let t = self.cur.k_next * step;
            if t > stop {
                break;
            }
            let q = self.q0 + self.dq * t;
            if !slab.contains(q.z) || self.empty_cell(q).is_some() {
                break;
            }
            let (value, g) = vol.value_gradient(p, q);
            let cell = vol.cell_at(w, q, value);
            if cell != a.cell {
                break;
            }
            self.counters.volume_samples += 1;
            let [s0, s1] = &mut slots;
            let (pa, pb) = if prev == 0 { (s0, s1) } else { (s1, s0) };
            (pb.t, pb.q, pb.value, pb.valued, pb.cell) = (t, q, value, true, cell);
            self.finish_into(pb, Some(g));
            self.interval(pa, pb);
            prev ^= 1;
            self.cur.k_next += 1.0;
        }
        *a = slots[prev];
        None
    }

    /// [`Self::march`] where the scene is lean ([`PreparedScene::lean`]): four samples at
    /// a time, the same samples, normals, transfer-function values, colours and
    /// composites, in the same floating-point operations as [`Self::finish_into`],
    /// [`Self::color`] and [`Self::interval`] (so the pixel does not depend on which loop
    /// took a sample), with everything the general functions look up per sample — the
    /// material, the lights, the table — fetched once and the previous sample kept in
    /// registers; in an invisible cell only values and cells are read. Returns `None`
    /// (having done nothing) for a visible cell the cutting objects in force remove, and
    /// otherwise the sample of another cell it stopped at, if that is why it stopped.
    #[inline]
    fn march_lean(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
        stop: f32,
        slab: Slab,
    ) -> Option<Option<(f32, Vec4)>> {
        #[cfg(target_arch = "x86_64")]
        if crate::isa::fast() {
            // SAFETY: the x86-64-v3 kernels run only where the processor has AVX2, FMA and
            // F16C.
            return unsafe { self.march_lean_v3(a, vol, p, w, stop, slab) };
        }
        self.march_lean_in::<false>(a, vol, p, w, stop, slab)
    }

    /// The lean loop compiled for x86-64-v3 (its kernels inlined with AVX2, FMA and F16C).
    ///
    /// # Safety
    /// The processor has AVX2, FMA and F16C.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(
        enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
    )]
    unsafe fn march_lean_v3(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
        stop: f32,
        slab: Slab,
    ) -> Option<Option<(f32, Vec4)>> {
        self.march_lean_in::<true>(a, vol, p, w, stop, slab)
    }
}
