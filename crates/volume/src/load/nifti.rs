//! NIfTI-1 and NIfTI-2 single files (`.nii`, `.nii.gz`). NIfTI-1 headers are parsed by
//! the `nifti` crate (byte order, validation); it does not read NIfTI-2, whose 540-byte
//! header of fixed offsets is read here. Voxel data is read by the layout, so that it can
//! be streamed slice by slice.
//!
//! Placement follows nibabel's `get_best_affine`: the sform when `sform_code > 0`, else
//! the qform (quaternion, `qfac` in `pixdim[0]`) when `qform_code > 0`, else a
//! `pixdim`-scaled grid centred on the origin with x flipped; the RAS affine is then
//! turned into LPS, the loaders' frame.

use super::{read_layout, FileType, Layout, Packing};
use crate::frame::split_axes;
use crate::{Grid, VolumeError, VolumeInfo};
use brewster_math::{Mat3, Vec3};
use flate2::read::MultiGzDecoder;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

/// Load a NIfTI-1 or NIfTI-2 single file (`.nii` or gzip-compressed `.nii.gz`); the first
/// volume of a 4-D series, `scl_slope`/`scl_inter` applied, placed by its best affine.
pub fn load_nifti(path: &Path) -> Result<Grid, VolumeError> {
    read_layout(&nifti_layout(path)?)
}

/// The header fields Brewster reads, the same for both versions.
struct Header {
    /// 348 (NIfTI-1) or 540 (NIfTI-2).
    header_bytes: u32,
    ndim: usize,
    dim: [i64; 3],
    datatype: i16,
    pixdim: [f64; 8],
    vox_offset: f64,
    scl_slope: f64,
    scl_inter: f64,
    qform_code: i32,
    sform_code: i32,
    /// quatern_b, c, d, qoffset_x, y, z.
    quatern: [f64; 6],
    srow: [[f64; 4]; 3],
    big_endian: bool,
}

/// Parse a NIfTI header into the layout of its voxel data.
pub fn nifti_layout(path: &Path) -> Result<Layout, VolumeError> {
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut reader = BufReader::new(file);
    let mut magic = [0u8; 2];
    let n = reader
        .read(&mut magic)
        .map_err(|e| VolumeError::io(path, e))?;
    let gzip = n == 2 && magic == [0x1f, 0x8b];
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let stream: Box<dyn Read> = if gzip {
        Box::new(BufReader::new(MultiGzDecoder::new(BufReader::new(file))))
    } else {
        Box::new(BufReader::new(file))
    };
    let mut bytes = Vec::with_capacity(540);
    stream
        .take(540)
        .read_to_end(&mut bytes)
        .map_err(|e| VolumeError::io(path, e))?;
    let sizeof = |be: bool| {
        bytes.get(..4).map(|b| {
            let a: [u8; 4] = b.try_into().expect("four bytes");
            if be {
                i32::from_be_bytes(a)
            } else {
                i32::from_le_bytes(a)
            }
        })
    };
    let h = match (sizeof(false), sizeof(true)) {
        (Some(540), _) => nifti2(&bytes, false, path)?,
        (_, Some(540)) => nifti2(&bytes, true, path)?,
        _ => nifti1(&bytes, path)?,
    };
    layout(&h, gzip, path)
}

fn nifti1(bytes: &[u8], path: &Path) -> Result<Header, VolumeError> {
    let h = ::nifti::NiftiHeader::from_reader(bytes)
        .map_err(|e| VolumeError::format(path, format!("bad NIfTI header: {e}")))?;
    if h.sizeof_hdr != 348 {
        return Err(VolumeError::format(
            path,
            format!(
                "not a NIfTI-1 header: sizeof_hdr is {}, not 348",
                h.sizeof_hdr
            ),
        ));
    }
    if &h.magic != b"n+1\0" {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: "NIfTI header/image pairs (.hdr/.img); use a single .nii file".into(),
        });
    }
    let f = |v: f32| v as f64;
    Ok(Header {
        header_bytes: 348,
        ndim: h.dim[0] as usize,
        // The crate reads dim as u16; the format says i16.
        dim: [1, 2, 3].map(|a| h.dim[a] as i16 as i64),
        datatype: h.datatype,
        pixdim: h.pixdim.map(f),
        vox_offset: f(h.vox_offset),
        scl_slope: f(h.scl_slope),
        scl_inter: f(h.scl_inter),
        qform_code: h.qform_code as i32,
        sform_code: h.sform_code as i32,
        quatern: [
            h.quatern_b,
            h.quatern_c,
            h.quatern_d,
            h.quatern_x,
            h.quatern_y,
            h.quatern_z,
        ]
        .map(f),
        srow: [h.srow_x.map(f), h.srow_y.map(f), h.srow_z.map(f)],
        big_endian: h.endianness == ::nifti::Endianness::Big,
    })
}

/// The NIfTI-2 header at its fixed offsets (nifti2.h).
fn nifti2(b: &[u8], be: bool, path: &Path) -> Result<Header, VolumeError> {
    if b.len() < 540 {
        return Err(VolumeError::Truncated {
            path: path.to_owned(),
            expected: 540,
            found: b.len() as u64,
        });
    }
    if &b[4..12] != b"n+2\0\r\n\x1a\n" {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: "NIfTI-2 header/image pairs (.hdr/.img); use a single .nii file".into(),
        });
    }
    let word = |at: usize, n: usize| -> [u8; 8] {
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(&b[at..at + n]);
        if be {
            a[..n].reverse();
        }
        a
    };
    let i16_at = |at: usize| i16::from_le_bytes(word(at, 2)[..2].try_into().expect("2"));
    let i32_at = |at: usize| i32::from_le_bytes(word(at, 4)[..4].try_into().expect("4"));
    let i64_at = |at: usize| i64::from_le_bytes(word(at, 8));
    let f64_at = |at: usize| f64::from_le_bytes(word(at, 8));
    let dim0 = i64_at(16);
    let pixdim: [f64; 8] = std::array::from_fn(|i| f64_at(104 + 8 * i));
    Ok(Header {
        header_bytes: 540,
        ndim: dim0.clamp(0, 8) as usize,
        dim: [1, 2, 3].map(|a| i64_at(16 + 8 * a)),
        datatype: i16_at(12),
        pixdim,
        vox_offset: i64_at(168) as f64,
        scl_slope: f64_at(176),
        scl_inter: f64_at(184),
        qform_code: i32_at(344),
        sform_code: i32_at(348),
        quatern: std::array::from_fn(|i| f64_at(352 + 8 * i)),
        srow: std::array::from_fn(|r| std::array::from_fn(|c| f64_at(400 + 32 * r + 8 * c))),
        big_endian: be,
    })
}

fn layout(h: &Header, gzip: bool, path: &Path) -> Result<Layout, VolumeError> {
    if !(1..=7).contains(&h.ndim) {
        return Err(VolumeError::format(
            path,
            format!("dim[0] = {} is not in 1..7", h.ndim),
        ));
    }
    let mut dims = [1usize; 3];
    for (a, (d, &v)) in dims.iter_mut().zip(&h.dim).take(h.ndim.min(3)).enumerate() {
        if v < 1 || v > i32::MAX as i64 {
            return Err(VolumeError::format(
                path,
                format!("dim[{}] = {v}: every dimension must be at least 1", a + 1),
            ));
        }
        *d = v as usize;
    }
    let ty = match h.datatype {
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
    let offset = h.vox_offset;
    let min_offset = h.header_bytes as f64;
    if !(offset.is_finite() && offset >= min_offset) {
        return Err(VolumeError::format(
            path,
            format!("vox_offset {offset} is before the data"),
        ));
    }
    let (spacing, direction, origin) = placement(h, dims, path)?;
    let scale = nifti_scale(h.scl_slope, h.scl_inter);
    Layout::new(
        path,
        path,
        VolumeInfo {
            dims,
            spacing,
            origin,
            direction,
        },
        offset as u64,
        ty,
        h.big_endian,
        scale,
        if gzip { Packing::Gzip } else { Packing::Plain },
    )
}

/// The rescaling a NIfTI header's `scl_slope` and `scl_inter` ask for, in f32: none when
/// the slope is 0 or either is not finite (the standard's "no scaling"), or they are the
/// identity.
pub fn nifti_scale(slope: f64, inter: f64) -> Option<(f32, f32)> {
    let (slope, inter) = (slope as f32, inter as f32);
    (slope != 0.0 && slope.is_finite() && inter.is_finite() && (slope, inter) != (1.0, 0.0))
        .then_some((slope, inter))
}

/// The best affine of a header (nibabel's rule), in RAS: rows of `[linear | offset]`;
/// with `skip_sform`, the one after the sform (qform, else pixdim).
fn best_affine(h: &Header, dims: [usize; 3], path: &Path, skip_sform: bool) -> [[f64; 4]; 3] {
    if h.sform_code > 0 && !skip_sform {
        return h.srow;
    }
    let zooms = |a: usize| {
        let z = h.pixdim[a + 1].abs();
        if z.is_finite() && z > 0.0 {
            z
        } else {
            tracing::warn!(file = %path.display(), axis = a, pixdim = h.pixdim[a + 1],
                "NIfTI pixdim is not a positive spacing; using 1");
            1.0
        }
    };
    if h.qform_code > 0 {
        let [b, c, d, qx, qy, qz] = h.quatern;
        let mut a2 = 1.0 - (b * b + c * c + d * d);
        let (mut b, mut c, mut d) = (b, c, d);
        if a2 < 0.0 {
            // Rounding put (b, c, d) just outside the unit ball: a 180° turn.
            let n = (b * b + c * c + d * d).sqrt();
            (b, c, d) = (b / n, c / n, d / n);
            a2 = 0.0;
        }
        let a = a2.sqrt();
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let z = [zooms(0), zooms(1), zooms(2) * qfac];
        let q = [qx, qy, qz];
        return std::array::from_fn(|i| [r[i][0] * z[0], r[i][1] * z[1], r[i][2] * z[2], q[i]]);
    }
    // Neither: a grid centred on the origin, x flipped (radiological), as nibabel's
    // get_base_affine.
    let z = [-zooms(0), zooms(1), zooms(2)];
    std::array::from_fn(|i| {
        let mut row = [0.0; 4];
        row[i] = z[i];
        row[3] = -((dims[i] as f64 - 1.0) / 2.0) * z[i];
        row
    })
}

/// Spacing, LPS directions and LPS origin of a header. A sheared sform cannot be traced
/// in its grid's frame; where the header also has a qform (always rigid) that is used
/// instead, with a warning, as ITK does.
fn placement(h: &Header, dims: [usize; 3], path: &Path) -> Result<(Vec3, Mat3, Vec3), VolumeError> {
    match placement_of(h, dims, path, false) {
        Err(VolumeError::Unsupported { what, .. }) if h.sform_code > 0 && h.qform_code > 0 => {
            tracing::warn!(file = %path.display(), sform = %what,
                "the sform is sheared: placing the volume by its qform");
            placement_of(h, dims, path, true)
        }
        other => other,
    }
}

fn placement_of(
    h: &Header,
    dims: [usize; 3],
    path: &Path,
    skip_sform: bool,
) -> Result<(Vec3, Mat3, Vec3), VolumeError> {
    ras_placement(best_affine(h, dims, path, skip_sform), dims, path)
}

/// Spacing, LPS directions and LPS origin of a voxel-to-RAS affine (rows of
/// `[linear | offset]`, as NIfTI's sform and nibabel's `affine`), for a grid of `dims`:
/// the x and y rows negated, a 2-D image's missing third axis completed by its normal.
/// `path` names the volume in errors.
pub fn ras_placement(
    ras: [[f64; 4]; 3],
    dims: [usize; 3],
    path: &Path,
) -> Result<(Vec3, Mat3, Vec3), VolumeError> {
    if ras.iter().flatten().any(|v| !v.is_finite()) {
        return Err(VolumeError::format(
            path,
            format!("the voxel-to-world matrix {ras:?} is not finite"),
        ));
    }
    // RAS → LPS: negate the x and y rows.
    let lps: [[f64; 4]; 3] = std::array::from_fn(|i| {
        let s = if i < 2 { -1.0 } else { 1.0 };
        ras[i].map(|v| v * s)
    });
    let mut cols: [[f64; 3]; 3] = std::array::from_fn(|a| [lps[0][a], lps[1][a], lps[2][a]]);
    // A 2-D image's third axis may be all zeros: complete the frame by its normal.
    let len = |c: [f64; 3]| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    if dims[2] == 1 && len(cols[2]) == 0.0 {
        let (u, v) = (cols[0], cols[1]);
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let l = len(n);
        cols[2] = if l > 0.0 {
            n.map(|x| x / l)
        } else {
            [0.0, 0.0, 1.0]
        };
    }
    let (spacing, direction) = split_axes(cols, path)?;
    let origin = Vec3::new(lps[0][3] as f32, lps[1][3] as f32, lps[2][3] as f32);
    Ok((spacing, direction, origin))
}
