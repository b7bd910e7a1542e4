//! NRRD (`.nrrd` with the data attached after the header, `.nhdr` with a detached data
//! file; raw and gzip encodings), 3D Slicer's own format. Written by hand: the format's
//! header is a few lines of `field: value`, and the one crate for it on crates.io reads
//! whole files into memory, where Brewster streams slices.
//!
//! Placement: `space directions` (one vector per index axis) and `space origin`, in the
//! header's `space` (LPS, RAS or LAS), turned into LPS; without them, `spacings` and an
//! origin at zero.

use super::{read_layout, FileType, Layout, Packing};
use crate::frame::split_axes;
use crate::{Grid, VolumeError, VolumeInfo};
use brewster_math::Vec3;
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

/// Load a NRRD volume into memory.
pub fn load_nrrd(path: &Path) -> Result<Grid, VolumeError> {
    read_layout(&nrrd_layout(path)?)
}

/// Headers longer than this are not NRRD headers.
const MAX_HEADER: u64 = 1 << 20;

/// Parse a NRRD header into the layout of its voxel data.
pub fn nrrd_layout(path: &Path) -> Result<Layout, VolumeError> {
    let f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut r = BufReader::new(f);
    let mut header_bytes = 0u64;
    let mut line = String::new();
    let mut fields: HashMap<String, String> = HashMap::new();
    let mut first = true;
    let mut attached = false;
    loop {
        line.clear();
        let n = std::io::Read::take(&mut r, MAX_HEADER.saturating_sub(header_bytes))
            .read_line(&mut line)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::InvalidData => {
                    VolumeError::format(path, "NRRD header is not text")
                }
                _ => VolumeError::io(path, e),
            })?;
        if n == 0 {
            if header_bytes >= MAX_HEADER {
                return Err(VolumeError::format(path, "NRRD header longer than 1 MiB"));
            }
            break;
        }
        header_bytes += n as u64;
        let text = line.trim_end_matches(['\n', '\r']);
        if first {
            if !text.starts_with("NRRD000") {
                return Err(VolumeError::format(
                    path,
                    format!("not a NRRD file: first line {text:?}"),
                ));
            }
            first = false;
            continue;
        }
        if text.is_empty() {
            attached = true;
            break;
        }
        if text.starts_with('#') || text.contains(":=") {
            continue; // comments and key/value pairs
        }
        let Some((k, v)) = text.split_once(": ") else {
            return Err(VolumeError::format(
                path,
                format!("NRRD header line {text:?} is not 'field: value'"),
            ));
        };
        fields.insert(k.trim().to_ascii_lowercase(), v.trim().to_owned());
    }
    let get = |k: &str| fields.get(k).map(String::as_str);
    let need = |k: &str| {
        get(k).ok_or_else(|| VolumeError::format(path, format!("NRRD header has no '{k}'")))
    };
    let unsupported = |what: String| VolumeError::Unsupported {
        path: path.to_owned(),
        what,
    };
    let dimension: usize = need("dimension")?
        .parse()
        .map_err(|_| VolumeError::format(path, "NRRD dimension is not a number"))?;
    if !(2..=3).contains(&dimension) {
        return Err(unsupported(format!(
            "NRRD with dimension {dimension} (2 or 3 supported)"
        )));
    }
    let sizes: Vec<usize> = need("sizes")?
        .split_whitespace()
        .map(|t| t.parse::<usize>().ok().filter(|&v| v >= 1))
        .collect::<Option<_>>()
        .filter(|v: &Vec<usize>| v.len() == dimension)
        .ok_or_else(|| {
            VolumeError::format(path, format!("NRRD sizes {:?} are invalid", get("sizes")))
        })?;
    let mut dims = [1usize; 3];
    dims[..dimension].copy_from_slice(&sizes);
    let ty_name = need("type")?;
    let ty = match ty_name.to_ascii_lowercase().as_str() {
        "signed char" | "int8" | "int8_t" => FileType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => FileType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            FileType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => FileType::U16,
        "int" | "signed int" | "int32" | "int32_t" => FileType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => FileType::U32,
        "float" => FileType::F32,
        "double" => FileType::F64,
        other => return Err(unsupported(format!("NRRD type {other:?}"))),
    };
    let big_endian = match get("endian") {
        Some("big") => true,
        Some("little") | None => false,
        Some(o) => return Err(VolumeError::format(path, format!("NRRD endian {o:?}"))),
    };
    let gzip = match need("encoding")? {
        "raw" => false,
        "gzip" | "gz" => true,
        o => {
            return Err(unsupported(format!(
                "NRRD encoding {o:?} (raw and gzip supported)"
            )))
        }
    };
    if get("line skip")
        .or(get("lineskip"))
        .is_some_and(|v| v != "0")
    {
        return Err(unsupported("NRRD 'line skip'".into()));
    }
    let byte_skip: i64 = get("byte skip")
        .or(get("byteskip"))
        .unwrap_or("0")
        .parse()
        .map_err(|_| VolumeError::format(path, "NRRD byte skip is not a number"))?;

    // Placement: the axes' vectors and the origin in the header's space, then in LPS.
    let to_lps = match get("space").map(str::to_ascii_lowercase).as_deref() {
        None => Vec3::ONE,
        Some("left-posterior-superior" | "lps") => Vec3::ONE,
        Some("right-anterior-superior" | "ras") => Vec3::new(-1.0, -1.0, 1.0),
        Some("left-anterior-superior" | "las") => Vec3::new(1.0, -1.0, 1.0),
        Some(other) => {
            return Err(unsupported(format!(
                "NRRD space {other:?} (left-posterior-superior, right-anterior-superior, \
                 left-anterior-superior supported)"
            )))
        }
    };
    let (spacing, direction, origin) = if let Some(d) = get("space directions") {
        let axes = vectors(d, path)?;
        if axes.len() != dimension {
            return Err(VolumeError::format(
                path,
                format!(
                    "NRRD space directions has {} vectors for {dimension} axes",
                    axes.len()
                ),
            ));
        }
        let mut cols = [[0.0, 0.0, 1.0]; 3];
        for (a, v) in axes.iter().enumerate() {
            let Some(v) = v else {
                return Err(unsupported(format!(
                    "NRRD axis {a} without a space direction"
                )));
            };
            if v.len() != 3 {
                return Err(VolumeError::format(
                    path,
                    "NRRD space directions must be 3-vectors",
                ));
            }
            cols[a] = [0, 1, 2].map(|r| v[r] * to_lps[r] as f64);
        }
        let (spacing, direction) = split_axes(cols, path)?;
        let origin = match get("space origin") {
            Some(o) => match vectors(o, path)?.as_slice() {
                [Some(v)] if v.len() == 3 => {
                    Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32) * to_lps
                }
                _ => {
                    return Err(VolumeError::format(
                        path,
                        format!("NRRD space origin {o:?} is not one 3-vector"),
                    ))
                }
            },
            None => Vec3::ZERO,
        };
        (spacing, direction, origin)
    } else {
        let mut spacing = Vec3::ONE;
        if let Some(s) = get("spacings") {
            for (a, t) in s.split_whitespace().take(dimension).enumerate() {
                let v: f32 = t.parse().unwrap_or(f32::NAN);
                if v.is_finite() && v > 0.0 {
                    spacing[a] = v;
                }
            }
        }
        (spacing, brewster_math::Mat3::IDENTITY, Vec3::ZERO)
    };
    let info = VolumeInfo {
        dims,
        spacing,
        origin,
        direction,
    };

    // Where the voxels are.
    let data_file = get("data file").or(get("datafile"));
    let (file, mut offset, packing) = match data_file {
        None if !attached => {
            return Err(VolumeError::format(
                path,
                "NRRD header ends without its data or a 'data file'",
            ))
        }
        None => (
            path.to_owned(),
            header_bytes,
            if gzip {
                Packing::GzipFrom
            } else {
                Packing::Plain
            },
        ),
        Some(d) if d.starts_with("LIST") || d.split_whitespace().count() > 1 => {
            return Err(unsupported(
                "NRRD with a list or pattern of data files".into(),
            ))
        }
        Some(d) => {
            let p = path.parent().unwrap_or(Path::new(".")).join(d);
            if !p.is_file() {
                return Err(VolumeError::format(
                    path,
                    format!("NRRD data file {} does not exist", p.display()),
                ));
            }
            (p, 0, if gzip { Packing::Gzip } else { Packing::Plain })
        }
    };
    let bytes = dims.iter().product::<usize>() as u64 * ty.size() as u64;
    if byte_skip == -1 {
        if gzip {
            return Err(unsupported(
                "NRRD 'byte skip: -1' with gzip encoding".into(),
            ));
        }
        let len = std::fs::metadata(&file)
            .map_err(|e| VolumeError::io(&file, e))?
            .len();
        offset = len.checked_sub(bytes).ok_or(VolumeError::Truncated {
            path: file.clone(),
            expected: bytes,
            found: len,
        })?;
    } else if byte_skip >= 0 {
        if gzip && data_file.is_none() {
            return Err(unsupported(
                "NRRD 'byte skip' inside attached gzip data".into(),
            ));
        }
        offset += byte_skip as u64;
    } else {
        return Err(VolumeError::format(
            path,
            format!("NRRD byte skip {byte_skip}"),
        ));
    }
    Layout::new(path, &file, info, offset, ty, big_endian, None, packing)
}

/// `(a,b,c) (d,e,f) none …` → one entry per vector, `None` for `none`.
fn vectors(s: &str, path: &Path) -> Result<Vec<Option<Vec<f64>>>, VolumeError> {
    // Split on white space outside parentheses: some writers put spaces after commas.
    let mut tokens = vec![String::new()];
    let mut depth = 0i32;
    for c in s.chars() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            _ => {}
        }
        if c.is_whitespace() && depth == 0 {
            if !tokens.last().is_some_and(String::is_empty) {
                tokens.push(String::new());
            }
        } else if !c.is_whitespace() {
            tokens.last_mut().expect("one token").push(c);
        }
    }
    tokens.retain(|t| !t.is_empty());
    tokens
        .iter()
        .map(|t| {
            let t = t.as_str();
            if t == "none" {
                return Ok(None);
            }
            let inner = t
                .strip_prefix('(')
                .and_then(|t| t.strip_suffix(')'))
                .ok_or_else(|| VolumeError::format(path, format!("NRRD vector {t:?}")))?;
            inner
                .split(',')
                .map(|x| {
                    x.trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| VolumeError::format(path, format!("NRRD vector {t:?}")))
                })
                .collect::<Result<Vec<f64>, _>>()
                .map(Some)
        })
        .collect()
}
