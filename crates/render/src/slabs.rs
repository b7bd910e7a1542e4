//! The blocks' slabs along z (paper §1: the volume in blocks of slices): which slices a
//! block holds, which block owns a sample, where a ray leaves a slab.

/// The slab boundaries: slice indices `0 = p_0 < p_1 < … < p_n = nz − 1`. Block `j`
/// spans slices `p_j ..= p_{j+1}`; in index-space z it owns `[p_j, p_{j+1})` (the first
/// block everything below, the last everything above).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct BlockPlan {
    pub planes: Vec<usize>,
}

impl BlockPlan {
    /// Blocks of `gaps` slice gaps (`gaps + 1` slices) over `nz` slices.
    pub fn new(nz: usize, gaps: usize) -> BlockPlan {
        let gaps = gaps.max(1);
        let mut planes = vec![0];
        let last = nz.saturating_sub(1);
        while *planes.last().expect("non-empty") < last {
            let next = (planes.last().expect("non-empty") + gaps).min(last);
            planes.push(next);
        }
        if planes.len() == 1 {
            planes.push(0);
        }
        BlockPlan { planes }
    }

    /// One block holding everything (no volume, or a fully resident volume).
    pub fn single(nz: usize) -> BlockPlan {
        BlockPlan::new(nz, nz.max(2))
    }

    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.planes.len() - 1
    }

    /// The block owning index-space height `qz`.
    #[inline]
    pub fn owner(&self, qz: f32) -> usize {
        let interior = &self.planes[1..self.planes.len() - 1];
        interior.partition_point(|&p| p as f32 <= qz)
    }

    /// Block `j`'s slab in index-space z, worked out once for a block's rays:
    /// [`Slab::owns`] answers `owner(qz) == j` with two comparisons instead of a search.
    #[inline]
    pub fn slab(&self, j: usize) -> Slab {
        let lo = if j == 0 {
            f32::NEG_INFINITY
        } else {
            self.planes[j] as f32
        };
        let hi = if j + 1 == self.len() {
            f32::INFINITY
        } else {
            self.planes[j + 1] as f32
        };
        Slab {
            lo,
            hi,
            first: j == 0,
        }
    }

    /// Slices that must be resident to sample anywhere in block `j` with gradients:
    /// one slice beyond each end (four slices for a two-slice block).
    pub fn window(&self, j: usize, nz: usize) -> (usize, usize) {
        let lo = self.planes[j].saturating_sub(1);
        let hi = (self.planes[j + 1] + 1).min(nz.saturating_sub(1));
        (lo, hi)
    }
}

/// A block's slab in index-space z, `[lo, hi)`; the first block reaches down and the
/// last up without end.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Slab {
    lo: f32,
    hi: f32,
    /// The first block's slab, which also owns NaN heights.
    first: bool,
}

impl Slab {
    /// Whether this slab's block owns height `qz` (`owner(qz)` is the block).
    #[inline]
    pub fn owns(self, qz: f32) -> bool {
        if qz.is_nan() {
            self.first
        } else {
            self.contains(qz)
        }
    }

    /// True when height `qz` (not NaN) lies in the slab.
    #[inline]
    pub fn contains(self, qz: f32) -> bool {
        self.lo <= qz && (qz < self.hi || self.hi == f32::INFINITY)
    }

    /// The slab's lower and upper bound (`∞` for the last block's).
    #[inline(always)]
    pub fn bounds(self) -> (f32, f32) {
        (self.lo, self.hi)
    }

    /// The ray parameter at which height `qz0 + dqz · t` leaves the slab (∞ if never):
    /// where a search for the block's last sample along a ray starts.
    #[inline]
    pub fn exit(self, qz0: f32, dqz: f32) -> f32 {
        crate::lattice::exit_1d(self.lo, self.hi, qz0, dqz)
    }
}
