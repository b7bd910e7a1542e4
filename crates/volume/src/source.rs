//! Where voxels come from when they are needed: a [`SliceSource`] hands out one z-slice
//! at a time, so the renderer can keep only a few slices resident (paper §3.2: "at most
//! four slices of raw data in system memory"). An in-memory [`Grid`] is one source;
//! file-backed sources read slices from disk on demand.

use crate::{Grid, VolumeError};
use brewster_math::{Aabb, Isometry, Mat3, Vec3};
use std::fmt::Debug;

/// The geometry of a volume: voxel counts, spacing, origin and the directions of its
/// index axes. Voxel `(i, j, k)` sits at `origin + direction · ((i, j, k) × spacing)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VolumeInfo {
    /// Voxel counts along x, y, z.
    pub dims: [usize; 3],
    /// Distance between neighbouring voxel centres (world units).
    pub spacing: Vec3,
    /// World position of voxel (0, 0, 0).
    pub origin: Vec3,
    /// World directions of the index axes i, j, k (columns, orthonormal); the identity
    /// when the grid's axes are the world's.
    pub direction: Mat3,
}

impl VolumeInfo {
    /// An axis-aligned volume's geometry.
    pub fn aligned(dims: [usize; 3], spacing: Vec3, origin: Vec3) -> VolumeInfo {
        VolumeInfo {
            dims,
            spacing,
            origin,
            direction: Mat3::IDENTITY,
        }
    }

    /// World position of continuous voxel index `idx`.
    pub fn index_to_world(&self, idx: Vec3) -> Vec3 {
        self.origin + self.direction * (idx * self.spacing)
    }

    /// The rigid motion from the grid frame (`origin + index × spacing`, where the
    /// renderer traces) to the world; the identity for an axis-aligned volume.
    pub fn grid_to_world(&self) -> Isometry {
        if self.direction == Mat3::IDENTITY {
            Isometry::IDENTITY
        } else {
            Isometry::about(self.origin, self.direction)
        }
    }

    /// The box around the volume in world coordinates (its grid-frame box turned).
    pub fn world_bounds(&self) -> Aabb {
        let g = self.grid_to_world();
        let b = self.bounds();
        b.corners()
            .iter()
            .fold(Aabb::EMPTY, |acc, &c| acc.grow(g.point(c)))
    }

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
            direction: self.direction,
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
