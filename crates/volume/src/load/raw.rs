//! Headerless raw volumes with an explicit layout.

use super::{read_layout, FileType, Layout, Packing};
use crate::{Grid, VolumeError, VolumeInfo};
use brewster_math::Vec3;
use std::path::Path;

/// The layout of a raw file: what a header would have said.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSpec {
    /// Voxel counts x, y, z.
    pub dims: [usize; 3],
    /// Element type.
    pub ty: FileType,
    /// Byte order of multi-byte elements.
    pub big_endian: bool,
    /// Voxel spacing.
    pub spacing: Vec3,
    /// Bytes to skip before the data.
    pub header_bytes: u64,
}

/// Load a raw file laid out as `spec` says (x fastest).
pub fn load_raw(path: &Path, spec: &RawSpec) -> Result<Grid, VolumeError> {
    read_layout(&raw_layout(path, spec)?)
}

/// The layout a raw spec describes.
pub fn raw_layout(path: &Path, spec: &RawSpec) -> Result<Layout, VolumeError> {
    let info = VolumeInfo::aligned(spec.dims, spec.spacing, Vec3::ZERO);
    Layout::new(
        path,
        path,
        info,
        spec.header_bytes,
        spec.ty,
        spec.big_endian,
        None,
        Packing::Plain,
    )
}
