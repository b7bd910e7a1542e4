//! NIfTI-1 (`.nii`, `.nii.gz`). The header is parsed by the `nifti` crate (it handles byte
//! order and validation); voxel data is read here so that the read is bounded by the file
//! and, later, can be streamed slice by slice.

use super::{read_layout, FileType, Layout, Packing};
use crate::{Grid, VolumeError, VolumeInfo};
use brewster_math::Vec3;
use flate2::read::MultiGzDecoder;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

/// Load a NIfTI-1 single file (`.nii` or gzip-compressed `.nii.gz`); the first volume of a
/// 4-D series. Spacing from `pixdim`, `scl_slope`/`scl_inter` applied; the
/// orientation matrices are ignored (world = index × spacing).
pub fn load_nifti(path: &Path) -> Result<Grid, VolumeError> {
    read_layout(&nifti_layout(path)?)
}

/// Parse a NIfTI-1 header into the layout of its voxel data.
pub fn nifti_layout(path: &Path) -> Result<Layout, VolumeError> {
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut reader = BufReader::new(file);
    let mut magic = [0u8; 2];
    let n = reader
        .read(&mut magic)
        .map_err(|e| VolumeError::io(path, e))?;
    let gzip = n == 2 && magic == [0x1f, 0x8b];
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut stream: Box<dyn Read> = if gzip {
        Box::new(BufReader::new(MultiGzDecoder::new(BufReader::new(file))))
    } else {
        Box::new(BufReader::new(file))
    };
    let header = ::nifti::NiftiHeader::from_reader(&mut stream)
        .map_err(|e| VolumeError::format(path, format!("bad NIfTI header: {e}")))?;
    if header.sizeof_hdr != 348 {
        return Err(VolumeError::format(
            path,
            format!(
                "not a NIfTI-1 header: sizeof_hdr is {}, not 348",
                header.sizeof_hdr
            ),
        ));
    }
    if &header.magic != b"n+1\0" {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: "NIfTI header/image pairs (.hdr/.img); use a single .nii file".into(),
        });
    }
    let ndim = header.dim[0] as usize;
    if !(1..=7).contains(&ndim) {
        return Err(VolumeError::format(
            path,
            format!("dim[0] = {ndim} is not in 1..7"),
        ));
    }
    let mut dims = [1usize; 3];
    for (a, d) in dims.iter_mut().enumerate().take(ndim.min(3)) {
        // The crate reads dim as u16; the format says i16.
        let v = header.dim[a + 1] as i16;
        if v < 1 {
            return Err(VolumeError::format(
                path,
                format!("dim[{}] = {v}: every dimension must be at least 1", a + 1),
            ));
        }
        *d = v as usize;
    }
    let ty = match header.datatype {
        2 => FileType::U8,
        4 => FileType::I16,
        8 => FileType::I32,
        16 => FileType::F32,
        64 => FileType::F64,
        256 => FileType::I8,
        512 => FileType::U16,
        768 => FileType::U32,
        t => {
            return Err(VolumeError::Unsupported {
                path: path.to_owned(),
                what: format!("NIfTI datatype code {t} (RGB, complex and 64-bit integers)"),
            })
        }
    };
    let mut spacing = Vec3::ONE;
    for a in 0..3 {
        let s = header.pixdim[a + 1].abs();
        if dims[a] > 1 || s > 0.0 {
            if !(s.is_finite() && s > 0.0) {
                tracing::warn!(file = %path.display(), axis = a, pixdim = s,
                    "NIfTI pixdim is not a positive spacing; using 1");
                continue;
            }
            spacing[a] = s;
        }
    }
    let offset = header.vox_offset;
    if !(offset.is_finite() && offset >= 348.0) {
        return Err(VolumeError::format(
            path,
            format!("vox_offset {offset} is before the data"),
        ));
    }
    let (slope, inter) = (header.scl_slope, header.scl_inter);
    let scale = (slope != 0.0 && slope.is_finite() && inter.is_finite()).then_some((slope, inter));
    Layout::new(
        path,
        path,
        VolumeInfo {
            dims,
            spacing,
            origin: Vec3::ZERO,
        },
        offset as u64,
        ty,
        header.endianness == ::nifti::Endianness::Big,
        scale,
        if gzip { Packing::Gzip } else { Packing::Plain },
    )
}
