//! `brewster`: the command-line edge. Parses flags (clap), sets up logging (tracing),
//! turns inputs into a scene, runs the renderer and writes files; every error leaves as
//! one line on stderr with a non-zero exit code.

use anyhow::{bail, Context, Result};
use brewster_math::Vec3;
use brewster_output::{write_atomic, write_png, Depth};
use brewster_render::{FrameStats, Renderer, StageState};
use brewster_scene::{Encoding, Interpolation, Scene};
use brewster_volume::load::{self, FileType, LoadOptions, RawSpec};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "brewster",
    version,
    about = "Hybrid volume + geometry ray caster and render farm"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render the embedded demo, a volume file (with an automatic transfer function), or
    /// a scene.
    Render(RenderArgs),
}

#[derive(Args)]
struct RenderArgs {
    /// A volume file (.nii, .nii.gz, .mha, .mhd, raw with --raw-dims, or a directory of
    /// slice images). Without it, the embedded demo is rendered.
    input: Option<PathBuf>,
    /// Output image.
    #[arg(short, long, default_value = "brewster.png")]
    output: PathBuf,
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
    #[arg(long)]
    step: Option<f32>,
    /// Reconstruction between voxels: "trilinear" (scalar, then classify) or "nearest".
    #[arg(long, value_parser = ["trilinear", "nearest"])]
    interpolation: Option<String>,
    /// Write 16-bit PNG channels.
    #[arg(long)]
    png16: bool,
    /// Write linear values instead of sRGB.
    #[arg(long)]
    linear: bool,
    /// Voxel spacing "X,Y,Z" replacing the file's.
    #[arg(long, value_parser = parse_vec3)]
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
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f32>()
                .map_err(|_| format!("{t:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] => Ok(Vec3::new(x, y, z)),
        _ => Err(format!("expected three comma-separated numbers, got {s:?}")),
    }
}

fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    let v: Vec<usize> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<usize>()
                .map_err(|_| format!("{t:?} is not a whole number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(format!("expected X,Y,Z, got {s:?}")),
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("BREWSTER_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("brewster: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn load_scene(args: &RenderArgs) -> Result<Scene> {
    let Some(input) = &args.input else {
        return Ok(brewster_scene::demo());
    };
    if input.extension().is_some_and(|e| e == "rhai") {
        bail!(
            "{}: scene scripts are not supported by this build yet",
            input.display()
        );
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
    let opts = LoadOptions {
        spacing: args.spacing,
        raw,
        slice_spacing: args.slice_spacing,
    };
    let grid = load::load(input, &opts)?;
    tracing::info!(file = %input.display(), dims = ?grid.dims, spacing = ?grid.spacing, "volume loaded");
    Ok(brewster_scene::auto_scene(Arc::new(grid)))
}

fn render(args: RenderArgs) -> Result<()> {
    let mut scene = load_scene(&args)?;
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
    if let (Some(i), Some(v)) = (&args.interpolation, scene.volume.as_mut()) {
        v.interpolation = if i == "nearest" { Interpolation::Nearest } else { Interpolation::Trilinear };
    }
    let name = args
        .output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "frame".into());
    let mut renderer = Renderer::new(args.threads)?;
    let mut frame = renderer.render(&scene, &name)?;
    let depth = if args.png16 {
        Depth::Sixteen
    } else {
        Depth::Eight
    };
    write_png(&args.output, &frame, scene.settings.encoding, depth)?;
    frame.stats.stage("write_image", StageState::Ran);
    tracing::info!(file = %args.output.display(), wall_s = frame.stats.wall_s, "image written");
    if let Some(p) = &args.stats_json {
        write_stats(p, &[frame.stats])?;
    }
    Ok(())
}

/// Write the `--stats-json` document: `{"frames": [...]}`.
fn write_stats(path: &Path, frames: &[FrameStats]) -> Result<()> {
    let doc = serde_json::json!({ "frames": frames });
    let text = serde_json::to_vec_pretty(&doc)?;
    write_atomic(path, &text)?;
    Ok(())
}
