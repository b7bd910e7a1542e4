//! The hybrid ray-casting pipeline (paper §3, DESIGN §2).
//!
//! [`Renderer::render`] runs the stages of figure 8 in `pipeline/`; blocks, buckets,
//! the resident window and footprints are in `blocks.rs`, the blocks' BSP trees in
//! `bsp.rs`. The per-pixel work is the Trace in `trace/` (a resumable `Cursor`: volume
//! samples, surfaces and cutting boundaries merged in ray order), shading in `shade.rs`,
//! volume point queries in `sample/` (on the lattice of `lattice.rs`), the composited colour of a pixel in `zbuffer.rs`.
//! What Global_Update prepares lives in `prepare.rs`. A new effect goes in its stage; the
//! trace only composites.

mod blocks;
mod bsp;
mod grid_frame;
pub mod isa;
mod lattice;
mod pipeline;
mod preint;
mod prepare;
mod sample;
mod sampling;
mod shade;
pub mod shadow;
mod simd;
mod slabs;
pub mod stats;
mod trace;
mod window;
pub mod zbuffer;

pub use pipeline::{
    region_needs, shadow_layouts, shadow_region_needs, shadow_tiles, RegionNeeds, Renderer,
    ScanOptions, ShadowInputs,
};
pub use shadow::{ShadowLayout, ShadowMap, ShadowPart, ShadowTile, SHADOW_TILE};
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
    /// A region outside the image was asked for.
    #[error("region {region:?} is not inside the {width}×{height} image")]
    Region {
        /// The region.
        region: Region,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// A slave's region needs a shadow map the master has not sent.
    #[error("light {0} casts shadows but its shadow map was not installed (a region is rendered with the master's maps)")]
    ShadowMapMissing(usize),
    /// A region looked up a shadow-map tile its map does not hold.
    #[error("light {0}'s shadow map lacks a tile this region looks up")]
    ShadowTileMissing(usize),
    /// Exact shadow rays need every slice at hand.
    #[error(
        "exact shadow rays need the whole volume resident: raise --memory-mb, or use shadow maps"
    )]
    ShadowRays,
    /// The frame was abandoned: its cancellation flag was set (`Renderer::set_cancel`).
    #[error("the frame was cancelled")]
    Cancelled,
    /// The worker pool could not start.
    #[error("cannot start render threads: {0}")]
    Threads(String),
}

/// A rectangle of pixels `[x0, x1) × [y0, y1)` of a full image: the part of a frame a
/// slave renders (Global_Relocate maps it into the full image's rays).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Region {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl Region {
    /// The whole `width × height` image.
    pub fn full(width: u32, height: u32) -> Region {
        Region {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// Columns covered.
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Rows covered.
    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Pixels covered.
    pub fn pixels(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }

    /// True when the region lies inside a `width × height` image and is not empty.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.x0 < self.x1 && self.y0 < self.y1 && self.x1 <= width && self.y1 <= height
    }
}

/// A rendered frame (or a region of one): linear colour, coverage, depth and cost per
/// pixel, and its statistics.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Width in pixels (of the region).
    pub width: u32,
    /// Height in pixels (of the region).
    pub height: u32,
    /// Where the pixels sit in the full image (the whole image for a stand-alone frame).
    pub region: Region,
    /// Linear RGB over the background, row by row.
    pub color: Vec<Vec3>,
    /// Coverage `1 − transmittance`.
    pub alpha: Vec<f32>,
    /// Distance of the first significant hit along the ray (∞ where none).
    pub depth: Vec<f32>,
    /// Work units each pixel cost (volume samples, object tests, block visits, weighted
    /// by their price): the cost map the farm balances its regions with. Deterministic.
    pub cost: Vec<u32>,
    /// What the frame cost and which stages ran.
    pub stats: FrameStats,
}
