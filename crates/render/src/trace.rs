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

use crate::blocks::{BlockPlan, Slab, Window};
use crate::bsp::{Bsp, CornerMask, LeafLists, CUT_ID};
use crate::prepare::{LightShadow, PreparedLight};
use crate::prepare::{PreparedScene, PreparedVolume};
use crate::sample::{Corners8, HalfPairs, Packed};
use crate::shade::{normal_from_gradient, normals_from_gradients, normals_x4};
use crate::shade::{shade, shade_lanes, shade_x4, Vec3x4};
use crate::stats::Counters;
use crate::zbuffer::Entry;
use brewster_geometry::SurfaceHit;
use brewster_math::{exp, exp_lanes, Aabb, BVec4A, Ray, Vec2, Vec3, Vec3A, Vec4};
use brewster_scene::MaterialId;

/// Samples the lean loop takes, shades and composites together. The loop is bound by
/// the latency of its chain (voxel reads, blend, normal, shading, opacity), not by its
/// instructions: eight samples, two four-wide registers' worth, give the processor more
/// independent work to overlap than four (8 % faster on one core; 12 and 16 are not).
const LANES: usize = 8;
/// The lean loop's lanes in four-wide registers.
const QUADS: usize = LANES / 4;

/// What the lean loop's gathering reads, copied out of the tracer so that it sits in
/// registers: the ray in index space, where its samples may go, the cell they must stay in.
/// `FAST`: the run is in the lean loop's x86-64-v3 copy ([`crate::isa::fast`]), which
/// vouches for AVX2, FMA and F16C.
#[derive(Clone, Copy)]
struct Run<'a, const FAST: bool> {
    vol: &'a PreparedVolume,
    p: &'a Packed,
    w: &'a Window,
    /// The ray in index space and where its samples may go.
    stride: Stride,
    /// The ray that reads these voxels next ([`Scratch::next_row`]) in index space,
    /// as the stride's `q0` and `dq` are.
    next_row: Option<(Vec3A, Vec3A)>,
    bsp: Option<&'a Bsp>,
    dims: [usize; 3],
    cell: u32,
    /// For values without a label volume, the cell's edges (`Classification::bounds`).
    bounds: Option<(Option<f32>, Option<f32>)>,
    /// The block's voxels where they are blended pairwise ([`PreparedVolume::half_pairs`]).
    pairs: Option<HalfPairs<'a>>,
}

impl<const FAST: bool> Run<'_, FAST> {
    /// Whether value `v` at `q` falls into the run's cell: for plain values the cell's two
    /// edges, exactly `cell_at`'s count of edges at or below `v`.
    #[inline(always)]
    fn in_cell(&self, q: Vec3A, v: f32) -> bool {
        match self.bounds {
            // (`!(e <= v)`: above the upper edge, or NaN as `cell_at` counts it)
            Some((lo, hi)) => {
                lo.is_none_or(|e| e <= v)
                    && hi.is_none_or(|e| {
                        matches!(e.partial_cmp(&v), Some(std::cmp::Ordering::Greater) | None)
                    })
            }
            None => self.vol.cell_at(self.w, q.into(), v) == self.cell,
        }
    }

    /// The index-space position at ray distance `t`, as the gathering works it out.
    #[inline(always)]
    fn at(&self, t: f32) -> Vec3A {
        self.stride.q0 + self.stride.dq * t
    }

    /// Samples `k .. k + 8` side by side ([`Lanes`]): their times, positions and lower
    /// corners, and how many of them, from the first, the run may take before their
    /// values are read — those before the block's last sample, the ray's end and
    /// `stop`, in the block's slab and outside empty space: the tests [`Self::gather`]
    /// and [`Self::skim`] make first.
    #[inline(always)]
    fn lanes(&self, k: f32) -> Lanes {
        let (t, q, inside) = steps8::<FAST>(k, &self.stride);
        let c = self.vol.lattice.corners8::<FAST>(&q, self.p.z0);
        // (A `match`, not `map_or`, which the compiler left as a call.)
        let empty = match self.bsp {
            Some(b) => b.empty_corners8(&c.ijk[0], &c.ijk[1]),
            None => 0,
        };
        Lanes {
            t,
            q,
            ok: (!(inside & !empty)).trailing_zeros() as usize,
            c,
        }
    }

    /// Up to LANES samples from index `k` on into `b`, stopping at the first one the
    /// general loop would not take here (past the block, the ray's end or `stop`, in
    /// empty space, in another cell); returns how many.
    #[inline(always)]
    fn gather(&self, k: f32, b: &mut Batch) -> usize {
        // (The voxels' storage is chosen here once, not in each sample's blend.)
        match self.pairs {
            Some(h) => self.gather_with(k, b, &PairBlend(h)),
            None => self.gather_with(k, b, &CornerBlend(self.vol, self.p)),
        }
    }

    /// [`Self::gather`] with `blend`, [`PreparedVolume::blend_corner`] for this block.
    #[inline(always)]
    fn gather_with(&self, k: f32, b: &mut Batch, blend: &impl Blend) -> usize {
        let l = self.lanes(k);
        b.next = None;
        // (All eight times at once, which the batch's 8-wide arithmetic reads back: lane
        // by lane, the stores could not be forwarded to that load. Lanes past the last
        // sample taken are not used.)
        b.t = l.t;
        // Every lane the run may take is blended, then their cells are tested together
        // (a lane past the first of another cell is read in vain, which happens once a
        // run).
        let m = l.ok.min(LANES);
        for n in 0..m {
            // (Every other sample: at steps under a voxel, neighbouring samples' voxels
            // share most of their cache lines; 2–4 % faster than every sample.)
            if n % 2 == 0 {
                prefetch_next_row(self.vol, self.p, self.stride.slab, self.next_row, l.t[n]);
            }
            debug_assert!(self
                .bsp
                .is_none_or(|b| b.empty_at(l.q[0][n], l.q[1][n], self.dims).is_none()));
            b.r[n] = blend.blend(l.c.base(n), l.c.f(n));
        }
        let n = (!self.in_cell8(&l, &b.r, m)).trailing_zeros() as usize;
        if n < m {
            b.next = Some((l.t[n], b.r[n]));
        }
        n.min(m)
    }

    /// As bits (lane `l` in bit `l`), which of the first `m` lanes' blends `r` fall into
    /// the run's cell ([`Self::in_cell`] lane by lane; 8-wide where the cell is two edges
    /// and the build has AVX2). Bits from `m` on are unset.
    #[inline(always)]
    fn in_cell8(&self, l: &Lanes, r: &[Vec4; LANES], m: usize) -> u32 {
        let first = (1u32 << m) - 1;
        #[cfg(target_arch = "x86_64")]
        if let (true, Some((lo, hi))) = (FAST, self.bounds) {
            let v: [f32; LANES] = std::array::from_fn(|i| r[i].x);
            // SAFETY: the x86-64-v3 copy runs where the processor has AVX2.
            return unsafe { in_edges8_avx2(&v, lo, hi) } & first;
        }
        let mut bits = 0;
        for (n, r) in r.iter().enumerate().take(m) {
            if !self.in_cell(l.at(n), r.x) {
                break;
            }
            bits |= 1 << n;
        }
        bits
    }

    /// The samples from `k` on that stay in the run's invisible cell, as
    /// [`Self::gather`] finds them, where `mask` marks the corners whose voxels all lie
    /// in the cell: a sample at a marked corner is in the cell without its voxels being
    /// read. Returns the sample after the last one in the cell, how many were read, and
    /// the sample of another cell it stopped at, if that is why; leaves the last sample
    /// in the cell in `last` with its value if it was read. (The count leaves out the
    /// sample of another cell, which the caller counts when it takes it.)
    #[inline(always)]
    fn skim(
        &self,
        k: f32,
        mask: &CornerMask,
        last: &mut Option<(f32, Option<f32>)>,
    ) -> (f32, u64, Option<(f32, Vec4)>) {
        match self.pairs {
            Some(h) => self.skim_with(k, mask, last, &PairBlend(h)),
            None => self.skim_with(k, mask, last, &CornerBlend(self.vol, self.p)),
        }
    }

    /// [`Self::skim`] with `blend`, [`PreparedVolume::blend_corner`] for this block.
    #[inline(always)]
    fn skim_with(
        &self,
        mut k: f32,
        mask: &CornerMask,
        last: &mut Option<(f32, Option<f32>)>,
        blend: &impl Blend,
    ) -> (f32, u64, Option<(f32, Vec4)>) {
        let mut read = 0;
        loop {
            let l = self.lanes(k);
            for n in 0..l.ok {
                let (t, kn) = (l.t[n], k + n as f32);
                let [i, j, kz] = [l.c.ijk[0][n], l.c.ijk[1][n], l.c.ijk[2][n]];
                if mask.has(i, j, kz as usize, self.p.z0) {
                    *last = Some((t, None));
                } else {
                    let r = blend.blend(l.c.base(n), l.c.f(n));
                    if !self.in_cell(l.at(n), r.x) {
                        // (Counted by the caller, which takes it.)
                        return (kn, read, Some((t, r)));
                    }
                    read += 1;
                    *last = Some((t, Some(r.x)));
                }
            }
            if l.ok < 8 {
                return (k + l.ok as f32, read, None);
            }
            k += 8.0;
        }
    }
}

/// A ray's samples as a run may take them: in index space from `q0` along `dq`, `step`
/// apart, up to sample `k_end` and time `stop`, in `slab`.
#[derive(Clone, Copy, Debug)]
struct Stride {
    q0: Vec3A,
    dq: Vec3A,
    step: f32,
    k_end: f32,
    stop: f32,
    slab: Slab,
}

/// Samples `k .. k + 8` of stride `r`: their times and positions, and as bits (lane `l` in
/// bit `l`) which of them the stride allows — the same operations as one sample at a time
/// (`t = (k + l) · step`, `q0 + dq · t`, [`Slab::contains`]), in 8-wide instructions where
/// the build has AVX2.
#[inline(always)]
fn steps8<const FAST: bool>(k: f32, r: &Stride) -> ([f32; 8], [[f32; 8]; 3], u32) {
    #[cfg(target_arch = "x86_64")]
    if FAST {
        // SAFETY: the x86-64-v3 copy runs where the processor has AVX2.
        return unsafe { steps8_avx2(k, r) };
    }
    steps8_one_by_one(k, r)
}

/// [`steps8`] in AVX2's 8-wide registers.
///
/// # Safety
/// The processor has AVX2, FMA and F16C (the x86-64-v3 kernels).
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
)]
#[inline]
unsafe fn steps8_avx2(k: f32, r: &Stride) -> ([f32; 8], [[f32; 8]; 3], u32) {
    use std::arch::x86_64::*;
    let (q0, dq, step) = (r.q0.to_array(), r.dq.to_array(), r.step);
    let ((lo, hi), (k_end, stop)) = (r.slab.bounds(), (r.k_end, r.stop));
    let (mut t, mut q) = ([0.0f32; 8], [[0.0f32; 8]; 3]);
    // SAFETY: the processor has AVX2 (the caller's promise); stores are of whole arrays
    // of eight lanes.
    unsafe {
        let kn = _mm256_add_ps(
            _mm256_set1_ps(k),
            _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0),
        );
        let tv = _mm256_mul_ps(kn, _mm256_set1_ps(step));
        _mm256_storeu_ps(t.as_mut_ptr(), tv);
        // (`q0 + dq · t` with the operands in `Vec3A`'s order.)
        let at = |a: usize| {
            _mm256_add_ps(
                _mm256_set1_ps(q0[a]),
                _mm256_mul_ps(_mm256_set1_ps(dq[a]), tv),
            )
        };
        let z = at(2);
        _mm256_storeu_ps(q[0].as_mut_ptr(), at(0));
        _mm256_storeu_ps(q[1].as_mut_ptr(), at(1));
        _mm256_storeu_ps(q[2].as_mut_ptr(), z);
        // `!(kn > k_end) && !(t > stop)`: not greater, or unordered (NaN goes on, as
        // the one-by-one tests let it); then `Slab::contains`.
        let before = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_NGT_UQ>(kn, _mm256_set1_ps(k_end)),
            _mm256_cmp_ps::<_CMP_NGT_UQ>(tv, _mm256_set1_ps(stop)),
        );
        let below = _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_LT_OQ>(z, _mm256_set1_ps(hi)),
            _mm256_castsi256_ps(_mm256_set1_epi32(-i32::from(hi == f32::INFINITY))),
        );
        let in_slab = _mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_set1_ps(lo), z), below);
        let bits = _mm256_movemask_ps(_mm256_and_ps(before, in_slab)) as u32;
        (t, q, bits)
    }
}

/// As bits (lane `l` in bit `l`), which of the eight values `v` lie in the cell between
/// edges `lo` and `hi` ([`Run::in_cell`]'s tests: `e <= v` for the lower edge, false for
/// NaN, and `!(e <= v)` for the upper, true for NaN).
///
/// # Safety
/// The processor has AVX2, FMA and F16C (the x86-64-v3 kernels).
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
)]
#[inline]
unsafe fn in_edges8_avx2(v: &[f32; LANES], lo: Option<f32>, hi: Option<f32>) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: the processor has AVX2 (the caller's promise); the load is of a whole array
    // of eight lanes.
    unsafe {
        let v = _mm256_loadu_ps(v.as_ptr());
        let all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
        let above_lo = lo.map_or(all, |e| _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_set1_ps(e), v));
        let below_hi = hi.map_or(all, |e| _mm256_cmp_ps::<_CMP_NLE_UQ>(_mm256_set1_ps(e), v));
        _mm256_movemask_ps(_mm256_and_ps(above_lo, below_hi)) as u32
    }
}

/// How a run blends a sample's eight voxels at lower corner `base` and fractions `f`:
/// chosen once per run ([`Run::gather`]), so that each sample's blend does not choose
/// again. (A trait, not a closure: a closure is compiled without the x86-64-v3 copy's
/// target features, which would keep its kernels out of line.)
trait Blend {
    fn blend(&self, base: usize, f: Vec3A) -> Vec4;
}

/// Half-precision voxels blended pairwise; exist only in the x86-64-v3 copy
/// ([`PreparedVolume::half_pairs`] is asked there alone).
struct PairBlend<'a>(HalfPairs<'a>);

impl Blend for PairBlend<'_> {
    #[inline(always)]
    fn blend(&self, base: usize, f: Vec3A) -> Vec4 {
        // SAFETY: half-precision pairs are taken only in the x86-64-v3 copy
        // (`march_lean_in::<true>`), on a processor with AVX2, FMA and F16C.
        unsafe { self.0.blend(base, f) }
    }
}

/// A block's voxels as [`PreparedVolume::blend_corner`] reads them.
struct CornerBlend<'a>(&'a PreparedVolume, &'a Packed);

impl Blend for CornerBlend<'_> {
    #[inline(always)]
    fn blend(&self, base: usize, f: Vec3A) -> Vec4 {
        self.0.blend_corner(self.1, base, f)
    }
}

/// [`steps8`] one sample at a time (where the build has no AVX2, and the reference its
/// tests compare with).
fn steps8_one_by_one(k: f32, r: &Stride) -> ([f32; 8], [[f32; 8]; 3], u32) {
    let (mut t, mut q, mut bits) = ([0.0f32; 8], [[0.0f32; 8]; 3], 0);
    for l in 0..8 {
        let kn = k + l as f32;
        t[l] = kn * r.step;
        let p = r.q0 + r.dq * t[l];
        for a in 0..3 {
            q[a][l] = p[a];
        }
        let inside = !(kn > r.k_end || t[l] > r.stop) && r.slab.contains(p.z);
        bits |= u32::from(inside) << l;
    }
    (t, q, bits)
}

/// Eight consecutive samples of a run worked out side by side ([`Run::lanes`]).
struct Lanes {
    t: [f32; 8],
    /// Positions in index space, `q[axis][lane]`.
    q: [[f32; 8]; 3],
    /// How many lanes, from the first, the run may take before reading their values.
    ok: usize,
    c: Corners8,
}

impl Lanes {
    /// Lane `l`'s position.
    #[inline(always)]
    fn at(&self, l: usize) -> Vec3A {
        Vec3A::new(self.q[0][l], self.q[1][l], self.q[2][l])
    }
}

/// A batch of the lean loop's samples: their times and the packed blends their values
/// and gradients come from ([`PreparedVolume::blend`]; the value is the first lane).
#[derive(Default)]
struct Batch {
    t: [f32; LANES],
    r: [Vec4; LANES],
    /// The sample the gathering stopped at when that sample lies in another cell (and
    /// otherwise could have been taken): its time and blend.
    next: Option<(f32, Vec4)>,
}

impl Batch {
    /// Quad `h`'s four blends.
    #[inline(always)]
    fn quad(&self, h: usize) -> [Vec4; 4] {
        std::array::from_fn(|i| self.r[4 * h + i])
    }
}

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
    /// transfer-function volume).
    tf: Option<(f32, Vec3)>,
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
}

/// What a block does with an object for a ray.
enum Due {
    /// Already tested, or known never to be met.
    Settled,
    /// The ray enters its bounds in a later block.
    Later,
    /// The ray never meets its bounds.
    Never,
    /// The ray enters its bounds here: test it now.
    Now,
}

/// The bit of object `i` in a settled mask (objects past 64 are never marked).
#[inline]
fn bit(i: u32) -> u64 {
    if i < 64 {
        1u64 << i
    } else {
        0
    }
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
/// nearer, most of its cache lines are the traced ray's own. (A side view of Colin27,
/// rows 0.9–1.1 voxels apart, is 11 % faster with the prefetch; the reference scene, rows
/// half a voxel apart, was 4 % slower with it.)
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
                let k0 = (ta.max(0.0) / ps.step).ceil();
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

    /// Test the bucket's objects that this ray enters in this block (each object is
    /// tested once per ray: in the block where the ray first enters its bounds).
    fn discover(&mut self, s: &mut Scratch) {
        if !self.ps.many_objects
            && self.cur.settled_surfaces & self.ps.all_surfaces == self.ps.all_surfaces
            && self.cur.settled_cuts & self.ps.all_cuts == self.ps.all_cuts
        {
            // Every object has been tested along this ray (in an earlier block) or never
            // will be: nothing is left to find, and the lists need not be walked.
            return;
        }
        match (self.blk.bsp, self.blk.lists) {
            (Some(bsp), Some(lists)) => {
                // The BSP's object lists: only objects attached to the leaves this ray's
                // stretch of the block crosses (plus those reaching outside the volume).
                s.candidates.clear();
                if let Some((t0, t1)) = self.block_span() {
                    let (q0, dq) = ([self.q0.x, self.q0.y], [self.dq.x, self.dq.y]);
                    bsp.objects_along(lists, q0, dq, t0, t1, &mut s.candidates);
                } else {
                    s.candidates.extend_from_slice(&lists.outside);
                }
                s.candidates.sort_unstable();
                s.candidates.dedup();
                let ids = std::mem::take(&mut s.candidates);
                let split = ids.partition_point(|&i| i & CUT_ID == 0);
                self.discover_surfaces(&ids[..split], s);
                let mut cuts = std::mem::take(&mut s.cuts);
                cuts.clear();
                cuts.extend(ids[split..].iter().map(|&i| i & !CUT_ID));
                self.discover_cuts(&cuts, s);
                (s.candidates, s.cuts) = (ids, cuts);
            }
            _ => {
                self.discover_surfaces(self.blk.surfaces, s);
                self.discover_cuts(self.blk.cuts, s);
            }
        }
    }

    /// The ray's parameter range inside the volume box within this block's slab (padded
    /// a little), or `None` when it has none.
    fn block_span(&self) -> Option<(f32, f32)> {
        let vol = self.vol?;
        let (ta, tb) = vol.bounds.clip(self.ray)?;
        let (mut lo, mut hi) = (ta.max(0.0), tb);
        let planes = &self.blk.plan.planes;
        let j = self.blk.j;
        if self.dq.z != 0.0 {
            let t = |p: usize| (p as f32 - self.q0.z) / self.dq.z;
            let (a, b) = (
                if j == 0 {
                    f32::NEG_INFINITY
                } else {
                    t(planes[j])
                },
                if j + 1 == self.blk.plan.len() {
                    f32::INFINITY
                } else {
                    t(planes[j + 1])
                },
            );
            let (a, b) = if a <= b { (a, b) } else { (b, a) };
            lo = lo.max(a - 1e-4 * (a.abs() + 1.0));
            hi = hi.min(b + 1e-4 * (b.abs() + 1.0));
        }
        (lo <= hi).then_some((lo, hi))
    }

    /// Whether object `i` with `bounds` is to be tested by this ray in this block: each
    /// object is tested once per ray, in the block where the ray enters its bounds.
    fn due(&mut self, bounds: &Aabb, settled: u64, i: u32) -> Due {
        if settled & bit(i) != 0 {
            return Due::Settled;
        }
        self.counters.object_checks += 1;
        match bounds.clip(self.ray) {
            Some((t0, t1)) if t1 >= 0.0 => {
                let t = t0.max(0.0);
                if self.blk.slab.owns(self.q0.z + self.dq.z * t) {
                    Due::Now
                } else {
                    Due::Later
                }
            }
            _ => Due::Never,
        }
    }

    fn discover_surfaces(&mut self, ids: &[u32], s: &mut Scratch) {
        let mut found = false;
        for &i in ids {
            let o = &self.ps.surfaces[i as usize];
            match self.due(&o.bounds, self.cur.settled_surfaces, i) {
                Due::Settled | Due::Later => continue,
                Due::Never => {
                    self.cur.settled_surfaces |= bit(i);
                    continue;
                }
                Due::Now => self.cur.settled_surfaces |= bit(i),
            }
            self.counters.geometry_tests += 1;
            s.tmp.clear();
            o.object.intersect(self.ray, 0.0, self.t_max, &mut s.tmp);
            for (sub, h) in s.tmp.iter().enumerate() {
                self.cur.hits.push(Hit {
                    t: h.t,
                    normal: h.normal,
                    uv: h.uv,
                    material: o.material,
                    own: o.cut_bit,
                    obj: i,
                    sub: sub as u32,
                });
                found = true;
            }
        }
        if found {
            let hi = self.cur.hi;
            self.cur.hits[hi..].sort_by(|a, b| {
                a.t.total_cmp(&b.t)
                    .then(a.obj.cmp(&b.obj))
                    .then(a.sub.cmp(&b.sub))
            });
        }
    }

    fn discover_cuts(&mut self, ids: &[u32], s: &mut Scratch) {
        let mut found = false;
        for &i in ids {
            let c = &self.ps.cuts[i as usize];
            match self.due(&c.bounds, self.cur.settled_cuts, i) {
                Due::Settled | Due::Later => continue,
                Due::Never => {
                    self.cur.settled_cuts |= bit(i);
                    continue;
                }
                Due::Now => self.cur.settled_cuts |= bit(i),
            }
            self.counters.geometry_tests += 1;
            s.intervals.clear();
            c.object.intervals(self.ray, &mut s.intervals);
            let bit = 1u64 << i;
            for &(a, b) in &s.intervals {
                if a < b {
                    self.cur.cuts.push(CutEvent {
                        t: a,
                        bit,
                        enter: true,
                    });
                    self.cur.cuts.push(CutEvent {
                        t: b,
                        bit,
                        enter: false,
                    });
                    found = true;
                }
            }
        }
        if found {
            let ci = self.cur.ci;
            self.cur.cuts[ci..].sort_by(|a, b| {
                a.t.total_cmp(&b.t)
                    .then(a.enter.cmp(&b.enter))
                    .then(a.bit.cmp(&b.bit))
            });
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

    /// Samples from `k_next` on that lie in the current empty BSP leaf (and block) change
    /// nothing but the surfaces between them: composite those, and leave the last sample
    /// of the run as `prev` (its value unread). Membership of sample `k` in the leaf is
    /// monotone in `k` (positions are monotone in `k`), so the run is found by galloping.
    fn skip_empty_run(&mut self, cell: u32, step: f32) {
        let dims = self.vol.expect("volume").info.dims;
        let q = self.q0 + self.dq * (self.cur.k_next * step);
        let rect = self
            .blk
            .bsp
            .expect("empty cells come from the BSP")
            .empty_rect(q.x, q.y, dims, cell);
        let slab = self.blk.slab;
        let inside = |k: f32| {
            let q = self.q0 + self.dq * (k * step);
            slab.contains(q.z) && rect.contains(q.x, q.y, dims)
        };
        let first = self.cur.k_next;
        // Where the ray leaves the leaf's rectangle or the block's slab: a guess that the
        // search starts from (the answer is the predicate's, whatever the guess).
        let t_exit = rect
            .exit([self.q0.x, self.q0.y], [self.dq.x, self.dq.y], dims)
            .min(slab.exit(self.q0.z, self.dq.z));
        let lo = last_inside_near(first, self.cur.k_end, t_exit / step, inside);
        let t_last = lo * step;
        self.hits_before(t_last, true);
        self.counters.samples_skipped += (lo - first + 1.0) as u64;
        let q = self.q0 + self.dq * t_last;
        self.cur.prev = Some(Sample::bare(t_last, q, None, cell));
        self.cur.k_next = lo + 1.0;
    }

    /// Read a skipped sample's value (only boundary placement between two different
    /// cells needs it).
    #[inline]
    fn ensure_value(&mut self, s: &mut Sample) {
        if !s.valued {
            s.value = self.read_value(s.q).0;
            s.valued = true;
            self.counters.volume_samples += 1;
        }
    }

    /// The empty cell of `q`'s 2-D BSP cell, if every value there is one invisible cell.
    #[inline]
    fn empty_cell(&mut self, q: Vec3) -> Option<u32> {
        let bsp = self.blk.bsp?;
        bsp.empty_at(q.x, q.y, self.vol.expect("volume").info.dims)
    }

    /// The invisible cell a sample at `q` falls into, known from the block's corner
    /// masks without reading it (only blocks with packed voxels have them).
    #[inline]
    fn invisible_corner(&self, q: Vec3) -> Option<u32> {
        let (bsp, p) = (
            self.blk.bsp.filter(|b| b.has_corner_masks())?,
            self.blk.packed?,
        );
        let (_, _, [i, j, k]) = self.vol?.lattice.corner_ij(q.into(), p.z0);
        bsp.invisible_at(i, j, k as usize, p.z0)
    }

    /// Take the volume sample at `t`. Its normal is computed here, while the data around
    /// it is resident, whenever its material is visible and lit.
    #[inline]
    fn sample(&mut self, t: f32, q: Vec3) -> Sample {
        if let Some(cell) = self.empty_cell(q).or_else(|| self.invisible_corner(q)) {
            // In an empty region of the block, or at a corner whose voxels all lie in
            // one invisible cell: the cell is known, nothing to read (an invisible
            // sample has no normal, emphasis or transfer-function values; its value is
            // read if a boundary between it and the next sample needs it).
            self.counters.samples_skipped += 1;
            return Sample::bare(t, q, None, cell);
        }
        let vol = self.vol.expect("sampling needs a volume");
        let w = self.blk.window.expect("sampling needs resident slices");
        if let Some(p) = self.blk.packed {
            prefetch_next_row(vol, p, self.blk.slab, self.next_row, t);
        }
        let (value, packed_g) = self.read_value(q);
        let cell = vol.cell_at(w, q, value);
        self.counters.volume_samples += 1;
        self.finish_sample(t, q, value, cell, packed_g)
    }

    /// The reconstructed value at `q`, with its gradient when the block's packed voxels
    /// give it for free.
    #[inline]
    fn read_value(&self, q: Vec3) -> (f32, Option<Vec3>) {
        let vol = self.vol.expect("sampling needs a volume");
        match self.blk.packed {
            Some(p) => {
                let (v, g) = vol.value_gradient(p, q);
                (v, Some(g))
            }
            None => (
                vol.value(self.blk.window.expect("resident slices"), q),
                None,
            ),
        }
    }

    /// The sample at `t` (index-space `q`) of reconstructed `value` in `cell`: its
    /// normal (from the packed gradient when there is one), boundary emphasis and
    /// transfer-function values, as far as its material needs them.
    #[inline]
    fn finish_sample(
        &self,
        t: f32,
        q: Vec3,
        value: f32,
        cell: u32,
        packed_g: Option<Vec3>,
    ) -> Sample {
        let mut s = Sample::bare(t, q, Some(value), cell);
        self.finish_into(&mut s, packed_g);
        s
    }

    /// [`Self::finish_sample`] in place: fill in `s`'s normal, emphasis and
    /// transfer-function values from its value and cell (no copy of the sample).
    #[inline]
    fn finish_into(&self, s: &mut Sample, packed_g: Option<Vec3>) {
        let (q, value, cell) = (s.q, s.value, s.cell);
        let vol = self.vol.expect("sampling needs a volume");
        let ci = vol.cell(cell);
        let visible = ci.sigma > 0.0;
        let lit =
            visible && self.ps.materials[ci.material as usize].phong && !self.ps.lights.is_empty();
        let emphasis = self.ps.boundary.filter(|_| visible);
        let g = (lit || emphasis.is_some()).then(|| {
            packed_g.unwrap_or_else(|| {
                let w = self.blk.window.expect("sampling needs resident slices");
                vol.gradient(w, q, self.ps.gradient)
            })
        });
        let normal = match (lit, g) {
            (true, Some(g)) => normal_from_gradient(g, vol.normal_scale),
            _ => None,
        };
        let emph = match (emphasis, g) {
            (Some(b), Some(g)) => Some(b.factor(g.length())),
            _ => None,
        };
        let tf = match &vol.tf {
            Some(t) if visible => Some(t.lookup(value)),
            _ => None,
        };
        s.color = None;
        s.normal = normal;
        s.emph = emph;
        s.tf = tf;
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

    /// The colour of material `mat` at ray distance `t` with normal `n`: its texture (at
    /// `uv`, surfaces only), each light scaled by the light's visibility, depth cueing.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn shade_at(
        &self,
        mat: MaterialId,
        albedo: Option<Vec3>,
        n: Option<Vec3>,
        t: f32,
        uv: Option<Vec2>,
        two_sided: bool,
    ) -> Vec3 {
        let m = &self.ps.materials[mat as usize];
        let p = self.ray.at(t);
        let base = match (albedo, uv, &self.ps.textures[mat as usize]) {
            (Some(a), _, _) => a,
            (None, Some(uv), Some(tex)) => tex.color(m.color, uv.x, uv.y),
            _ => m.color,
        };
        let c = shade(
            m,
            base,
            n,
            self.ray.dir,
            p,
            &self.ps.lights,
            two_sided,
            |l, ldir| self.visibility(l, p, ldir, uv.is_some()),
        );
        match &self.ps.depth_cue {
            Some(d) => c * d.factor(t),
            None => c,
        }
    }

    /// The fraction of light `l` that reaches `p` (arriving from direction `ldir`) at a
    /// surface or inside the volume.
    #[inline]
    fn visibility(&self, l: &PreparedLight, p: Vec3, ldir: Vec3, surface: bool) -> f32 {
        visibility(self.ps, self.vol, self.blk.window, l, p, ldir, surface)
    }

    /// Fill the probe's depth bins up to a composite at `[t0, t1]` of extinction `sigma`
    /// (a surface: `t0 = t1`), from the transmittance before it.
    #[inline]
    fn record(&mut self, t0: f32, t1: f32, sigma: f32) {
        let Some(b) = self.ps.probe else {
            return;
        };
        b.record(
            &mut self.cur.deep,
            self.cur.entry.transmittance,
            t0,
            t1,
            sigma,
        );
    }

    /// Composite a volume segment (recording it for the probe).
    #[inline]
    fn absorb(&mut self, c: Vec3, sigma: f32, alpha: f32, t0: f32, t1: f32) {
        self.record(t0, t1, sigma);
        self.cur.entry.absorb(c, sigma, alpha, t0, t1);
    }

    /// True when a transfer function gives each sample its own extinction and colour.
    #[inline]
    fn has_tf(&self) -> bool {
        self.vol.is_some_and(|v| v.tf.is_some())
    }

    /// The cell `ci` with a transfer function's extinction between samples `a` and `b`
    /// (their mean at `u = ½`); `alpha_step` 0 marks it as not precomputed.
    #[inline]
    fn tf_cell(
        &self,
        ci: crate::prepare::CellInfo,
        a: &Sample,
        b: &Sample,
        u: f32,
    ) -> crate::prepare::CellInfo {
        match self.vol.and_then(|v| v.tf.as_ref()) {
            Some(t) => {
                let sa = a.tf.unwrap_or_else(|| t.lookup(a.value)).0;
                let sb = b.tf.unwrap_or_else(|| t.lookup(b.value)).0;
                crate::prepare::CellInfo {
                    sigma: sa + (sb - sa) * u,
                    alpha_step: 0.0,
                    ..ci
                }
            }
            None => ci,
        }
    }

    /// Extinction and opacity of material cell `ci` over `len`, with the boundary
    /// emphasis `e` if there is one.
    #[inline]
    fn opacity(ci: crate::prepare::CellInfo, e: Option<f32>, len: f32, full: bool) -> (f32, f32) {
        match e {
            Some(e) => {
                let sigma = ci.sigma * e;
                (sigma, 1.0 - exp(-sigma * len))
            }
            None if full => (ci.sigma, ci.alpha_step),
            None => (ci.sigma, 1.0 - exp(-ci.sigma * len)),
        }
    }

    /// The colour of material `cell` shaded with sample `s`'s normal.
    fn color(&self, s: &mut Sample, cell: u32) -> Vec3 {
        let vol = self.vol.expect("volume");
        let own = cell == s.cell;
        if own {
            if let Some(c) = s.color {
                return c;
            }
        }
        let albedo = vol
            .tf
            .as_ref()
            .map(|t| s.tf.unwrap_or_else(|| t.lookup(s.value)).1);
        let c = self.shade_at(vol.cell(cell).material, albedo, s.normal, s.t, None, true);
        if own {
            s.color = Some(c);
        }
        c
    }

    /// The next surface crossing's distance (∞ when none is known).
    #[inline]
    fn next_hit(&self) -> f32 {
        self.cur
            .hits
            .get(self.cur.hi)
            .map_or(f32::INFINITY, |h| h.t)
    }

    /// The sample loop's common case, run tight: from sample `a` on, while the next
    /// sample lies in this block, outside empty space, in `a`'s cell, with no surface or
    /// cut boundary before it, take it and integrate up to it — exactly what [`Self::run`]
    /// and [`Self::integrate`] would do with it, without their per-sample bookkeeping
    /// (only blocks with packed voxels). Where the lean loop stops at a sample of another
    /// cell (a material boundary), that sample is taken and integrated here as `run`
    /// would, and the march goes on from it. Leaves the last sample taken in `a`; a
    /// sample that fails another condition is left for the general loop.
    fn march(&mut self, a: &mut Sample, xs: &mut Vec<(f32, u32)>) {
        let (Some(vol), Some(p), Some(w)) = (self.vol, self.blk.packed, self.blk.window) else {
            return;
        };
        let step = self.ps.step;
        loop {
            let Some((t, r)) = self.march_once(a, vol, p, w) else {
                return;
            };
            // The lean loop stopped at a sample of another cell: take it as `run` would
            // (the same sample, the same integration), from the blend already read, and
            // march on from it.
            if self.done() {
                return;
            }
            debug_assert_eq!(t, self.cur.k_next * step);
            let q = self.q0 + self.dq * t;
            let (value, g) = (r.x, (Vec3A::new(r.y, r.z, r.w) * 0.5).into());
            let cell = vol.cell_at(w, q, value);
            self.counters.volume_samples += 1;
            let mut s = self.finish_sample(t, q, value, cell, Some(g));
            debug_assert_ne!(a.cell, s.cell);
            self.ensure_value(a);
            self.integrate(a, &mut s, xs);
            self.cur.k_next += 1.0;
            *a = s;
            if self.done() || self.cur.k_next > self.cur.k_end {
                return;
            }
        }
    }

    /// One stretch of [`Self::march`]: from sample `a` while the samples stay in its
    /// cell; returns the sample of another cell the lean loop stopped at, if it did.
    #[inline]
    fn march_once(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
    ) -> Option<(f32, Vec4)> {
        let step = self.ps.step;
        self.cuts_to(a.t);
        if self.cut_away() {
            // Cutting objects remove every visible material from here until the cut-away
            // state ends or a surface comes: no sample before that can change the pixel.
            // Jump to the last one in this block and take it as the previous sample,
            // exactly as stepping through would have left it.
            let stop = self.next_hit().min(self.cut_away_until());
            if let Some(last) = self.last_cut_away(stop) {
                *a = self.land(last);
            }
            return None;
        }
        let stop = self.next_hit().min(self.next_cut_change());
        let slab = self.blk.slab;
        if self.blk.lean {
            if let Some(next) = self.march_lean(a, vol, p, w, stop, slab) {
                return next;
            }
        }
        // The previous and the next sample alternate between two slots (no copy per
        // sample); `prev` is the one holding the previous.
        let mut slots = [*a, *a];
        let mut prev = 0;
        while !self.done() && self.cur.k_next <= self.cur.k_end {
            let t = self.cur.k_next * step;
            if t > stop {
                break;
            }
            let q = self.q0 + self.dq * t;
            if !slab.contains(q.z) || self.empty_cell(q).is_some() {
                break;
            }
            let (value, g) = vol.value_gradient(p, q);
            let cell = vol.cell_at(w, q, value);
            if cell != a.cell {
                break;
            }
            self.counters.volume_samples += 1;
            let [s0, s1] = &mut slots;
            let (pa, pb) = if prev == 0 { (s0, s1) } else { (s1, s0) };
            (pb.t, pb.q, pb.value, pb.valued, pb.cell) = (t, q, value, true, cell);
            self.finish_into(pb, Some(g));
            self.interval(pa, pb);
            prev ^= 1;
            self.cur.k_next += 1.0;
        }
        *a = slots[prev];
        None
    }

    /// [`Self::march`] where the scene is lean ([`PreparedScene::lean`]): four samples at
    /// a time, the same samples, normals, transfer-function values, colours and
    /// composites, in the same floating-point operations as [`Self::finish_into`],
    /// [`Self::color`] and [`Self::interval`] (so the pixel does not depend on which loop
    /// took a sample), with everything the general functions look up per sample — the
    /// material, the lights, the table — fetched once and the previous sample kept in
    /// registers; in an invisible cell only values and cells are read. Returns `None`
    /// (having done nothing) for a visible cell the cutting objects in force remove, and
    /// otherwise the sample of another cell it stopped at, if that is why it stopped.
    #[inline]
    fn march_lean(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
        stop: f32,
        slab: Slab,
    ) -> Option<Option<(f32, Vec4)>> {
        #[cfg(target_arch = "x86_64")]
        if crate::isa::fast() {
            // SAFETY: the x86-64-v3 kernels run only where the processor has AVX2, FMA and
            // F16C.
            return unsafe { self.march_lean_v3(a, vol, p, w, stop, slab) };
        }
        self.march_lean_in::<false>(a, vol, p, w, stop, slab)
    }

    /// The lean loop compiled for x86-64-v3 (its kernels inlined with AVX2, FMA and F16C).
    ///
    /// # Safety
    /// The processor has AVX2, FMA and F16C.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(
        enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
    )]
    unsafe fn march_lean_v3(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
        stop: f32,
        slab: Slab,
    ) -> Option<Option<(f32, Vec4)>> {
        self.march_lean_in::<true>(a, vol, p, w, stop, slab)
    }

    /// [`Self::march_lean`]'s body, for the x86-64-v3 copy (`FAST`) or the portable one.
    #[inline(always)]
    fn march_lean_in<const FAST: bool>(
        &mut self,
        a: &mut Sample,
        vol: &PreparedVolume,
        p: &Packed,
        w: &Window,
        stop: f32,
        slab: Slab,
    ) -> Option<Option<(f32, Vec4)>> {
        let ci = vol.cell(a.cell);
        let cell = a.cell;
        let (step, k_end) = (self.ps.step, self.cur.k_end);
        let (q0, dq) = (self.q0, self.dq);
        let (bsp, dims) = (self.blk.bsp, vol.info.dims);
        let run = Run::<FAST> {
            vol,
            p,
            w,
            stride: Stride {
                q0: q0.into(),
                dq: dq.into(),
                step,
                k_end,
                stop,
                slab,
            },
            next_row: self.next_row,
            bsp,
            dims,
            cell,
            bounds: vol.class.bounds(cell).filter(|_| w.labels.is_none()),
            pairs: if FAST { vol.half_pairs(p) } else { None },
        };
        let mut b = Batch::default();
        let mut k = self.cur.k_next;
        if ci.sigma <= 0.0 {
            // An invisible cell: its samples need no normal, colour or composite
            // (`finish_into` leaves them bare, `interval` adds nothing); only their values
            // and cells are read, to find where the cell ends.
            if self.done() {
                return Some(None);
            }
            let (k0, mut last) = (k, None);
            let mask = bsp.and_then(|t| t.invisible_corners(cell));
            let (read, next) = match mask {
                Some(mask) => {
                    let (end, read, next) = run.skim(k, mask, &mut last);
                    k = end;
                    (read, next)
                }
                None => {
                    loop {
                        let n = run.gather(k, &mut b);
                        if n > 0 {
                            last = Some((b.t[n - 1], Some(b.r[n - 1].x)));
                            k += n as f32;
                        }
                        if n < LANES {
                            break;
                        }
                    }
                    ((k - k0) as u64, b.next)
                }
            };
            if let Some((t, v)) = last {
                *a = Sample::bare(t, run.at(t).into(), v, cell);
                self.counters.volume_samples += read;
                self.counters.samples_skipped += (k - k0) as u64 - read;
            }
            self.cur.k_next = k;
            return Some(next);
        }
        if !self.ps.allowed(ci.material, self.mask(), 0) {
            return None;
        }
        let ps = self.ps;
        let m = ps.materials[ci.material as usize];
        let lit = m.phong && !ps.lights.is_empty();
        let soa = self.blk.directional;
        let tf = vol.tf.as_ref();
        let (dir, min_t) = (self.ray.dir, ps.min_transmittance);
        let (ray, window) = (self.ray, self.blk.window);
        // The previous sample: its time, colour (cached, as `color` leaves it) and
        // extinction; the packed blend of the last sample taken, once one is.
        let mut ta = a.t;
        let mut col_a = Vec3A::from(self.color(a, a.cell));
        let mut sig_a = tf.map(|t| a.tf.unwrap_or_else(|| t.lookup(a.value)).0);
        let mut r_a = None;
        let k0 = k;
        // The sample of another cell the loop stopped at, if it stopped there.
        let mut next = None;
        let entry = &mut self.cur.entry;
        loop {
            if entry.transmittance < min_t {
                break;
            }
            let n = run.gather(k, &mut b);
            if n == 0 {
                next = b.next;
                break;
            }
            // Their transfer-function values, normals, colours and opacities, lane by
            // lane as `finish_into`, `color` and `interval` would work them out: four
            // lanes to a register (where the lights allow it), and only the quads that
            // hold samples.
            let ts = b.t;
            let mut cols = [Vec3A::ZERO; LANES];
            let mut sig = [ci.sigma; LANES];
            for h in 0..QUADS {
                if 4 * h >= n {
                    break;
                }
                let (values, g) = Vec3x4::from_wxyz(b.quad(h));
                let base = match tf {
                    Some(tab) => {
                        let (s4, c4) = tab.lookup_x4(values);
                        sig[4 * h..4 * h + 4].copy_from_slice(&s4.to_array());
                        c4
                    }
                    None => Vec3x4::splat(m.color),
                };
                let g = g.scale(Vec4::splat(0.5));
                let (normals, has_n) = if !lit {
                    (Vec3x4::ZERO, BVec4A::FALSE)
                } else if soa {
                    normals_x4(g, vol.normal_scale)
                } else {
                    let (n, ok) = normals_from_gradients(g.lanes(), vol.normal_scale);
                    (Vec3x4::from_lanes(n), BVec4A::from_array(ok))
                };
                let c = if soa {
                    shade_x4(&m, base, normals, has_n, dir, &ps.lights).lanes()
                } else {
                    shade_lanes(
                        &m,
                        base.lanes(),
                        normals.lanes(),
                        std::array::from_fn(|i| has_n.test(i)),
                        dir,
                        |i| ray.at(ts[4 * h + i]),
                        &ps.lights,
                        true,
                        // (Asked only for lights that cast shadows, as `shade_at` asks, and
                        // not for the quad's lanes past the batch.)
                        |i, l, d| {
                            if 4 * h + i < n {
                                visibility(
                                    ps,
                                    Some(vol),
                                    window,
                                    l,
                                    ray.at(ts[4 * h + i]),
                                    d,
                                    false,
                                )
                            } else {
                                1.0
                            }
                        },
                    )
                };
                cols[4 * h..4 * h + 4].copy_from_slice(&c);
            }
            let mut opacity = [(ci.sigma, ci.alpha_step); LANES];
            if let Some(sa) = sig_a {
                let mut arg = [0.0f32; LANES];
                for i in 0..LANES {
                    let (sa, ta) = if i == 0 {
                        (sa, ta)
                    } else {
                        (sig[i - 1], ts[i - 1])
                    };
                    let s = sa + (sig[i] - sa) * 0.5;
                    (opacity[i].0, arg[i]) = (s, -s * (ts[i] - ta));
                }
                let e = exp_lanes(arg);
                for i in 0..LANES {
                    opacity[i].1 = 1.0 - e[i];
                }
            }
            // Composite them in order.
            let c: [Vec3A; LANES] =
                std::array::from_fn(|i| (if i == 0 { col_a } else { cols[i - 1] } + cols[i]) * 0.5);
            let taken = entry.absorb_lanes(n, min_t, &c, &opacity, ta, &ts);
            if taken > 0 {
                (ta, col_a) = (ts[taken - 1], cols[taken - 1]);
            }
            if taken > 0 {
                sig_a = tf.map(|_| sig[taken - 1]);
                r_a = Some(b.r[taken - 1]);
                k += taken as f32;
            }
            if taken < LANES {
                // (Where every sample gathered was taken, the gathering's stop is next.)
                if taken == n {
                    next = b.next;
                }
                break;
            }
        }
        if let Some(r) = r_a {
            // The last sample taken becomes the previous one, as `finish_into` and
            // `color` leave it: its normal and transfer-function values from its blend
            // by the one-sample functions (the same bits as its lane's).
            let (value, g) = (r.x, Vec3::new(r.y, r.z, r.w) * 0.5);
            *a = Sample {
                t: ta,
                q: run.at(ta).into(),
                value,
                valued: true,
                cell,
                color: Some(col_a.into()),
                normal: lit
                    .then(|| normal_from_gradient(g, vol.normal_scale))
                    .flatten(),
                emph: None,
                tf: tf.map(|t| t.lookup(value)),
            };
            self.counters.volume_samples += (k - k0) as u64;
        }
        self.cur.k_next = k;
        Some(next)
    }

    /// Take sample `last` after skipping those from the next one up to it.
    fn land(&mut self, last: f32) -> Sample {
        self.counters.samples_skipped += (last - self.cur.k_next) as u64;
        let t = last * self.ps.step;
        let s = self.sample(t, self.q0 + self.dq * t);
        self.cur.k_next = last + 1.0;
        s
    }

    /// The last sample index in this block at or before `stop`, from the next sample on;
    /// `None` when the next sample already lies past `stop`, the block or the ray.
    fn last_cut_away(&self, stop: f32) -> Option<f32> {
        let (step, slab) = (self.ps.step, self.blk.slab);
        let owned = |k: f32| {
            let (t, qz) = (k * step, self.q0.z + self.dq.z * (k * step));
            t <= stop && slab.contains(qz)
        };
        let first = self.cur.k_next;
        if first > self.cur.k_end || !owned(first) {
            return None;
        }
        let t_exit = stop.min(slab.exit(self.q0.z, self.dq.z));
        Some(last_inside_near(
            first,
            self.cur.k_end,
            t_exit / step,
            owned,
        ))
    }

    /// [`Self::run`]'s way through a clip plane's far side: where cutting objects remove
    /// every visible material from the previous sample (at a ray's first sample in the
    /// block, from `t`, once the surfaces before it are composited) to beyond `t`, the
    /// next sample, jump as [`Self::march`] would after taking that sample, without the
    /// empty runs and samples on the way (which change nothing there: they were most of a
    /// side view's work through a sagittal clip plane). Returns whether it jumped.
    fn skip_cut_away(&mut self, t: f32) -> bool {
        if self.cur.cuts.is_empty() {
            return false;
        }
        let from = match &self.cur.prev {
            Some(p) => p.t,
            None => {
                self.hits_before(t, true);
                t
            }
        };
        if self.done() {
            // (An opaque surface before the first sample ended the ray.)
            return true;
        }
        self.cuts_to(from);
        if !self.cut_away() {
            return false;
        }
        let stop = self.cut_away_until();
        if t >= stop {
            return false;
        }
        let Some(last) = self.last_cut_away(stop) else {
            return false;
        };
        // Surfaces on the way are composited in order as the intervals between the
        // samples skipped would have composited them (those at the last sample's own
        // distance come after it, in the next interval).
        self.hits_before(last * self.ps.step, true);
        if self.done() {
            return true;
        }
        let after = last + 1.0;
        if after > self.cur.k_end || after * self.ps.step <= stop {
            // The block ends before the cut does (or the ray's samples end): the samples
            // after this stretch are removed too, or there are none, so no interval from
            // it will composite anything but surfaces, which are composited by their own
            // times. Leave no previous sample, as at a ray's start (and read no voxel),
            // and go on from the last sample the cut removes (the first the ray takes
            // again, in a later block; the blocks between find the ray idle unless they
            // hold objects or crossings it has not met, which they then composite).
            let step = self.ps.step;
            let resume = if after > self.cur.k_end {
                after
            } else {
                last_inside_near(after, self.cur.k_end, stop / step, |k| k * step <= stop)
            };
            self.counters.samples_skipped += (resume - self.cur.k_next) as u64;
            self.cur.prev = None;
            self.cur.k_next = resume;
            return true;
        }
        self.cur.prev = Some(self.land(last));
        true
    }

    /// True when the cutting objects in force allow none of the volume's visible
    /// materials (inside a clip plane's removed half-space).
    #[inline]
    fn cut_away(&self) -> bool {
        self.cut_away_under(self.mask())
    }

    /// [`Self::cut_away`] under cut mask `mask`.
    #[inline]
    fn cut_away_under(&self, mask: u64) -> bool {
        mask != 0
            && self.vol.is_some_and(|v| {
                !v.cells
                    .iter()
                    .any(|c| c.sigma > 0.0 && self.ps.allowed(c.material, mask, 0))
            })
    }

    /// Where the cut boundaries ahead first leave a mask under which some visible
    /// material is allowed (∞ if none does): from the current cut-away position up to
    /// there, the volume stays removed, whichever cutting objects remove it (a cutting
    /// sphere's boundaries inside a clip plane's far side change nothing).
    fn cut_away_until(&self) -> f32 {
        let (mut mask, cuts) = (self.mask(), &self.cur.cuts[self.cur.ci..]);
        for (i, e) in cuts.iter().enumerate() {
            mask = e.apply(mask);
            // (Boundaries at one distance all apply before the next sample.)
            if cuts.get(i + 1).is_none_or(|n| n.t > e.t) && !self.cut_away_under(mask) {
                return e.t;
            }
        }
        f32::INFINITY
    }

    /// Integrate between samples `a` and `b` of one cell with nothing in between.
    #[inline]
    fn interval(&mut self, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(a.cell);
        if ci.sigma > 0.0 && self.ps.allowed(ci.material, self.mask(), 0) {
            let c = (self.color(a, a.cell) + self.color(b, b.cell)) * 0.5;
            let e = mean(a.emph, b.emph, 0.5);
            let ci = self.tf_cell(ci, a, b, 0.5);
            let (sigma, alpha) = Self::opacity(ci, e, b.t - a.t, !self.has_tf());
            self.absorb(c, sigma, alpha, a.t, b.t);
        }
    }

    /// Integrate the ray between samples `a` and `b`.
    fn integrate(&mut self, a: &mut Sample, b: &mut Sample, xs: &mut Vec<(f32, u32)>) {
        let (ta, tb) = (a.t, b.t);
        self.cuts_to(ta);
        if a.cell == b.cell && self.next_hit() >= tb && self.next_cut_change() >= tb {
            // The common case: one material, nothing in between.
            self.interval(a, b);
            return;
        }
        self.crossings(a, b, xs);
        let mut t = ta;
        let mut cell = a.cell;
        let mut xi = 0;
        loop {
            let t_mat = xs.get(xi).map_or(f32::INFINITY, |x| x.0);
            let t_hit = self.next_hit();
            let t_next = t_mat.min(t_hit).min(self.next_cut_change()).min(tb).max(t);
            if t_next > t {
                self.segment(t, t_next, cell, a, b);
                if self.done() {
                    return;
                }
            }
            t = t_next;
            self.cuts_to(t);
            while xi < xs.len() && xs[xi].0 <= t {
                cell = xs[xi].1;
                xi += 1;
            }
            while let Some(h) = self.cur.hits.get(self.cur.hi).copied() {
                if h.t > t || h.t >= tb {
                    break;
                }
                self.surface(h);
                self.cur.hi += 1;
                if self.done() {
                    return;
                }
            }
            if t >= tb {
                return;
            }
        }
    }

    /// Material boundaries between two samples, as (t, cell after).
    fn crossings(&self, a: &Sample, b: &Sample, out: &mut Vec<(f32, u32)>) {
        out.clear();
        if a.cell == b.cell {
            return;
        }
        let vol = self.vol.expect("volume");
        let dt = b.t - a.t;
        if vol.midpoint_boundaries() {
            out.push((a.t + 0.5 * dt, b.cell));
            return;
        }
        let edges = vol.class.edges();
        let (va, vb) = (a.value, b.value);
        if b.cell > a.cell {
            for i in a.cell..b.cell {
                let u = ((edges[i as usize] - va) / (vb - va)).clamp(0.0, 1.0);
                out.push((a.t + u * dt, i + 1));
            }
        } else {
            for i in (b.cell..a.cell).rev() {
                let u = ((va - edges[i as usize]) / (va - vb)).clamp(0.0, 1.0);
                out.push((a.t + u * dt, i));
            }
        }
    }

    /// Composite the volume between `t0` and `t1`, all of material cell `cell`: a piece
    /// of an interval split by a boundary, shaded at its own midpoint with the normal
    /// interpolated between the two samples' normals, so the result does not depend on
    /// where the samples happened to fall (no "wood grain") and needs no voxel access.
    fn segment(&mut self, t0: f32, t1: f32, cell: u32, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(cell);
        if ci.sigma <= 0.0 || !self.ps.allowed(ci.material, self.mask(), 0) {
            return;
        }
        let len = t1 - t0;
        let (c, (sigma, alpha)) = if len == b.t - a.t {
            let ci = self.tf_cell(ci, a, b, 0.5);
            (
                (self.color(a, cell) + self.color(b, cell)) * 0.5,
                Self::opacity(ci, mean(a.emph, b.emph, 0.5), len, !self.has_tf()),
            )
        } else {
            let mid = 0.5 * (t0 + t1);
            let u = (mid - a.t) / (b.t - a.t);
            let n = match (a.normal, b.normal) {
                (Some(na), Some(nb)) => (na + (nb - na) * u).try_normalize().or(Some(nb)),
                (na, nb) => na.or(nb),
            };
            // A transfer function is read at the piece's own value.
            let (ci, albedo) = match &vol.tf {
                Some(t) => {
                    let (sigma, c) = t.lookup(a.value + (b.value - a.value) * u);
                    (
                        crate::prepare::CellInfo {
                            sigma,
                            alpha_step: 0.0,
                            ..ci
                        },
                        Some(c),
                    )
                }
                None => (ci, None),
            };
            let c = self.shade_at(ci.material, albedo, n, mid, None, true);
            (c, Self::opacity(ci, mean(a.emph, b.emph, u), len, false))
        };
        self.absorb(c, sigma, alpha, t0, t1);
    }
}

/// The fraction of light `l` that reaches `p` (arriving from direction `ldir`) at a
/// surface or inside the volume: its shadow map's transmittance, or an exact shadow ray's
/// through the resident volume `window`. (A function of the scene rather than of the
/// tracer, so that the lean loop can call it while it composites into the tracer's entry.)
#[inline]
fn visibility(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    window: Option<&Window>,
    l: &PreparedLight,
    p: Vec3,
    ldir: Vec3,
    surface: bool,
) -> f32 {
    match &l.shadow {
        LightShadow::None => 1.0,
        LightShadow::Map(m) => m.transmittance(p, surface),
        LightShadow::Rays => match (&ps.exact, vol.and(window)) {
            (Some(x), w) => x.transmittance(vol, w, l, p, ldir),
            (None, _) => 1.0,
        },
    }
}

/// The last sample index from `first` (which is inside) up to `end` for which `inside`
/// holds, where `inside` is monotone (true, then false): by galloping, then bisection.
#[inline(always)]
fn last_inside(first: f32, end: f32, inside: impl Fn(f32) -> bool) -> f32 {
    let (mut lo, mut d) = (first, 1.0f32);
    // Gallop: lo is inside; find hi outside (or past the end).
    let hi = loop {
        let probe = lo + d;
        if probe > end || !inside(probe) {
            break probe.min(end + 1.0);
        }
        lo = probe;
        d *= 2.0;
    };
    bisect(lo, hi, inside)
}

/// The last index inside between `lo` (inside) and `hi` (outside, or past the end), by
/// bisection: the end of both searches for a monotone run.
#[inline(always)]
fn bisect(mut lo: f32, mut hi: f32, inside: impl Fn(f32) -> bool) -> f32 {
    while hi - lo > 1.0 {
        // (`lo` and `hi` are whole numbers, so half their distance is whole or a half:
        // truncating it is `floor` without a library call.)
        let mid = (lo + ((hi - lo) * 0.5) as i64 as f32).max(lo + 1.0);
        if inside(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// [`last_inside`] starting from `guess` (where geometry says the run ends; any value,
/// even NaN or infinite): a couple of probes when the guess is good, and the same
/// answer as [`last_inside`] whatever the guess, since only `inside` decides.
#[inline(always)]
fn last_inside_near(first: f32, end: f32, guess: f32, inside: impl Fn(f32) -> bool) -> f32 {
    let g = if guess.is_nan() {
        first
    } else {
        // (`first` is a sample index, at least 0: truncation is `floor` here, without
        // a library call; beyond 2²⁴ every float is whole.)
        let g = guess.clamp(first, end);
        if g < 16_777_216.0 {
            g as i64 as f32
        } else {
            g
        }
    };
    if g == first || inside(g) {
        return last_inside(g, end, inside);
    }
    // `first` is inside, `g` is not: gallop down from `g`, then bisect.
    let (mut lo, mut hi, mut d) = (first, g, 1.0f32);
    loop {
        let probe = hi - d;
        if probe <= first {
            break;
        }
        if inside(probe) {
            lo = probe;
            break;
        }
        hi = probe;
        d *= 2.0;
    }
    bisect(lo, hi, inside)
}

/// `a + (b − a) · u` where both are known, else whichever is.
#[inline]
fn mean(a: Option<f32>, b: Option<f32>, u: f32) -> Option<f32> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a + (b - a) * u),
        (a, b) => a.or(b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::BlockPlan;
    use proptest::prelude::*;

    /// Numbers in `lo..hi` mostly, and now and then an edge case (zeros, infinities, NaN,
    /// huge).
    fn number(lo: f32, hi: f32) -> impl Strategy<Value = f32> {
        prop_oneof![
            3 => lo..hi,
            1 => prop::sample::select(vec![
                0.0f32, -0.0, 0.5, 1.0, 7.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 1e30,
            ]),
        ]
    }

    proptest! {
        // Eight times the default case count, scaled with PROPTEST_CASES
        // (scripts/proptest-long.sh raises it).
        #![proptest_config(ProptestConfig::with_cases(8 * ProptestConfig::default().cases))]
        /// Eight samples' times, positions and tests side by side are each sample's own,
        /// bit for bit, in every block's slab (the first and last are open-ended).
        #[test]
        fn eight_steps_at_once_are_each_samples_own(
            k in number(0.0, 60.0),
            step in number(0.05, 2.0),
            q0 in prop::array::uniform3(number(-10.0, 50.0)),
            dq in prop::array::uniform3(number(-1.0, 1.0)),
            k_end in number(0.0, 70.0),
            stop in number(0.0, 100.0),
            (nz, gaps, j) in (2usize..40, 1usize..12, 0usize..8),
        ) {
            let plan = BlockPlan::new(nz, gaps);
            let slab = plan.slab(j % plan.len());
            let (q0, dq) = (Vec3A::from_array(q0), Vec3A::from_array(dq));
            let r = Stride { q0, dq, step, k_end, stop, slab };
            // The x86-64-v3 kernel where the processor has it.
            let wide = if crate::isa::fast() { steps8::<true>(k, &r) } else { steps8::<false>(k, &r) };
            let ((t, q, bits), (t1, q1, bits1)) = (wide, steps8_one_by_one(k, &r));
            // (Bits, but any NaN as one: the compiler may swap a product's operands,
            // which changes only which NaN comes out, and every NaN position reads as 0.)
            let bits_of = |x: f32| if x.is_nan() { f32::NAN.to_bits() } else { x.to_bits() };
            prop_assert_eq!(t.map(bits_of), t1.map(bits_of));
            prop_assert_eq!(q.map(|a| a.map(bits_of)), q1.map(|a| a.map(bits_of)));
            prop_assert_eq!(bits, bits1);
        }
    }
}
