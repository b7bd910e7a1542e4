//! The visualisation procedure of the paper (§3.1, figure 8) as one function per stage,
//! each in a tracing span of the stage's name:
//!
//! Global_Update → Global_Relocate → Global_Startup → Z_Buffer_Irrelevant →
//! Shadow_Calculation → Scan_Data (Hybrid_Box, Loading_Direction,
//! Block_and_Bucket_Management, Hybrid_Scanning) → Z_Buffer_Terminated → (Write_Image /
//! Send_Image, by the caller) → Global_Cleanup.

use crate::prepare::{volume_key, world_step, PreparedScene, PreparedVolume};
use crate::stats::{Counters, FrameStats, StageState};
use crate::trace::{trace_ray, Scratch};
use crate::zbuffer::ZBuffer;
use crate::{Frame, RenderError};
use brewster_math::{Aabb, View};
use brewster_scene::Scene;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;
use tracing::info_span;

/// Renders frames; keeps what Global_Update built so later frames can reuse it.
pub struct Renderer {
    pool: rayon::ThreadPool,
    volume: Option<Arc<PreparedVolume>>,
}

impl Renderer {
    /// A renderer using `threads` worker threads (0: one per core).
    pub fn new(threads: usize) -> Result<Renderer, RenderError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("brewster-render-{i}"))
            .build()
            .map_err(|e| RenderError::Threads(e.to_string()))?;
        Ok(Renderer { pool, volume: None })
    }

    /// Worker threads in use.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Render one frame of `scene`, named `name`, stand-alone, through the scene's camera.
    pub fn render(&mut self, scene: &Scene, name: &str) -> Result<Frame, RenderError> {
        let s = &scene.settings;
        let view = scene.camera.view(s.width, s.height)?;
        self.render_view(scene, &view, name)
    }

    /// Render one frame through a given view (a stereo field's camera, say); the view's
    /// size must be the scene's image size.
    pub fn render_view(
        &mut self,
        scene: &Scene,
        view: &View,
        name: &str,
    ) -> Result<Frame, RenderError> {
        let start = Instant::now();
        let _frame = info_span!("visualization", frame = name).entered();
        scene.validate()?;
        let (w, h) = (scene.settings.width, scene.settings.height);
        if (view.width, view.height) != (w, h) {
            return Err(RenderError::ViewSize {
                view: (view.width, view.height),
                image: (w, h),
            });
        }
        let mut stats = FrameStats::new(name, w, h);

        let (ps, vol) = self.global_update(scene, &mut stats);
        global_relocate(&mut stats);
        let mut zb = global_startup(scene, &mut stats);
        z_buffer_irrelevant(&mut stats);
        shadow_calculation(scene, &mut stats);
        let counters = self
            .pool
            .install(|| scan_data(&ps, vol.as_deref(), view, &mut zb, &mut stats));
        let frame = z_buffer_terminated(&ps, &zb, &mut stats);
        global_cleanup(zb, &mut stats);

        stats.rays = counters.rays;
        stats.volume_samples = counters.volume_samples;
        stats.geometry_tests = counters.geometry_tests;
        stats.wall_s = start.elapsed().as_secs_f64();
        Ok(Frame { stats, ..frame })
    }

    /// Global_Update: compare the frame's parameters with what was prepared before and
    /// rebuild only what changed (here: the float volume and its cell tables).
    fn global_update(
        &mut self,
        scene: &Scene,
        stats: &mut FrameStats,
    ) -> (PreparedScene, Option<Arc<PreparedVolume>>) {
        let _s = info_span!("global_update").entered();
        let ps = PreparedScene::new(scene);
        let key = volume_key(scene, world_step(scene));
        let reuse = match (&self.volume, &key) {
            (Some(v), Some(k)) => v.key == *k,
            _ => false,
        };
        let state = if reuse {
            StageState::Reused
        } else {
            self.volume = key
                .and_then(|k| PreparedVolume::new(scene, &ps.materials, ps.step, k))
                .map(Arc::new);
            StageState::Ran
        };
        stats.stage("global_update", state);
        (ps, self.volume.clone())
    }
}

/// Global_Relocate: a slave maps its region into full-image coordinates; stand-alone
/// renders the whole image, so nothing moves.
fn global_relocate(stats: &mut FrameStats) {
    let _s = info_span!("global_relocate").entered();
    stats.stage("global_relocate", StageState::Skipped);
}

/// Global_Startup: per-frame initialisation — a fresh z-buffer.
fn global_startup(scene: &Scene, stats: &mut FrameStats) -> ZBuffer {
    let _s = info_span!("global_startup").entered();
    let s = &scene.settings;
    stats.stage("global_startup", StageState::Ran);
    ZBuffer::new(s.width, s.height)
}

/// Z_Buffer_Irrelevant: mark pixels that need no ray (interleaved scanning, logo
/// inserts, regions outside a slave's part). No such mode is active in a plain frame.
fn z_buffer_irrelevant(stats: &mut FrameStats) {
    let _s = info_span!("z_buffer_irrelevant").entered();
    stats.stage("z_buffer_irrelevant", StageState::Skipped);
}

/// Shadow_Calculation: shadow maps per shadow-casting light. Without such a light the
/// stage is skipped and costs nothing.
fn shadow_calculation(scene: &Scene, stats: &mut FrameStats) {
    let _s = info_span!("shadow_calculation").entered();
    if scene.lights.iter().any(|l| l.shadows) {
        tracing::warn!(
            "shadow-casting lights are lit without shadows: shadow maps are not built yet"
        );
    }
    stats.stage("shadow_calculation", StageState::Skipped);
}

/// Scan_Data: Hybrid_Box, Loading_Direction, then scan the data.
fn scan_data(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    view: &View,
    zb: &mut ZBuffer,
    stats: &mut FrameStats,
) -> Counters {
    let _s = info_span!("scan_data").entered();
    stats.stage("scan_data", StageState::Ran);
    let hybrid = hybrid_box(ps, vol, stats);
    loading_direction(vol, view, stats);
    hybrid_scanning(ps, vol, view, hybrid, zb, stats)
}

/// Hybrid_Box: the bounds of all data (volume and finite objects).
fn hybrid_box(ps: &PreparedScene, vol: Option<&PreparedVolume>, stats: &mut FrameStats) -> Aabb {
    let _s = info_span!("hybrid_box").entered();
    let mut b = vol.map_or(Aabb::EMPTY, |v| v.bounds);
    for o in &ps.surfaces {
        b = b.union(&o.bounds);
    }
    stats.stage("hybrid_box", StageState::Ran);
    b
}

/// Loading_Direction: which end of the slice stack is nearest the camera.
fn loading_direction(vol: Option<&PreparedVolume>, view: &View, stats: &mut FrameStats) {
    let _s = info_span!("loading_direction").entered();
    if let Some(v) = vol {
        let z = v.bounds;
        let order = if view.eye.z < z.min.z {
            "low-to-high"
        } else if view.eye.z > z.max.z {
            "high-to-low"
        } else {
            "centre-outwards"
        };
        tracing::debug!(order, "loading direction along z");
        stats.stage("loading_direction", StageState::Ran);
    }
}

/// Hybrid_Scanning: cast a ray through every relevant pixel, in parallel by rows; the
/// result of a pixel does not depend on which thread traced it.
fn hybrid_scanning(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    view: &View,
    hybrid: Aabb,
    zb: &mut ZBuffer,
    stats: &mut FrameStats,
) -> Counters {
    let _s = info_span!("hybrid_scanning").entered();
    stats.stage("hybrid_scanning", StageState::Ran);
    let width = zb.width as usize;
    zb.entries
        .par_chunks_mut(width)
        .enumerate()
        .map_init(Scratch::default, |scratch, (y, row)| {
            let mut c = Counters::default();
            for (x, entry) in row.iter_mut().enumerate() {
                if entry.done {
                    continue;
                }
                let ray = view.ray(x as f32 + 0.5, y as f32 + 0.5);
                if hybrid.is_empty() || hybrid.clip(&ray).is_none_or(|(_, t1)| t1 < 0.0) {
                    entry.done = true;
                    continue;
                }
                trace_ray(ps, vol, &ray, entry, scratch, &mut c);
            }
            c
        })
        .reduce(Counters::default, |a, b| a + b)
}

/// Z_Buffer_Terminated: every pixel has ended; reduce z-buffer entries to colours.
fn z_buffer_terminated(ps: &PreparedScene, zb: &ZBuffer, stats: &mut FrameStats) -> Frame {
    let _s = info_span!("z_buffer_terminated").entered();
    stats.stage("z_buffer_terminated", StageState::Ran);
    Frame {
        width: zb.width,
        height: zb.height,
        color: zb
            .entries
            .iter()
            .map(|e| e.resolve(ps.background))
            .collect(),
        alpha: zb.entries.iter().map(|e| 1.0 - e.transmittance).collect(),
        depth: zb.entries.iter().map(|e| e.depth).collect(),
        stats: FrameStats::new("", 0, 0),
    }
}

/// Global_Cleanup: free per-frame resources.
fn global_cleanup(zb: ZBuffer, stats: &mut FrameStats) {
    let _s = info_span!("global_cleanup").entered();
    drop(zb);
    stats.stage("global_cleanup", StageState::Ran);
}
