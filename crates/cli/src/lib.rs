//! `brewster`: the command-line edge. Parses flags (clap), sets up logging (tracing),
//! turns inputs into a scene, runs the renderer and writes files; every error leaves as
//! one line on stderr with a non-zero exit code.
//!
//! The binary's `main` calls [`main`] here; the render command's top is here too. The
//! command line is `args`, the list of frames to render `jobs`, the render loop (local or
//! farm) `run`, writing images, depth maps, stats and the manifest `write`, the progress
//! bar `progress`. [`embed`] runs the same render command inside another program (the
//! Python package) and hands back the pictures instead of writing them.

#![forbid(unsafe_code)]

mod args;
mod config;
pub mod embed;
mod farm;
mod info;
mod jobs;
mod progress;
mod run;
mod view;
mod write;

use args::*;
use jobs::*;
use progress::*;
use run::*;
use write::*;

use anyhow::{bail, Context, Result};
use brewster_math::Vec3;
use brewster_math::View;
use brewster_output::{
    write_atomic, write_depth_png, write_mpo, write_png_rgb, write_video, Depth, VideoFrame,
};
use brewster_render::{Frame, FrameStats, Renderer, ScanOptions, StageState};
use brewster_scene::{
    Encoding, Interpolation, Scene, ShadowMethod, SliceSource, StereoDesc, StereoMode,
};
use brewster_stereo::autostereo::{self, Pattern};
use brewster_stereo::display::{self, Glasses, Picture};
use brewster_stereo::{Field, Limit, StartCondition, StereoSystem};
use brewster_volume::load::{self, FileType, LoadOptions, RawSpec};
use clap::{Args, Parser, Subcommand};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

/// The `brewster` program: parse the command line, run the command, report an error as
/// one line on stderr.
pub fn main() -> ExitCode {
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
        Command::View(args) => view::view(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("brewster: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn render(args: RenderArgs) -> Result<()> {
    let mut renderer = Renderer::new(args.threads)?.with_options(scan_options(&args)?);
    run(&args, &mut Local(&mut renderer), RunMode::default())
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
