//! DICOM series: a directory of single-slice DICOM files (CT, MR), parsed with the `dicom`
//! crates, sorted by slice position along the slice normal, rescale slope/intercept
//! applied per slice, placed by ImagePositionPatient and ImageOrientationPatient (LPS;
//! the slice spacing from the positions). A gantry tilt is refused.
//! Native (uncompressed) transfer syntaxes only.

use crate::{Grid, ScalarData, VolumeError};
use brewster_math::Vec3;
use dicom_dictionary_std::tags;
use dicom_object::{open_file, DefaultDicomObject};
use std::path::{Path, PathBuf};

/// One parsed slice.
struct Slice {
    path: PathBuf,
    position: Vec3,
    /// Patient directions along a row (increasing column) and down a column
    /// (ImageOrientationPatient), and their normal.
    row_dir: Vec3,
    col_dir: Vec3,
    normal: Vec3,
    rows: usize,
    cols: usize,
    spacing: (f32, f32),
    thickness: Option<f32>,
    values: Vec<f32>,
    integer: Option<Storage>,
}

/// Integer storage a slice's values fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Storage {
    U8,
    I16,
    U16,
}

/// True when `path` starts like a DICOM Part 10 file ("DICM" after the 128-byte preamble).
pub(crate) fn looks_like_dicom(path: &Path) -> bool {
    use std::io::Read;
    let mut b = [0u8; 132];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut b))
        .is_ok()
        && &b[128..132] == b"DICM"
}

/// True when `dir` holds at least one DICOM file.
pub(crate) fn dir_has_dicom(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok())
                .any(|e| e.path().is_file() && looks_like_dicom(&e.path()))
        })
        .unwrap_or(false)
}

/// Load every DICOM file in `dir` as one volume.
pub fn load_dicom_series(dir: &Path) -> Result<Grid, VolumeError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| VolumeError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && looks_like_dicom(p))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(VolumeError::format(
            dir,
            "no DICOM files (nor PNG/TIFF slices) in the directory",
        ));
    }
    let mut slices = files
        .iter()
        .map(|p| read_slice(p))
        .collect::<Result<Vec<_>, _>>()?;
    let first = &slices[0];
    let (rows, cols, normal) = (first.rows, first.cols, first.normal);
    let (row_dir, col_dir) = (first.row_dir, first.col_dir);
    if let Some(s) = slices.iter().find(|s| {
        (s.row_dir - row_dir).abs().max_element() > 1e-4
            || (s.col_dir - col_dir).abs().max_element() > 1e-4
    }) {
        return Err(VolumeError::format(
            &s.path,
            format!(
                "slice orientation {:?} {:?} differs from the series' first slice's {:?} {:?}",
                s.row_dir, s.col_dir, row_dir, col_dir
            ),
        ));
    }
    if let Some(s) = slices.iter().find(|s| (s.rows, s.cols) != (rows, cols)) {
        return Err(VolumeError::format(
            &s.path,
            format!(
                "slice is {}×{}, the series' first slice is {cols}×{rows}",
                s.cols, s.rows
            ),
        ));
    }
    slices.sort_by(|a, b| a.position.dot(normal).total_cmp(&b.position.dot(normal)));
    let gaps: Vec<f32> = slices
        .windows(2)
        .map(|w| (w[1].position - w[0].position).dot(normal).abs())
        .collect();
    if let Some(i) = gaps.iter().position(|&g| g == 0.0) {
        return Err(VolumeError::format(
            &slices[i + 1].path,
            "two slices of the series share one position",
        ));
    }
    let dz = if gaps.is_empty() {
        slices[0].thickness.unwrap_or(1.0)
    } else {
        let mut g = gaps.clone();
        g.sort_by(f32::total_cmp);
        g[g.len() / 2]
    };
    let (sy, sx) = slices[0].spacing;
    // The stack must run along the slices' normal: a gantry tilt (slices sheared along
    // the stack) is refused rather than rendered distorted.
    if slices.len() > 1 {
        let run = slices[slices.len() - 1].position - slices[0].position;
        let along = run.dot(normal);
        let sideways = (run - normal * along).length() / (slices.len() - 1) as f32;
        if sideways > 0.01 * sx.min(sy) {
            let tilt = sideways
                .atan2(along.abs() / (slices.len() - 1) as f32)
                .to_degrees();
            return Err(VolumeError::Unsupported {
                path: dir.to_owned(),
                what: format!(
                    "a gantry tilt of {tilt:.2}° (each slice is {sideways:.3} mm off its \
                     neighbour's normal); resample the series to a perpendicular stack first"
                ),
            });
        }
    }
    let n = rows * cols;
    let same_int = slices.iter().all(|s| s.integer == slices[0].integer);
    let all = || slices.iter().flat_map(|s| s.values.iter().copied());
    let data = match (slices[0].integer, same_int) {
        (Some(Storage::U8), true) => ScalarData::U8(all().map(|v| v as u8).collect()),
        (Some(Storage::I16), true) => ScalarData::I16(all().map(|v| v as i16).collect()),
        (Some(Storage::U16), true) => ScalarData::U16(all().map(|v| v as u16).collect()),
        _ => ScalarData::F32(all().collect()),
    };
    debug_assert_eq!(data.len(), n * slices.len());
    // DICOM's patient frame is LPS: index i runs along a row, j down a column, k along
    // the normal (slices sorted ascending along it), from the first slice's corner pixel.
    let direction = brewster_math::Mat3::from_cols(row_dir, col_dir, normal);
    Grid::new(
        [cols, rows, slices.len()],
        Vec3::new(sx, sy, dz),
        slices[0].position,
        data,
        dir,
    )?
    .with_direction(direction, dir)
}

fn read_slice(path: &Path) -> Result<Slice, VolumeError> {
    let bad = |m: String| VolumeError::format(path, m);
    let obj: DefaultDicomObject =
        open_file(path).map_err(|e| bad(format!("cannot read DICOM: {e}")))?;
    let ts = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .to_owned();
    let big = match ts.as_str() {
        "1.2.840.10008.1.2" | "1.2.840.10008.1.2.1" => false,
        "1.2.840.10008.1.2.2" => true,
        other => {
            return Err(VolumeError::Unsupported {
                path: path.to_owned(),
                what: format!(
                    "compressed DICOM transfer syntax {other} (decompress the series first)"
                ),
            })
        }
    };
    let int = |tag, name: &str| -> Result<i64, VolumeError> {
        obj.element(tag)
            .map_err(|_| bad(format!("missing {name}")))?
            .value()
            .to_int::<i64>()
            .map_err(|e| bad(format!("{name}: {e}")))
    };
    let floats = |tag| -> Option<Vec<f64>> {
        obj.element_opt(tag)
            .ok()
            .flatten()
            .and_then(|e| e.value().to_multi_float64().ok())
    };
    let float = |tag| -> Option<f64> {
        obj.element_opt(tag)
            .ok()
            .flatten()
            .and_then(|e| e.value().to_float64().ok())
    };
    let rows = int(tags::ROWS, "Rows")?;
    let cols = int(tags::COLUMNS, "Columns")?;
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&cols) {
        return Err(bad(format!("image size {cols}×{rows} is invalid")));
    }
    let bits = int(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let signed = obj
        .element_opt(tags::PIXEL_REPRESENTATION)
        .ok()
        .flatten()
        .and_then(|e| e.value().to_int::<i64>().ok())
        .unwrap_or(0)
        == 1;
    let samples = obj
        .element_opt(tags::SAMPLES_PER_PIXEL)
        .ok()
        .flatten()
        .and_then(|e| e.value().to_int::<i64>().ok())
        .unwrap_or(1);
    if samples != 1 {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!("{samples} samples per pixel (colour DICOM)"),
        });
    }
    let pixels = obj
        .element(tags::PIXEL_DATA)
        .map_err(|_| bad("missing PixelData".into()))?
        .value()
        .to_bytes()
        .map_err(|e| bad(format!("PixelData: {e}")))?;
    let n = (rows * cols) as usize;
    let need = n * (bits as usize / 8).max(1);
    if !(bits == 8 || bits == 16) {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!("{bits} bits allocated per pixel"),
        });
    }
    if pixels.len() < need {
        return Err(VolumeError::Truncated {
            path: path.to_owned(),
            expected: need as u64,
            found: pixels.len() as u64,
        });
    }
    let mut values: Vec<f32> = match (bits, signed) {
        (8, false) => pixels[..n].iter().map(|&b| b as f32).collect(),
        (8, true) => pixels[..n].iter().map(|&b| b as i8 as f32).collect(),
        (_, s) => pixels[..2 * n]
            .chunks_exact(2)
            .map(|c| {
                let a = [c[0], c[1]];
                match (big, s) {
                    (false, false) => u16::from_le_bytes(a) as f32,
                    (false, true) => i16::from_le_bytes(a) as f32,
                    (true, false) => u16::from_be_bytes(a) as f32,
                    (true, true) => i16::from_be_bytes(a) as f32,
                }
            })
            .collect(),
    };
    let slope = float(tags::RESCALE_SLOPE).unwrap_or(1.0) as f32;
    let inter = float(tags::RESCALE_INTERCEPT).unwrap_or(0.0) as f32;
    let identity = slope == 1.0 && inter == 0.0;
    if !identity {
        for v in &mut values {
            *v = *v * slope + inter;
        }
    }
    // Keep integer storage where the values allow it (CT: slope 1, intercept −1024 → i16).
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let whole = slope.fract() == 0.0 && inter.fract() == 0.0;
    let integer = if !whole {
        None
    } else if bits == 8 && !signed && identity {
        Some(Storage::U8)
    } else if lo >= -32768.0 && hi <= 32767.0 {
        Some(Storage::I16)
    } else if lo >= 0.0 && hi <= 65535.0 {
        Some(Storage::U16)
    } else {
        None
    };
    let pos = floats(tags::IMAGE_POSITION_PATIENT).filter(|v| v.len() == 3);
    let ori = floats(tags::IMAGE_ORIENTATION_PATIENT).filter(|v| v.len() == 6);
    let position = pos.as_ref().map_or(Vec3::ZERO, |v| {
        Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
    });
    let (row_dir, col_dir) = ori
        .and_then(|o| {
            let r = Vec3::new(o[0] as f32, o[1] as f32, o[2] as f32).try_normalize()?;
            let c = Vec3::new(o[3] as f32, o[4] as f32, o[5] as f32).try_normalize()?;
            Some((r, c))
        })
        .unwrap_or((Vec3::X, Vec3::Y));
    let normal = row_dir.cross(col_dir).try_normalize().unwrap_or(Vec3::Z);
    let position = if pos.is_none() {
        // No position: fall back to the instance number.
        let k = obj
            .element_opt(tags::INSTANCE_NUMBER)
            .ok()
            .flatten()
            .and_then(|e| e.value().to_int::<i64>().ok())
            .unwrap_or(0);
        normal * k as f32
    } else {
        position
    };
    let sp = floats(tags::PIXEL_SPACING).filter(|v| v.len() == 2 && v[0] > 0.0 && v[1] > 0.0);
    let spacing = sp.map_or((1.0, 1.0), |v| (v[0] as f32, v[1] as f32));
    let thickness = float(tags::SLICE_THICKNESS)
        .map(|t| t as f32)
        .filter(|t| *t > 0.0);
    Ok(Slice {
        path: path.to_owned(),
        position,
        row_dir,
        col_dir,
        normal,
        rows: rows as usize,
        cols: cols as usize,
        spacing,
        thickness,
        values,
        integer,
    })
}
