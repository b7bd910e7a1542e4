//! The visualisation procedure of the paper (§3.1, figure 8) as one function per stage,
//! each in a tracing span of the stage's name:
//!
//! Global_Update → Global_Relocate → Global_Startup → Z_Buffer_Irrelevant →
//! Shadow_Calculation → Scan_Data (Hybrid_Box, Loading_Direction,
//! Block_and_Bucket_Management → Hybrid_Scanning per block, Z_Buffer_Terminated) →
//! (Write_Image / Send_Image, by the caller) → Global_Cleanup.
//!
//! The renderer's API and the frame's stages are here; the memory plan is `plan`, the
//! shadow maps' cache and the distributed shadow pass `shadows`, Scan_Data and the pixel
//! loop `scan`, Hybrid_Scanning's buckets and footprints `hybrid`, what a farm region
//! needs `needs`.

mod hybrid;
mod needs;
mod plan;
mod scan;
mod shadows;

use hybrid::*;
use needs::needs_in_grid_frame;
pub use needs::{region_needs, RegionNeeds};
use plan::*;
use scan::*;
use shadows::*;
pub use shadows::{shadow_layouts, shadow_region_needs, shadow_tiles, ShadowInputs};

use crate::blocks::{loading_order, Buckets, Footprint};
use crate::bsp::{Bsp, LeafLists, CUT_ID};
use crate::grid_frame::{in_grid_frame, view_in_grid_frame, Moved};
use crate::prepare::padded;
use crate::prepare::ExactShadows;
use crate::prepare::LightShadow;
use crate::prepare::{volume_key, world_step, PreparedScene, PreparedVolume};
use crate::sample::Packed;
use crate::sampling::{logo_mask, sample_frame, traced_region, Pattern, Samples, Scan};
use crate::slabs::BlockPlan;
use crate::window::{Resident, Window};

use crate::shadow::{
    compress, ShadowLayout, ShadowMap, ShadowPart, COMPRESSION_TOLERANCE, SHADOW_TILE,
};
use crate::stats::{Counters, FrameStats, StageState};
use crate::trace::{advance, BlockCtx, Cursor, Scratch};
use crate::{Frame, Region, RenderError};
use brewster_math::{Aabb, View};
use brewster_scene::Scene;
use brewster_scene::ShadowMethod;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;
use tracing::info_span;

/// How Scan_Data may use memory; every choice gives the same image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanOptions {
    /// Bound on resident volume data plus z-buffer, bytes (`--memory-mb`). `None`: keep
    /// the whole volume resident and do the image in one pass.
    pub memory_budget: Option<u64>,
    /// Force the block thickness (slices per block, at least 2), for tests and benchmarks.
    pub block_slices: Option<usize>,
    /// Force the number of image rows per z-buffer pass.
    pub pass_rows: Option<u32>,
    /// Turn the blocks' BSP trees (empty-space skipping) off; the image is the same.
    pub no_bsp: bool,
    /// Take every sample through the general sample loop, never the lean one; the image
    /// is the same (what the tests check the lean loop against).
    pub no_lean: bool,
}

/// Slices per block when the whole volume is resident. Thick: every block a ray visits
/// costs it a set-up, an object discovery and a fresh start of the sample loop, and since
/// the corner masks skip invisible voxels sample by sample, thin blocks' finer BSP leaves
/// save less than that. Not the whole volume: its leaves would be
/// columns through all of it, and the demo's shadow rays read twice the samples.
const IN_CORE_BLOCK_SLICES: usize = 64;

/// Slices per block of a slave's region: thinner than in core, because a region's
/// blocks are shipped over the network and a thinner block wastes less at the region's
/// edges.
const PART_BLOCK_SLICES: usize = 4;

/// Renders frames; keeps what Global_Update built so later frames can reuse it.
pub struct Renderer {
    pool: rayon::ThreadPool,
    options: ScanOptions,
    volume: Option<Arc<PreparedVolume>>,
    /// The whole volume, resident, when the budget allows it (reused across frames).
    full: Option<Arc<Window>>,
    /// Slices read to make `full` resident, reported by the frame that read them.
    full_read: u64,
    /// The blocks' BSP trees, built when a block is first resident, for this volume and
    /// block plan.
    blocks: BlockCache,
    /// Shadow maps of earlier frames.
    shadows: ShadowCache,
    /// The scene's objects moved into an oblique volume's grid frame, kept across frames.
    moved: Moved,
    /// Set by another thread to abandon the frame in flight (an interactive viewer's
    /// newer camera): `RenderError::Cancelled` within a row's work.
    cancel: Option<Arc<std::sync::atomic::AtomicBool>>,
}

/// BSP trees per block, valid for one prepared volume and one block plan.
#[derive(Default)]
pub(crate) struct BlockCache {
    volume: usize,
    planes: Vec<usize>,
    trees: Vec<Option<Arc<Bsp>>>,
    /// Packed voxels (values with central differences) per block.
    packs: Vec<Option<Arc<Packed>>>,
    /// Bytes held by `trees` and `packs`, and how many may be held (a share of the memory budget
    /// when streaming; trees beyond it are built, used and dropped).
    bytes: u64,
    limit: u64,
    /// Z-buffer rows' cursor vectors, kept from pass to pass and frame to frame: a
    /// 512² frame's cursors are 75 MB, which allocated afresh each frame cost as much in
    /// page faults as a tenth of the scan.
    cursors: Vec<Vec<Cursor>>,
}

/// What the block cache may hold without a memory budget: BSP trees are small, but packed
/// voxels take 16 bytes per voxel, 23 with their bricks' aprons (3 GB for a 512³ CT), so
/// beyond this they are built per frame, block by block, and dropped (a 1024³ volume
/// would otherwise need 24 GB).
const IN_CORE_CACHE_BYTES: u64 = 4 << 30;

/// Bytes one pixel's z-buffer entry costs, with room for a few surface crossings.
const CURSOR_BYTES: u64 = std::mem::size_of::<Cursor>() as u64 + 64;

impl Renderer {
    /// A renderer using `threads` worker threads (0: one per core).
    pub fn new(threads: usize) -> Result<Renderer, RenderError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("brewster-render-{i}"))
            .build()
            .map_err(|e| RenderError::Threads(e.to_string()))?;
        Ok(Renderer {
            pool,
            options: ScanOptions::default(),
            volume: None,
            full: None,
            full_read: 0,
            blocks: BlockCache::default(),
            shadows: ShadowCache::default(),
            moved: Moved::default(),
            cancel: None,
        })
    }

    /// Check `flag` while scanning: once it is set the frame in flight (and any later
    /// one, until it is cleared) stops within a row's work with
    /// [`RenderError::Cancelled`]. What earlier frames prepared stays valid.
    pub fn set_cancel(&mut self, flag: Option<Arc<std::sync::atomic::AtomicBool>>) {
        self.cancel = flag;
    }

    /// Set the memory and blocking options for later frames.
    pub fn with_options(mut self, options: ScanOptions) -> Renderer {
        self.options = options;
        self
    }

    /// Change the options (a slave renders each job with the job's).
    pub fn set_options(&mut self, options: ScanOptions) {
        self.options = options;
    }

    /// The options later frames are rendered with.
    pub fn options(&self) -> ScanOptions {
        self.options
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
        let full = Region::full(view.width, view.height);
        self.render_part(scene, view, full, false, name)
    }

    /// Render only `region` of the frame seen through `view` as the stand-alone frame is
    /// rendered — every slice at hand, in core with its thick blocks, shadow maps of its
    /// own — for a slave that holds the whole volume (an interactive viewer's farm): the
    /// region's pixels are the stand-alone frame's, bit for bit.
    pub fn render_region_whole(
        &mut self,
        scene: &Scene,
        view: &View,
        region: Region,
        name: &str,
    ) -> Result<Frame, RenderError> {
        self.render_part(scene, view, region, false, name)
    }

    /// Render only `region` of the frame seen through `view`, as a slave does (paper
    /// §3.1): Global_Relocate maps the region's pixels to the full image's rays,
    /// Z_Buffer_Irrelevant leaves everything else alone, and only the blocks whose
    /// footprint meets the region are read from the volume source. Every pixel is
    /// bit-identical to the same pixel of [`Renderer::render_view`].
    pub fn render_region(
        &mut self,
        scene: &Scene,
        view: &View,
        region: Region,
        name: &str,
    ) -> Result<Frame, RenderError> {
        self.render_part(scene, view, region, true, name)
    }

    fn render_part(
        &mut self,
        scene: &Scene,
        view: &View,
        region: Region,
        part: bool,
        name: &str,
    ) -> Result<Frame, RenderError> {
        let start = Instant::now();
        let _frame = info_span!("visualization", frame = name).entered();
        check_target(scene, view, &[region])?;
        let view = &view_in_grid_frame(scene, view);
        let scene = &*in_grid_frame(scene, &mut self.moved);
        let (w, h) = (scene.settings.width, scene.settings.height);
        let mut stats = FrameStats::new(name, region.width(), region.height());

        let (mut ps, vol) = self.global_update(scene, &mut stats);
        let sp = scan_plan(&self.options, scene, vol.as_deref(), w, h, part)?;
        if sp.in_core {
            self.make_full_resident(scene, vol.as_deref())?;
        } else {
            self.full = None;
        }
        global_relocate(part, &mut stats);
        global_startup(&mut stats);
        let logo = z_buffer_irrelevant(scene, part, &mut stats);
        let full = self.full.clone();
        let mut blocks = std::mem::take(&mut self.blocks);
        let vol_id = vol.as_ref().map_or(0, |v| Arc::as_ptr(v) as usize);
        if blocks.volume != vol_id || blocks.planes != sp.plan.planes {
            blocks = BlockCache {
                volume: vol_id,
                planes: sp.plan.planes.clone(),
                trees: vec![None; sp.plan.len()],
                packs: vec![None; sp.plan.len()],
                bytes: 0,
                limit: match (sp.in_core, self.options.memory_budget) {
                    (false, Some(b)) => b / 8,
                    _ => IN_CORE_CACHE_BYTES,
                },
                cursors: std::mem::take(&mut blocks.cursors),
            };
        }
        let shadows = &mut self.shadows;
        let frame = self.pool.install(|| {
            let mut ctx = ScanCtx {
                scene,
                part,
                vol: vol.as_deref(),
                sp: &sp,
                full: full.as_deref(),
                blocks: &mut blocks,
                cancel: self.cancel.as_deref(),
            };
            shadow_calculation(shadows, &mut ctx, &mut ps, &mut stats)?;
            let ps = &ps;
            let mut scan = |sc: &Scan, st: &mut FrameStats| ctx.scan(ps, view, sc, st);
            sample_frame(
                &scene.settings,
                view,
                region,
                logo.as_deref(),
                &mut scan,
                &mut stats,
            )
        });
        self.blocks = blocks;
        let frame = frame?;
        // A slave's map holds only the tiles its region needs: a lookup beyond them
        // would have been a guess, so the frame is refused.
        for (i, l) in ps.lights.iter().enumerate() {
            if let LightShadow::Map(m) = &l.shadow {
                if m.missed() {
                    return Err(RenderError::ShadowTileMissing(i));
                }
            }
        }
        if let Some(x) = &ps.exact {
            stats.shadow_rays += x.rays.load(std::sync::atomic::Ordering::Relaxed);
        }
        stats.slices_read += std::mem::take(&mut self.full_read);
        global_cleanup(&mut stats);
        stats.wall_s = start.elapsed().as_secs_f64();
        Ok(Frame { stats, ..frame })
    }

    /// Render texels `region` of the shadow map `layout` describes, from only the data
    /// [`shadow_region_needs`] names: a slave's share of the distributed
    /// Shadow_Calculation. Every texel is bit-identical to the stand-alone map's.
    pub fn render_shadow_region(
        &mut self,
        scene: &Scene,
        layout: &ShadowLayout,
        region: Region,
    ) -> Result<ShadowPart, RenderError> {
        let _s = info_span!("shadow_calculation", light = layout.light).entered();
        scene.validate()?;
        let scene = &*in_grid_frame(scene, &mut self.moved);
        let res = layout.view.width;
        if !region.fits(res, res) {
            return Err(RenderError::Region {
                region,
                width: res,
                height: res,
            });
        }
        let mut stats = FrameStats::new("shadow_part", region.width(), region.height());
        let (ps, vol) = self.global_update(scene, &mut stats);
        let (w, h) = (scene.settings.width, scene.settings.height);
        let sp = scan_plan(&self.options, scene, vol.as_deref(), w, h, true)?;
        self.full = None;
        let mut blocks = BlockCache {
            trees: vec![None; sp.plan.len()],
            packs: vec![None; sp.plan.len()],
            limit: 0,
            ..BlockCache::default()
        };
        self.pool.install(|| {
            let mut ctx = ScanCtx {
                scene,
                part: true,
                vol: vol.as_deref(),
                sp: &sp,
                full: None,
                blocks: &mut blocks,
                cancel: self.cancel.as_deref(),
            };
            shadow_probe(&mut ctx, &ps, layout, region, &mut stats)
        })
    }

    /// Forget every shadow map kept or installed: the next frame builds its own (a farm's
    /// slave before a whole frame, which may have been lit with only some tiles of an
    /// installed map before).
    pub fn clear_shadow_maps(&mut self) {
        self.shadows.maps.clear();
    }

    /// Use `maps` (light index, map: assembled by a farm's master) for frames of
    /// `scene` and of later scenes with the same shadow inputs, instead of building them.
    pub fn install_shadow_maps(&mut self, scene: &Scene, maps: &[(usize, Arc<ShadowMap>)]) {
        let scene = in_grid_frame(scene, &mut self.moved);
        for (light, map) in maps {
            if let Some(l) = scene.lights.get(*light) {
                let key = ShadowKey::new(&scene, l.kind);
                self.shadows.maps.retain(|(k, _, _)| !k.same(&key));
                self.shadows.maps.push((key, *light, map.clone()));
            }
        }
    }

    /// The shadow maps the last frame used, by light index.
    pub fn shadow_maps(&self) -> Vec<(usize, Arc<ShadowMap>)> {
        self.shadows
            .maps
            .iter()
            .map(|(_, l, m)| (*l, m.clone()))
            .collect()
    }

    /// Global_Update: compare the frame's parameters with what was prepared before and
    /// rebuild only what changed (the volume's tables and, in core, its resident slices).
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
            self.full = None;
            self.volume = key
                .and_then(|k| PreparedVolume::new(scene, &ps.materials, ps.step, k))
                .map(Arc::new);
            StageState::Ran
        };
        stats.stage("global_update", state);
        stats.describe(scene);
        (ps, self.volume.clone())
    }

    fn make_full_resident(
        &mut self,
        scene: &Scene,
        vol: Option<&PreparedVolume>,
    ) -> Result<(), RenderError> {
        let (Some(layer), Some(v)) = (scene.volume.as_ref(), vol) else {
            return Ok(());
        };
        if self.full.is_none() {
            let mut r = Resident::default();
            r.load(
                layer.source.as_ref(),
                layer.labels.as_deref(),
                0,
                v.info.dims[2] - 1,
            )?;
            self.full = Some(Arc::new(r.window));
        }
        Ok(())
    }
}

/// Global_Relocate: a slave maps its region into full-image coordinates; stand-alone
/// renders the whole image, so nothing moves.
fn global_relocate(part: bool, stats: &mut FrameStats) {
    let _s = info_span!("global_relocate").entered();
    stats.stage("global_relocate", state(part));
}

fn state(ran: bool) -> StageState {
    if ran {
        StageState::Ran
    } else {
        StageState::Skipped
    }
}

/// Global_Startup: per-frame initialisation of the modules (the z-buffer is allocated
/// per pass in Scan_Data).
fn global_startup(stats: &mut FrameStats) {
    let _s = info_span!("global_startup").entered();
    stats.stage("global_startup", StageState::Ran);
}

/// Z_Buffer_Irrelevant: mark pixels that need no ray (interleaved scanning, logo
/// inserts, regions outside a slave's part). A slave's z-buffer holds only its region,
/// so everything outside it is irrelevant by construction; the logo's opaque texels are
/// returned as a mask; interleaving marks its lattice when it scans.
fn z_buffer_irrelevant(scene: &Scene, part: bool, stats: &mut FrameStats) -> Option<Vec<bool>> {
    let _s = info_span!("z_buffer_irrelevant").entered();
    let s = &scene.settings;
    let logo = logo_mask(s.logo.as_ref(), s.width, s.height);
    let ran = part || logo.is_some() || s.interleave.is_some();
    stats.stage("z_buffer_irrelevant", state(ran));
    logo
}

/// Z_Buffer_Terminated: how many pixels of the pass are still live after a block in
/// which `ended` of them finished.
fn z_buffer_terminated(live: usize, ended: u64) -> usize {
    live.saturating_sub(ended as usize)
}

/// Global_Cleanup: free per-frame resources.
fn global_cleanup(stats: &mut FrameStats) {
    let _s = info_span!("global_cleanup").entered();
    stats.stage("global_cleanup", StageState::Ran);
}

/// A valid scene, a view of the scene's image size, and regions inside that image.
fn check_target(scene: &Scene, view: &View, regions: &[Region]) -> Result<(), RenderError> {
    scene.validate()?;
    let (w, h) = (scene.settings.width, scene.settings.height);
    if (view.width, view.height) != (w, h) {
        return Err(RenderError::ViewSize {
            view: (view.width, view.height),
            image: (w, h),
        });
    }
    match regions.iter().find(|r| !r.fits(w, h)) {
        Some(&region) => Err(RenderError::Region {
            region,
            width: w,
            height: h,
        }),
        None => Ok(()),
    }
}
