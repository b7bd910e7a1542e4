//! Writing what a frame produced: images (and stereo pictures), video frames, depth
//! maps, the `--stats-json` document and the manifest, each written atomically.

use super::*;

/// Write one frame's outputs as its plan says; returns the pictures a video shows and
/// the files written.
pub(super) fn write_frame(
    args: &RenderArgs,
    w: &Written,
    depth: Depth,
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
            write_png(out, f, enc, depth)?;
            files.push(out.clone());
            files.extend(depth_map(args, out, "depth", f)?);
            Ok((vec![pic(f)], files))
        }
        Plan::Auto { system, pattern } => {
            let f = &w.frames[0];
            let z = autostereo::normalise_depth(&f.depth);
            let e = 2.0 * system.offset_x_pixels(f.width);
            let p = autostereo::autostereogram(&z, f.width, f.height, e, *pattern, 0);
            write_png_rgb(out, p.width, p.height, &p.color, enc, depth)?;
            files.push(out.clone());
            files.extend(depth_map(args, out, "depth", f)?);
            Ok((vec![p], files))
        }
        Plan::Pair { mode, .. } => {
            let mut fields = Vec::new();
            for (f, suffix) in w.frames.iter().zip(["left", "right"]) {
                files.extend(depth_map(args, out, &format!("{suffix}_depth"), f)?);
                fields.push(pic(f));
            }
            let (l, r) = (&fields[0], &fields[1]);
            let shown = match *mode {
                StereoMode::Separate | StereoMode::FrameSequential => {
                    for (p, suffix) in [(l, "left"), (r, "right")] {
                        let file = sibling(out, suffix);
                        write_png_rgb(&file, p.width, p.height, &p.color, enc, depth)?;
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
                    write_mpo(&file, &f(l), &f(r), 92)?;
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
                    write_png_rgb(out, c.width, c.height, &c.color, enc, depth)?;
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
) -> Result<Option<PathBuf>> {
    if !args.depth_maps {
        return Ok(None);
    }
    let z = autostereo::normalise_depth(&frame.depth);
    let file = sibling(output, suffix);
    write_depth_png(&file, frame.width, frame.height, &z)?;
    Ok(Some(file))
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
