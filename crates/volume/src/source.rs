//! Where voxels come from when they are needed: a [`SliceSource`] hands out one z-slice
//! at a time, so the renderer can keep only a few slices resident (paper §3.2: "at most
//! four slices of raw data in system memory"). An in-memory [`Grid`] is one source;
//! file-backed sources read slices from disk on demand.

use crate::{Grid, VolumeError};
use brewster_math::{Aabb, Vec3};
use std::fmt::Debug;

/// The geometry of a volume: voxel counts, spacing and origin.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VolumeInfo {
    /// Voxel counts along x, y, z.
    pub dims: [usize; 3],
    /// Distance between neighbouring voxel centres (world units).
    pub spacing: Vec3,
    /// World position of voxel (0, 0, 0).
    pub origin: Vec3,
}

impl VolumeInfo {
    /// The box from the first voxel centre to the last; an axis with a single voxel gets
    /// the thickness of one voxel around it so the data is never a zero-width slab.
    pub fn bounds(&self) -> Aabb {
        let mut lo = self.origin;
        let mut hi = self.origin;
        for a in 0..3 {
            if self.dims[a] > 1 {
                hi[a] += (self.dims[a] - 1) as f32 * self.spacing[a];
            } else {
                lo[a] -= 0.5 * self.spacing[a];
                hi[a] += 0.5 * self.spacing[a];
            }
        }
        Aabb::new(lo, hi)
    }

    /// Voxels in one z-slice.
    pub fn slice_len(&self) -> usize {
        self.dims[0] * self.dims[1]
    }
}

/// A volume that can be read one z-slice at a time.
pub trait SliceSource: Send + Sync + Debug {
    /// Dimensions, spacing and origin.
    fn info(&self) -> VolumeInfo;

    /// Append slice `k` (x fastest, then y) to `out` as floats; non-finite voxels become 0.
    fn read_slice(&self, k: usize, out: &mut Vec<f32>) -> Result<(), VolumeError>;

    /// True when the voxels are already in memory (reading a slice costs no I/O).
    fn in_memory(&self) -> bool;
}

impl SliceSource for Grid {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            dims: self.dims,
            spacing: self.spacing,
            origin: self.origin,
        }
    }

    fn read_slice(&self, k: usize, out: &mut Vec<f32>) -> Result<(), VolumeError> {
        let n = self.dims[0] * self.dims[1];
        let start = out.len();
        self.data.extend_f32(k * n..(k + 1) * n, out);
        for v in &mut out[start..] {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
        Ok(())
    }

    fn in_memory(&self) -> bool {
        true
    }
}
