//! Trace (DESIGN §2): per pixel, merge the equidistant volume samples, the sorted
//! geometry intersections and the cutting objects' boundaries into one ordered list of
//! events; read the material between consecutive events; shade; composite front to back
//! into the pixel's z-buffer entry.
//!
//! Samples sit at `t = k · step` along the ray (global indices). A block owns the
//! samples whose index-space height falls in its slab, so [`advance`] can be called
//! block after block and the pixel's [`Cursor`] resumes exactly where it stopped: the
//! same operations in the same order as a single pass over a resident volume, hence
//! bit-identical images for any block thickness, loading order or pass count.
//!
//! Between two samples the classification is piecewise constant: where the samples fall
//! into different cells the boundary is placed by linear interpolation of the value
//! (trilinear) or at the midpoint (nearest, labels). Everything an interval needs is a
//! sample quantity, so an interval may straddle two blocks.
//!
//! This module holds the pixel's state ([`Cursor`]), its events and the ray's walk
//! through a block ([`advance`]); the stages of that walk are its submodules: object
//! discovery (`discover`), sample reads and empty-space skipping (`probe`), the general
//! march (`march`), the lean loop (`lean`) and its eight-wide lanes (`lanes`),
//! cutting (`cuts`), interval integration (`integrate`), shading and compositing
//! (`composite`); `roots` finds where a test along the ray stops holding.

mod composite;
mod cuts;
mod discover;
mod integrate;
mod lanes;
mod lean;
mod lean_pre;
mod march;
mod probe;
mod project;
mod roots;
mod shadow_ray;

use crate::bsp::{Bsp, CornerMask, LeafLists, CUT_ID};
use crate::lattice::Corners8;
use crate::prepare::{LightShadow, PreparedLight};
use crate::prepare::{PreparedScene, PreparedVolume};
use crate::sample::{HalfPairs, Packed};
use crate::shade::{light_lanes, light_x4, Lighting};
use crate::shade::{normal_from_gradient, normals_from_gradients, normals_x4};
use crate::shade::{shade, shade_lanes, shade_x4, Vec3x4};
use crate::slabs::{BlockPlan, Slab};
use crate::stats::Counters;
use crate::window::Window;
use crate::zbuffer::Entry;
use brewster_geometry::SurfaceHit;
use brewster_math::{exp, exp_lanes, Aabb, BVec4A, Ray, Vec2, Vec3, Vec3A, Vec4};
use brewster_scene::MaterialId;
use composite::visibility;
use roots::last_inside_near;
use shadow_ray::exact_transmittance;

/// Samples the lean loop takes, shades and composites together. The loop is bound by
/// the latency of its chain (voxel reads, blend, normal, shading, opacity), not by its
/// instructions: eight samples, two four-wide registers' worth, give the processor more
/// independent work to overlap than four (measured: docs/performance.md).
const LANES: usize = 8;

/// The lean loop's lanes in four-wide registers.
const QUADS: usize = LANES / 4;

/// A surface crossing with what the trace needs to composite it.
#[derive(Clone, Copy, Debug)]
struct Hit {
    t: f32,
    normal: Vec3,
    uv: Vec2,
    material: MaterialId,
    /// The cut bit of the object, if it is a visible cutting object.
    own: u64,
    /// Object index and crossing index: the tie-break that makes the order of equal-`t`
    /// hits independent of when they were found.
    obj: u32,
    sub: u32,
}

/// A cutting object's boundary along the ray.
#[derive(Clone, Copy, Debug)]
struct CutEvent {
    t: f32,
    bit: u64,
    enter: bool,
}

impl CutEvent {
    /// The cut mask after this boundary, from the mask before it.
    #[inline]
    fn apply(&self, mask: u64) -> u64 {
        if self.enter {
            mask | self.bit
        } else {
            mask & !self.bit
        }
    }
}

/// One volume sample.
#[derive(Clone, Copy, Debug)]
struct Sample {
    t: f32,
    /// Index-space position (to read the value later when the BSP skipped it).
    q: Vec3,
    /// The reconstructed value; valid once `valued`.
    value: f32,
    valued: bool,
    cell: u32,
    /// Shaded colour for the sample's own cell, once computed.
    color: Option<Vec3>,
    /// Unit normal from the gradient (only for visible, lit materials; `None` where the
    /// field is flat).
    normal: Option<Vec3>,
    /// Boundary-emphasis opacity factor (only for visible materials, when asked for).
    emph: Option<f32>,
    /// A transfer function's extinction and colour at this sample (visible samples of a
    /// transfer-function volume read at the samples, not pre-integrated).
    tf: Option<(f32, Vec3)>,
    /// The lights' effect at this sample, once worked out (pre-integrated slabs).
    light: Option<Lighting>,
    /// The index-space gradient its normal came from (visible, lit samples): a
    /// pre-integrated slab lights its middle with the mean of its ends' gradients.
    grad: Option<Vec3>,
}

impl Sample {
    /// A sample at `t` (index-space `q`) in `cell` with nothing worked out yet: its value
    /// if read (`None` where empty space was skipped), no colour, normal, emphasis or
    /// transfer-function values.
    #[inline(always)]
    fn bare(t: f32, q: Vec3, value: Option<f32>, cell: u32) -> Sample {
        Sample {
            t,
            q,
            value: value.unwrap_or(0.0),
            valued: value.is_some(),
            cell,
            color: None,
            normal: None,
            emph: None,
            tf: None,
            light: None,
            grad: None,
        }
    }
}

/// A pixel's resumable ray state: its z-buffer entry and where its trace stands.
#[derive(Clone, Debug, Default)]
pub(crate) struct Cursor {
    /// Colour, transmittance, depth, done.
    pub entry: Entry,
    started: bool,
    prev: Option<Sample>,
    /// Next sample index and the last one inside the volume box.
    k_next: f32,
    k_end: f32,
    hits: Vec<Hit>,
    hi: usize,
    cuts: Vec<CutEvent>,
    ci: usize,
    mask: u64,
    /// Index-space height of the ray origin and its rate along the ray: where the next
    /// sample lies, without rebuilding the ray.
    qz0: f32,
    dqz: f32,
    /// Objects (by index, the first 64) and cutting objects already settled for this ray:
    /// tested, or known never to be met.
    settled_surfaces: u64,
    settled_cuts: u64,
    /// Work units spent on this pixel so far (its entry in the cost map).
    pub work: u32,
    /// Shadow_Calculation's probe: transmittance at the depth bins filled so far
    /// (empty until the ray first composites something).
    pub deep: Vec<f32>,
    /// The pixel's ray, made once (every block of every pass reuses it).
    pub ray: Option<Ray>,
    /// Where along the ray the scene begins: 0, or with jittered sampling the distance
    /// its origin was moved back ([`crate::sampling::Pattern::primary`]). Nothing before
    /// it is seen, and depths are measured from it.
    pub t_min: f32,
    /// A projection's value so far (MIP, MinIP, average; [`Self::finish_projection`]).
    proj: project::Projection,
}

impl Cursor {
    /// Back to a fresh cursor, keeping its lists' allocations (a cursor reused from
    /// pixel to pixel).
    pub fn reset(&mut self) {
        let mut hits = std::mem::take(&mut self.hits);
        let mut cuts = std::mem::take(&mut self.cuts);
        let mut deep = std::mem::take(&mut self.deep);
        hits.clear();
        cuts.clear();
        deep.clear();
        *self = Cursor {
            hits,
            cuts,
            deep,
            ..Cursor::default()
        };
    }

    /// True when block `j` cannot change this pixel: its bucket holds no object, every
    /// known crossing has been composited, and the next sample lies in another block.
    #[inline]
    pub fn idle_in(&self, slab: Slab, bucket: (u64, u64, bool), step: f32) -> bool {
        let (surfaces, cuts, overflow) = bucket;
        self.started
            && !overflow
            && surfaces & !self.settled_surfaces == 0
            && cuts & !self.settled_cuts == 0
            && self.hi == self.hits.len()
            && (self.k_next > self.k_end || !slab.owns(self.qz0 + self.dqz * (self.k_next * step)))
    }
}

/// The block being scanned: its index, the plan, the resident window, its BSP tree, its
/// buckets.
pub(crate) struct BlockCtx<'a> {
    pub ps: &'a PreparedScene,
    pub vol: Option<&'a PreparedVolume>,
    pub j: usize,
    pub plan: &'a BlockPlan,
    /// Block `j`'s slab (`plan.slab(j)`, worked out once).
    pub slab: Slab,
    pub window: Option<&'a Window>,
    /// The block's packed voxels, when the volume's reconstruction allows them.
    pub packed: Option<&'a Packed>,
    pub bsp: Option<&'a Bsp>,
    /// The objects attached to the BSP's leaves (for large buckets).
    pub lists: Option<&'a LeafLists>,
    pub surfaces: &'a [u32],
    pub cuts: &'a [u32],
    /// [`PreparedScene::lean`], worked out once per block.
    pub lean: bool,
    /// [`crate::shade::directional`] of the scene's lights (the lean loop shades in four-wide
    /// registers), worked out once per block.
    pub directional: bool,
}

/// Per-thread buffers reused from ray to ray.
#[derive(Default)]
pub(crate) struct Scratch {
    tmp: Vec<SurfaceHit>,
    intervals: Vec<(f32, f32)>,
    candidates: Vec<u32>,
    cuts: Vec<u32>,
    crossings: Vec<(f32, u32)>,
    /// The ray that will read the traced ray's voxels next, from the same origin, as the
    /// difference of its direction from the traced ray's (world space): the pixel loop's
    /// same pixel one row on. Where it is known, the voxels that ray reads at each
    /// distance are prefetched as the traced ray reads its own ([`prefetch_next_row`]).
    pub next_row: Option<Vec3>,
}

/// How far apart (voxels) the next row's ray must be for its voxels to be prefetched:
/// nearer, most of its cache lines are the traced ray's own, and the prefetch only costs.
const NEXT_ROW_APART: f32 = 0.75;

/// Ask for the packed voxels that ray `next_row` (index space: origin, direction) reads
/// at distance `t`, where that lies in `slab`. The pixel loop goes row by row, and one row
/// first touches about half the cache lines it reads, which come from beyond the L2
/// cache; the next row's ray reads the same distances a voxel or so away, so each line is
/// asked for a row (some 100 µs) before it is read (see [`NEXT_ROW_APART`] for where
/// that pays). A prefetch reads nothing, so the image does not change.
#[inline(always)]
fn prefetch_next_row(
    vol: &PreparedVolume,
    p: &Packed,
    slab: Slab,
    next_row: Option<(Vec3A, Vec3A)>,
    t: f32,
) {
    if let Some((q0, dq)) = next_row {
        let q = q0 + dq * t;
        if slab.contains(q.z) {
            let (base, _, _) = vol.lattice.corner_ij(q, p.z0);
            vol.prefetch_corner(p, base);
        }
    }
}

/// Advance the pixel's ray through block `blk.j`; `in_geo` says the pixel lies where the
/// block's objects may be (otherwise they are not looked at).
pub(crate) fn advance(
    blk: &BlockCtx,
    ray: &Ray,
    cur: &mut Cursor,
    in_geo: bool,
    scratch: &mut Scratch,
    counters: &mut Counters,
) {
    advance_to(blk, ray, f32::INFINITY, cur, in_geo, scratch, counters)
}

/// [`advance`] for a ray that ends at `t_max` (a shadow ray towards a point light).
pub(crate) fn advance_to(
    blk: &BlockCtx,
    ray: &Ray,
    t_max: f32,
    cur: &mut Cursor,
    in_geo: bool,
    scratch: &mut Scratch,
    counters: &mut Counters,
) {
    let (ps, vol) = (blk.ps, blk.vol);
    let (q0, dq) = match vol {
        Some(v) => (
            (ray.origin - v.info.origin) * v.inv_spacing,
            ray.dir * v.inv_spacing,
        ),
        None => (Vec3::ZERO, Vec3::ZERO),
    };
    if !cur.started {
        cur.started = true;
        counters.rays += 1;
        (cur.qz0, cur.dqz) = (q0.z, dq.z);
        cur.k_next = 1.0;
        cur.k_end = 0.0;
        if let Some(v) = vol {
            if let Some((ta, tb)) = v.bounds.clip(ray) {
                let tb = tb.min(t_max);
                let k0 = (ta.max(cur.t_min) / ps.step).ceil();
                let k1 = (tb / ps.step).floor();
                if tb >= 0.0 && k1 >= k0 {
                    (cur.k_next, cur.k_end) = (k0, k1);
                }
            }
        }
    }
    // (Only where the next row's ray is most of a voxel away at this block's first
    // sample: nearer, it reads mostly the lines this ray reads, which are then cached.)
    let next_row = match (vol, scratch.next_row) {
        (Some(v), Some(d)) => {
            let d = d * v.inv_spacing;
            let t = cur.k_next * ps.step;
            ((d * t).length_squared() >= NEXT_ROW_APART * NEXT_ROW_APART)
                .then(|| (Vec3A::from(q0), Vec3A::from(dq + d)))
        }
        _ => None,
    };
    let mut tr = Tracer {
        ps,
        vol,
        blk,
        ray,
        cur,
        counters,
        q0,
        dq,
        next_row,
        t_max,
    };
    if in_geo {
        tr.discover(scratch);
    }
    tr.run(&mut scratch.crossings);
    if cur.entry.done {
        counters.ended += 1;
    }
}

/// Everything one ray's trace reads and writes in one block.
struct Tracer<'a> {
    ps: &'a PreparedScene,
    vol: Option<&'a PreparedVolume>,
    blk: &'a BlockCtx<'a>,
    ray: &'a Ray,
    cur: &'a mut Cursor,
    counters: &'a mut Counters,
    /// Index-space ray origin and direction.
    q0: Vec3,
    dq: Vec3,
    /// The ray that reads these voxels next, in index space ([`Scratch::next_row`]).
    next_row: Option<(Vec3A, Vec3A)>,
    /// Where the ray ends.
    t_max: f32,
}

impl Tracer<'_> {
    /// The block owning ray parameter `t` (the same arithmetic as sample placement, so
    /// it is monotone along the ray).
    #[inline]
    fn owner(&self, t: f32) -> usize {
        self.blk.plan.owner(self.q0.z + self.dq.z * t)
    }

    /// True when block `b` comes no later than the current one along this ray.
    #[inline]
    fn reached(&self, b: usize) -> bool {
        if self.dq.z >= 0.0 {
            b <= self.blk.j
        } else {
            b >= self.blk.j
        }
    }

    #[inline]
    fn done(&self) -> bool {
        self.cur.entry.transmittance < self.ps.min_transmittance
    }

    /// Cut mask in force at the current position.
    #[inline]
    fn mask(&self) -> u64 {
        self.cur.mask
    }

    #[inline]
    fn next_cut_change(&self) -> f32 {
        self.cur
            .cuts
            .get(self.cur.ci)
            .map_or(f32::INFINITY, |e| e.t)
    }

    /// Apply every cut boundary at or before `t`.
    #[inline]
    fn cuts_to(&mut self, t: f32) {
        while let Some(e) = self.cur.cuts.get(self.cur.ci) {
            if e.t > t {
                break;
            }
            self.cur.mask = e.apply(self.cur.mask);
            self.cur.ci += 1;
        }
    }

    fn run(&mut self, crossings: &mut Vec<(f32, u32)>) {
        let step = self.ps.step;
        if self.ps.blend != brewster_scene::Blend::Composite {
            self.project();
        }
        while !self.done() && self.cur.k_next <= self.cur.k_end {
            let t = self.cur.k_next * step;
            let q = self.q0 + self.dq * t;
            if !self.blk.slab.owns(q.z) {
                let owner = self.blk.plan.owner(q.z);
                debug_assert!(
                    !self.reached(owner),
                    "sample k={} at qz={} belongs to block {owner}, already passed (now {})",
                    self.cur.k_next,
                    q.z,
                    self.blk.j
                );
                // The next sample lies in a later block: read this block's last value now,
                // while its slices are resident, in case the next interval needs it.
                if let Some(mut p) = self.cur.prev.take() {
                    self.ensure_value(&mut p);
                    self.cur.prev = Some(p);
                }
                break;
            }
            if self.skip_cut_away(t) {
                continue;
            }
            if let Some(cell) = self.empty_cell(q) {
                if self.cur.prev.is_none_or(|p| p.cell == cell) {
                    self.skip_empty_run(cell, step);
                    continue;
                }
            }
            let s = match self.cur.prev.take() {
                None => {
                    // Surfaces in front of the first sample come first; an opaque one
                    // ends the ray before any voxel is read.
                    self.hits_before(t, true);
                    if self.done() {
                        break;
                    }
                    self.sample(t, q)
                }
                Some(mut a) => {
                    let mut s = self.sample(t, q);
                    if a.cell != s.cell {
                        self.ensure_value(&mut a);
                        self.ensure_value(&mut s);
                    }
                    self.integrate(&mut a, &mut s, crossings);
                    s
                }
            };
            self.cur.k_next += 1.0;
            let mut a = s;
            self.march(&mut a, crossings);
            self.cur.prev = Some(a);
        }
        if self.done() {
            self.cur.entry.done = true;
            return;
        }
        if self.cur.k_next > self.cur.k_end {
            // No samples ahead: surfaces up to the end of this block.
            self.hits_before(f32::INFINITY, false);
        } else if self.cur.prev.is_none() {
            // Samples ahead in a later block: surfaces before the first of them.
            self.hits_before(self.cur.k_next * step, false);
        }
        if self.done() || self.finished() {
            self.cur.entry.done = true;
        }
    }

    /// No samples ahead, every object settled, every crossing composited: nothing can
    /// change this pixel any more.
    #[inline]
    fn finished(&self) -> bool {
        self.cur.k_next > self.cur.k_end
            && !self.ps.many_objects
            && self.cur.settled_surfaces & self.ps.all_surfaces == self.ps.all_surfaces
            && self.cur.settled_cuts & self.ps.all_cuts == self.ps.all_cuts
            && self.cur.hi == self.cur.hits.len()
    }

    /// Composite the surface crossings before `t_lim` (in order). `all_known` says the
    /// limit lies in this block; otherwise only crossings this block owns are taken.
    fn hits_before(&mut self, t_lim: f32, all_known: bool) {
        while let Some(h) = self.cur.hits.get(self.cur.hi).copied() {
            if h.t >= t_lim || self.done() || (!all_known && !self.reached(self.owner(h.t))) {
                break;
            }
            self.surface(h);
            self.cur.hi += 1;
        }
    }

    fn surface(&mut self, h: Hit) {
        self.cuts_to(h.t);
        if !self.ps.allowed(h.material, self.mask(), h.own) {
            return;
        }
        let alpha = self.ps.materials[h.material as usize].surface_alpha;
        if alpha <= 0.0 {
            return;
        }
        let n = if h.normal.dot(self.ray.dir) > 0.0 {
            -h.normal
        } else {
            h.normal
        };
        let col = self.shade_at(h.material, None, Some(n), h.t, Some(h.uv), false);
        self.record(h.t, h.t, 0.0);
        self.cur.entry.surface(col, alpha, h.t);
    }

    /// The next surface crossing's distance (∞ when none is known).
    #[inline]
    fn next_hit(&self) -> f32 {
        self.cur
            .hits
            .get(self.cur.hi)
            .map_or(f32::INFINITY, |h| h.t)
    }

    /// Take sample `last` after skipping those from the next one up to it.
    fn land(&mut self, last: f32) -> Sample {
        self.counters.samples_skipped += (last - self.cur.k_next) as u64;
        let t = last * self.ps.step;
        let s = self.sample(t, self.q0 + self.dq * t);
        self.cur.k_next = last + 1.0;
        s
    }
}
