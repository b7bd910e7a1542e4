//! Writing frames to disk. Every file is written to a temporary name in the target
//! directory and renamed into place, so an interrupted run never leaves a partial file
//! under the final name. Colour is linear inside Brewster and sRGB-encoded here (unless
//! the scene asks for linear output).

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
        Depth::Eight => {
            let buf = image::RgbImage::from_raw(w, h, rgb8(color, enc)).expect("buffer size");
            encode_png(path, image::DynamicImage::ImageRgb8(buf))?
        }
        Depth::Sixteen => {
            let data: Vec<u16> = color
                .iter()
                .flat_map(|&c| {
                    let e = encode(c, enc) * 65535.0 + Vec3::splat(0.5);
                    [e.x as u16, e.y as u16, e.z as u16]
                })
                .collect();
            let buf = image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(w, h, data)
                .expect("buffer size");
            encode_png(path, image::DynamicImage::ImageRgb16(buf))?
        }
    };
    write_atomic(path, &bytes)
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
    // Temporary files are created private (0600); the result is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o644)).map_err(io)?;
    }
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
