//! The lean loop's lanes: eight samples side by side — their times, positions and
//! corners ([`steps8`], `Lattice::corners8`), how a run gathers and skims them ([`Run`]),
//! the blend chosen once per run ([`Blend`]) — with x86-64-v3 kernels and the one-by-one
//! reference each is tested against.

use super::*;

/// What the lean loop's gathering reads, copied out of the tracer so that it sits in
/// registers: the ray in index space, where its samples may go, the cell they must stay in.
/// `FAST`: the run is in the lean loop's x86-64-v3 copy ([`crate::isa::fast`]), which
/// vouches for AVX2, FMA and F16C.
#[derive(Clone, Copy)]
pub(super) struct Run<'a, const FAST: bool> {
    pub(super) vol: &'a PreparedVolume,
    pub(super) p: &'a Packed,
    pub(super) w: &'a Window,
    /// The ray in index space and where its samples may go.
    pub(super) stride: Stride,
    /// The ray that reads these voxels next ([`Scratch::next_row`]) in index space,
    /// as the stride's `q0` and `dq` are.
    pub(super) next_row: Option<(Vec3A, Vec3A)>,
    pub(super) bsp: Option<&'a Bsp>,
    pub(super) dims: [usize; 3],
    pub(super) cell: u32,
    /// For values without a label volume, the cell's edges (`Classification::bounds`).
    pub(super) bounds: Option<(Option<f32>, Option<f32>)>,
    /// The block's voxels where they are blended pairwise ([`PreparedVolume::half_pairs`]).
    pub(super) pairs: Option<HalfPairs<'a>>,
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
    pub(super) fn at(&self, t: f32) -> Vec3A {
        self.stride.q0 + self.stride.dq * t
    }

    /// Samples `k .. k + 8` side by side ([`Lanes`]): their times, positions and lower
    /// corners, and how many of them, from the first, the run may take before their
    /// values are read — those before the block's last sample, the ray's end and
    /// `stop`, in the block's slab and outside empty space: the tests [`Self::gather`]
    /// and [`Self::skim`] make first.
    #[inline(always)]
    pub(super) fn lanes(&self, k: f32) -> Lanes {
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
    pub(super) fn gather(&self, k: f32, b: &mut Batch) -> usize {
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
            // share most of their cache lines.)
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
    pub(super) fn skim(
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
pub(super) struct Stride {
    pub(super) q0: Vec3A,
    pub(super) dq: Vec3A,
    pub(super) step: f32,
    pub(super) k_end: f32,
    pub(super) stop: f32,
    pub(super) slab: Slab,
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
pub(super) trait Blend {
    fn blend(&self, base: usize, f: Vec3A) -> Vec4;
}

/// Half-precision voxels blended pairwise; exist only in the x86-64-v3 copy
/// ([`PreparedVolume::half_pairs`] is asked there alone).
pub(super) struct PairBlend<'a>(HalfPairs<'a>);

impl Blend for PairBlend<'_> {
    #[inline(always)]
    fn blend(&self, base: usize, f: Vec3A) -> Vec4 {
        // SAFETY: half-precision pairs are taken only in the x86-64-v3 copy
        // (`march_lean_in::<true>`), on a processor with AVX2, FMA and F16C.
        unsafe { self.0.blend(base, f) }
    }
}

/// A block's voxels as [`PreparedVolume::blend_corner`] reads them.
pub(super) struct CornerBlend<'a>(&'a PreparedVolume, &'a Packed);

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
pub(super) struct Lanes {
    pub(super) t: [f32; 8],
    /// Positions in index space, `q[axis][lane]`.
    pub(super) q: [[f32; 8]; 3],
    /// How many lanes, from the first, the run may take before reading their values.
    pub(super) ok: usize,
    pub(super) c: Corners8,
}

impl Lanes {
    /// Lane `l`'s position.
    #[inline(always)]
    pub(super) fn at(&self, l: usize) -> Vec3A {
        Vec3A::new(self.q[0][l], self.q[1][l], self.q[2][l])
    }
}

/// A batch of the lean loop's samples: their times and the packed blends their values
/// and gradients come from ([`PreparedVolume::blend`]; the value is the first lane).
#[derive(Default)]
pub(super) struct Batch {
    pub(super) t: [f32; LANES],
    pub(super) r: [Vec4; LANES],
    /// The sample the gathering stopped at when that sample lies in another cell (and
    /// otherwise could have been taken): its time and blend.
    pub(super) next: Option<(f32, Vec4)>,
}

impl Batch {
    /// Quad `h`'s four blends.
    #[inline(always)]
    pub(super) fn quad(&self, h: usize) -> [Vec4; 4] {
        std::array::from_fn(|i| self.r[4 * h + i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slabs::BlockPlan;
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
