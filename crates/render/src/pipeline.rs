//! The visualisation procedure of the paper (§3.1, figure 8) as one function per stage,
//! each in a tracing span of the stage's name:
//!
//! Global_Update → Global_Relocate → Global_Startup → Z_Buffer_Irrelevant →
//! Shadow_Calculation → Scan_Data (Hybrid_Box, Loading_Direction,
//! Block_and_Bucket_Management → Hybrid_Scanning per block, Z_Buffer_Terminated) →
//! (Write_Image / Send_Image, by the caller) → Global_Cleanup.

use crate::blocks::{loading_order, padded, BlockPlan, Buckets, Footprint, Resident, Window};
use crate::bsp::{Bsp, LeafLists, CUT_ID};
use crate::grid_frame::{in_grid_frame, view_in_grid_frame, Moved};
use crate::prepare::LightShadow;
use crate::prepare::{volume_key, world_step, PreparedScene, PreparedVolume};
use crate::sample::Packed;
use crate::sampling::{logo_mask, sample_frame, traced_region, Pattern, Samples, Scan};

use crate::shadow::{
    compress, ExactShadows, ShadowLayout, ShadowMap, ShadowPart, COMPRESSION_TOLERANCE, SHADOW_TILE,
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
/// save less than that (Colin27 from the side 12 % faster at 64 slices than at 16, from
/// above 28 %, the reference scene the same). Not the whole volume: its leaves would be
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

/// How a frame is cut into blocks and passes.
pub(crate) struct ScanPlan {
    plan: BlockPlan,
    in_core: bool,
    rows_per_pass: u32,
    bsp: bool,
    /// The lean sample loop may run (where the scene allows it).
    lean: bool,
    /// Blocks carry packed voxels (when the reconstruction allows them and the memory
    /// budget leaves room for them).
    pack: bool,
}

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
        })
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
            };
            shadow_probe(&mut ctx, &ps, layout, region, &mut stats)
        })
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

/// Choose block thickness and pass rows from the memory budget. A `part` (a slave's
/// region) never keeps the whole volume resident: its blocks are read one by one, and
/// only those its region needs.
fn scan_plan(
    o: &ScanOptions,
    scene: &Scene,
    vol: Option<&PreparedVolume>,
    w: u32,
    h: u32,
    part: bool,
) -> Result<ScanPlan, RenderError> {
    let Some(v) = vol else {
        return Ok(ScanPlan {
            plan: BlockPlan::single(1),
            in_core: false,
            rows_per_pass: o.pass_rows.unwrap_or(h).clamp(1, h),
            bsp: false,
            lean: !o.no_lean,
            pack: false,
        });
    };
    let nz = v.info.dims[2];
    let layers = if scene.volume.as_ref().is_some_and(|l| l.labels.is_some()) {
        2
    } else {
        1
    };
    // Float voxels per layer, and the packed copy (value and differences) of the
    // blocks in use — unless a budget would then hold fewer than 8 slices: packing is a
    // speed-up, not worth thin blocks (the image is the same either way).
    let floats = (v.info.slice_len() * 4 * layers) as u64;
    let packed = v.lattice.packed_bytes_per_slice();
    // And only when the whole volume's packed blocks can stay in the block cache:
    // packing costs about what 1/8 of its voxels' samples save, so blocks packed anew
    // every frame (a 1024³ volume: 24 GB of them) would cost more than they save.
    let cache = o
        .memory_budget
        .map_or(IN_CORE_CACHE_BYTES, |b| (b / 8).min(IN_CORE_CACHE_BYTES));
    let pack = v.packable(scene.settings.gradient)
        && nz as u64 * packed <= cache
        && o.memory_budget
            .is_none_or(|b| b / 2 / (floats + packed) >= 8);
    let slice_bytes = floats + if pack { packed } else { 0 };
    let zbuffer = w as u64 * h as u64 * CURSOR_BYTES;
    let (gaps, in_core, rows) = match (o.block_slices, o.memory_budget) {
        (Some(n), _) => {
            let g = n.max(2) - 1;
            (g, g + 1 >= nz, o.pass_rows.unwrap_or(h))
        }
        (None, None) => (nz, true, o.pass_rows.unwrap_or(h)),
        (None, Some(budget)) if nz as u64 * slice_bytes + zbuffer <= budget => {
            (nz, true, o.pass_rows.unwrap_or(h))
        }
        (None, Some(budget)) => {
            let slices = (budget / 2 / slice_bytes.max(1)) as usize;
            if slices < 4 {
                return Err(RenderError::Memory {
                    budget,
                    needed: 4 * slice_bytes + w as u64 * CURSOR_BYTES,
                });
            }
            let gaps = (slices - 3).min(nz);
            let left = budget.saturating_sub((gaps as u64 + 3) * slice_bytes);
            let rows = (left / (w as u64 * CURSOR_BYTES)).max(1) as u32;
            (gaps, gaps + 1 >= nz, o.pass_rows.unwrap_or(rows))
        }
    };
    let in_core = in_core && !part;
    let gaps = if part && o.block_slices.is_none() {
        gaps.min(PART_BLOCK_SLICES - 1)
    } else {
        gaps
    };
    let plan = match (in_core, o.block_slices, o.no_bsp) {
        (true, None, false) => BlockPlan::new(nz, IN_CORE_BLOCK_SLICES - 1),
        (true, _, _) => BlockPlan::single(nz),
        (false, _, _) => BlockPlan::new(nz, gaps),
    };
    Ok(ScanPlan {
        plan,
        in_core,
        rows_per_pass: rows.clamp(1, h),
        bsp: !o.no_bsp,
        lean: !o.no_lean,
        pack,
    })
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

/// What a scan of the current frame reads: the scene, its prepared volume, the memory
/// plan, the resident volume and the BSP trees.
pub(crate) struct ScanCtx<'a> {
    pub scene: &'a Scene,
    /// A slave's region: shadow maps come from the master (a part has not the data).
    pub part: bool,
    pub vol: Option<&'a PreparedVolume>,
    pub sp: &'a ScanPlan,
    pub full: Option<&'a Window>,
    pub blocks: &'a mut BlockCache,
}

impl ScanCtx<'_> {
    /// Run Scan_Data once for `scan`'s rays of `view`.
    pub fn scan(
        &mut self,
        ps: &PreparedScene,
        view: &View,
        scan: &Scan,
        stats: &mut FrameStats,
    ) -> Result<Samples, RenderError> {
        scan_data(
            self.scene,
            ps,
            self.vol,
            self.sp,
            Target { view },
            Cached {
                full: self.full,
                blocks: self.blocks,
            },
            scan,
            stats,
        )
    }
}

/// Deep shadow maps kept across frames, per light, with what they were built from.
#[derive(Default)]
pub(crate) struct ShadowCache {
    maps: Vec<(ShadowKey, usize, Arc<ShadowMap>)>,
}

/// Everything a light's shadow map depends on.
#[derive(Clone, Debug)]
struct ShadowKey {
    light: brewster_scene::LightKind,
    settings: brewster_scene::ShadowSettings,
    volume: Option<crate::prepare::VolumeKey>,
    /// Step, transparency limit, boundary emphasis (and the gradient it reads).
    integration: (u32, u32, Option<(u32, u32)>, brewster_scene::Gradient),
    /// Per object: pointer, a fingerprint of its shape (not for meshes), material, role.
    objects: Vec<(
        usize,
        Option<String>,
        brewster_scene::MaterialId,
        brewster_scene::Role,
    )>,
    /// Per material: what makes it absorb.
    materials: Vec<(u32, u32)>,
}

impl ShadowKey {
    fn new(scene: &Scene, light: brewster_scene::LightKind) -> ShadowKey {
        let s = &scene.settings;
        ShadowKey {
            light,
            settings: s.shadows,
            volume: volume_key(scene, world_step(scene)),
            integration: (
                s.step.to_bits(),
                s.min_transmittance.to_bits(),
                s.boundary
                    .map(|b| (b.strength.to_bits(), b.reference.to_bits())),
                if s.boundary.is_some() {
                    s.gradient
                } else {
                    brewster_scene::Gradient::Central
                },
            ),
            objects: scene
                .objects
                .iter()
                .map(|o| {
                    let shape = o
                        .object
                        .describe()
                        .filter(|d| !matches!(d, brewster_geometry::Shape::Mesh(_)))
                        .map(|d| format!("{d:?}"));
                    (
                        Arc::as_ptr(&o.object) as *const () as usize,
                        shape,
                        o.material,
                        o.role.clone(),
                    )
                })
                .collect(),
            materials: scene
                .materials
                .iter()
                .map(|m| (m.opacity.to_bits(), m.unit_distance.to_bits()))
                .collect(),
        }
    }

    /// The same inputs: equal settings, and each object the same one or an equal shape.
    fn same(&self, o: &ShadowKey) -> bool {
        self.light == o.light
            && self.settings == o.settings
            && self.volume == o.volume
            && self.integration == o.integration
            && self.materials == o.materials
            && self.objects.len() == o.objects.len()
            && self.objects.iter().zip(&o.objects).all(|(a, b)| {
                (a.0 == b.0 || (a.1.is_some() && a.1 == b.1)) && a.2 == b.2 && a.3 == b.3
            })
    }
}

/// Shadow_Calculation: a deep shadow map per shadow-casting light, built from the
/// light's view by the same scan in probe mode, or kept from an earlier frame when
/// nothing it depends on changed (`reused`); exact shadow rays when asked for. Without a
/// shadow-casting light the stage is skipped and costs nothing.
fn shadow_calculation(
    cache: &mut ShadowCache,
    ctx: &mut ScanCtx,
    ps: &mut PreparedScene,
    stats: &mut FrameStats,
) -> Result<(), RenderError> {
    let _s = info_span!("shadow_calculation").entered();
    let scene = ctx.scene;
    let wanted: Vec<usize> = (0..ps.lights.len())
        .filter(|&i| ps.lights[i].wants_shadows)
        .collect();
    if wanted.is_empty() {
        cache.maps.clear();
        stats.stage("shadow_calculation", StageState::Skipped);
        return Ok(());
    }
    let settings = scene.settings.shadows;
    let exact_ok = ctx.vol.is_none() || ctx.full.is_some();
    let vol = ctx.vol;
    let rays = |ps: &mut PreparedScene, i: usize| -> Result<(), RenderError> {
        if !exact_ok {
            return Err(RenderError::ShadowRays);
        }
        if ps.exact.is_none() {
            ps.exact = Some(Arc::new(ExactShadows::new(ps, vol)));
        }
        ps.lights[i].shadow = LightShadow::Rays;
        Ok(())
    };
    if settings.method == ShadowMethod::Rays {
        for &i in &wanted {
            rays(ps, i)?;
        }
        stats.stage("shadow_calculation", StageState::Ran);
        return Ok(());
    }
    let hybrid = shadow_hybrid(scene);
    let mut kept = Vec::new();
    let mut built = 0;
    let shadow_lights: Vec<&brewster_scene::Light> =
        scene.lights.iter().filter(|l| l.casts_shadows()).collect();
    for (n, &i) in wanted.iter().enumerate() {
        let light = shadow_lights[n];
        let key = ShadowKey::new(scene, light.kind);
        let old = cache
            .maps
            .iter()
            .position(|(k, _, _)| k.same(&key))
            .map(|p| cache.maps.swap_remove(p).2);
        let map = match old {
            Some(m) => Some(m),
            None if ctx.part => return Err(RenderError::ShadowMapMissing(i)),
            None => {
                let _b = info_span!("build_shadow_map", light = i).entered();
                let m = build_shadow_map(ctx, ps, i, &light.kind, &hybrid, settings, stats)?;
                built += usize::from(m.is_some());
                m.map(Arc::new)
            }
        };
        match map {
            Some(m) => {
                ps.lights[i].shadow = LightShadow::Map(m.clone());
                kept.push((key, i, m));
            }
            None if exact_ok => {
                tracing::warn!("light {i} sits inside the data: no single shadow map sees it all, using exact shadow rays");
                rays(ps, i)?;
            }
            None => {
                tracing::warn!("light {i} sits inside the data and the volume is streamed: it casts no shadows");
            }
        }
    }
    cache.maps = kept;
    stats.shadow_maps_built += built as u64;
    let state = if built > 0 || ps.exact.is_some() {
        StageState::Ran
    } else {
        StageState::Reused
    };
    stats.stage("shadow_calculation", state);
    Ok(())
}

/// Render a light's deep shadow map: the scan in probe mode from the light's view.
fn build_shadow_map(
    ctx: &mut ScanCtx,
    ps: &PreparedScene,
    light: usize,
    kind: &brewster_scene::LightKind,
    hybrid: &Aabb,
    settings: brewster_scene::ShadowSettings,
    stats: &mut FrameStats,
) -> Result<Option<ShadowMap>, RenderError> {
    let res = settings.resolution;
    let Some((view, bins)) = ShadowMap::layout(kind, hybrid, res, settings.depth_bins) else {
        return Ok(None);
    };
    let layout = ShadowLayout { light, view, bins };
    let part = shadow_probe(ctx, ps, &layout, Region::full(res, res), stats)?;
    Ok(Some(
        ShadowMap::assemble(&layout, &[part]).expect("one part covers the map"),
    ))
}

/// The scan in probe mode over `region` of a light's map: every texel's compressed
/// transmittance.
fn shadow_probe(
    ctx: &mut ScanCtx,
    ps: &PreparedScene,
    layout: &ShadowLayout,
    region: Region,
    stats: &mut FrameStats,
) -> Result<ShadowPart, RenderError> {
    let bins = layout.bins;
    let probe = ps.probe(Some(bins));
    let mut st = FrameStats::new("shadow_map", region.width(), region.height());
    // The map's z-buffer (cursors and their depth bins) gets the memory the image's has.
    let budget = ctx.sp.rows_per_pass as u64 * ctx.scene.settings.width as u64 * CURSOR_BYTES;
    let per_row = region.width() as u64 * (CURSOR_BYTES + 4 * (bins.n as u64 + 1));
    let sp = ScanPlan {
        plan: ctx.sp.plan.clone(),
        in_core: ctx.sp.in_core,
        rows_per_pass: (budget / per_row).clamp(1, region.height() as u64) as u32,
        bsp: ctx.sp.bsp,
        lean: ctx.sp.lean,
        pack: ctx.sp.pack,
    };
    let s = scan_data(
        ctx.scene,
        &probe,
        ctx.vol,
        &sp,
        Target { view: &layout.view },
        Cached {
            full: ctx.full,
            blocks: ctx.blocks,
        },
        &Scan {
            region,
            pattern: Pattern::Centre,
            mask: None,
        },
        &mut st,
    )?;
    let mut offsets = Vec::with_capacity(region.pixels() as usize + 1);
    let mut knots = Vec::with_capacity(s.deep_knots.len());
    offsets.push(0);
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let i = s.index(x, y).expect("every texel is traced");
            knots.extend_from_slice(s.deep_of(i));
            offsets.push(knots.len() as u32);
        }
    }
    stats.shadow_texel_rays += st.rays;
    stats.shadow_samples += st.volume_samples;
    stats.slices_read += st.slices_read;
    Ok(ShadowPart {
        light: layout.light,
        region,
        offsets,
        knots,
    })
}

/// The data of the scene as Shadow_Calculation bounds it: the volume and every visible
/// object.
fn shadow_hybrid(scene: &Scene) -> Aabb {
    let mut b = scene
        .volume
        .as_ref()
        .map_or(Aabb::EMPTY, |v| v.source.info().bounds());
    for o in &scene.objects {
        let visible = match &o.role {
            brewster_scene::Role::Visible => true,
            brewster_scene::Role::Cutting { visible, .. } => *visible,
        };
        if visible {
            b = b.union(&o.object.bounds());
        }
    }
    b
}

/// The shadow maps a frame of `scene` needs (one per shadow-casting light that a map can
/// serve), with their cameras and depth bins: what a farm splits among its slaves.
pub fn shadow_layouts(scene: &Scene) -> Vec<ShadowLayout> {
    let scene = &*in_grid_frame(scene, &mut Moved::default());
    let s = &scene.settings.shadows;
    if s.method != ShadowMethod::Map {
        return Vec::new();
    }
    let hybrid = shadow_hybrid(scene);
    scene
        .lights
        .iter()
        .enumerate()
        .filter(|(_, l)| l.casts_shadows())
        .filter_map(|(i, l)| {
            ShadowMap::layout(&l.kind, &hybrid, s.resolution, s.depth_bins).map(|(view, bins)| {
                ShadowLayout {
                    light: i,
                    view,
                    bins,
                }
            })
        })
        .collect()
}

/// The tiles of light map `layout` that a render of `region` through `view` may look
/// up: the light-space bounds of the part of the data the region's rays cross (the
/// region's view frustum, a pixel wider, clipped to the data's box), two texels wider
/// for filtering. What a farm ships a slave of a map.
pub fn shadow_tiles(scene: &Scene, view: &View, region: Region, layout: &ShadowLayout) -> Vec<u32> {
    let view = &view_in_grid_frame(scene, view);
    let scene = &*in_grid_frame(scene, &mut Moved::default());
    let map = ShadowMap::empty(layout);
    let all = || (0..map.tiles.len() as u32).collect::<Vec<u32>>();
    let b = shadow_hybrid(scene);
    if b.is_empty() {
        return Vec::new();
    }
    let r = traced_region(&scene.settings, region);
    let (x0, y0, x1, y1) = (
        r.x0 as f32 - 1.0,
        r.y0 as f32 - 1.0,
        r.x1 as f32 + 1.0,
        r.y1 as f32 + 1.0,
    );
    let dirs = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].map(|(x, y)| view.ray(x, y).dir);
    let eye = view.eye;
    let centre = (dirs[0] + dirs[1] + dirs[2] + dirs[3]).normalize_or_zero();
    // The frustum's four side planes through the eye, normals pointing inwards.
    let planes: Vec<brewster_math::Vec3> = (0..4)
        .map(|i| {
            let n = dirs[i].cross(dirs[(i + 1) % 4]);
            if n.dot(centre) < 0.0 {
                -n
            } else {
                n
            }
        })
        .collect();
    let scale = b.size().length().max(f32::MIN_POSITIVE);
    let inside = |p: brewster_math::Vec3| {
        let d = p - eye;
        d.dot(centre) >= -1e-4 * scale
            && planes
                .iter()
                .all(|n| n.dot(d) >= -1e-4 * scale * n.length())
    };
    let mut pts = Vec::new();
    // Corner rays clipped to the box.
    for d in dirs {
        let ray = brewster_math::Ray::new(eye, d);
        if let Some((t0, t1)) = b.clip(&ray) {
            if t1 >= 0.0 {
                pts.push(ray.at(t0.max(0.0)));
                pts.push(ray.at(t1));
            }
        }
    }
    // Box corners inside the frustum, and box edges crossing its side planes.
    let c = b.corners();
    for &p in &c {
        if inside(p) {
            pts.push(p);
        }
    }
    for i in 0..8 {
        for j in i + 1..8 {
            let (p, q) = (c[i], c[j]);
            // An edge differs from its corners in exactly one axis.
            let diff = (p - q).abs();
            if [diff.x > 0.0, diff.y > 0.0, diff.z > 0.0]
                .iter()
                .filter(|&&x| x)
                .count()
                != 1
            {
                continue;
            }
            for n in &planes {
                let (a, e) = (n.dot(p - eye), n.dot(q - eye));
                if (a < 0.0) != (e < 0.0) && a != e {
                    let x = p + (q - p) * (a / (a - e));
                    if inside(x) {
                        pts.push(x);
                    }
                }
            }
        }
    }
    if b.min.cmple(eye).all() && b.max.cmpge(eye).all() {
        pts.push(eye);
    }
    if pts.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = (
        brewster_math::Vec2::splat(f32::INFINITY),
        brewster_math::Vec2::splat(f32::NEG_INFINITY),
    );
    for p in pts {
        match layout.view.project(p) {
            Some((x, y, _)) if x.is_finite() && y.is_finite() => {
                lo = lo.min(brewster_math::Vec2::new(x, y));
                hi = hi.max(brewster_math::Vec2::new(x, y));
            }
            _ => return all(),
        }
    }
    let res = layout.view.width as f32;
    let t = SHADOW_TILE as f32;
    let cell = |v: f32| ((v / t).floor().clamp(0.0, (res / t).ceil() - 1.0)) as u32;
    let (tx0, ty0) = (cell(lo.x - 2.5), cell(lo.y - 2.5));
    let (tx1, ty1) = (cell(hi.x + 2.5), cell(hi.y + 2.5));
    let per = map.tiles_per_side();
    let mut out = Vec::new();
    for ty in ty0..=ty1 {
        for tx in tx0..=tx1 {
            out.push(ty * per + tx);
        }
    }
    out
}

/// Identifies what a scene's shadow maps were built from, so a farm knows when to
/// rebuild them (a camera-only animation keeps its maps).
#[derive(Clone, Debug)]
pub struct ShadowInputs(Vec<ShadowKey>);

impl ShadowInputs {
    /// The inputs of `scene`'s shadow maps.
    pub fn of(scene: &Scene) -> ShadowInputs {
        ShadowInputs(
            scene
                .lights
                .iter()
                .filter(|l| l.casts_shadows())
                .map(|l| ShadowKey::new(scene, l.kind))
                .collect(),
        )
    }

    /// True when maps built for `self` serve `other` unchanged.
    pub fn same(&self, other: &ShadowInputs) -> bool {
        self.0.len() == other.0.len() && self.0.iter().zip(&other.0).all(|(a, b)| a.same(b))
    }
}

/// Slice indices the probe scan of `regions` of light map `layout` reads (what a slave
/// must hold to render those texels), as [`region_needs`] for frames.
pub fn shadow_region_needs(
    scene: &Scene,
    layout: &ShadowLayout,
    regions: &[Region],
    options: &ScanOptions,
) -> Result<Vec<RegionNeeds>, RenderError> {
    // The layout's camera is in the grid frame already: move only the scene.
    let mut light_scene = in_grid_frame(scene, &mut Moved::default()).into_owned();
    let res = layout.view.width;
    light_scene.settings.width = res;
    light_scene.settings.height = res;
    light_scene.settings.antialias = brewster_scene::Antialias::None;
    light_scene.settings.interleave = None;
    light_scene.settings.logo = None;
    check_target(&light_scene, &layout.view, regions)?;
    needs_in_grid_frame(&light_scene, &layout.view, regions, options)
}

/// The camera a scan's rays come from.
#[derive(Clone, Copy)]
pub(crate) struct Target<'a> {
    pub view: &'a View,
}

/// What earlier frames left resident: the whole volume (in core) and the BSP trees.
pub(crate) struct Cached<'a> {
    pub full: Option<&'a Window>,
    pub blocks: &'a mut BlockCache,
}

/// One image row of a pass's z-buffer: the traced pixels' columns and their rays'
/// cursors (`per` consecutive cursors per pixel).
struct ZRow {
    y: u32,
    xs: Vec<u32>,
    cur: Vec<Cursor>,
}

/// Scan_Data (figure 9): Hybrid_Box, Loading_Direction, then for each z-buffer pass the
/// block-and-bucket loop in loading order, stopping when every ray has ended. The
/// z-buffer holds only the pixels `scan` traces (Z_Buffer_Irrelevant's marks), each
/// with the rays of its pattern; passes are cut so that they hold no more rays than the
/// memory plan allows.
#[allow(clippy::too_many_arguments)]
pub(crate) fn scan_data(
    scene: &Scene,
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    sp: &ScanPlan,
    target: Target,
    cache: Cached,
    scan: &Scan,
    stats: &mut FrameStats,
) -> Result<Samples, RenderError> {
    let _s = info_span!("scan_data").entered();
    let view = target.view;
    let region = scan.region;
    let Cached { full, blocks } = cache;
    stats.stage("scan_data", StageState::Ran);
    let hybrid = hybrid_box(ps, vol, stats);
    let plan = &sp.plan;
    let nz = vol.map_or(1, |v| v.info.dims[2]);
    let eye_qz = vol.map_or(0.0, |v| (view.eye.z - v.info.origin.z) / v.info.spacing.z);
    let order = {
        let _s = info_span!("loading_direction").entered();
        let (order, dir) = loading_order(plan, eye_qz, nz);
        stats.stage("loading_direction", StageState::Ran);
        stats.loading_direction = dir.to_owned();
        order
    };
    let (buckets, footprints) = {
        let _s = info_span!("block_and_bucket_management").entered();
        let b = Buckets::new(ps, plan, vol, view.eye);
        let f: Vec<Regions> = (0..plan.len())
            .map(|j| footprint(ps, vol, plan, &b, j, view))
            .collect();
        (b, f)
    };
    stats.stage("block_and_bucket_management", StageState::Ran);
    stats.block_slices = if vol.is_some() {
        plan.planes[1] - plan.planes[0] + 1
    } else {
        0
    };

    let per = scan.pattern.count();
    let w = region.width();
    let mut out = Samples::new(region, per, ps.probe.is_some());
    let mut counters = Counters::default();
    let mut resident = Resident::default();
    let layer = scene.volume.as_ref();
    // The traced columns of every row (Z_Buffer_Irrelevant's marks).
    let traced = |y: u32| -> Vec<u32> {
        (region.x0..region.x1)
            .filter(|&x| scan.mask.is_none_or(|m| m[(y * view.width + x) as usize]))
            .collect()
    };
    let limit = (sp.rows_per_pass as usize * w as usize).max(1);
    let mut y = region.y0;
    while y < region.y1 {
        // A pass: rows while they fit the plan's ray budget (at least one row).
        let mut rows = Vec::new();
        let mut rays = 0usize;
        while y < region.y1 {
            let xs = traced(y);
            let n = xs.len() * per;
            if !rows.is_empty() && rays + n > limit {
                break;
            }
            rays += n;
            rows.push(ZRow {
                y,
                xs,
                cur: Vec::new(),
            });
            y += 1;
        }
        if rays == 0 {
            continue;
        }
        let pass = Region {
            y0: rows[0].y,
            y1: rows[rows.len() - 1].y + 1,
            ..region
        };
        stats.passes += 1;
        stats.rays_cast += rays as u64;
        out.reserve(rays);
        if let Some(f) = full {
            // In core every block is resident at once: each pixel's rays go through
            // their blocks one after the other (the same blocks, in the same order, as
            // block by block), with the pixel's cursors kept hot instead of a z-buffer
            // of cursors for the whole pass.
            let parts: Vec<(usize, BlockParts)> = order
                .iter()
                .filter(|&&j| footprints[j].all.meets(&pass))
                .map(|&j| {
                    let window = vol.map(|_| f);
                    let fp = &footprints[j].all;
                    (
                        j,
                        block_parts(j, window, fp, &pass, ps, vol, sp, blocks, &buckets, stats),
                    )
                })
                .collect();
            let blks: Vec<(BlockCtx, &Regions)> = parts
                .iter()
                .map(|(j, p)| (block_ctx(*j, p, ps, vol, sp, &buckets), &footprints[*j]))
                .collect();
            let (per_row, c) = scan_pixels(&blks, view, &scan.pattern, hybrid, &rows, ps, per);
            counters = counters + c;
            for (row, r) in rows.iter().zip(per_row) {
                out.take_row(row, r);
            }
            continue;
        }
        // The pass's z-buffer of cursors, in vectors kept from earlier passes and frames.
        for row in &mut rows {
            row.cur = blocks.cursors.pop().unwrap_or_default();
        }
        // Rays that miss all data need nothing (they keep the background).
        let missed: usize = rows
            .par_iter_mut()
            .map(|row| {
                // The row's cursors, made here: in parallel, not in the pass's set-up.
                row.cur.clear();
                row.cur.resize(row.xs.len() * per, Cursor::default());
                let mut n = 0;
                for (i, &x) in row.xs.iter().enumerate() {
                    for k in 0..per {
                        let ray = scan.pattern.ray(view, x, row.y, k);
                        n += usize::from(!start_ray(&mut row.cur[i * per + k], ray, hybrid));
                    }
                }
                n
            })
            .sum();
        let mut left = rays - missed;
        for &j in &order {
            if left == 0 {
                break;
            }
            // A block whose footprint misses this pass's pixels changes none of them: it
            // is not even read (a slave's region needs only the blocks it sees).
            if !footprints[j].all.meets(&pass) {
                continue;
            }
            // Voxels are read only where the block's slab of the volume is seen; where
            // the pass sees only its bucket's objects the block runs without them.
            let window = match (vol, layer) {
                (Some(v), Some(l)) if footprints[j].vol.meets(&pass) => {
                    let (z0, z1) = plan.window(j, v.info.dims[2]);
                    resident.load(l.source.as_ref(), l.labels.as_deref(), z0, z1)?;
                    Some(&resident.window)
                }
                _ => None,
            };
            let fp = &footprints[j].all;
            let parts = block_parts(j, window, fp, &pass, ps, vol, sp, blocks, &buckets, stats);
            let blk = block_ctx(j, &parts, ps, vol, sp, &buckets);
            let c = hybrid_scanning(&blk, &footprints[j], view, &scan.pattern, &mut rows);
            left = z_buffer_terminated(left, c.ended);
            counters = counters + c;
        }
        // Each row's results are resolved (and its cursors freed) in parallel, then
        // appended in row order.
        let per_row: Vec<RowResults> = rows
            .par_iter_mut()
            .map(|row| RowResults::of(row, ps, per))
            .collect();
        for (row, r) in rows.iter().zip(per_row) {
            out.take_row(row, r);
        }
        blocks.cursors.extend(rows.into_iter().map(|r| r.cur));
    }
    stats.stage("hybrid_scanning", StageState::Ran);
    stats.stage("z_buffer_terminated", StageState::Ran);
    stats.peak_resident_slices = stats
        .peak_resident_slices
        .max(full.map_or(resident.peak_slices, |f| f.slices()));
    stats.slices_read += resident.slices_read;
    stats.rays += counters.rays;
    stats.volume_samples += counters.volume_samples;
    stats.samples_skipped += counters.samples_skipped;
    stats.object_checks += counters.object_checks;
    for (a, b) in stats.region_pixels.iter_mut().zip([
        counters.region_v,
        counters.region_g,
        counters.region_h,
    ]) {
        *a += b;
    }
    stats.geometry_tests += counters.geometry_tests;
    Ok(out)
}

/// A block's products for one pass: its resident voxels, BSP tree, packed voxels and
/// object lists (what a [`BlockCtx`] points to).
struct BlockParts<'w> {
    window: Option<&'w Window>,
    bsp: Option<Arc<Bsp>>,
    packed: Option<Arc<Packed>>,
    lists: Option<LeafLists>,
}

/// Block_And_Bucket_Management for block `j` with its voxels in `window`: its BSP tree
/// and packed voxels (from the cache, or built and kept), its object lists, counted in
/// the frame's stats with its footprint `fp`'s pixels in `pass`.
#[allow(clippy::too_many_arguments)]
fn block_parts<'w>(
    j: usize,
    window: Option<&'w Window>,
    fp: &Footprint,
    pass: &Region,
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    sp: &ScanPlan,
    blocks: &mut BlockCache,
    buckets: &Buckets,
    stats: &mut FrameStats,
) -> BlockParts<'w> {
    let plan = &sp.plan;
    stats.blocks_loaded += 1;
    stats.footprint_pixels += fp.pixels_in(pass);
    let bsp = match (vol, window) {
        (Some(v), Some(w)) if sp.bsp => {
            let tree = keep(
                &mut blocks.trees[j],
                &mut blocks.bytes,
                blocks.limit,
                Bsp::bytes,
                || {
                    let _s = info_span!("create_bsp_tree", block = j).entered();
                    // Corner masks for packed blocks (their samples are read by the
                    // lattice the masks index); not with `no_lean`, whose general loop
                    // is the reference that reads every sample outside empty space.
                    let corners = sp.pack && sp.lean;
                    Bsp::build(v, w, plan.planes[j], plan.planes[j + 1], corners)
                },
            );
            stats.bsp_nodes += tree.len() as u64;
            Some(tree)
        }
        _ => None,
    };
    let packed = match (vol, window) {
        (Some(v), Some(w)) if sp.pack => Some(keep(
            &mut blocks.packs[j],
            &mut blocks.bytes,
            blocks.limit,
            Packed::bytes,
            || {
                let _s = info_span!("pack_voxels", block = j).entered();
                Packed::build(v, w, plan.planes[j], plan.planes[j + 1])
            },
        )),
        _ => None,
    };
    stats.blocks_packed += u64::from(packed.is_some());
    stats.blocks_packed_half += u64::from(packed.as_ref().is_some_and(|p| p.is_half()));
    let lists = match (&bsp, vol) {
        (Some(t), Some(v)) if buckets.surfaces[j].len() + buckets.cuts[j].len() > LIST_MIN => {
            Some(attach_objects(t, v, ps, buckets, j))
        }
        _ => None,
    };
    BlockParts {
        window,
        bsp,
        packed,
        lists,
    }
}

/// The [`BlockCtx`] of block `j` with its `parts`.
fn block_ctx<'a>(
    j: usize,
    parts: &'a BlockParts<'_>,
    ps: &'a PreparedScene,
    vol: Option<&'a PreparedVolume>,
    sp: &'a ScanPlan,
    buckets: &'a Buckets,
) -> BlockCtx<'a> {
    let plan = &sp.plan;
    BlockCtx {
        ps,
        vol,
        j,
        plan,
        slab: plan.slab(j),
        window: parts.window,
        packed: parts.packed.as_deref(),
        bsp: parts.bsp.as_deref(),
        lists: parts.lists.as_ref(),
        surfaces: &buckets.surfaces[j],
        cuts: &buckets.cuts[j],
        lean: sp.lean && ps.lean(),
        directional: crate::shade::directional(&ps.lights),
    }
}

/// Give cursor `c` its ray; false (and the cursor done) when the ray misses all data
/// (the hybrid box), so it keeps the background.
#[inline]
fn start_ray(c: &mut Cursor, ray: brewster_math::Ray, hybrid: Aabb) -> bool {
    if hybrid.is_empty() || hybrid.clip(&ray).is_none_or(|(_, t1)| t1 < 0.0) {
        c.entry.done = true;
        false
    } else {
        c.ray = Some(ray);
        true
    }
}

/// Hybrid_Scanning pixel by pixel (in core: every block resident): each pixel's rays
/// start, go through `blks` in loading order wherever the pixel lies in the block's
/// footprint, and are resolved, in parallel over rows. Every ray takes exactly the
/// blocks, in the order and with the state, that block-by-block scanning gives it.
fn scan_pixels(
    blks: &[(BlockCtx, &Regions)],
    view: &View,
    pattern: &Pattern,
    hybrid: Aabb,
    rows: &[ZRow],
    ps: &PreparedScene,
    per: usize,
) -> (Vec<RowResults>, Counters) {
    let _s = info_span!("hybrid_scanning", blocks = blks.len()).entered();
    let buckets: Vec<_> = blks.iter().map(|(b, _)| bucket_of(b)).collect();
    // Consecutive rows on one thread read mostly the same voxels: pieces of up to 8 rows
    // (faster than 2 here), smaller where that would leave fewer than 8 per thread.
    let piece = (rows.len() / (rayon::current_num_threads() * 8)).clamp(1, 8);
    let done: Vec<(RowResults, Counters)> = rows
        .par_iter()
        .with_max_len(piece)
        .map_init(
            || (Scratch::default(), vec![Cursor::default(); per]),
            |(scratch, cur), row| {
                let mut c = Counters::default();
                let mut r = RowResults::with_capacity(row.xs.len(), per);
                let y = row.y;
                // The columns some block's footprint covers: elsewhere no block scans the
                // pixel, which keeps the background without its rays even being made.
                let (a, b) = blks.iter().fold((u32::MAX, 0), |(a, b), (_, fp)| {
                    let (fa, fb) = fp.all.spans[y as usize];
                    if fa < fb {
                        (a.min(fa), b.max(fb))
                    } else {
                        (a, b)
                    }
                });
                for &x in &row.xs {
                    for (k, cu) in cur.iter_mut().enumerate() {
                        cu.reset();
                        if x >= a && x < b {
                            start_ray(cu, pattern.ray(view, x, y, k), hybrid);
                        } else {
                            cu.entry.done = true;
                        }
                    }
                    // The ray that reads these voxels next: through the centre of this
                    // pixel one row on (for every ray of the pixel), whose voxels are
                    // prefetched. (A view's rays all start at its eye.)
                    scratch.next_row = cur[0]
                        .ray
                        .map(|ray| view.dir(x as f32 + 0.5, y as f32 + 1.5) - ray.dir);
                    for ((blk, fp), &bucket) in blks.iter().zip(&buckets) {
                        // (Once every ray of the pixel has ended — or never started, off
                        // the volume — no block changes it.)
                        if cur.iter().all(|c| c.entry.done) {
                            break;
                        }
                        if within(&fp.all, x, y) {
                            scan_pixel(blk, fp, bucket, view, pattern, x, y, cur, scratch, &mut c);
                        }
                    }
                    r.push_pixel(cur, ps);
                }
                (r, c)
            },
        )
        .collect();
    let mut total = Counters::default();
    let results = done
        .into_iter()
        .map(|(r, c)| {
            total = total + c;
            r
        })
        .collect();
    (results, total)
}

/// One finished z-buffer row's results, per ray: colour over the background, coverage,
/// depth; per pixel: work; in probe mode the rays' compressed transmittance functions
/// (`ends`: where each ray's knots end).
struct RowResults {
    color: Vec<brewster_math::Vec3>,
    alpha: Vec<f32>,
    depth: Vec<f32>,
    cost: Vec<u32>,
    knots: Vec<crate::shadow::Knot>,
    ends: Vec<u32>,
}

impl RowResults {
    /// Room for `pixels` pixels of `per` rays.
    fn with_capacity(pixels: usize, per: usize) -> RowResults {
        let n = pixels * per;
        RowResults {
            color: Vec::with_capacity(n),
            alpha: Vec::with_capacity(n),
            depth: Vec::with_capacity(n),
            cost: Vec::with_capacity(pixels),
            knots: Vec::new(),
            ends: Vec::new(),
        }
    }

    /// Resolve `row`'s cursors (`per` rays per pixel), freeing them.
    fn of(row: &mut ZRow, ps: &PreparedScene, per: usize) -> RowResults {
        let mut r = RowResults::with_capacity(row.xs.len(), per);
        for pixel in row.cur.chunks_mut(per.max(1)) {
            r.push_pixel(pixel, ps);
        }
        // Emptied (what the cursors hold is freed), kept for the next pass.
        row.cur.clear();
        r
    }

    /// Resolve one pixel's cursors (its rays).
    fn push_pixel(&mut self, pixel: &mut [Cursor], ps: &PreparedScene) {
        let mut work = 0u32;
        for c in pixel {
            self.color.push(c.entry.resolve(ps.background));
            self.alpha.push(1.0 - c.entry.transmittance);
            self.depth.push(c.entry.depth);
            work = work.saturating_add(c.work);
            if let Some(b) = ps.probe {
                b.finish(&mut c.deep, c.entry.transmittance);
                compress(&c.deep, COMPRESSION_TOLERANCE, &mut self.knots);
                self.ends.push(self.knots.len() as u32);
            }
        }
        self.cost.push(work);
    }
}

impl Samples {
    /// Append a finished z-buffer row's results to the scan's output.
    fn take_row(&mut self, row: &ZRow, r: RowResults) {
        let per = self.per;
        let reg = self.region;
        for (i, &x) in row.xs.iter().enumerate() {
            let p = ((row.y - reg.y0) * reg.width() + (x - reg.x0)) as usize;
            self.slot[p] = ((self.color.len() + i * per) / per) as u32;
        }
        let base = self.deep_knots.len() as u32;
        self.deep_offsets.extend(r.ends.iter().map(|e| base + e));
        self.deep_knots.extend_from_slice(&r.knots);
        self.color.extend_from_slice(&r.color);
        self.alpha.extend_from_slice(&r.alpha);
        self.depth.extend_from_slice(&r.depth);
        self.cost.extend_from_slice(&r.cost);
    }
}

/// A block's cached product in `slot`, or `build` it and keep it there while the cache's
/// `bytes` stay within `limit` (beyond it the product is built, used and dropped).
fn keep<T>(
    slot: &mut Option<Arc<T>>,
    bytes: &mut u64,
    limit: u64,
    size: impl Fn(&T) -> u64,
    build: impl FnOnce() -> T,
) -> Arc<T> {
    if let Some(t) = slot {
        return t.clone();
    }
    let t = Arc::new(build());
    if *bytes + size(&t) <= limit {
        *bytes += size(&t);
        *slot = Some(t.clone());
    }
    t
}

/// Buckets with more objects than this use the BSP's object lists.
const LIST_MIN: usize = 8;

/// Attach block `j`'s bucket to its BSP leaves (ids: surfaces, and cuts with `CUT_ID`).
fn attach_objects(
    t: &Bsp,
    v: &PreparedVolume,
    ps: &PreparedScene,
    b: &Buckets,
    j: usize,
) -> LeafLists {
    let entry = |id: u32, bounds: &Aabb| {
        let p = padded(bounds);
        let lo = (p.min - v.info.origin) * v.inv_spacing;
        let hi = (p.max - v.info.origin) * v.inv_spacing;
        let inside = p.min.cmpge(v.bounds.min).all() && p.max.cmple(v.bounds.max).all();
        (id, [lo.x, lo.y, hi.x, hi.y], inside)
    };
    let objects: Vec<(u32, [f32; 4], bool)> = b.surfaces[j]
        .iter()
        .map(|&i| entry(i, &ps.surfaces[i as usize].bounds))
        .chain(
            b.cuts[j]
                .iter()
                .map(|&i| entry(i | CUT_ID, &ps.cuts[i as usize].bounds)),
        )
        .collect();
    t.attach(&objects, v.info.dims)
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

/// The screen regions of block `j`: its volume slab (region V) and its bucket's objects
/// (region G), overlapping in region H; everything else is E and never scanned.
fn footprint(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    plan: &BlockPlan,
    b: &Buckets,
    j: usize,
    view: &View,
) -> Regions {
    let (zlo, zhi) = plan.world_slab(j, vol);
    let clip = |bx: Aabb| {
        let mut c = bx;
        c.min.z = c.min.z.max(zlo);
        c.max.z = c.max.z.min(zhi);
        c
    };
    let vf = match vol {
        Some(v) => Footprint::of_box(view, &padded(&clip(v.bounds))),
        None => Footprint::empty(view.height),
    };
    let mut f = vf.clone();
    let geo = b.surfaces[j]
        .iter()
        .map(|&i| ps.surfaces[i as usize].bounds)
        .chain(b.cuts[j].iter().map(|&i| ps.cuts[i as usize].bounds))
        .fold(Aabb::EMPTY, |acc, x| acc.union(&padded(&x)));
    let geo = if geo.is_empty() {
        Footprint::empty(view.height)
    } else {
        Footprint::of_box(view, &clip(geo))
    };
    f.union(&geo);
    Regions {
        all: f,
        geo,
        vol: vf,
    }
}

/// A block's screen regions: everything it may touch, the part where its volume slab
/// may be (V ∪ H) and the part where its bucket's objects may be (G ∪ H).
struct Regions {
    all: Footprint,
    geo: Footprint,
    vol: Footprint,
}

#[inline]
fn within(f: &Footprint, x: u32, y: u32) -> bool {
    let (a, b) = f.spans[y as usize];
    x >= a && x < b
}

/// Hybrid_Scanning: advance every live ray of the pass's pixels in the block's
/// footprint, rows in parallel; a ray's result does not depend on which thread traced it.
fn hybrid_scanning(
    blk: &BlockCtx,
    fp: &Regions,
    view: &View,
    pattern: &Pattern,
    rows: &mut [ZRow],
) -> Counters {
    let _s = info_span!("hybrid_scanning", block = blk.j).entered();
    let per = pattern.count();
    let bucket = bucket_of(blk);
    // Only the rows the footprint covers, in small pieces: a block's footprint is often
    // a narrow band of the pass, and rayon's even halves would leave one thread alone
    // with it.
    let spans = &fp.all.spans;
    let live = |r: &ZRow| {
        let (a, b) = spans[r.y as usize];
        a < b
    };
    let lo = rows.iter().position(live).unwrap_or(rows.len());
    let hi = rows.iter().rposition(live).map_or(lo, |i| i + 1);
    rows[lo..hi]
        .par_iter_mut()
        .with_max_len(2)
        .map_init(Scratch::default, |scratch, row| {
            let mut c = Counters::default();
            let y = row.y;
            let (x0, x1) = fp.all.spans[y as usize];
            let first = row.xs.partition_point(|&x| x < x0);
            for i in first..row.xs.len() {
                let x = row.xs[i];
                if x >= x1 {
                    break;
                }
                let cur = &mut row.cur[i * per..(i + 1) * per];
                scan_pixel(blk, fp, bucket, view, pattern, x, y, cur, scratch, &mut c);
            }
            c
        })
        .reduce(Counters::default, |a, b| a + b)
}

/// A block's bucket as the trace's idle test reads it: masks of its surfaces and
/// cutting objects (the first 64), and whether it holds more.
fn bucket_of(blk: &BlockCtx) -> (u64, u64, bool) {
    let mask = |ids: &[u32]| {
        ids.iter()
            .fold(0u64, |m, &i| m | if i < 64 { 1 << i } else { 0 })
    };
    let overflow = blk.surfaces.iter().chain(blk.cuts).any(|&i| i >= 64);
    (mask(blk.surfaces), mask(blk.cuts), overflow)
}

/// Advance the rays of pixel `(x, y)` (its cursors `cur`) through block `blk`, the pixel
/// lying in the block's footprint `fp`: each live ray the block can change.
#[allow(clippy::too_many_arguments)]
#[inline]
fn scan_pixel(
    blk: &BlockCtx,
    fp: &Regions,
    bucket: (u64, u64, bool),
    view: &View,
    pattern: &Pattern,
    x: u32,
    y: u32,
    cur: &mut [Cursor],
    scratch: &mut Scratch,
    c: &mut Counters,
) {
    let ps = blk.ps;
    // Region G or H: the bucket's objects may be entered here; region V: only volume,
    // so the cheaper path that never looks at objects.
    let in_geo = within(&fp.geo, x, y);
    let objects = if in_geo { bucket } else { (0, 0, false) };
    let in_vol = within(&fp.vol, x, y);
    for (k, cur) in cur.iter_mut().enumerate() {
        if cur.entry.done || cur.idle_in(blk.slab, objects, ps.step) {
            continue;
        }
        match (in_geo, in_vol) {
            (true, true) => c.region_h += 1,
            (true, false) => c.region_g += 1,
            (false, _) => c.region_v += 1,
        }
        let ray = *cur.ray.get_or_insert_with(|| pattern.ray(view, x, y, k));
        let before = *c;
        advance(blk, &ray, cur, in_geo, scratch, c);
        cur.work = cur.work.saturating_add(work_units(&before, c));
    }
}

/// The price of what one pixel did in one block, in work units: the cost map the farm
/// balances its regions with. The weights are the relative times the sample loop,
/// skipped runs, bounds checks and surface tests take on this code (measured with the
/// scan benchmark); only their ratios matter.
fn work_units(before: &Counters, after: &Counters) -> u32 {
    let d = |a: u64, b: u64| (b - a) as u32;
    8 + 4 * d(before.volume_samples, after.volume_samples)
        + d(before.samples_skipped, after.samples_skipped) / 4
        + 2 * d(before.object_checks, after.object_checks)
        + 8 * d(before.geometry_tests, after.geometry_tests)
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

/// What a slave needs to render one region: the volume slices (of the scalar volume and,
/// if there is one, the label volume: the same indices) and the scene's objects.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RegionNeeds {
    /// Slice indices, ascending.
    pub slices: Vec<usize>,
    /// Indices into `scene.objects` whose bounds are seen from the region.
    pub objects: Vec<usize>,
}

/// For each region, the data [`Renderer::render_region`] with `options` will read: the
/// windows of the blocks whose footprint meets the region, and the objects whose bounds'
/// footprint meets it. The master ships exactly this (minus what a slave holds), so a
/// slave never sees data outside its part of the image.
pub fn region_needs(
    scene: &Scene,
    view: &View,
    regions: &[Region],
    options: &ScanOptions,
) -> Result<Vec<RegionNeeds>, RenderError> {
    check_target(scene, view, regions)?;
    let view = view_in_grid_frame(scene, view);
    needs_in_grid_frame(
        &in_grid_frame(scene, &mut Moved::default()),
        &view,
        regions,
        options,
    )
}

/// [`region_needs`] of a scene and view already in the frame the renderer traces in.
fn needs_in_grid_frame(
    scene: &Scene,
    view: &View,
    regions: &[Region],
    options: &ScanOptions,
) -> Result<Vec<RegionNeeds>, RenderError> {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let ps = PreparedScene::new(scene);
    let vol = volume_key(scene, ps.step)
        .and_then(|k| PreparedVolume::new(scene, &ps.materials, ps.step, k));
    let vol = vol.as_ref();
    let sp = scan_plan(options, scene, vol, w, h, true)?;
    let plan = &sp.plan;
    let buckets = Buckets::new(&ps, plan, vol, view.eye);
    let footprints: Vec<Regions> = (0..plan.len())
        .map(|j| footprint(&ps, vol, plan, &buckets, j, view))
        .collect();
    let objects: Vec<Footprint> = scene
        .objects
        .iter()
        .map(|o| Footprint::of_box(view, &padded(&o.object.bounds())))
        .collect();
    Ok(regions
        .iter()
        .map(|r| {
            // Adaptive oversampling and interleaving also trace an apron around it.
            let r = &traced_region(&scene.settings, *r);
            let mut slices = Vec::new();
            if let Some(v) = vol {
                let nz = v.info.dims[2];
                let mut seen = vec![false; nz];
                for (j, f) in footprints.iter().enumerate() {
                    if f.vol.meets(r) {
                        let (z0, z1) = plan.window(j, nz);
                        seen[z0..=z1].iter_mut().for_each(|s| *s = true);
                    }
                }
                slices = (0..nz).filter(|&z| seen[z]).collect();
            }
            RegionNeeds {
                slices,
                objects: (0..objects.len())
                    .filter(|&i| objects[i].meets(r))
                    .collect(),
            }
        })
        .collect())
}
