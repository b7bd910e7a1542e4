//! The memory plan: how many slices a block holds, which blocks stay resident and
//! packed, from the volume, the budget and the frame's passes.

use super::*;

/// How a frame is cut into blocks and passes.
pub(crate) struct ScanPlan {
    pub(super) plan: BlockPlan,
    pub(super) in_core: bool,
    pub(super) rows_per_pass: u32,
    pub(super) bsp: bool,
    /// The lean sample loop may run (where the scene allows it).
    pub(super) lean: bool,
    /// Blocks carry packed voxels (when the reconstruction allows them and the memory
    /// budget leaves room for them).
    pub(super) pack: bool,
}

/// Choose block thickness and pass rows from the memory budget. A `part` (a slave's
/// region) never keeps the whole volume resident: its blocks are read one by one, and
/// only those its region needs.
pub(super) fn scan_plan(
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
