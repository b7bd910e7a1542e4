//! Voxel data: the scalar [`Grid`] with spacing and origin, its loaders (NIfTI-1,
//! MetaImage, raw, slice stacks), the procedural head [`phantom`], and [`classify`]:
//! mapping scalar values or labels to material ids with selectable [`Interpolation`].
//!
//! World coordinates of voxel `(i, j, k)` are `origin + direction · ((i, j, k) × spacing)`
//! in the scene's patient frame ([`frame`]: LPS unless the scene says RAS); the data is
//! point-sampled at voxel centres and the volume's box runs from the first centre to the
//! last. Loaders go in `load/`, one file per format (and `array.rs` places arrays another
//! program hands over by the same rules); new classification schemes go in
//! `classify.rs`.

#![forbid(unsafe_code)]

pub mod array;
pub mod classify;
mod error;
pub mod frame;
mod grid;
pub mod load;
pub mod phantom;
mod source;

pub use classify::{Classification, Interpolation, MaterialId, Range, Transfer, EMPTY};
pub use error::VolumeError;
pub use frame::{Placement, WorldFrame};
pub use grid::{rescaled, Grid, ScalarData, ScalarType, Voxel};
pub use source::{SliceSource, VolumeInfo};
