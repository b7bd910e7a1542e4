//! The hybrid ray-casting pipeline (paper §3, DESIGN §2).
//!
//! [`Renderer::render`] runs the stages of figure 8 in `pipeline.rs`; blocks, buckets,
//! the resident window and footprints are in `blocks.rs`, the blocks' BSP trees in
//! `bsp.rs`. The per-pixel work is the Trace in `trace.rs` (a resumable `Cursor`: volume
//! samples, surfaces and cutting boundaries merged in ray order), shading in `shade.rs`,
//! volume point queries in `sample.rs`, the composited colour of a pixel in `zbuffer.rs`.
//! What Global_Update prepares lives in `prepare.rs`. A new effect goes in its stage; the
//! trace only composites.

mod blocks;
mod bsp;
mod pipeline;
mod prepare;
mod sample;
mod shade;
pub mod stats;
mod trace;
pub mod zbuffer;

pub use pipeline::{Renderer, ScanOptions};
pub use stats::{FrameStats, StageState, STAGES};

use brewster_math::{camera::CameraError, Vec3};
use brewster_scene::SceneError;

/// Why a frame cannot be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The scene is invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The camera is degenerate.
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    /// A view was given for an image of another size.
    #[error("view is {view:?} pixels but the image is {image:?}")]
    ViewSize {
        /// The view's size.
        view: (u32, u32),
        /// The scene's image size.
        image: (u32, u32),
    },
    /// The memory budget cannot hold even the smallest block and one image row.
    #[error("memory budget of {budget} bytes is too small: at least {needed} bytes are needed")]
    Memory {
        /// The budget.
        budget: u64,
        /// The smallest workable amount.
        needed: u64,
    },
    /// Voxels could not be read while streaming.
    #[error(transparent)]
    Volume(#[from] brewster_volume::VolumeError),
    /// The worker pool could not start.
    #[error("cannot start render threads: {0}")]
    Threads(String),
}

/// A rendered frame: linear colour, coverage and depth per pixel, and its statistics.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB over the background, row by row.
    pub color: Vec<Vec3>,
    /// Coverage `1 − transmittance`.
    pub alpha: Vec<f32>,
    /// Distance of the first significant hit along the ray (∞ where none).
    pub depth: Vec<f32>,
    /// What the frame cost and which stages ran.
    pub stats: FrameStats,
}
