//! The command line (clap): commands, the render options, and the parsers of their
//! values (triples, frame ranges, shadows, anti-aliasing, block slices).

use super::*;

#[derive(Parser)]
#[command(
    name = "brewster",
    version,
    args_override_self = true,
    about = "Hybrid volume + geometry ray caster and render farm"
)]
pub(super) struct Cli {
    /// Check the command line (and its --config file) and print the options it comes
    /// to, then exit without doing anything (as `nginx -t` does for a deployment).
    #[arg(long)]
    pub(super) check: bool,
    #[command(subcommand)]
    pub(super) command: Command,
}

#[derive(Subcommand, Debug)]
pub(super) enum Command {
    /// Render the embedded demo, a volume file (with an automatic transfer function), or
    /// a scene.
    Render(RenderArgs),
    /// Run a scene on a farm: listen for slaves, split every frame among them, write
    /// the frames (skipping those a previous run finished).
    Master(farm::MasterArgs),
    /// Join a master and render the regions it sends.
    Slave(farm::SlaveArgs),
    /// Start a master and N slave processes on this machine, render, stop them all.
    Cluster(farm::ClusterArgs),
    /// Make a self-signed TLS certificate and key for a master.
    TlsCert(farm::TlsCertArgs),
    /// Describe a volume file: dimensions, voxel type, value range, spacing, the
    /// voxel-to-world matrix and its orientation (as fslhd or nib-ls do).
    Info(info::InfoArgs),
    /// Explore the demo, a volume file or a scene in the browser: orbit, zoom, edit the
    /// transfer function, save the view as a scene, render an animation.
    View(view::ViewArgs),
}

#[derive(Args, Clone, Debug)]
pub(crate) struct RenderArgs {
    /// A scene script (.rhai) or a volume file (.nii, .nii.gz, .mha, .mhd, raw with
    /// --raw-dims, or a directory of slice images). Without it, the embedded demo.
    pub(super) input: Option<PathBuf>,
    /// Output image (default `brewster.png`; for a script emitting one frame, that frame).
    #[arg(short, long)]
    pub(super) output: Option<PathBuf>,
    /// Where a script's frames go, as `DIR/NAME.png` (default: the current directory).
    #[arg(long, value_name = "DIR")]
    pub(super) out_dir: Option<PathBuf>,
    /// Render only frames A to B of a script (inclusive, counted from 0), or frame N.
    #[arg(long, value_name = "A..B")]
    pub(super) frames: Option<String>,
    /// Also encode the frames of this run into a video: `.gif` (built in) or any format
    /// ffmpeg writes (`.mp4`, `.webm`, …; needs ffmpeg on PATH).
    #[arg(long, value_name = "PATH")]
    pub(super) video: Option<PathBuf>,
    /// Frames per second of `--video`.
    #[arg(long, default_value_t = 25)]
    pub(super) fps: u32,
    /// Image width in pixels (overrides the scene).
    #[arg(long)]
    pub(super) width: Option<u32>,
    /// Image height in pixels (overrides the scene).
    #[arg(long)]
    pub(super) height: Option<u32>,
    /// Worker threads (default: one per core). The image does not depend on it.
    #[arg(long, default_value_t = 0)]
    pub(super) threads: usize,
    /// Write per-frame statistics as JSON to this file.
    #[arg(long, value_name = "PATH")]
    pub(super) stats_json: Option<PathBuf>,
    /// Volume sample distance in voxels (overrides the scene).
    #[arg(long, allow_negative_numbers = true)]
    pub(super) step: Option<f32>,
    /// Sample every primary ray from its first equidistant position, not a hashed
    /// fraction of a step before it (jittered sampling is on by default: rings become fine
    /// noise).
    #[arg(long)]
    pub(super) no_jitter: bool,
    /// Read a transfer function at the samples alone instead of integrating each slab
    /// between two samples over its values (pre-integration is on by default).
    #[arg(long)]
    pub(super) no_preintegration: bool,
    /// How samples make the pixel: composite (emission and absorption), mip, minip or
    /// average (the largest, smallest or mean value along the ray, through its colour).
    #[arg(long, value_name = "MODE")]
    pub(super) blend: Option<brewster_scene::Blend>,
    /// Reconstruction between voxels: "trilinear" (scalar, then classify), "nearest" or
    /// "cubic" (B-spline).
    #[arg(long)]
    pub(super) interpolation: Option<Interpolation>,
    /// Shading gradients: "central" differences, "sobel", or "cubic" (the B-spline's
    /// derivative).
    #[arg(long)]
    pub(super) gradient: Option<brewster_scene::Gradient>,
    /// Anti-aliasing: none, jittered:N (stratified, N rays), adaptive:THRESHOLD[:LEVELS],
    /// subsample:N (N×N grid). Deterministic: the image does not depend on tiling.
    #[arg(long, value_name = "METHOD", value_parser = parse_antialias)]
    pub(super) antialias: Option<brewster_scene::Antialias>,
    /// Open a preview in the browser at ADDR (loopback; default 127.0.0.1:8765): the
    /// frame as it builds up, the frame counter and ETA, and a farm's slaves.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = brewster_preview::DEFAULT_ADDR)]
    pub(super) preview: Option<SocketAddr>,
    /// Keep the preview page up this many seconds after the last frame is written (the
    /// process then ends; Ctrl-C ends it sooner).
    #[arg(long, value_name = "SECS", default_value_t = 0, requires = "preview")]
    pub(super) preview_linger: u64,
    /// Shadows of shadow-casting lights: map[:RESOLUTION[:DEPTHS]] (deep shadow maps,
    /// default 256:1024), rays (exact shadow rays), off (no light casts shadows).
    #[arg(long, value_name = "METHOD", value_parser = parse_shadows)]
    pub(super) shadows: Option<ShadowFlag>,
    /// Stereo output: separate, frame-sequential, anaglyph-gray (red/cyan), anaglyph-gray-rg,
    /// anaglyph-color, anaglyph-dubois, wide-eyed, cross-eyed, side-by-side, top-bottom,
    /// autostereogram, autostereogram-texture, mpo.
    #[arg(long)]
    pub(super) stereo: Option<StereoMode>,
    /// Stereo: distance between the eyes (any unit, the same for all stereo lengths).
    #[arg(long, default_value_t = 6.4)]
    pub(super) eye_distance: f32,
    /// Stereo: distance from the eyes to the screen.
    #[arg(long, default_value_t = 76.0)]
    pub(super) viewing_distance: f32,
    /// Stereo: width of the picture on the screen.
    #[arg(long, default_value_t = 40.0)]
    pub(super) screen_width: f32,
    /// Stereo: where the look-at point sits (> 0 behind the screen, < 0 in front).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(super) object_distance: f32,
    /// Stereo pairs: pixels between the two halves.
    #[arg(long, default_value_t = 16)]
    pub(super) gap: u32,
    /// Memory budget for resident voxels and the z-buffer, MiB: the volume is streamed
    /// from its file in blocks of slices and the image done in passes as needed.
    #[arg(long, value_name = "MIB")]
    pub(super) memory_mb: Option<u64>,
    /// MiB the cache of inflated compressed volumes may hold (`$BREWSTER_CACHE`, else
    /// `~/.cache/brewster`); past it the copies used longest ago are deleted.
    #[arg(long, value_name = "MIB", default_value_t = 10240)]
    pub(super) cache_mb: u64,
    /// Slices per block (at least 2), overriding the choice from the memory budget.
    #[arg(long, value_name = "N")]
    pub(super) block_slices: Option<usize>,
    /// Turn off the blocks' BSP trees (empty-space skipping); the image is the same.
    #[arg(long)]
    pub(super) no_bsp: bool,
    /// Also write each frame's depth map (`NAME_depth.png`, 16-bit grey, white nearest).
    #[arg(long)]
    pub(super) depth_maps: bool,
    /// Write 16-bit PNG channels.
    #[arg(long)]
    pub(super) png16: bool,
    /// Write linear values instead of sRGB.
    #[arg(long)]
    pub(super) linear: bool,
    /// Voxel spacing "X,Y,Z" replacing the file's.
    #[arg(long, value_parser = parse_spacing)]
    pub(super) spacing: Option<Vec3>,
    /// Dimensions "X,Y,Z" of a headerless raw volume.
    #[arg(long, value_parser = parse_dims)]
    pub(super) raw_dims: Option<[usize; 3]>,
    /// Element type of a raw volume (u8, i8, u16, i16, u32, i32, f32, f64).
    #[arg(long, default_value = "u8")]
    pub(super) raw_type: String,
    /// Raw volume is big-endian.
    #[arg(long)]
    pub(super) raw_big_endian: bool,
    /// Bytes to skip at the start of a raw volume.
    #[arg(long, default_value_t = 0)]
    pub(super) raw_header: u64,
    /// Distance between slices of a slice-image directory.
    #[arg(long)]
    pub(super) slice_spacing: Option<f32>,
    /// For a volume file: the side the camera looks from (anterior: at the face,
    /// superior up; posterior, left, right, superior, inferior).
    #[arg(long, default_value = "anterior")]
    pub(super) view: brewster_scene::AnatomicalView,
    /// For a volume file: the transfer function, after 3D Slicer's presets: auto (Otsu
    /// thresholds of the histogram), ct-bone, ct-soft-tissue, ct-lung, ct-angio (CT in
    /// Hounsfield units), mr-default, mr-brain (MR stretched to the 1st–99th percentile).
    #[arg(long, default_value = "auto")]
    pub(super) preset: brewster_scene::Preset,
}

/// Parse "X,Y,Z" into three values of `T`.
fn parse_triple<T: std::str::FromStr + Copy>(s: &str, what: &str) -> Result<[T; 3], String> {
    let v: Vec<T> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<T>()
                .map_err(|_| format!("{t:?} is not {what}"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(format!("expected X,Y,Z, got {s:?}")),
    }
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    parse_triple::<f32>(s, "a number").map(Vec3::from_array)
}

fn parse_spacing(s: &str) -> Result<Vec3, String> {
    let v = parse_vec3(s)?;
    if !(v.is_finite() && v.min_element() > 0.0) {
        return Err(format!("spacing {s:?} must be three positive numbers"));
    }
    Ok(v)
}

fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    parse_triple(s, "a whole number")
}

/// Parse `--frames A..B` (inclusive, 0-based) or `--frames N` against `total` frames.
pub(super) fn parse_frames(r: &str, total: usize) -> Result<(usize, usize)> {
    let num = |s: &str| {
        s.trim()
            .parse::<usize>()
            .with_context(|| format!("--frames {r:?}: {s:?} is not a frame number"))
    };
    let (a, b) = match r.split_once("..") {
        Some((a, b)) => (num(a)?, num(b.trim_start_matches('='))?),
        None => {
            let n = num(r)?;
            (n, n)
        }
    };
    if a > b || b >= total {
        bail!(
            "--frames {r}: the script renders frames 0..{} ({total} frames)",
            total - 1
        );
    }
    Ok((a, b))
}

/// `--shadows`.
#[derive(Clone, Copy, Debug)]
pub(super) enum ShadowFlag {
    Off,
    Rays,
    Map(u32, u32),
}

/// Part `p` of a `:`-separated flag value as a whole number in `lo..=hi` (`default` when
/// absent).
fn flag_u32(p: Option<&str>, what: &str, lo: u32, hi: u32, default: u32) -> Result<u32, String> {
    match p {
        None => Ok(default),
        Some(x) => match x.parse::<u32>() {
            Ok(v) if (lo..=hi).contains(&v) => Ok(v),
            _ => Err(format!(
                "{what} '{x}' must be a whole number from {lo} to {hi}"
            )),
        },
    }
}

fn parse_shadows(s: &str) -> Result<ShadowFlag, String> {
    let mut parts = s.split(':');
    let flag = match parts.next().unwrap_or("") {
        "off" => ShadowFlag::Off,
        m => match m.parse::<ShadowMethod>() {
            Ok(ShadowMethod::Rays) => ShadowFlag::Rays,
            Ok(ShadowMethod::Map) => {
                let res = flag_u32(parts.next(), "map resolution", 8, 8192, 256)?;
                let bins = flag_u32(parts.next(), "map depths", 2, 4096, 1024)?;
                ShadowFlag::Map(res, bins)
            }
            Err(e) => {
                return Err(format!(
                    "'{s}': {e}, or off; use map[:RESOLUTION[:DEPTHS]], rays or off"
                ))
            }
        },
    };
    if parts.next().is_some() {
        return Err(format!("'{s}': too many ':' parts"));
    }
    Ok(flag)
}

fn parse_antialias(s: &str) -> Result<brewster_scene::Antialias, String> {
    use brewster_scene::{Antialias, AntialiasMethod as M};
    let mut parts = s.split(':');
    let method: M = parts.next().unwrap_or("").parse().map_err(|e| {
        format!("'{s}': {e}; use none, jittered:N, adaptive:THRESHOLD[:LEVELS] or subsample:N")
    })?;
    let int = flag_u32;
    let a = match method {
        M::None => Antialias::None,
        M::Jittered => Antialias::Jittered {
            samples: int(parts.next(), "jittered rays", 1, 1024, 16)?,
        },
        M::Subsample => Antialias::Subsample {
            n: int(parts.next(), "subsample n", 1, 32, 3)?,
        },
        M::Adaptive => {
            let threshold = match parts.next() {
                None => 0.03,
                Some(x) => match x.parse::<f32>() {
                    Ok(v) if v >= 0.0 && v.is_finite() => v,
                    _ => return Err(format!("adaptive threshold '{x}' must be a number ≥ 0")),
                },
            };
            Antialias::Adaptive {
                threshold,
                levels: int(parts.next(), "adaptive levels", 1, 4, 2)?,
            }
        }
    };
    if parts.next().is_some() {
        return Err(format!("'{s}': too many ':' parts"));
    }
    Ok(a)
}

/// `--block-slices` names at least two slices.
pub(crate) fn check_block_slices(args: &RenderArgs) -> Result<()> {
    if args.block_slices.is_some_and(|n| n < 2) {
        bail!("--block-slices must be at least 2 (a block is two neighbouring slices or more)");
    }
    Ok(())
}
