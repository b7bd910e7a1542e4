//! Point queries on the resident window of the volume: reconstruction (nearest,
//! trilinear, cubic B-spline), the cell of a position, and gradients (central
//! differences, Sobel, the B-spline's derivative). Index-space z is absolute; the window
//! holds slices `z0 ..= z1`, and a query must stay within it (a block's samples with
//! their gradients need one slice beyond each end: every stencil here reaches from
//! `floor(q) − 1` to `floor(q) + 2`).
//!
//! Packed blocks and their blends are in `packed`, the general reconstruction in
//! `reconstruct`; both are methods of [`PreparedVolume`]. The lattice they index is
//! [`crate::lattice`].

mod packed;
mod reconstruct;
#[cfg(test)]
pub(crate) mod tests;

use crate::lattice::{BRICK, BRICK_EDGE, BRICK_VOXELS};
use crate::prepare::PreparedVolume;
use crate::window::Window;
use brewster_math::{Vec3, Vec3A, Vec4};
use brewster_scene::{Gradient, Interpolation};
use rayon::prelude::*;

pub(crate) use packed::{HalfPairs, Packed};
