//! Volume loaders, one module per format, and [`load`], which picks one by the path.

mod metaimage;
mod nifti;
mod raw;
mod slices;

pub use self::metaimage::load_metaimage;
pub use self::nifti::load_nifti;
pub use self::raw::{load_raw, RawSpec};
pub use self::slices::load_slices;

use crate::{Grid, ScalarData, VolumeError};
use brewster_math::Vec3;
use std::io::Read;
use std::path::Path;

/// Element types found in files; the ones a [`Grid`] does not store are converted to f32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileType {
    /// u8
    U8,
    /// i8
    I8,
    /// i16
    I16,
    /// u16
    U16,
    /// i32
    I32,
    /// u32
    U32,
    /// f32
    F32,
    /// f64
    F64,
}

impl FileType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            FileType::U8 | FileType::I8 => 1,
            FileType::I16 | FileType::U16 => 2,
            FileType::I32 | FileType::U32 | FileType::F32 => 4,
            FileType::F64 => 8,
        }
    }

    /// Parse a name as used on the command line and in scenes (`u8`, `int16`, `float`…).
    pub fn parse(name: &str) -> Option<FileType> {
        Some(match name.to_ascii_lowercase().as_str() {
            "u8" | "uint8" | "uchar" => FileType::U8,
            "i8" | "int8" | "char" => FileType::I8,
            "i16" | "int16" | "short" => FileType::I16,
            "u16" | "uint16" | "ushort" => FileType::U16,
            "i32" | "int32" | "int" => FileType::I32,
            "u32" | "uint32" | "uint" => FileType::U32,
            "f32" | "float32" | "float" => FileType::F32,
            "f64" | "float64" | "double" => FileType::F64,
            _ => return None,
        })
    }
}

/// How to read a file beyond what its header says.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Replace the file's voxel spacing.
    pub spacing: Option<Vec3>,
    /// Layout of a headerless raw file (required for `.raw`/`.bin`/`.img` without header).
    pub raw: Option<RawSpec>,
    /// Distance between slices of a slice stack (pixel spacing comes from `spacing`).
    pub slice_spacing: Option<f32>,
}

/// Load a volume, choosing the format by the path: `.nii`/`.nii.gz` (NIfTI-1),
/// `.mha`/`.mhd` (MetaImage), a directory of PNG/TIFF slices, or raw with
/// [`LoadOptions::raw`].
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Grid, VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mut grid = if let Some(spec) = &opts.raw {
        load_raw(path, spec)?
    } else if path.is_dir() {
        load_slices(path, opts.slice_spacing.unwrap_or(1.0))?
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        load_nifti(path)?
    } else if name.ends_with(".mha") || name.ends_with(".mhd") {
        load_metaimage(path)?
    } else {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: "unknown volume format (expected .nii, .nii.gz, .mha, .mhd, a directory \
                   of slice images, or raw with explicit dimensions)"
                .into(),
        });
    };
    if let Some(s) = opts.spacing {
        grid = Grid::new(grid.dims, s, grid.origin, grid.data, path)?;
    }
    Ok(grid)
}

/// Read exactly `expected` bytes of voxel data from `r`, or report truncation.
pub(crate) fn read_voxels(
    mut r: impl Read,
    expected: usize,
    path: &Path,
) -> Result<Vec<u8>, VolumeError> {
    let mut buf = Vec::new();
    // Never trust the header with the allocation: read what is there, up to `expected`.
    let got = r
        .by_ref()
        .take(expected as u64)
        .read_to_end(&mut buf)
        .map_err(|e| VolumeError::io(path, e))?;
    if got < expected {
        return Err(VolumeError::Truncated {
            path: path.to_owned(),
            expected: expected as u64,
            found: got as u64,
        });
    }
    Ok(buf)
}

/// Decode raw bytes into grid storage, applying `value · slope + inter` when given.
pub(crate) fn decode(
    bytes: &[u8],
    ty: FileType,
    big_endian: bool,
    scale: Option<(f32, f32)>,
) -> ScalarData {
    macro_rules! words {
        ($t:ty, $n:expr) => {
            bytes.chunks_exact($n).map(|c| {
                let a: [u8; $n] = c.try_into().expect("chunk size");
                if big_endian {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            })
        };
    }
    let data = match ty {
        FileType::U8 => ScalarData::U8(bytes.to_vec()),
        FileType::I8 => ScalarData::I16(bytes.iter().map(|&b| b as i8 as i16).collect()),
        FileType::I16 => ScalarData::I16(words!(i16, 2).collect()),
        FileType::U16 => ScalarData::U16(words!(u16, 2).collect()),
        FileType::I32 => ScalarData::F32(words!(i32, 4).map(|v| v as f32).collect()),
        FileType::U32 => ScalarData::F32(words!(u32, 4).map(|v| v as f32).collect()),
        FileType::F32 => ScalarData::F32(words!(f32, 4).collect()),
        FileType::F64 => ScalarData::F32(words!(f64, 8).map(|v| v as f32).collect()),
    };
    match scale {
        Some((slope, inter)) if (slope, inter) != (1.0, 0.0) => {
            let n = data.len();
            let mut v = Vec::with_capacity(n);
            data.extend_f32(0..n, &mut v);
            ScalarData::F32(v.into_iter().map(|x| x * slope + inter).collect())
        }
        _ => data,
    }
}

/// Bytes of voxel data for `dims` of `ty`, or a clear error on overflow.
pub(crate) fn data_size(dims: [usize; 3], ty: FileType, path: &Path) -> Result<usize, VolumeError> {
    dims.iter()
        .try_fold(ty.size(), |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| VolumeError::format(path, format!("dimensions {dims:?} overflow")))
}
