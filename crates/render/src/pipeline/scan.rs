//! Scan_Data: the frame's blocks in loading order, each block's parts (window, packs,
//! BSP, buckets) and the pixel loop over its footprint, rows in parallel, each pixel's
//! cursor resumed where the last block left it.

use super::*;
use std::sync::atomic::{AtomicBool, Ordering};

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
    /// Set by another thread to abandon the frame (`Renderer::set_cancel`).
    pub cancel: Option<&'a AtomicBool>,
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
                cancel: self.cancel,
            },
            scan,
            stats,
        )
    }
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
    /// The frame's cancellation flag, checked per row (in core) or per block (streamed).
    pub cancel: Option<&'a AtomicBool>,
}

/// True once `cancel` is set: the scan stops taking rows and blocks.
fn cancelled(cancel: Option<&AtomicBool>) -> bool {
    cancel.is_some_and(|c| c.load(Ordering::Relaxed))
}

/// One image row of a pass's z-buffer: the traced pixels' columns and their rays'
/// cursors (`per` consecutive cursors per pixel).
pub(super) struct ZRow {
    pub(super) y: u32,
    pub(super) xs: Vec<u32>,
    pub(super) cur: Vec<Cursor>,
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
    let Cached {
        full,
        blocks,
        cancel,
    } = cache;
    stats.stage("scan_data", StageState::Ran);
    let hybrid = hybrid_box(ps, vol, stats);
    let plan = &sp.plan;
    let nz = vol.map_or(1, |v| v.info.dims[2]);
    let eye_qz = vol.map_or(0.0, |v| {
        (view.order_eye().z - v.info.origin.z) / v.info.spacing.z
    });
    let order = {
        let _s = info_span!("loading_direction").entered();
        let (order, dir) = loading_order(plan, eye_qz, nz);
        stats.stage("loading_direction", StageState::Ran);
        stats.loading_direction = dir.to_owned();
        order
    };
    let (buckets, footprints) = {
        let _s = info_span!("block_and_bucket_management").entered();
        let b = Buckets::new(ps, plan, vol, view.order_eye());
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
            let (per_row, c) =
                scan_pixels(&blks, view, &scan.pattern, hybrid, &rows, ps, per, cancel);
            if cancelled(cancel) {
                return Err(RenderError::Cancelled);
            }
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
                        let ray = scan.pattern.primary(view, x, row.y, k, ps.jitter, ps.step);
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
            if cancelled(cancel) {
                blocks.cursors.extend(rows.into_iter().map(|r| r.cur));
                return Err(RenderError::Cancelled);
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
            .map(|row| RowResults::of(row, ps, vol, per))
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
pub(super) struct BlockParts<'w> {
    pub(super) window: Option<&'w Window>,
    pub(super) bsp: Option<Arc<Bsp>>,
    pub(super) packed: Option<Arc<Packed>>,
    pub(super) lists: Option<LeafLists>,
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
                    let ranges = v.projected_scene();
                    let slab = (plan.planes[j], plan.planes[j + 1]);
                    Bsp::build(v, w, slab, corners, ranges)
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
fn start_ray(c: &mut Cursor, (ray, t_min): (brewster_math::Ray, f32), hybrid: Aabb) -> bool {
    if hybrid.is_empty() || hybrid.clip(&ray).is_none_or(|(_, t1)| t1 < t_min) {
        c.entry.done = true;
        false
    } else {
        c.ray = Some(ray);
        c.t_min = t_min;
        true
    }
}

/// Hybrid_Scanning pixel by pixel (in core: every block resident): each pixel's rays
/// start, go through `blks` in loading order wherever the pixel lies in the block's
/// footprint, and are resolved, in parallel over rows. Every ray takes exactly the
/// blocks, in the order and with the state, that block-by-block scanning gives it.
/// Once `cancel` is set the remaining rows are left untraced (the caller drops them).
#[allow(clippy::too_many_arguments)]
fn scan_pixels(
    blks: &[(BlockCtx, &Regions)],
    view: &View,
    pattern: &Pattern,
    hybrid: Aabb,
    rows: &[ZRow],
    ps: &PreparedScene,
    per: usize,
    cancel: Option<&AtomicBool>,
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
                if cancelled(cancel) {
                    return (r, c);
                }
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
                            start_ray(
                                cu,
                                pattern.primary(view, x, y, k, ps.jitter, ps.step),
                                hybrid,
                            );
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
                    r.push_pixel(cur, ps, blks.first().and_then(|(b, _)| b.vol));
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
pub(super) struct RowResults {
    pub(super) color: Vec<brewster_math::Vec3>,
    pub(super) alpha: Vec<f32>,
    pub(super) depth: Vec<f32>,
    pub(super) cost: Vec<u32>,
    pub(super) knots: Vec<crate::shadow::Knot>,
    pub(super) ends: Vec<u32>,
}

impl RowResults {
    /// Room for `pixels` pixels of `per` rays.
    pub(super) fn with_capacity(pixels: usize, per: usize) -> RowResults {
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
    pub(super) fn of(
        row: &mut ZRow,
        ps: &PreparedScene,
        vol: Option<&PreparedVolume>,
        per: usize,
    ) -> RowResults {
        let mut r = RowResults::with_capacity(row.xs.len(), per);
        for pixel in row.cur.chunks_mut(per.max(1)) {
            r.push_pixel(pixel, ps, vol);
        }
        // Emptied (what the cursors hold is freed), kept for the next pass.
        row.cur.clear();
        r
    }

    /// Resolve one pixel's cursors (its rays).
    fn push_pixel(
        &mut self,
        pixel: &mut [Cursor],
        ps: &PreparedScene,
        vol: Option<&PreparedVolume>,
    ) {
        let mut work = 0u32;
        for c in pixel {
            c.finish_projection(ps.blend, vol);
            self.color.push(c.entry.resolve(ps.background));
            self.alpha.push(1.0 - c.entry.transmittance);
            // (Measured from where the scene begins: the same depth as without jitter.)
            self.depth.push(c.entry.depth - c.t_min);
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
pub(super) fn keep<T>(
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

/// Advance the rays of pixel `(x, y)` (its cursors `cur`) through block `blk`, the pixel
/// lying in the block's footprint `fp`: each live ray the block can change.
#[allow(clippy::too_many_arguments)]
#[inline]
pub(super) fn scan_pixel(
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
        let ray = match cur.ray {
            Some(r) => r,
            None => {
                let (r, t_min) = pattern.primary(view, x, y, k, ps.jitter, ps.step);
                (cur.ray, cur.t_min) = (Some(r), t_min);
                r
            }
        };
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
