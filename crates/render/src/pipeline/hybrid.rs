//! Hybrid_Scanning: objects attached to blocks (buckets, or BSP leaves when many) and
//! each block's footprint on the image, where its objects and voxels can be met.

use super::*;

/// Buckets with more objects than this use the BSP's object lists.
pub(super) const LIST_MIN: usize = 8;

/// Attach block `j`'s bucket to its BSP leaves (ids: surfaces, and cuts with `CUT_ID`).
pub(super) fn attach_objects(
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
pub(super) fn hybrid_box(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    stats: &mut FrameStats,
) -> Aabb {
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
pub(super) fn footprint(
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
pub(super) struct Regions {
    pub(super) all: Footprint,
    pub(super) geo: Footprint,
    pub(super) vol: Footprint,
}

#[inline]
pub(super) fn within(f: &Footprint, x: u32, y: u32) -> bool {
    let (a, b) = f.spans[y as usize];
    x >= a && x < b
}

/// Hybrid_Scanning: advance every live ray of the pass's pixels in the block's
/// footprint, rows in parallel; a ray's result does not depend on which thread traced it.
pub(super) fn hybrid_scanning(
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
pub(super) fn bucket_of(blk: &BlockCtx) -> (u64, u64, bool) {
    let mask = |ids: &[u32]| {
        ids.iter()
            .fold(0u64, |m, &i| m | if i < 64 { 1 << i } else { 0 })
    };
    let overflow = blk.surfaces.iter().chain(blk.cuts).any(|&i| i >= 64);
    (mask(blk.surfaces), mask(blk.cuts), overflow)
}
