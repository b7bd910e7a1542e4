//! MetaImage (`.mha` with the data inline, `.mhd` with a separate `.raw`/`.zraw`).
//!
//! Written by hand: no maintained Rust crate reads MetaImage, and the format is a short
//! list of `Key = Value` lines ending with `ElementDataFile`.

use super::{read_layout, FileType, Layout, Packing};
use crate::{Grid, VolumeError, VolumeInfo};
use brewster_math::{Mat3, Vec3};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

/// Longest header accepted; a real one is a few hundred bytes.
const MAX_HEADER: u64 = 64 * 1024;

/// Load a MetaImage file (2-D or 3-D, one channel, optionally zlib-compressed).
pub fn load_metaimage(path: &Path) -> Result<Grid, VolumeError> {
    read_layout(&metaimage_layout(path)?)
}

/// Parse a MetaImage header into the layout of its voxel data.
pub fn metaimage_layout(path: &Path) -> Result<Layout, VolumeError> {
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut reader = BufReader::new(file);
    let mut keys: HashMap<String, String> = HashMap::new();
    let mut consumed = 0u64;
    let mut line = Vec::new();
    loop {
        line.clear();
        let n = (&mut reader)
            .take(MAX_HEADER - consumed.min(MAX_HEADER))
            .read_until(b'\n', &mut line)
            .map_err(|e| VolumeError::io(path, e))?;
        if n == 0 {
            return Err(VolumeError::format(
                path,
                "MetaImage header ends without ElementDataFile (or is longer than 64 KiB)",
            ));
        }
        consumed += n as u64;
        let text = String::from_utf8_lossy(&line);
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let Some((k, v)) = text.split_once('=') else {
            return Err(VolumeError::format(
                path,
                format!(
                    "MetaImage header line {:?} is not 'Key = Value'",
                    truncate(text)
                ),
            ));
        };
        let k = k.trim().to_ascii_lowercase();
        let v = v.trim().to_string();
        let last = k == "elementdatafile";
        keys.insert(k, v);
        if last {
            break;
        }
    }
    let get = |k: &str| keys.get(k).map(String::as_str);
    let nums = |k: &str| -> Result<Option<Vec<f64>>, VolumeError> {
        get(k)
            .map(|v| {
                v.split_whitespace()
                    .map(|t| {
                        t.parse::<f64>().map_err(|_| {
                            VolumeError::format(
                                path,
                                format!("MetaImage {k}: {t:?} is not a number"),
                            )
                        })
                    })
                    .collect()
            })
            .transpose()
    };
    let ndims = nums("ndims")?
        .and_then(|v| v.first().copied())
        .ok_or_else(|| VolumeError::format(path, "MetaImage header has no NDims"))?;
    if !(ndims == 2.0 || ndims == 3.0) {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!("MetaImage with NDims = {ndims} (2 or 3 supported)"),
        });
    }
    let nd = ndims as usize;
    let dim_size = nums("dimsize")?
        .ok_or_else(|| VolumeError::format(path, "MetaImage header has no DimSize"))?;
    if dim_size.len() != nd
        || dim_size
            .iter()
            .any(|&d| !((1.0..=1e9).contains(&d) && d.fract() == 0.0))
    {
        return Err(VolumeError::format(
            path,
            format!("MetaImage DimSize {dim_size:?} is invalid"),
        ));
    }
    let mut dims = [1usize; 3];
    for a in 0..nd {
        dims[a] = dim_size[a] as usize;
    }
    let mut spacing = Vec3::ONE;
    if let Some(s) = nums("elementspacing")?.or(nums("elementsize")?) {
        for a in 0..nd.min(s.len()) {
            spacing[a] = s[a] as f32;
        }
    }
    let mut origin = Vec3::ZERO;
    if let Some(o) = nums("offset")?.or(nums("origin")?).or(nums("position")?) {
        for a in 0..nd.min(o.len()) {
            origin[a] = o[a] as f32;
        }
    }
    if let Some(ch) = nums("elementnumberofchannels")? {
        if ch.first().copied().unwrap_or(1.0) != 1.0 {
            return Err(VolumeError::Unsupported {
                path: path.to_owned(),
                what: "MetaImage with more than one channel per voxel".into(),
            });
        }
    }
    let ty_name = get("elementtype")
        .ok_or_else(|| VolumeError::format(path, "MetaImage header has no ElementType"))?;
    let ty = match ty_name.to_ascii_uppercase().as_str() {
        "MET_UCHAR" => FileType::U8,
        "MET_CHAR" => FileType::I8,
        "MET_SHORT" => FileType::I16,
        "MET_USHORT" => FileType::U16,
        "MET_INT" | "MET_LONG" => FileType::I32,
        "MET_UINT" | "MET_ULONG" => FileType::U32,
        "MET_FLOAT" => FileType::F32,
        "MET_DOUBLE" => FileType::F64,
        other => {
            return Err(VolumeError::Unsupported {
                path: path.to_owned(),
                what: format!("MetaImage ElementType {other}"),
            })
        }
    };
    let is_true = |k: &str| get(k).is_some_and(|v| v.eq_ignore_ascii_case("true"));
    let big = is_true("binarydatabyteordermsb") || is_true("elementbyteordermsb");
    let compressed = is_true("compresseddata");
    let data_file = get("elementdatafile").unwrap_or("LOCAL");

    // TransformMatrix (or its synonyms) lists each index axis's direction in turn, as
    // ITK's MetaImageIO writes it (the direction matrix's columns).
    let mut direction = Mat3::IDENTITY;
    if let Some(m) = nums("transformmatrix")?
        .or(nums("rotation")?)
        .or(nums("orientation")?)
    {
        if m.len() != nd * nd {
            return Err(VolumeError::format(
                path,
                format!(
                    "MetaImage TransformMatrix has {} numbers, not {}",
                    m.len(),
                    nd * nd
                ),
            ));
        }
        let mut cols = [[0f32; 3]; 3];
        for (a, col) in cols.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate() {
                *v = if a < nd && r < nd {
                    m[a * nd + r] as f32
                } else if a == r {
                    1.0
                } else {
                    0.0
                };
            }
        }
        direction = crate::frame::check_direction(Mat3::from_cols_array_2d(&cols), path)?;
    }
    let info = VolumeInfo {
        dims,
        spacing,
        origin,
        direction,
    };
    let packing = if compressed {
        Packing::Zlib
    } else {
        Packing::Plain
    };
    if data_file.eq_ignore_ascii_case("LOCAL") {
        return Layout::new(path, path, info, consumed, ty, big, None, packing);
    }
    if data_file.eq_ignore_ascii_case("LIST") || data_file.contains('%') {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: "MetaImage with a list or pattern of data files".into(),
        });
    }
    let p = path.parent().unwrap_or(Path::new(".")).join(data_file);
    if data_file != "LOCAL" && !p.is_file() {
        return Err(VolumeError::format(
            path,
            format!("ElementDataFile {} does not exist", p.display()),
        ));
    }
    let header_size = nums("headersize")?
        .and_then(|v| v.first().copied())
        .unwrap_or(0.0);
    let offset = if header_size == -1.0 && !compressed {
        let len = std::fs::metadata(&p)
            .map_err(|e| VolumeError::io(&p, e))?
            .len();
        let size = super::data_size(dims, ty, path)? as u64;
        len.checked_sub(size).ok_or(VolumeError::Truncated {
            path: p.clone(),
            expected: size,
            found: len,
        })?
    } else {
        header_size.max(0.0) as u64
    };
    Layout::new(path, &p, info, offset, ty, big, None, packing)
}

fn truncate(s: &str) -> String {
    s.chars().take(60).collect()
}
