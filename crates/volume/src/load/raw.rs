//! Headerless raw volumes with an explicit layout.

use super::{data_size, decode, read_voxels, FileType};
use crate::{Grid, VolumeError};
use brewster_math::Vec3;
use std::fs::File;
use std::io::{BufReader, Seek, SeekFrom};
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
    let size = data_size(spec.dims, spec.ty, path)?;
    let mut f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    f.seek(SeekFrom::Start(spec.header_bytes))
        .map_err(|e| VolumeError::io(path, e))?;
    let bytes = read_voxels(BufReader::new(f), size, path)?;
    let data = decode(&bytes, spec.ty, spec.big_endian, None);
    Grid::new(spec.dims, spec.spacing, Vec3::ZERO, data, path)
}
