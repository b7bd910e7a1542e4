//! DICOM series: a directory of single-slice DICOM files (CT, MR), parsed with the `dicom`
//! crates, sorted by slice position along the slice normal, rescale slope/intercept
//! applied per slice, placed by ImagePositionPatient and ImageOrientationPatient (LPS;
//! the slice spacing from the positions). A gantry tilt is refused. Native and compressed
//! pixel data (RLE, JPEG baseline, extended and lossless, JPEG 2000 through
//! `dicom-pixeldata`; JPEG-LS through `pure_jpegls`); multi-frame files (enhanced CT/MR)
//! give one slice per frame, placed by their per-frame functional groups.

use crate::{Grid, ScalarData, VolumeError};
use brewster_math::Vec3;
use dicom_core::Tag;
use dicom_dictionary_std::tags;
use dicom_object::{open_file, DefaultDicomObject, InMemDicomObject};
use dicom_pixeldata::{ConvertOptions, ModalityLutOption, PixelDecoder};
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

/// Load every DICOM file in `dir` (or the one file `dir` names: a multi-frame image) as
/// one volume.
pub fn load_dicom_series(dir: &Path) -> Result<Grid, VolumeError> {
    let mut files: Vec<PathBuf> = if dir.is_file() {
        vec![dir.to_owned()]
    } else {
        std::fs::read_dir(dir)
            .map_err(|e| VolumeError::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && looks_like_dicom(p))
            .collect()
    };
    files.sort();
    if files.is_empty() {
        return Err(VolumeError::format(
            dir,
            "no DICOM files (nor PNG/TIFF slices) in the directory",
        ));
    }
    let mut slices = Vec::new();
    for p in &files {
        slices.extend(read_slices(p)?);
    }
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

/// JPEG-LS transfer syntaxes (lossless, near-lossless), decoded with `pure_jpegls`.
const JPEG_LS: [&str; 2] = ["1.2.840.10008.1.2.4.80", "1.2.840.10008.1.2.4.81"];

/// A top-level float attribute of `obj` (one number or several).
fn floats_of(obj: &InMemDicomObject, tag: Tag) -> Option<Vec<f64>> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.value().to_multi_float64().ok())
}

/// Every frame of one file as slices (one for a classic single-frame image, one per frame
/// of a multi-frame file, positioned by its per-frame functional groups).
fn read_slices(path: &Path) -> Result<Vec<Slice>, VolumeError> {
    let bad = |m: String| VolumeError::format(path, m);
    let obj: DefaultDicomObject =
        open_file(path).map_err(|e| bad(format!("cannot read DICOM: {e}")))?;
    let ts = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .to_owned();
    let int = |tag, name: &str| -> Result<i64, VolumeError> {
        obj.element(tag)
            .map_err(|_| bad(format!("missing {name}")))?
            .value()
            .to_int::<i64>()
            .map_err(|e| bad(format!("{name}: {e}")))
    };
    let opt_int = |tag| -> Option<i64> {
        obj.element_opt(tag)
            .ok()
            .flatten()
            .and_then(|e| e.value().to_int::<i64>().ok())
    };
    let rows = int(tags::ROWS, "Rows")?;
    let cols = int(tags::COLUMNS, "Columns")?;
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&cols) {
        return Err(bad(format!("image size {cols}×{rows} is invalid")));
    }
    let bits = int(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let signed = opt_int(tags::PIXEL_REPRESENTATION).unwrap_or(0) == 1;
    let samples = opt_int(tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    if samples != 1 {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!("{samples} samples per pixel (colour DICOM)"),
        });
    }
    if !(bits == 8 || bits == 16) {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!("{bits} bits allocated per pixel"),
        });
    }
    let frames = opt_int(tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1) as usize;
    if frames > 65536 {
        return Err(bad(format!("{frames} frames")));
    }
    let n = (rows * cols) as usize;
    let stored = if JPEG_LS.contains(&ts.as_str()) {
        jpeg_ls_frames(&obj, frames, rows as u32, cols as u32, bits, signed, path)?
    } else {
        let pixels = obj
            .element(tags::PIXEL_DATA)
            .map_err(|_| bad("missing PixelData".into()))?;
        if pixels.value().fragments().is_none() {
            // Native data: check the length before a decoder trusts it.
            let have = pixels.value().to_bytes().map(|b| b.len()).unwrap_or(0);
            let need = n * frames * (bits as usize / 8);
            if have < need {
                return Err(VolumeError::Truncated {
                    path: path.to_owned(),
                    expected: need as u64,
                    found: have as u64,
                });
            }
        }
        let decoded = obj
            .decode_pixel_data()
            .map_err(|e| VolumeError::Unsupported {
                path: path.to_owned(),
                what: format!("pixel data of transfer syntax {ts}: {e}"),
            })?;
        let raw = ConvertOptions::new().with_modality_lut(ModalityLutOption::None);
        (0..frames as u32)
            .map(|f| {
                decoded
                    .to_vec_frame_with_options::<f32>(f, &raw)
                    .map_err(|e| bad(format!("frame {f}: {e}")))
                    .and_then(|v| {
                        if v.len() < n {
                            Err(bad(format!("frame {f} has {} of {n} pixels", v.len())))
                        } else {
                            Ok(v[..n].to_vec())
                        }
                    })
            })
            .collect::<Result<Vec<_>, _>>()?
    };

    let per_frame = obj
        .element_opt(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE)
        .ok()
        .flatten()
        .and_then(|e| e.value().items().map(|i| i.to_vec()))
        .unwrap_or_default();
    let shared = obj
        .element_opt(tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE)
        .ok()
        .flatten()
        .and_then(|e| e.value().items().and_then(|i| i.first().cloned()));
    // An attribute of frame `f`: its own functional group, the shared one, or the top level.
    let frame_attr = |f: usize, group: Tag, tag: Tag| -> Option<Vec<f64>> {
        let from = |item: &InMemDicomObject| {
            item.element_opt(group)
                .ok()
                .flatten()
                .and_then(|e| e.value().items().and_then(|i| i.first().cloned()))
                .and_then(|g| {
                    g.element_opt(tag)
                        .ok()
                        .flatten()
                        .and_then(|e| e.value().to_multi_float64().ok())
                })
        };
        per_frame
            .get(f)
            .and_then(from)
            .or_else(|| shared.as_ref().and_then(from))
            .or_else(|| floats_of(&obj, tag))
    };

    let mut out = Vec::with_capacity(frames);
    for (f, mut values) in stored.into_iter().enumerate() {
        let rescale = |tag| frame_attr(f, tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE, tag);
        let slope = rescale(tags::RESCALE_SLOPE)
            .and_then(|v| v.first().copied())
            .unwrap_or(1.0) as f32;
        let inter = rescale(tags::RESCALE_INTERCEPT)
            .and_then(|v| v.first().copied())
            .unwrap_or(0.0) as f32;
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
        let pos = frame_attr(
            f,
            tags::PLANE_POSITION_SEQUENCE,
            tags::IMAGE_POSITION_PATIENT,
        )
        .filter(|v| v.len() == 3);
        let ori = frame_attr(
            f,
            tags::PLANE_ORIENTATION_SEQUENCE,
            tags::IMAGE_ORIENTATION_PATIENT,
        )
        .filter(|v| v.len() == 6);
        let (row_dir, col_dir) = ori
            .and_then(|o| {
                let r = Vec3::new(o[0] as f32, o[1] as f32, o[2] as f32).try_normalize()?;
                let c = Vec3::new(o[3] as f32, o[4] as f32, o[5] as f32).try_normalize()?;
                Some((r, c))
            })
            .unwrap_or((Vec3::X, Vec3::Y));
        let normal = row_dir.cross(col_dir).try_normalize().unwrap_or(Vec3::Z);
        let measures = |tag| frame_attr(f, tags::PIXEL_MEASURES_SEQUENCE, tag);
        let thickness = measures(tags::SLICE_THICKNESS)
            .and_then(|v| v.first().copied())
            .map(|t| t as f32)
            .filter(|t| *t > 0.0);
        let position = match (&pos, per_frame.is_empty() && frames > 1) {
            (Some(v), false) => Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32),
            (first, _) => {
                // No position of its own: the file's position (or the instance number)
                // plus the frame's place in the stack.
                let base = first.as_ref().map_or_else(
                    || normal * opt_int(tags::INSTANCE_NUMBER).unwrap_or(0) as f32,
                    |v| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32),
                );
                let gap = floats_of(&obj, tags::SPACING_BETWEEN_SLICES)
                    .and_then(|v| v.first().copied())
                    .map(|g| g as f32)
                    .or(thickness)
                    .unwrap_or(1.0);
                base + normal * gap * f as f32
            }
        };
        let sp = measures(tags::PIXEL_SPACING).filter(|v| v.len() == 2 && v[0] > 0.0 && v[1] > 0.0);
        let spacing = sp.map_or((1.0, 1.0), |v| (v[0] as f32, v[1] as f32));
        let name = if frames > 1 {
            PathBuf::from(format!("{} (frame {})", path.display(), f + 1))
        } else {
            path.to_owned()
        };
        out.push(Slice {
            path: name,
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
        });
    }
    Ok(out)
}

/// The stored values of each frame of a JPEG-LS file (one fragment per frame, or the
/// fragments of a single frame joined).
fn jpeg_ls_frames(
    obj: &DefaultDicomObject,
    frames: usize,
    rows: u32,
    cols: u32,
    bits: i64,
    signed: bool,
    path: &Path,
) -> Result<Vec<Vec<f32>>, VolumeError> {
    let bad = |m: String| VolumeError::format(path, m);
    let e = obj
        .element(tags::PIXEL_DATA)
        .map_err(|_| bad("missing PixelData".into()))?;
    let fragments = e
        .value()
        .fragments()
        .ok_or_else(|| bad("JPEG-LS pixel data is not encapsulated".into()))?;
    let streams: Vec<Vec<u8>> = if frames == 1 {
        vec![fragments.concat()]
    } else if fragments.len() == frames {
        fragments.to_vec()
    } else {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!(
                "JPEG-LS with {} fragments for {frames} frames",
                fragments.len()
            ),
        });
    };
    let stored_bits = obj
        .element_opt(tags::BITS_STORED)
        .ok()
        .flatten()
        .and_then(|e| e.value().to_int::<u32>().ok())
        .unwrap_or(bits as u32)
        .clamp(1, 16);
    streams
        .iter()
        .enumerate()
        .map(|(f, s)| {
            let (v, w, h) = jpegls::decode(s, cols, rows)
                .map_err(|e| bad(format!("JPEG-LS frame {f}: {e}")))?;
            if (w, h) != (cols, rows) || v.len() < (rows * cols) as usize {
                return Err(bad(format!(
                    "JPEG-LS frame {f} is {w}×{h}, the header says {cols}×{rows}"
                )));
            }
            // Stored bits as the pixel representation reads them (two's complement).
            let shift = 32 - stored_bits;
            Ok(v.iter()
                .map(|&x| {
                    if signed {
                        (((x as u32) << shift) as i32 >> shift) as f32
                    } else {
                        x as f32
                    }
                })
                .collect())
        })
        .collect()
}
