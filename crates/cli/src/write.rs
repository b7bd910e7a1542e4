//! Writing what a frame produced: images (and stereo pictures), video frames, depth
//! maps, the `--stats-json` document and the manifest, each written atomically.

use super::*;

/// Write one frame's outputs as its plan says; returns the pictures a video shows and
/// the files written.
pub(super) fn write_frame(
    args: &RenderArgs,
    w: &Written,
    depth: Depth,
    sink: &Sink,
) -> Result<(Vec<Picture>, Vec<PathBuf>)> {
    let enc = w.encoding;
    let out = &w.output;
    let mut files = Vec::new();
    let pic = |f: &Frame| Picture {
        width: f.width,
        height: f.height,
        color: f.color.clone(),
    };
    match &w.plan {
        Plan::Mono => {
            let f = &w.frames[0];
            sink.png(out, f.width, f.height, &f.color, enc, depth)?;
            files.push(out.clone());
            files.extend(depth_map(args, out, "depth", f, sink)?);
            Ok((vec![pic(f)], files))
        }
        Plan::Auto { system, pattern } => {
            let f = &w.frames[0];
            let z = autostereo::normalise_depth(&f.depth);
            let e = 2.0 * system.offset_x_pixels(f.width);
            let p = autostereo::autostereogram(&z, f.width, f.height, e, *pattern, 0);
            sink.png(out, p.width, p.height, &p.color, enc, depth)?;
            files.push(out.clone());
            files.extend(depth_map(args, out, "depth", f, sink)?);
            Ok((vec![p], files))
        }
        Plan::Pair { mode, .. } => {
            let mut fields = Vec::new();
            for (f, suffix) in w.frames.iter().zip(["left", "right"]) {
                files.extend(depth_map(args, out, &format!("{suffix}_depth"), f, sink)?);
                fields.push(pic(f));
            }
            let (l, r) = (&fields[0], &fields[1]);
            let shown = match *mode {
                StereoMode::Separate | StereoMode::FrameSequential => {
                    for (p, suffix) in [(l, "left"), (r, "right")] {
                        let file = sibling(out, suffix);
                        sink.png(&file, p.width, p.height, &p.color, enc, depth)?;
                        files.push(file);
                    }
                    if *mode == StereoMode::Separate {
                        vec![l.clone()]
                    } else {
                        vec![l.clone(), r.clone()]
                    }
                }
                StereoMode::Mpo => {
                    let f = |p: &Picture| video_frame(p, enc);
                    let file = out.with_extension("mpo");
                    sink.mpo(&file, &f(l), &f(r))?;
                    files.push(file);
                    vec![l.clone()]
                }
                m => {
                    let c = match m {
                        StereoMode::AnaglyphGray => display::anaglyph_gray(l, r, Glasses::RedCyan),
                        StereoMode::AnaglyphGrayRg => {
                            display::anaglyph_gray(l, r, Glasses::RedGreen)
                        }
                        StereoMode::AnaglyphColor => display::anaglyph_color(l, r),
                        StereoMode::AnaglyphDubois => display::anaglyph_dubois(l, r),
                        StereoMode::WideEyed => display::wide_eyed(l, r, args.gap),
                        StereoMode::CrossEyed => display::cross_eyed(l, r, args.gap),
                        StereoMode::SideBySide => display::side_by_side(l, r),
                        StereoMode::TopBottom => display::top_bottom(l, r),
                        StereoMode::Separate
                        | StereoMode::FrameSequential
                        | StereoMode::Mpo
                        | StereoMode::Autostereogram
                        | StereoMode::AutostereogramTexture => {
                            unreachable!("{m} is not a combined picture (handled above)")
                        }
                    };
                    sink.png(out, c.width, c.height, &c.color, enc, depth)?;
                    files.push(out.clone());
                    vec![c]
                }
            };
            Ok((shown, files))
        }
    }
}

/// The frames of a run already complete in its output directory
/// (`.brewster-manifest.json`: frame name → files), so a restarted master skips them.
pub(crate) struct Manifest {
    pub(super) path: PathBuf,
    pub(super) done: std::collections::BTreeMap<String, Vec<PathBuf>>,
}

impl Manifest {
    pub(super) fn load(dir: &Path) -> Result<Manifest> {
        let path = dir.join(".brewster-manifest.json");
        let done = match std::fs::read(&path) {
            Ok(b) => serde_json::from_slice(&b).with_context(|| {
                format!(
                    "{}: not a Brewster manifest (delete it to render every frame again)",
                    path.display()
                )
            })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Default::default(),
            Err(e) => return Err(e).with_context(|| format!("{}: cannot read", path.display())),
        };
        Ok(Manifest { path, done })
    }

    /// Whether frame `name` was finished and its files are all still there.
    pub(super) fn is_done(&self, name: &str) -> bool {
        self.done
            .get(name)
            .is_some_and(|files| !files.is_empty() && files.iter().all(|f| f.is_file()))
    }

    pub(super) fn record(&mut self, name: &str, files: &[PathBuf]) -> Result<()> {
        self.done.insert(name.to_owned(), files.to_vec());
        write_atomic(&self.path, &serde_json::to_vec_pretty(&self.done)?)?;
        Ok(())
    }
}

/// A picture as 8-bit RGB, for videos and MPO files.
pub(super) fn video_frame(p: &Picture, enc: Encoding) -> VideoFrame {
    VideoFrame {
        width: p.width,
        height: p.height,
        rgb: brewster_output::rgb8(&p.color, enc),
    }
}

/// With `--depth-maps`, write the frame's normalised depth beside `output` as
/// `STEM_suffix.png`.
fn depth_map(
    args: &RenderArgs,
    output: &Path,
    suffix: &str,
    frame: &brewster_render::Frame,
    sink: &Sink,
) -> Result<Option<PathBuf>> {
    if !args.depth_maps {
        return Ok(None);
    }
    let z = autostereo::normalise_depth(&frame.depth);
    let file = sibling(output, suffix);
    sink.depth(&file, frame.width, frame.height, &z)?;
    Ok(Some(file))
}

/// Where a run's pictures go.
#[derive(Clone, Default)]
pub(crate) enum Sink {
    /// Files, each written atomically.
    #[default]
    Files,
    /// Memory: the pixels each file would hold, named by the file's stem, in order.
    Memory(Arc<std::sync::Mutex<Vec<embed::Image>>>),
}

impl Sink {
    /// An RGB picture of linear colours, as an 8- or 16-bit PNG would hold it.
    fn png(
        &self,
        file: &Path,
        width: u32,
        height: u32,
        color: &[Vec3],
        enc: Encoding,
        depth: Depth,
    ) -> Result<()> {
        match self {
            Sink::Files => write_png_rgb(file, width, height, color, enc, depth)?,
            Sink::Memory(images) => {
                let pixels = match depth {
                    Depth::Eight => embed::Pixels::U8(brewster_output::rgb8(color, enc)),
                    Depth::Sixteen => embed::Pixels::U16(brewster_output::rgb16(color, enc)),
                };
                embed::Image::push(images, file, width, height, 3, pixels);
            }
        }
        Ok(())
    }

    /// A stereo pair as an MPO file, or in memory as its two 8-bit fields
    /// (`STEM_left`, `STEM_right`).
    fn mpo(&self, file: &Path, left: &VideoFrame, right: &VideoFrame) -> Result<()> {
        match self {
            Sink::Files => write_mpo(file, left, right, 92)?,
            Sink::Memory(images) => {
                for (f, suffix) in [(left, "left"), (right, "right")] {
                    let pixels = embed::Pixels::U8(f.rgb.clone());
                    embed::Image::push(
                        images,
                        &sibling(file, suffix),
                        f.width,
                        f.height,
                        3,
                        pixels,
                    );
                }
            }
        }
        Ok(())
    }

    /// A normalised depth map as a 16-bit grey PNG holds it.
    fn depth(&self, file: &Path, width: u32, height: u32, z: &[f32]) -> Result<()> {
        match self {
            Sink::Files => write_depth_png(file, width, height, z)?,
            Sink::Memory(images) => {
                let pixels = embed::Pixels::U16(brewster_output::depth16(z));
                embed::Image::push(images, file, width, height, 1, pixels);
            }
        }
        Ok(())
    }
}

/// `file` with `_suffix` added to its stem (`head.png` → `head_depth.png`).
fn sibling(file: &Path, suffix: &str) -> PathBuf {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = file
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_else(|| "png".into());
    file.with_file_name(format!("{stem}_{suffix}.{ext}"))
}

/// Write the `--stats-json` document: `{"kernels": ..., "frames": [...]}`, `kernels`
/// naming the sample loop's copy this processor runs (`x86-64-v3` or `portable`).
pub(super) fn write_stats(
    path: &Path,
    frames: &[FrameStats],
    farm: Option<serde_json::Value>,
) -> Result<()> {
    let mut doc = serde_json::json!({
        "kernels": brewster_render::isa::name(),
        "frames": frames,
    });
    if let Some(f) = farm {
        doc["farm"] = f;
    }
    let text = serde_json::to_vec_pretty(&doc)?;
    write_atomic(path, &text)?;
    Ok(())
}
