//! A sample's value, cell, colour and normal read from the volume (packed voxels or
//! the general reconstruction), and the runs of empty space the BSP lets a ray skip.

use super::*;

impl Tracer<'_> {
    /// Samples from `k_next` on that lie in the current empty BSP leaf (and block) change
    /// nothing but the surfaces between them: composite those, and leave the last sample
    /// of the run as `prev` (its value unread). Membership of sample `k` in the leaf is
    /// monotone in `k` (positions are monotone in `k`), so the run is found by galloping.
    pub(super) fn skip_empty_run(&mut self, cell: u32, step: f32) {
        let dims = self.vol.expect("volume").info.dims;
        let q = self.q0 + self.dq * (self.cur.k_next * step);
        let rect = self
            .blk
            .bsp
            .expect("empty cells come from the BSP")
            .empty_rect(q.x, q.y, dims, cell);
        let slab = self.blk.slab;
        let inside = |k: f32| {
            let q = self.q0 + self.dq * (k * step);
            slab.contains(q.z) && rect.contains(q.x, q.y, dims)
        };
        let first = self.cur.k_next;
        // Where the ray leaves the leaf's rectangle or the block's slab: a guess that the
        // search starts from (the answer is the predicate's, whatever the guess).
        let t_exit = rect
            .exit([self.q0.x, self.q0.y], [self.dq.x, self.dq.y], dims)
            .min(slab.exit(self.q0.z, self.dq.z));
        let lo = last_inside_near(first, self.cur.k_end, t_exit / step, inside);
        let t_last = lo * step;
        self.hits_before(t_last, true);
        self.counters.samples_skipped += (lo - first + 1.0) as u64;
        let q = self.q0 + self.dq * t_last;
        self.cur.prev = Some(Sample::bare(t_last, q, None, cell));
        self.cur.k_next = lo + 1.0;
    }

    /// Read a skipped sample's value (only boundary placement between two different
    /// cells needs it).
    #[inline]
    pub(super) fn ensure_value(&mut self, s: &mut Sample) {
        if !s.valued {
            s.value = self.read_value(s.q).0;
            s.valued = true;
            self.counters.volume_samples += 1;
        }
    }

    /// The empty cell of `q`'s 2-D BSP cell, if every value there is one invisible cell.
    #[inline]
    pub(super) fn empty_cell(&mut self, q: Vec3) -> Option<u32> {
        let bsp = self.blk.bsp?;
        bsp.empty_at(q.x, q.y, self.vol.expect("volume").info.dims)
    }

    /// The invisible cell a sample at `q` falls into, known from the block's corner
    /// masks without reading it (only blocks with packed voxels have them).
    #[inline]
    fn invisible_corner(&self, q: Vec3) -> Option<u32> {
        let (bsp, p) = (
            self.blk.bsp.filter(|b| b.has_corner_masks())?,
            self.blk.packed?,
        );
        let (_, _, [i, j, k]) = self.vol?.lattice.corner_ij(q.into(), p.z0);
        bsp.invisible_at(i, j, k as usize, p.z0)
    }

    /// Take the volume sample at `t`. Its normal is computed here, while the data around
    /// it is resident, whenever its material is visible and lit.
    #[inline]
    pub(super) fn sample(&mut self, t: f32, q: Vec3) -> Sample {
        if let Some(cell) = self.empty_cell(q).or_else(|| self.invisible_corner(q)) {
            // In an empty region of the block, or at a corner whose voxels all lie in
            // one invisible cell: the cell is known, nothing to read (an invisible
            // sample has no normal, emphasis or transfer-function values; its value is
            // read if a boundary between it and the next sample needs it).
            self.counters.samples_skipped += 1;
            return Sample::bare(t, q, None, cell);
        }
        let vol = self.vol.expect("sampling needs a volume");
        let w = self.blk.window.expect("sampling needs resident slices");
        if let Some(p) = self.blk.packed {
            prefetch_next_row(vol, p, self.blk.slab, self.next_row, t);
        }
        let (value, packed_g) = self.read_value(q);
        let cell = vol.cell_at(w, q, value);
        self.counters.volume_samples += 1;
        self.finish_sample(t, q, value, cell, packed_g)
    }

    /// The reconstructed value at `q`, with its gradient when the block's packed voxels
    /// give it for free.
    #[inline]
    pub(super) fn read_value(&self, q: Vec3) -> (f32, Option<Vec3>) {
        let vol = self.vol.expect("sampling needs a volume");
        match self.blk.packed {
            Some(p) => {
                let (v, g) = vol.value_gradient(p, q);
                (v, Some(g))
            }
            None => (
                vol.value(self.blk.window.expect("resident slices"), q),
                None,
            ),
        }
    }

    /// The sample at `t` (index-space `q`) of reconstructed `value` in `cell`: its
    /// normal (from the packed gradient when there is one), boundary emphasis and
    /// transfer-function values, as far as its material needs them.
    #[inline]
    pub(super) fn finish_sample(
        &self,
        t: f32,
        q: Vec3,
        value: f32,
        cell: u32,
        packed_g: Option<Vec3>,
    ) -> Sample {
        let mut s = Sample::bare(t, q, Some(value), cell);
        self.finish_into(&mut s, packed_g);
        s
    }

    /// [`Self::finish_sample`] in place: fill in `s`'s normal, emphasis and
    /// transfer-function values from its value and cell (no copy of the sample).
    #[inline]
    pub(super) fn finish_into(&self, s: &mut Sample, packed_g: Option<Vec3>) {
        let (q, value, cell) = (s.q, s.value, s.cell);
        let vol = self.vol.expect("sampling needs a volume");
        let ci = vol.cell(cell);
        let visible = ci.sigma > 0.0;
        let lit =
            visible && self.ps.materials[ci.material as usize].phong && !self.ps.lights.is_empty();
        let emphasis = self.ps.boundary.filter(|_| visible);
        let g = (lit || emphasis.is_some()).then(|| {
            packed_g.unwrap_or_else(|| {
                let w = self.blk.window.expect("sampling needs resident slices");
                vol.gradient(w, q, self.ps.gradient)
            })
        });
        let (normal, grad) = match (lit, g) {
            (true, Some(g)) => (normal_from_gradient(g, vol.normal_scale), Some(g)),
            _ => (None, None),
        };
        let emph = match (emphasis, g) {
            (Some(b), Some(g)) => Some(b.factor(g.length())),
            _ => None,
        };
        let tf = match &vol.tf {
            // (A pre-integrated slab reads the table between the samples, not at them.)
            Some(t) if visible && vol.pre.is_none() => Some(t.lookup(value)),
            _ => None,
        };
        s.color = None;
        s.light = None;
        s.grad = grad;
        s.normal = normal;
        s.emph = emph;
        s.tf = tf;
    }
}
