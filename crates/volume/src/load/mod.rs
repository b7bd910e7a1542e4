//! Volume loaders, one module per format, and [`load`], which picks one by the path.

mod budget;
mod dicom;
mod metaimage;
mod nifti;
mod nrrd;
mod raw;
mod slices;
mod stream;

pub use self::budget::{
    memory_available, resident_bytes, streaming_budget, RESIDENT_BYTES_PER_VOXEL,
};
pub use self::dicom::load_dicom_series;
pub use self::metaimage::{load_metaimage, metaimage_layout};
pub use self::nifti::{load_nifti, nifti_layout, nifti_scale, ras_placement};
pub use self::nrrd::{load_nrrd, nrrd_layout};
pub use self::raw::{load_raw, raw_layout, RawSpec};
pub use self::slices::load_slices;
pub use self::stream::{cache_dir, open, peek, FileSlices, InflateCache};

use crate::{Grid, Placement, ScalarData, VolumeError, VolumeInfo};
use brewster_math::Vec3;
use flate2::read::{MultiGzDecoder, ZlibDecoder};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// How the voxel bytes are stored in their file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// As they are: slices can be read in place.
    Plain,
    /// The whole file is gzip (`.nii.gz`); the offset is in the inflated stream.
    Gzip,
    /// The data from the offset on is one zlib stream (MetaImage `CompressedData`).
    Zlib,
    /// The data from the offset on is one gzip stream (NRRD data after its header).
    GzipFrom,
}

/// Where a volume's voxels are and how to decode them: what a header says.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Dimensions, spacing, origin.
    pub info: VolumeInfo,
    /// The header file (named in errors about the header).
    pub header: PathBuf,
    /// The file holding the voxels.
    pub file: PathBuf,
    /// Bytes before the first voxel (in the inflated stream for `Gzip`).
    pub offset: u64,
    /// Element type.
    pub ty: FileType,
    /// Byte order of multi-byte elements.
    pub big_endian: bool,
    /// `value · slope + intercept`, when not the identity.
    pub scale: Option<(f32, f32)>,
    /// Compression.
    pub packing: Packing,
}

impl Layout {
    /// A layout, checked: dimensions and spacing usable, size representable.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        header: &Path,
        file: &Path,
        info: VolumeInfo,
        offset: u64,
        ty: FileType,
        big_endian: bool,
        scale: Option<(f32, f32)>,
        packing: Packing,
    ) -> Result<Layout, VolumeError> {
        if info.dims.contains(&0) {
            return Err(VolumeError::format(
                header,
                format!("empty volume: dimensions {:?}", info.dims),
            ));
        }
        if !(info.spacing.is_finite() && info.spacing.min_element() > 0.0) {
            return Err(VolumeError::format(
                header,
                format!(
                    "voxel spacing must be positive and finite, got {:?}",
                    info.spacing
                ),
            ));
        }
        if !info.origin.is_finite() {
            return Err(VolumeError::format(
                header,
                format!("origin {:?} is not finite", info.origin),
            ));
        }
        data_size(info.dims, ty, header)?;
        Ok(Layout {
            info,
            header: header.to_owned(),
            file: file.to_owned(),
            offset,
            ty,
            big_endian,
            scale: scale.filter(|&s| s != (1.0, 0.0)),
            packing,
        })
    }

    /// Bytes of voxel data.
    pub fn data_bytes(&self) -> usize {
        self.info.dims.iter().product::<usize>() * self.ty.size()
    }

    /// Bytes of one z-slice.
    pub fn slice_bytes(&self) -> usize {
        self.info.slice_len() * self.ty.size()
    }

    /// A reader positioned at the first voxel byte (inflating when packed).
    pub(crate) fn reader(&self) -> Result<Box<dyn Read>, VolumeError> {
        let p = &self.file;
        let mut f = File::open(p).map_err(|e| VolumeError::io(p, e))?;
        Ok(match self.packing {
            Packing::Plain => {
                f.seek(SeekFrom::Start(self.offset))
                    .map_err(|e| VolumeError::io(p, e))?;
                Box::new(BufReader::new(f))
            }
            Packing::Zlib => {
                f.seek(SeekFrom::Start(self.offset))
                    .map_err(|e| VolumeError::io(p, e))?;
                Box::new(ZlibDecoder::new(BufReader::new(f)))
            }
            Packing::GzipFrom => {
                f.seek(SeekFrom::Start(self.offset))
                    .map_err(|e| VolumeError::io(p, e))?;
                Box::new(BufReader::new(MultiGzDecoder::new(BufReader::new(f))))
            }
            Packing::Gzip => {
                let mut r: Box<dyn Read> =
                    Box::new(BufReader::new(MultiGzDecoder::new(BufReader::new(f))));
                let skipped =
                    std::io::copy(&mut r.by_ref().take(self.offset), &mut std::io::sink())
                        .map_err(|e| VolumeError::io(p, e))?;
                if skipped < self.offset {
                    return Err(VolumeError::Truncated {
                        path: p.clone(),
                        expected: self.offset,
                        found: skipped,
                    });
                }
                r
            }
        })
    }
}

/// Read a whole volume into memory.
pub fn read_layout(l: &Layout) -> Result<Grid, VolumeError> {
    let bytes =
        read_voxels(l.reader()?, l.data_bytes(), &l.file).map_err(|e| match (e, l.packing) {
            (
                VolumeError::Io { path, error },
                Packing::Zlib | Packing::Gzip | Packing::GzipFrom,
            ) => VolumeError::format(
                path,
                format!("compressed voxel data cannot be inflated: {error}"),
            ),
            (e, _) => e,
        })?;
    let data = decode(&bytes, l.ty, l.big_endian, l.scale);
    Grid::new(l.info.dims, l.info.spacing, l.info.origin, data, &l.header)?
        .with_direction(l.info.direction, &l.header)
}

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
    /// Replace the file's origin (world position of voxel 0, 0, 0, after placement).
    pub origin: Option<Vec3>,
    /// Where the volume goes: by its header into a world frame (LPS by default), or its
    /// index frame.
    pub frame: Placement,
}

/// Load a volume, choosing the format by the path: `.nii`/`.nii.gz` (NIfTI-1 and -2),
/// `.mha`/`.mhd` (MetaImage), `.nrrd`/`.nhdr` (NRRD), a directory of DICOM files or of PNG/TIFF slices, or raw
/// with [`LoadOptions::raw`].
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Grid, VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let grid = if let Some(spec) = &opts.raw {
        load_raw(path, spec)?
    } else if (path.is_dir() && dicom::dir_has_dicom(path))
        || (path.is_file() && dicom::looks_like_dicom(path))
    {
        self::dicom::load_dicom_series(path)?
    } else if path.is_dir() {
        load_slices(path, opts.slice_spacing.unwrap_or(1.0))?
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        load_nifti(path)?
    } else if name.ends_with(".mha") || name.ends_with(".mhd") {
        load_metaimage(path)?
    } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        load_nrrd(path)?
    } else {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: "unknown volume format (expected .nii, .nii.gz, .mha, .mhd, .nrrd, .nhdr, \
                   a directory of DICOM files or slice images, or raw with explicit dimensions)"
                .into(),
        });
    };
    place_grid(grid, opts, path)
}

/// A grid in memory placed as `opts` say ([`LoadOptions::frame`], then the spacing and
/// origin overrides), as a loaded file is; `path` names it in errors.
pub fn place_grid(grid: Grid, opts: &LoadOptions, path: &Path) -> Result<Grid, VolumeError> {
    let info = place(crate::SliceSource::info(&grid), opts);
    if info == crate::SliceSource::info(&grid) {
        return Ok(grid);
    }
    Grid::new(grid.dims, info.spacing, info.origin, grid.data, path)?
        .with_direction(info.direction, path)
}

/// A volume's geometry as the options want it: placed by [`LoadOptions::frame`], then
/// the spacing and origin overrides.
pub fn place(lps: VolumeInfo, opts: &LoadOptions) -> VolumeInfo {
    let mut info = opts.frame.apply(lps);
    if let Some(s) = opts.spacing {
        info.spacing = s;
    }
    if let Some(o) = opts.origin {
        info.origin = o;
    }
    info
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
    match ty {
        FileType::U8 => ScalarData::from_values(bytes.iter().copied(), scale),
        FileType::I8 => ScalarData::from_values(bytes.iter().map(|&b| b as i8), scale),
        FileType::I16 => ScalarData::from_values(words!(i16, 2), scale),
        FileType::U16 => ScalarData::from_values(words!(u16, 2), scale),
        FileType::I32 => ScalarData::from_values(words!(i32, 4), scale),
        FileType::U32 => ScalarData::from_values(words!(u32, 4), scale),
        FileType::F32 => ScalarData::from_values(words!(f32, 4), scale),
        FileType::F64 => ScalarData::from_values(words!(f64, 8), scale),
    }
}

/// Bytes of voxel data for `dims` of `ty`, or a clear error on overflow.
pub(crate) fn data_size(dims: [usize; 3], ty: FileType, path: &Path) -> Result<usize, VolumeError> {
    dims.iter()
        .try_fold(ty.size(), |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| VolumeError::format(path, format!("dimensions {dims:?} overflow")))
}
