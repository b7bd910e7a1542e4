//! `brewster`: the command-line edge. Parses flags (clap), sets up logging (tracing),
//! turns inputs into a scene, runs the renderer and writes files; every error leaves as
//! one line on stderr with a non-zero exit code.

#![forbid(unsafe_code)]

mod config;
mod farm;
mod info;

use anyhow::{bail, Context, Result};
use brewster_math::Vec3;
use brewster_math::View;
use brewster_output::{
    write_atomic, write_depth_png, write_mpo, write_png, write_png_rgb, write_video, Depth,
    VideoFrame,
};
use brewster_render::{Frame, FrameStats, Renderer, ScanOptions, StageState};
use brewster_scene::{Encoding, Interpolation, Scene, SliceSource, StereoDesc, StereoMode};
use brewster_stereo::autostereo::{self, Pattern};
use brewster_stereo::display::{self, Glasses, Picture};
use brewster_stereo::{Field, Limit, StartCondition, StereoSystem};
use brewster_volume::load::{self, FileType, LoadOptions, RawSpec};
use clap::{Args, Parser, Subcommand};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "brewster",
    version,
    args_override_self = true,
    about = "Hybrid volume + geometry ray caster and render farm"
)]
struct Cli {
    /// Check the command line (and its --config file) and print the options it comes
    /// to, then exit without doing anything (as `nginx -t` does for a deployment).
    #[arg(long)]
    check: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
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
}

#[derive(Args, Clone, Debug)]
pub(crate) struct RenderArgs {
    /// A scene script (.rhai) or a volume file (.nii, .nii.gz, .mha, .mhd, raw with
    /// --raw-dims, or a directory of slice images). Without it, the embedded demo.
    input: Option<PathBuf>,
    /// Output image (default `brewster.png`; for a script emitting one frame, that frame).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Where a script's frames go, as `DIR/NAME.png` (default: the current directory).
    #[arg(long, value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// Render only frames A to B of a script (inclusive, counted from 0), or frame N.
    #[arg(long, value_name = "A..B")]
    frames: Option<String>,
    /// Also encode the frames of this run into a video: `.gif` (built in) or any format
    /// ffmpeg writes (`.mp4`, `.webm`, …; needs ffmpeg on PATH).
    #[arg(long, value_name = "PATH")]
    video: Option<PathBuf>,
    /// Frames per second of `--video`.
    #[arg(long, default_value_t = 25)]
    fps: u32,
    /// Image width in pixels (overrides the scene).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides the scene).
    #[arg(long)]
    height: Option<u32>,
    /// Worker threads (default: one per core). The image does not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Write per-frame statistics as JSON to this file.
    #[arg(long, value_name = "PATH")]
    stats_json: Option<PathBuf>,
    /// Volume sample distance in voxels (overrides the scene).
    #[arg(long, allow_negative_numbers = true)]
    step: Option<f32>,
    /// Reconstruction between voxels: "trilinear" (scalar, then classify), "nearest" or
    /// "cubic" (B-spline).
    #[arg(long)]
    interpolation: Option<Interpolation>,
    /// Shading gradients: "central" differences, "sobel", or "cubic" (the B-spline's
    /// derivative).
    #[arg(long)]
    gradient: Option<brewster_scene::Gradient>,
    /// Anti-aliasing: none, jittered:N (stratified, N rays), adaptive:THRESHOLD[:LEVELS],
    /// subsample:N (N×N grid). Deterministic: the image does not depend on tiling.
    #[arg(long, value_name = "METHOD", value_parser = parse_antialias)]
    antialias: Option<brewster_scene::Antialias>,
    /// Open a preview in the browser at ADDR (loopback; default 127.0.0.1:8765): the
    /// frame as it builds up, the frame counter and ETA, and a farm's slaves.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = brewster_preview::DEFAULT_ADDR)]
    preview: Option<SocketAddr>,
    /// Keep the preview page up this many seconds after the last frame is written (the
    /// process then ends; Ctrl-C ends it sooner).
    #[arg(long, value_name = "SECS", default_value_t = 0, requires = "preview")]
    preview_linger: u64,
    /// Shadows of shadow-casting lights: map[:RESOLUTION[:DEPTHS]] (deep shadow maps,
    /// default 256:1024), rays (exact shadow rays), off (no light casts shadows).
    #[arg(long, value_name = "METHOD", value_parser = parse_shadows)]
    shadows: Option<ShadowFlag>,
    /// Stereo output: separate, frame-sequential, anaglyph-gray (red/cyan), anaglyph-gray-rg,
    /// anaglyph-color, anaglyph-dubois, wide-eyed, cross-eyed, side-by-side, top-bottom,
    /// autostereogram, autostereogram-texture, mpo.
    #[arg(long)]
    stereo: Option<StereoMode>,
    /// Stereo: distance between the eyes (any unit, the same for all stereo lengths).
    #[arg(long, default_value_t = 6.4)]
    eye_distance: f32,
    /// Stereo: distance from the eyes to the screen.
    #[arg(long, default_value_t = 76.0)]
    viewing_distance: f32,
    /// Stereo: width of the picture on the screen.
    #[arg(long, default_value_t = 40.0)]
    screen_width: f32,
    /// Stereo: where the look-at point sits (> 0 behind the screen, < 0 in front).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    object_distance: f32,
    /// Stereo pairs: pixels between the two halves.
    #[arg(long, default_value_t = 16)]
    gap: u32,
    /// Memory budget for resident voxels and the z-buffer, MiB: the volume is streamed
    /// from its file in blocks of slices and the image done in passes as needed.
    #[arg(long, value_name = "MIB")]
    memory_mb: Option<u64>,
    /// Slices per block (at least 2), overriding the choice from the memory budget.
    #[arg(long, value_name = "N")]
    block_slices: Option<usize>,
    /// Turn off the blocks' BSP trees (empty-space skipping); the image is the same.
    #[arg(long)]
    no_bsp: bool,
    /// Also write each frame's depth map (`NAME_depth.png`, 16-bit grey, white nearest).
    #[arg(long)]
    depth_maps: bool,
    /// Write 16-bit PNG channels.
    #[arg(long)]
    png16: bool,
    /// Write linear values instead of sRGB.
    #[arg(long)]
    linear: bool,
    /// Voxel spacing "X,Y,Z" replacing the file's.
    #[arg(long, value_parser = parse_spacing)]
    spacing: Option<Vec3>,
    /// Dimensions "X,Y,Z" of a headerless raw volume.
    #[arg(long, value_parser = parse_dims)]
    raw_dims: Option<[usize; 3]>,
    /// Element type of a raw volume (u8, i8, u16, i16, u32, i32, f32, f64).
    #[arg(long, default_value = "u8")]
    raw_type: String,
    /// Raw volume is big-endian.
    #[arg(long)]
    raw_big_endian: bool,
    /// Bytes to skip at the start of a raw volume.
    #[arg(long, default_value_t = 0)]
    raw_header: u64,
    /// Distance between slices of a slice-image directory.
    #[arg(long)]
    slice_spacing: Option<f32>,
    /// For a volume file: the side the camera looks from (anterior: at the face,
    /// superior up; posterior, left, right, superior, inferior).
    #[arg(long, default_value = "anterior")]
    view: brewster_scene::AnatomicalView,
    /// For a volume file: the transfer function, after 3D Slicer's presets: auto (Otsu
    /// thresholds of the histogram), ct-bone, ct-soft-tissue, ct-lung, ct-angio (CT in
    /// Hounsfield units), mr-default, mr-brain (MR stretched to the 1st–99th percentile).
    #[arg(long, default_value = "auto")]
    preset: brewster_scene::Preset,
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

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("BREWSTER_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .with_target(false)
        // BREWSTER_LOG_SPANS=1: each pipeline stage's span reports its time when it
        // closes (with BREWSTER_LOG=info), for profiling a scene.
        .with_span_events(if std::env::var_os("BREWSTER_LOG_SPANS").is_some() {
            tracing_subscriber::fmt::format::FmtSpan::CLOSE
        } else {
            tracing_subscriber::fmt::format::FmtSpan::NONE
        })
        .init();
    // Chosen at run time: x86-64-v3 where the processor has AVX2, FMA and F16C, the
    // portable kernels elsewhere (the same images).
    tracing::info!(kernels = brewster_render::isa::name(), "sample loop");
    let args = match config::expand(std::env::args_os().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("brewster: error: {e:#}");
            return ExitCode::FAILURE;
        }
    };
    let cli = Cli::parse_from(args);
    if cli.check {
        println!("{:#?}", cli.command);
        return ExitCode::SUCCESS;
    }
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Master(args) => farm::master(args),
        Command::Slave(args) => farm::slave(args),
        Command::Cluster(args) => farm::cluster(args),
        Command::TlsCert(args) => farm::tls_cert(args),
        Command::Info(args) => info::info(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("brewster: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// One frame to render: its name, scene, stereo request and output file.
struct Job {
    name: String,
    scene: Scene,
    stereo: Option<StereoDesc>,
    output: PathBuf,
}

/// Turn the input (nothing, a volume file or a scene script) into frames to render.
fn jobs(args: &RenderArgs) -> Result<Vec<Job>> {
    let single = |scene: Scene| -> Vec<Job> {
        let output = args
            .output
            .clone()
            .unwrap_or_else(|| PathBuf::from("brewster.png"));
        let output = match &args.out_dir {
            Some(d) if args.output.is_none() => d.join(output),
            _ => output,
        };
        let name = output
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "frame".into());
        vec![Job {
            name,
            scene,
            stereo: None,
            output,
        }]
    };
    let Some(input) = &args.input else {
        return Ok(single(brewster_scene::demo()));
    };
    if input.extension().is_some_and(|e| e == "rhai") {
        let program = brewster_script::run_file(input, &brewster_script::Limits::default())?;
        if program.frames.is_empty() {
            bail!(
                "{}: the script renders no frame (call render(\"name\"))",
                input.display()
            );
        }
        let total = program.frames.len();
        let (first, last) = match &args.frames {
            Some(r) => parse_frames(r, total)?,
            None => (0, total - 1),
        };
        let dir = args.out_dir.clone().unwrap_or_else(|| PathBuf::from("."));
        let only_one = first == last;
        return Ok(program
            .frames
            .into_iter()
            .filter(|f| (first..=last).contains(&f.index))
            .map(|f| {
                let output = match (&args.output, only_one) {
                    (Some(o), true) => o.clone(),
                    _ => dir.join(format!("{}.png", f.name)),
                };
                Job {
                    name: f.name,
                    scene: f.scene,
                    stereo: f.stereo,
                    output,
                }
            })
            .collect());
    }
    let raw = match args.raw_dims {
        Some(dims) => Some(RawSpec {
            dims,
            ty: FileType::parse(&args.raw_type).with_context(|| {
                format!("--raw-type {:?} is not a known element type", args.raw_type)
            })?,
            big_endian: args.raw_big_endian,
            spacing: args.spacing.unwrap_or(Vec3::ONE),
            header_bytes: args.raw_header,
        }),
        None => None,
    };
    let load_opts = LoadOptions {
        spacing: args.spacing,
        raw,
        slice_spacing: args.slice_spacing,
        origin: None,
        frame: brewster_volume::Placement::default(),
    };
    // With a memory budget the voxels stay in their file and are streamed slice by slice.
    let source: Arc<dyn SliceSource> = if args.memory_mb.is_some() {
        load::open(input, &load_opts, &load::cache_dir())?
    } else {
        Arc::new(load::load(input, &load_opts)?)
    };
    let info = source.info();
    tracing::info!(file = %input.display(), dims = ?info.dims, spacing = ?info.spacing, "volume opened");
    Ok(single(brewster_scene::auto_scene(
        source,
        args.view,
        args.preset,
    )?))
}

/// Parse `--frames A..B` (inclusive, 0-based) or `--frames N` against `total` frames.
fn parse_frames(r: &str, total: usize) -> Result<(usize, usize)> {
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

/// Command-line overrides of a job's scene.
fn apply_overrides(args: &RenderArgs, scene: &mut Scene) {
    if let Some(w) = args.width {
        scene.settings.width = w;
    }
    if let Some(h) = args.height {
        scene.settings.height = h;
    }
    if let Some(s) = args.step {
        scene.settings.step = s;
    }
    if args.linear {
        scene.settings.encoding = Encoding::Linear;
    }
    if let (Some(i), Some(v)) = (args.interpolation, scene.volume.as_mut()) {
        v.interpolation = i;
    }
    if let Some(g) = args.gradient {
        scene.settings.gradient = g;
    }
    if let Some(a) = args.antialias {
        scene.settings.antialias = a;
    }
    match args.shadows {
        Some(ShadowFlag::Off) => scene.lights.iter_mut().for_each(|l| l.shadows = false),
        Some(ShadowFlag::Rays) => {
            scene.settings.shadows.method = brewster_scene::ShadowMethod::Rays
        }
        Some(ShadowFlag::Map(res, bins)) => {
            let sh = &mut scene.settings.shadows;
            sh.method = brewster_scene::ShadowMethod::Map;
            sh.resolution = res;
            sh.depth_bins = bins;
        }
        None => {}
    }
}

/// `--shadows`.
#[derive(Clone, Copy, Debug)]
enum ShadowFlag {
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
    let flag = match parts.next() {
        Some("off") => ShadowFlag::Off,
        Some("rays") => ShadowFlag::Rays,
        Some("map") => {
            let res = flag_u32(parts.next(), "map resolution", 8, 8192, 256)?;
            let bins = flag_u32(parts.next(), "map depths", 2, 4096, 1024)?;
            ShadowFlag::Map(res, bins)
        }
        _ => return Err(format!("'{s}': use map[:RESOLUTION[:DEPTHS]], rays or off")),
    };
    if parts.next().is_some() {
        return Err(format!("'{s}': too many ':' parts"));
    }
    Ok(flag)
}

fn parse_antialias(s: &str) -> Result<brewster_scene::Antialias, String> {
    use brewster_scene::Antialias;
    let mut parts = s.split(':');
    let method = parts.next().unwrap_or("");
    let int = flag_u32;
    let a = match method {
        "none" => Antialias::None,
        "jittered" => Antialias::Jittered {
            samples: int(parts.next(), "jittered rays", 1, 1024, 16)?,
        },
        "subsample" => Antialias::Subsample {
            n: int(parts.next(), "subsample n", 1, 32, 3)?,
        },
        "adaptive" => {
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
        _ => {
            return Err(format!(
                "'{s}': use none, jittered:N, adaptive:THRESHOLD[:LEVELS] or subsample:N"
            ))
        }
    };
    if parts.next().is_some() {
        return Err(format!("'{s}': too many ':' parts"));
    }
    Ok(a)
}

fn render(args: RenderArgs) -> Result<()> {
    let renderer = Renderer::new(args.threads)?.with_options(scan_options(&args)?);
    run(&args, &mut Local(renderer), &RunMode::default())
}

/// `--memory-mb`, `--block-slices`, `--no-bsp` as scan options.
fn scan_options(args: &RenderArgs) -> Result<ScanOptions> {
    check_block_slices(args)?;
    Ok(ScanOptions {
        memory_budget: args.memory_mb.map(|m| m.saturating_mul(1 << 20)),
        block_slices: args.block_slices,
        pass_rows: None,
        no_bsp: args.no_bsp,
        no_lean: false,
    })
}

/// `--block-slices` names at least two slices.
pub(crate) fn check_block_slices(args: &RenderArgs) -> Result<()> {
    if args.block_slices.is_some_and(|n| n < 2) {
        bail!("--block-slices must be at least 2 (a block is two neighbouring slices or more)");
    }
    Ok(())
}

/// Whatever renders the fields of a frame: this process, or the farm.
pub(crate) trait Fields {
    /// Render the views `views(scene)` gives, named `names`.
    fn render(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<Vec<Frame>>;

    /// A line about the farm for the progress display (nothing when stand-alone).
    fn progress_note(&self) -> Option<String> {
        None
    }

    /// Extra `--stats-json` content.
    fn stats(&self) -> Option<serde_json::Value> {
        None
    }

    /// What the preview calls this run.
    fn mode(&self) -> &'static str {
        "render"
    }

    /// Hand the preview to whatever shows regions as they arrive (the farm).
    fn set_preview(&mut self, _p: Arc<brewster_preview::Preview>) {}
}

/// Rendering in this process.
struct Local(Renderer);

impl Fields for Local {
    fn render(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<Vec<Frame>> {
        let views = views(scene).map_err(anyhow::Error::msg)?;
        views
            .iter()
            .zip(names)
            .map(|(v, n)| Ok(self.0.render_view(scene, v, n)?))
            .collect()
    }
}

/// How a run treats its output directory.
#[derive(Default)]
pub(crate) struct RunMode {
    /// Keep a manifest of finished frames in `--out-dir` and skip them on a restart.
    pub resume: bool,
}

/// Which fields a frame has and how they become pictures.
#[derive(Clone)]
enum Plan {
    /// One field through the scene's camera.
    Mono,
    /// One field, turned into a single-image stereogram from its depth.
    Auto {
        system: StereoSystem,
        pattern: Pattern,
    },
    /// Left and right fields, combined as `mode` says.
    Pair {
        system: StereoSystem,
        start: Option<StartCondition>,
        mode: StereoMode,
    },
}

impl Plan {
    fn new(stereo: Option<&StereoDesc>) -> Result<Plan> {
        let Some(st) = stereo else {
            return Ok(Plan::Mono);
        };
        let system = StereoSystem {
            eye_distance: st.eye_distance,
            viewing_distance: st.viewing_distance,
            screen_width: st.screen_width,
            object_distance: st.object_distance,
        };
        if system.check()? == Limit::BeyondFusion {
            tracing::warn!(
                object_distance = system.object_distance,
                limit = system.viewing_distance / 3.0,
                "|object distance| exceeds viewing distance / 3 (eq. 10): the fields may not fuse"
            );
        }
        Ok(match st.mode {
            StereoMode::Autostereogram => Plan::Auto {
                system,
                pattern: Pattern::RandomDot,
            },
            StereoMode::AutostereogramTexture => Plan::Auto {
                system,
                pattern: Pattern::Texture,
            },
            mode => Plan::Pair {
                system,
                start: st
                    .start
                    .map(|(distance, fov_deg, readjust)| StartCondition {
                        distance,
                        fov_deg,
                        readjust,
                    }),
                mode,
            },
        })
    }

    /// The field cameras for `scene` (at the scene's image size).
    fn views(&self, scene: &Scene) -> Result<Vec<View>, String> {
        let s = &scene.settings;
        let mono = scene
            .camera
            .view(s.width, s.height)
            .map_err(|e| format!("camera: {e}"))?;
        Ok(match self {
            Plan::Mono | Plan::Auto { .. } => vec![mono],
            Plan::Pair { system, start, .. } => [Field::Left, Field::Right]
                .into_iter()
                .map(|f| match start {
                    Some(st) => system.animated_field_view(&mono, scene.camera.fov_deg, st, f),
                    None => system.field_view(&mono, f),
                })
                .collect(),
        })
    }

    fn names(&self, name: &str) -> Vec<String> {
        match self {
            Plan::Mono | Plan::Auto { .. } => vec![name.to_owned()],
            Plan::Pair { .. } => vec![format!("{name}_left"), format!("{name}_right")],
        }
    }
}

/// What the writer needs to know of a frame.
struct Written {
    name: String,
    output: PathBuf,
    encoding: Encoding,
    plan: Plan,
    frames: Vec<Frame>,
}

/// Render every job of the run through `fields` and write the outputs; the files are
/// written on a thread of their own, so the next frame starts while the last is encoded.
pub(crate) fn run(args: &RenderArgs, fields: &mut dyn Fields, mode: &RunMode) -> Result<()> {
    if let Some(v) = &args.video {
        let gif = v.extension().is_some_and(|e| e.eq_ignore_ascii_case("gif"));
        let ffmpeg = || {
            std::process::Command::new("ffmpeg")
                .arg("-version")
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if !gif && !ffmpeg() {
            bail!(
                "{}: ffmpeg is not on PATH: install it, or write an animated .gif instead",
                v.display()
            );
        }
    }
    let mut jobs = jobs(args)?;
    if let Some(d) = &args.out_dir {
        std::fs::create_dir_all(d)
            .with_context(|| format!("{}: cannot create the output directory", d.display()))?;
    }
    let manifest = match (&args.out_dir, mode.resume) {
        (Some(d), true) => Some(Manifest::load(d)?),
        _ => None,
    };
    if let Some(m) = &manifest {
        let before = jobs.len();
        jobs.retain(|j| !m.is_done(&j.name));
        if jobs.len() < before {
            tracing::info!(
                skipped = before - jobs.len(),
                manifest = %m.path.display(),
                "frames already complete are skipped"
            );
        }
    }
    let depth = if args.png16 {
        Depth::Sixteen
    } else {
        Depth::Eight
    };
    let progress = Progress::new(jobs.len() as u64);
    let preview = match args.preview {
        Some(addr) => {
            let p = Arc::new(brewster_preview::Preview::start(addr, fields.mode())?);
            eprintln!("preview: http://{}/", p.addr());
            fields.set_preview(p.clone());
            Some(p)
        }
        None => None,
    };
    let total = jobs.len() as u64;
    let mut stats = Vec::new();
    let (tx, rx) = std::sync::mpsc::sync_channel::<Written>(2);
    let wargs = args.clone();
    let writer = std::thread::Builder::new()
        .name("brewster-write".into())
        .spawn(move || write_loop(&wargs, rx, depth, manifest))
        .context("cannot start the writer thread")?;
    let mut failed = None;
    for job in &mut jobs {
        apply_overrides(args, &mut job.scene);
        let stereo = match (&args.stereo, &job.stereo) {
            (Some(mode), _) => Some(StereoDesc {
                eye_distance: args.eye_distance,
                viewing_distance: args.viewing_distance,
                screen_width: args.screen_width,
                object_distance: args.object_distance,
                mode: *mode,
                start: None,
            }),
            (None, s) => s.clone(),
        };
        let plan = Plan::new(stereo.as_ref())?;
        let names = plan.names(&job.name);
        if let Some(p) = &preview {
            let s = &job.scene.settings;
            p.begin_frame(&job.name, total, s.width, s.height);
        }
        let mut frames = fields.render(&job.scene, &|s| plan.views(s), &names)?;
        if let (Some(p), Some(f)) = (&preview, frames.first()) {
            let rgb = brewster_output::rgb8(&f.color, job.scene.settings.encoding);
            p.paste(
                brewster_preview::Rect {
                    x0: 0,
                    y0: 0,
                    x1: f.width,
                    y1: f.height,
                },
                &rgb,
            );
        }
        for f in &mut frames {
            f.stats.stage("write_image", StageState::Ran);
            stats.push(f.stats.clone());
        }
        let w = Written {
            name: job.name.clone(),
            output: job.output.clone(),
            encoding: job.scene.settings.encoding,
            plan,
            frames,
        };
        if tx.send(w).is_err() {
            failed = Some(());
            break;
        }
        progress.frame_done(&job.output, fields.progress_note());
        if let Some(p) = &preview {
            p.frame_done();
        }
    }
    if let Some(p) = &preview {
        p.finish();
        if args.preview_linger > 0 {
            eprintln!(
                "preview: finished; the page stays up for {} s (Ctrl-C ends it)",
                args.preview_linger
            );
            // Not a synchronisation: the user asked to keep the page up this long.
            std::thread::sleep(std::time::Duration::from_secs(args.preview_linger));
        }
    }
    drop(tx);
    let video = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    if failed.is_some() {
        bail!("writing stopped early");
    }
    progress.finish();
    if let Some(v) = &args.video {
        write_video(v, &video, args.fps)?;
        tracing::info!(file = %v.display(), frames = video.len(), "video written");
    }
    if let Some(p) = &args.stats_json {
        write_stats(p, &stats, fields.stats())?;
    }
    Ok(())
}

/// The writer thread: files of each frame, the manifest after them; returns the video
/// pictures in order.
fn write_loop(
    args: &RenderArgs,
    rx: std::sync::mpsc::Receiver<Written>,
    depth: Depth,
    mut manifest: Option<Manifest>,
) -> Result<Vec<VideoFrame>> {
    let mut video = Vec::new();
    while let Ok(w) = rx.recv() {
        let (pics, files) = write_frame(args, &w, depth)?;
        if args.video.is_some() {
            video.extend(pics.iter().map(|p| video_frame(p, w.encoding)));
        }
        if let Some(m) = &mut manifest {
            m.record(&w.name, &files)?;
        }
    }
    Ok(video)
}

/// Write one frame's outputs as its plan says; returns the pictures a video shows and
/// the files written.
fn write_frame(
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
    path: PathBuf,
    done: std::collections::BTreeMap<String, Vec<PathBuf>>,
}

impl Manifest {
    fn load(dir: &Path) -> Result<Manifest> {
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
    fn is_done(&self, name: &str) -> bool {
        self.done
            .get(name)
            .is_some_and(|files| !files.is_empty() && files.iter().all(|f| f.is_file()))
    }

    fn record(&mut self, name: &str, files: &[PathBuf]) -> Result<()> {
        self.done.insert(name.to_owned(), files.to_vec());
        write_atomic(&self.path, &serde_json::to_vec_pretty(&self.done)?)?;
        Ok(())
    }
}

/// Progress of a run: a bar on a terminal, log lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u64,
    done: std::sync::atomic::AtomicU64,
    start: std::time::Instant,
}

impl Progress {
    fn new(frames: u64) -> Progress {
        use std::io::IsTerminal;
        let bar = (frames > 1 && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(frames);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} frames, {per_sec}, ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Progress {
            bar,
            total: frames,
            done: Default::default(),
            start: std::time::Instant::now(),
        }
    }

    fn frame_done(&self, file: &Path, note: Option<String>) {
        let note = note.unwrap_or_default();
        match &self.bar {
            Some(b) => {
                b.set_message(format!("{} {note}", file.display()));
                b.inc(1);
            }
            None => {
                let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                let left = self.total.saturating_sub(done);
                let eta = self.start.elapsed().as_secs_f64() / done as f64 * left as f64;
                tracing::info!(
                    file = %file.display(),
                    frames = format!("{done}/{}", self.total),
                    eta_s = format!("{eta:.1}"),
                    "frame rendered {note}",
                );
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// A picture as 8-bit RGB, for videos and MPO files.
fn video_frame(p: &Picture, enc: Encoding) -> VideoFrame {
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
fn write_stats(path: &Path, frames: &[FrameStats], farm: Option<serde_json::Value>) -> Result<()> {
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
