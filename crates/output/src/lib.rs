//! Writing frames to disk. Every file is written to a temporary name in the target
//! directory and renamed into place, so an interrupted run never leaves a partial file
//! under the final name. Colour is linear inside Brewster and sRGB-encoded here (unless
//! the scene asks for linear output).

#![forbid(unsafe_code)]

use brewster_math::Vec3;
use brewster_render::Frame;
use brewster_scene::Encoding;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an image could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file could not be created, written or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The target file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Encoding failed.
    #[error("{path}: cannot encode image: {message}")]
    Encode {
        /// The target file.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
}

/// Bits per channel of a PNG.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Depth {
    /// 8-bit channels.
    #[default]
    Eight,
    /// 16-bit channels.
    Sixteen,
}

/// The sRGB transfer curve for a linear value in `[0, 1]`.
#[inline]
pub fn srgb_encode(v: f32) -> f32 {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Encode a linear colour to display values in `[0, 1]`.
#[inline]
pub fn encode(c: Vec3, enc: Encoding) -> Vec3 {
    match enc {
        Encoding::Srgb => Vec3::new(srgb_encode(c.x), srgb_encode(c.y), srgb_encode(c.z)),
        Encoding::Linear => {
            let f = |v: f32| {
                if v.is_finite() {
                    v.clamp(0.0, 1.0)
                } else {
                    0.0
                }
            };
            Vec3::new(f(c.x), f(c.y), f(c.z))
        }
    }
}

/// 8-bit RGB bytes of linear colours.
pub fn rgb8(color: &[Vec3], enc: Encoding) -> Vec<u8> {
    color
        .iter()
        .flat_map(|&c| {
            let e = encode(c, enc) * 255.0 + Vec3::splat(0.5);
            [e.x as u8, e.y as u8, e.z as u8]
        })
        .collect()
}

/// 16-bit RGB channels of linear colours (what a 16-bit PNG holds).
pub fn rgb16(color: &[Vec3], enc: Encoding) -> Vec<u16> {
    color
        .iter()
        .flat_map(|&c| {
            let e = encode(c, enc) * 65535.0 + Vec3::splat(0.5);
            [e.x as u16, e.y as u16, e.z as u16]
        })
        .collect()
}

/// A normalised depth map (`z ∈ [0, 1]`, 1 nearest) as 16-bit grey levels (what
/// [`write_depth_png`] writes).
pub fn depth16(z: &[f32]) -> Vec<u16> {
    z.iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16)
        .collect()
}

/// Write `frame` as an RGB PNG.
pub fn write_png(
    path: &Path,
    frame: &Frame,
    enc: Encoding,
    depth: Depth,
) -> Result<(), OutputError> {
    write_png_rgb(path, frame.width, frame.height, &frame.color, enc, depth)
}

/// Write `w × h` linear colours (row by row) as an RGB PNG.
pub fn write_png_rgb(
    path: &Path,
    w: u32,
    h: u32,
    color: &[Vec3],
    enc: Encoding,
    depth: Depth,
) -> Result<(), OutputError> {
    assert_eq!(color.len(), w as usize * h as usize, "picture size");
    let bytes = match depth {
        Depth::Eight => png_rgb8(path, w, h, rgb8(color, enc))?,
        Depth::Sixteen => {
            let buf = image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(w, h, rgb16(color, enc))
                .expect("buffer size");
            encode_png(path, image::DynamicImage::ImageRgb16(buf))?
        }
    };
    write_atomic(path, &bytes)
}

/// The bytes of the 8-bit RGB PNG [`write_png_rgb`] writes for these pixels (`path`
/// names the picture in errors): what a server sends instead of a file.
pub fn png_rgb8(path: &Path, w: u32, h: u32, rgb: Vec<u8>) -> Result<Vec<u8>, OutputError> {
    let n = rgb.len();
    let buf = image::RgbImage::from_raw(w, h, rgb).ok_or_else(|| OutputError::Encode {
        path: path.to_owned(),
        message: format!("{n} bytes are not a {w}×{h} RGB picture"),
    })?;
    encode_png(path, image::DynamicImage::ImageRgb8(buf))
}

fn encode_png(path: &Path, img: image::DynamicImage) -> Result<Vec<u8>, OutputError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| OutputError::Encode {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
    Ok(out.into_inner())
}

/// Write `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_with_mode(path, bytes, 0o644)
}

/// [`write_atomic`] for secrets (tokens, private keys): the file stays readable by its
/// owner only (0600).
pub fn write_private(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_with_mode(path, bytes, 0o600)
}

fn write_with_mode(path: &Path, bytes: &[u8], mode: u32) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_owned(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(io)?;
    // Temporary files are created private (0600); the result gets the mode asked for.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(mode)).map_err(io)?;
    }
    #[cfg(not(unix))]
    let _ = mode;
    tmp.write_all(bytes).map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_endpoints_and_midpoint() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_encode(0.214_041_14) - 0.5).abs() < 1e-4);
        assert_eq!(srgb_encode(f32::NAN), 0.0);
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).unwrap().permissions().mode();
            assert_eq!(
                mode & 0o644,
                0o644,
                "written files are readable by others: {mode:o}"
            );
        }
    }

    #[test]
    fn animated_gif_holds_every_frame() {
        let dir = tempfile::tempdir().unwrap();
        let frames: Vec<VideoFrame> = (0..3u8)
            .map(|i| VideoFrame {
                width: 4,
                height: 2,
                rgb: vec![i * 80; 24],
            })
            .collect();
        let p = dir.path().join("a.gif");
        write_video(&p, &frames, 10).unwrap();
        let f = std::fs::File::open(&p).unwrap();
        let dec = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(f)).unwrap();
        use image::AnimationDecoder;
        assert_eq!(dec.into_frames().count(), 3);
        let mixed = vec![
            frames[0].clone(),
            VideoFrame {
                width: 2,
                height: 2,
                rgb: vec![0; 12],
            },
        ];
        assert!(write_video(&dir.path().join("b.gif"), &mixed, 10).is_err());
    }

    #[test]
    fn write_into_missing_directory_is_an_error_naming_the_file() {
        let e = write_atomic(Path::new("/nonexistent-dir/x.png"), b"x").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x.png"));
    }
}

/// One frame of an animation: 8-bit RGB.
#[derive(Clone, Debug)]
pub struct VideoFrame {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// RGB bytes, row by row.
    pub rgb: Vec<u8>,
}

/// Encode frames as an animation at `fps`: `.gif` with the image crate; any other
/// extension (`.mp4`, `.webm`, `.mkv`, …) through `ffmpeg`, which must be on `PATH`.
/// Written to a temporary name and renamed.
pub fn write_video(path: &Path, frames: &[VideoFrame], fps: u32) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_owned(),
        source,
    };
    let enc = |message: String| OutputError::Encode {
        path: path.to_owned(),
        message,
    };
    if frames.is_empty() {
        return Err(enc("no frames to encode".into()));
    }
    let (w, h) = (frames[0].width, frames[0].height);
    if frames.iter().any(|f| (f.width, f.height) != (w, h)) {
        return Err(enc("frames differ in size; a video needs one size".into()));
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if ext == "gif" {
        let mut out = Vec::new();
        {
            let mut g = image::codecs::gif::GifEncoder::new_with_speed(&mut out, 10);
            g.set_repeat(image::codecs::gif::Repeat::Infinite)
                .map_err(|e| enc(e.to_string()))?;
            let delay = image::Delay::from_numer_denom_ms(1000, fps.max(1));
            for f in frames {
                let rgba: Vec<u8> = f
                    .rgb
                    .chunks_exact(3)
                    .flat_map(|c| [c[0], c[1], c[2], 255])
                    .collect();
                let buf = image::RgbaImage::from_raw(w, h, rgba).expect("frame size");
                g.encode_frame(image::Frame::from_parts(buf, 0, 0, delay))
                    .map_err(|e| enc(e.to_string()))?;
            }
        }
        return write_atomic(path, &out);
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".video.")
        .suffix(&format!(".{ext}"))
        .tempfile_in(dir)
        .map_err(io)?;
    let mut child = std::process::Command::new("ffmpeg")
        .args([
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            &format!("{w}x{h}"),
            "-r",
            &fps.to_string(),
            "-i",
            "-",
        ])
        .args([
            "-pix_fmt",
            "yuv420p",
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
        ])
        .arg(tmp.path())
        .stdin(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| {
            enc(if e.kind() == std::io::ErrorKind::NotFound {
                "ffmpeg is not on PATH: install it, or write an animated .gif instead".into()
            } else {
                format!("cannot start ffmpeg: {e}")
            })
        })?;
    {
        let stdin = child.stdin.as_mut().expect("piped stdin");
        for f in frames {
            stdin.write_all(&f.rgb).map_err(io)?;
        }
    }
    drop(child.stdin.take());
    let status = child.wait().map_err(io)?;
    if !status.success() {
        return Err(enc(format!("ffmpeg failed ({status})")));
    }
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// Write a stereo pair as an MPO file (CIPA DC-007): two baseline JPEGs, the first with an
/// APP2 "MPF" segment whose MP Index IFD lists both images (type "disparity image"), the
/// second with its MP Attribute IFD. 3-D cameras, viewers and handhelds open it.
pub fn write_mpo(
    path: &Path,
    left: &VideoFrame,
    right: &VideoFrame,
    quality: u8,
) -> Result<(), OutputError> {
    let enc = |message: String| OutputError::Encode {
        path: path.to_owned(),
        message,
    };
    let jpeg = |f: &VideoFrame| -> Result<Vec<u8>, OutputError> {
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
            .encode(&f.rgb, f.width, f.height, image::ExtendedColorType::Rgb8)
            .map_err(|e| enc(e.to_string()))?;
        Ok(out)
    };
    let (a, b) = (jpeg(left)?, jpeg(right)?);
    // Little-endian TIFF-style IFD entries: tag, type, count, value/offset.
    fn entry(out: &mut Vec<u8>, tag: u16, ty: u16, count: u32, value: [u8; 4]) {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&count.to_le_bytes());
        out.extend_from_slice(&value);
    }
    const UNDEFINED: u16 = 7;
    const LONG: u16 = 4;
    // First image's MP header: "II*\0", IFD at 8; 3 entries; next IFD 0; then the entries.
    let ifd_len = 2 + 3 * 12 + 4;
    let entries_at = 8 + ifd_len as u32;
    let app2_a = |size_a: u32, offset_b: u32, size_b: u32| -> Vec<u8> {
        let mut h = b"II*\0".to_vec();
        h.extend_from_slice(&8u32.to_le_bytes());
        h.extend_from_slice(&3u16.to_le_bytes());
        entry(&mut h, 0xB000, UNDEFINED, 4, *b"0100");
        entry(&mut h, 0xB001, LONG, 1, 2u32.to_le_bytes());
        entry(&mut h, 0xB002, UNDEFINED, 32, entries_at.to_le_bytes());
        h.extend_from_slice(&0u32.to_le_bytes());
        // MP entries: attribute (representative flag + disparity type 0x020002), size,
        // offset (from the MP header), two dependent-image entries.
        for (attr, size, offset) in [
            (0x2002_0002u32, size_a, 0u32),
            (0x0002_0002, size_b, offset_b),
        ] {
            h.extend_from_slice(&attr.to_le_bytes());
            h.extend_from_slice(&size.to_le_bytes());
            h.extend_from_slice(&offset.to_le_bytes());
            h.extend_from_slice(&[0, 0, 0, 0]);
        }
        h
    };
    let app2_b = {
        let mut h = b"II*\0".to_vec();
        h.extend_from_slice(&8u32.to_le_bytes());
        h.extend_from_slice(&2u16.to_le_bytes());
        entry(&mut h, 0xB000, UNDEFINED, 4, *b"0100");
        entry(&mut h, 0xB101, LONG, 1, 2u32.to_le_bytes());
        h.extend_from_slice(&0u32.to_le_bytes());
        h
    };
    let segment = |payload: &[u8]| -> Vec<u8> {
        let mut s = vec![0xFF, 0xE2];
        s.extend_from_slice(&((payload.len() + 2 + 4) as u16).to_be_bytes());
        s.extend_from_slice(b"MPF\0");
        s.extend_from_slice(payload);
        s
    };
    // Insert after SOI and a leading APP0 (JFIF), if any.
    let insert_at = |j: &[u8]| -> usize {
        if j.len() > 6 && j[2] == 0xFF && j[3] == 0xE0 {
            4 + u16::from_be_bytes([j[4], j[5]]) as usize
        } else {
            2
        }
    };
    let seg_b = segment(&app2_b);
    let second: Vec<u8> = [&b[..insert_at(&b)], &seg_b[..], &b[insert_at(&b)..]].concat();
    let seg_a_len = segment(&app2_a(0, 0, 0)).len();
    let pos_a = insert_at(&a);
    let first_len = a.len() + seg_a_len;
    let mp_header = (pos_a + 8) as u32; // marker, length, "MPF\0"
    let seg_a = segment(&app2_a(
        first_len as u32,
        first_len as u32 - mp_header,
        second.len() as u32,
    ));
    let mut file = Vec::with_capacity(first_len + second.len());
    file.extend_from_slice(&a[..pos_a]);
    file.extend_from_slice(&seg_a);
    file.extend_from_slice(&a[pos_a..]);
    file.extend_from_slice(&second);
    write_atomic(path, &file)
}

#[cfg(test)]
mod mpo_tests {
    use super::*;

    #[test]
    fn mpo_index_points_at_both_jpegs() {
        let dir = tempfile::tempdir().unwrap();
        let f = |v: u8| VideoFrame {
            width: 16,
            height: 8,
            rgb: vec![v; 16 * 8 * 3],
        };
        let p = dir.path().join("pair.mpo");
        write_mpo(&p, &f(40), &f(200), 90).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[..2], &[0xFF, 0xD8]);
        let at = bytes.windows(4).position(|w| w == b"MPF\0").unwrap();
        let hdr = at + 4;
        assert_eq!(&bytes[hdr..hdr + 4], b"II*\0");
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
        let entries = hdr + u32_at(hdr + 8 + 2 + 2 * 12 + 8) as usize;
        let (size_a, size_b, off_b) = (
            u32_at(entries + 4),
            u32_at(entries + 16 + 4),
            u32_at(entries + 16 + 8),
        );
        assert_eq!((size_a + size_b) as usize, bytes.len());
        let b_start = hdr + off_b as usize;
        assert_eq!(b_start, size_a as usize);
        assert_eq!(&bytes[b_start..b_start + 2], &[0xFF, 0xD8]);
        let img_a = image::load_from_memory_with_format(
            &bytes[..size_a as usize],
            image::ImageFormat::Jpeg,
        )
        .unwrap();
        let img_b =
            image::load_from_memory_with_format(&bytes[b_start..], image::ImageFormat::Jpeg)
                .unwrap();
        assert_eq!((img_a.width(), img_b.height()), (16, 8));
        assert!(
            img_a.to_rgb8().get_pixel(3, 3)[0] < 80 && img_b.to_rgb8().get_pixel(3, 3)[0] > 160,
            "left then right"
        );
    }
}

/// Write a normalised depth map (`z ∈ [0, 1]`, 1 nearest) as a 16-bit grey PNG.
pub fn write_depth_png(path: &Path, width: u32, height: u32, z: &[f32]) -> Result<(), OutputError> {
    let buf = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(width, height, depth16(z))
        .expect("depth size");
    let bytes = encode_png(path, image::DynamicImage::ImageLuma16(buf))?;
    write_atomic(path, &bytes)
}
