//! The lattice of a volume's voxels: per axis the voxel pair and fraction of a
//! position ([`Axis`]), and the bricked layout of packed blocks ([`Lattice`]: a sample's
//! lower corner, its brick and place in it, eight samples at once in [`Corners8`]).

use brewster_math::{Vec3A, Vec4};

/// One axis of the voxel grid as the interpolation needs it, worked out once: the
/// largest coordinate, the largest lower corner and the step to the upper one (0 for a
/// one-voxel axis, whose only voxel is both corners).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Axis {
    lim: f32,
    top: usize,
    one: usize,
}

impl Axis {
    /// The axis of `n` voxels.
    pub fn new(n: usize) -> Axis {
        Axis {
            lim: n.saturating_sub(1) as f32,
            top: n.saturating_sub(2),
            one: usize::from(n >= 2),
        }
    }

    /// Lower index, upper index and fraction at coordinate `x` (clamped to the axis;
    /// NaN reads as 0).
    #[inline(always)]
    pub fn at(self, x: f32) -> (usize, usize, f32) {
        // The clamp written as the comparisons [`Lattice::corner`] makes four lanes at a
        // time (NaN and −0 become +0), so both give the same fraction bits.
        let x = if x > 0.0 { x } else { 0.0 };
        let x = if x < self.lim { x } else { self.lim };
        // SAFETY: `x` is finite and in [0, lim] (NaN became 0), and an axis is far
        // shorter than 2³¹ voxels, so the conversion is exact (and skips `as`'s checks
        // for NaN and overflow, which cost a sixth of the sample loop).
        let i = unsafe { x.to_int_unchecked::<i32>() }.min(self.top as i32);
        // (The fraction from the `i32`: one conversion, where a `usize` takes several.)
        (i as usize, i as usize + self.one, x - i as f32)
    }
}

/// The three [`Axis`]es of a grid side by side, for finding a sample's lower corner in
/// one pass of 4-wide operations (the lean loop's gathering does it for every sample):
/// the same clamps, indices and fractions as [`Axis::at`] on each axis.
#[derive(Clone, Debug)]
pub(crate) struct Lattice {
    /// Each axis's largest coordinate and largest lower corner.
    lim: Vec3A,
    top: Vec3A,
    /// Bricks of lower corners along x and y (`BRICK` corners each).
    pub(crate) bricks: [usize; 2],
    /// Per axis, lower corner → its part of the bricked index ([`Self::brick_index`]
    /// as three table reads and two additions: the divisions, remainders and products
    /// per sample had cost the reference scene 8 %).
    offsets: [std::sync::Arc<[usize]>; 3],
    /// Voxels from a lower corner to the upper one along x, y and z inside a brick of
    /// [`crate::sample::Packed`] voxels (0 on a one-voxel axis, whose only voxel is both corners).
    pub brick_steps: [usize; 3],
}

/// Eight samples' lower corners ([`Lattice::corners8`]), lane by lane: what
/// [`Lattice::corner_ij`] gives one sample.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Corners8 {
    /// The corner's brick in the block and its place in the brick: the index among the
    /// block's [`crate::sample::Packed`] voxels is `brick · BRICK_VOXELS + within` ([`Self::base`]). (A
    /// brick number fits in 32 bits: a block's bricks are 729 voxels of 8 bytes or more
    /// each, so 2³² of them would not fit in memory.)
    pub brick: [u32; 8],
    pub within: [u32; 8],
    /// Fractions towards the upper corner, per axis.
    pub f: [[f32; 8]; 3],
    /// The corner's indices, per axis (z absolute, not from the block's first slice).
    pub ijk: [[u32; 8]; 3],
}

impl Corners8 {
    /// Lane `l`'s index among the block's packed voxels.
    #[inline(always)]
    pub fn base(&self, l: usize) -> usize {
        self.brick[l] as usize * BRICK_VOXELS + self.within[l] as usize
    }

    /// Lane `l`'s fractions.
    #[inline(always)]
    pub fn f(&self, l: usize) -> Vec3A {
        Vec3A::new(self.f[0][l], self.f[1][l], self.f[2][l])
    }
}

/// Lower corners per brick edge of [`crate::sample::Packed`] voxels.
pub(crate) const BRICK: usize = 8;
// (`Lattice::corners8_avx2` divides by it with a shift and a mask.)
const _: () = assert!(BRICK == 8);
/// Voxels per brick edge: a brick's corners and the one-voxel apron beyond them, so that
/// a sample's eight voxels lie in one brick.
pub(crate) const BRICK_EDGE: usize = BRICK + 1;
/// Voxels per brick.
pub(crate) const BRICK_VOXELS: usize = BRICK_EDGE * BRICK_EDGE * BRICK_EDGE;

impl Lattice {
    /// The lattice of a grid of `dims` voxels.
    pub fn new(dims: [usize; 3]) -> Lattice {
        let a = dims.map(Axis::new);
        let [bx, by] = [a[0].top / BRICK + 1, a[1].top / BRICK + 1];
        // Corner `i` of an axis: its brick's place in the block, and its own in the brick.
        let axis = |n: usize, brick: usize, within: usize| -> std::sync::Arc<[usize]> {
            (0..n.max(1))
                .map(|i| (i / BRICK) * brick + (i % BRICK) * within)
                .collect()
        };
        Lattice {
            lim: Vec3A::new(a[0].lim, a[1].lim, a[2].lim),
            top: Vec3A::new(a[0].top as f32, a[1].top as f32, a[2].top as f32),
            bricks: [bx, by],
            offsets: [
                axis(dims[0], BRICK_VOXELS, 1),
                axis(dims[1], bx * BRICK_VOXELS, BRICK_EDGE),
                axis(dims[2], bx * by * BRICK_VOXELS, BRICK_EDGE * BRICK_EDGE),
            ],
            brick_steps: [
                a[0].one,
                a[1].one * BRICK_EDGE,
                a[2].one * BRICK_EDGE * BRICK_EDGE,
            ],
        }
    }

    /// The lower corner of index-space `q` as an index among the bricked [`crate::sample::Packed`]
    /// voxels of a block whose first slice is `z0` (at or below the corner), and the
    /// fractions towards the upper corner: [`Axis::at`] on each axis.
    #[inline(always)]
    pub fn corner(&self, q: Vec3A, z0: usize) -> (usize, Vec3A) {
        let (base, f, _) = self.corner_ij(q, z0);
        (base, f)
    }

    /// [`Self::corner`], with the corner's indices (x and y: the 2-D cell of the BSP's
    /// empty-space test, [`crate::bsp::Bsp::empty_corner`]; all three: the bit of its
    /// [`crate::bsp::CornerMask`]).
    #[inline(always)]
    pub fn corner_ij(&self, q: Vec3A, z0: usize) -> (usize, Vec3A, [u32; 3]) {
        // `max`/`min` are the comparisons `x > 0 ? x : 0` and `x < lim ? x : lim`, as
        // `Axis::at` writes them.
        let x = q.max(Vec3A::ZERO).min(self.lim);
        let [i, j, k] = trunc3(x.min(self.top));
        let f = x - Vec3A::new(i as f32, j as f32, k as f32);
        let (i, j, k) = (i as usize, j as usize, k as usize);
        (
            self.brick_index(i, j, k - z0),
            f,
            [i as u32, j as u32, k as u32],
        )
    }

    /// [`Self::corner_ij`] for eight samples side by side (`q[axis][lane]`, in a block from
    /// slice `z0`): the same clamps, corners and fraction bits, lane for lane, in 8-wide
    /// instructions where the build has AVX2 (one sample at a time, this had been half
    /// of the lean loop's instructions). Lanes whose samples lie outside the block give
    /// numbers that are never read (the arithmetic wraps instead of failing).
    /// `FAST`: in the x86-64-v3 kernels ([`crate::isa::fast`]), whose caller vouches for
    /// AVX2.
    #[inline(always)]
    pub fn corners8<const FAST: bool>(&self, q: &[[f32; 8]; 3], z0: usize) -> Corners8 {
        #[cfg(target_arch = "x86_64")]
        if FAST {
            // SAFETY: the x86-64-v3 kernels run where the processor has AVX2.
            return unsafe { self.corners8_avx2(q, z0) };
        }
        self.corners8_one_by_one(q, z0)
    }

    /// [`Self::corners8`] one lane at a time, from [`Self::corner_ij`]'s clamps and
    /// fractions (where the build has no AVX2, and the reference its tests compare with).
    #[allow(clippy::needless_range_loop)] // (lane `l` of several arrays)
    pub(crate) fn corners8_one_by_one(&self, q: &[[f32; 8]; 3], z0: usize) -> Corners8 {
        let mut c = Corners8::default();
        let [bx, by] = self.bricks.map(|b| b as u32);
        let (b8, e) = (BRICK as u32, BRICK_EDGE as u32);
        for l in 0..8 {
            let at = Vec3A::new(q[0][l], q[1][l], q[2][l]);
            // (From slice 0, which every corner lies at or above.)
            let (_, f, ijk) = self.corner_ij(at, 0);
            let [i, j, k] = [ijk[0], ijk[1], ijk[2].wrapping_sub(z0 as u32)];
            c.brick[l] = (k / b8)
                .wrapping_mul(by)
                .wrapping_add(j / b8)
                .wrapping_mul(bx)
                .wrapping_add(i / b8);
            c.within[l] = (k % b8 * e + j % b8) * e + i % b8;
            for a in 0..3 {
                c.f[a][l] = f[a];
                c.ijk[a][l] = ijk[a];
            }
        }
        c
    }

    /// [`Self::corners8`] in AVX2's 8-wide registers.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(
        enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
    )]
    #[inline]
    unsafe fn corners8_avx2(&self, q: &[[f32; 8]; 3], z0: usize) -> Corners8 {
        use std::arch::x86_64::*;
        let (lim, top) = (self.lim.to_array(), self.top.to_array());
        let mut c = Corners8::default();
        // SAFETY: the processor has AVX2 (the caller's promise); loads and stores are of
        // whole arrays of eight lanes. The conversion's lanes are in [0, top] (`max` turned
        // NaN into 0), so it is exact, as `corner_ij`'s is.
        unsafe {
            let mut i = [_mm256_setzero_si256(); 3];
            for a in 0..3 {
                // `corner_ij`'s `max`, `min` and `min`, with the operands in its order.
                let x = _mm256_max_ps(_mm256_loadu_ps(q[a].as_ptr()), _mm256_setzero_ps());
                let x = _mm256_min_ps(x, _mm256_set1_ps(lim[a]));
                i[a] = _mm256_cvttps_epi32(_mm256_min_ps(x, _mm256_set1_ps(top[a])));
                let f = _mm256_sub_ps(x, _mm256_cvtepi32_ps(i[a]));
                _mm256_storeu_ps(c.f[a].as_mut_ptr(), f);
                _mm256_storeu_si256(c.ijk[a].as_mut_ptr().cast(), i[a]);
            }
            // The brick `((k / 8) · by + j / 8) · bx + i / 8` and the place in it
            // `((k % 8) · 9 + j % 8) · 9 + i % 8`, with `k` from the block's first slice.
            let k = _mm256_sub_epi32(i[2], _mm256_set1_epi32(z0 as i32));
            let [bx, by] = self.bricks.map(|b| _mm256_set1_epi32(b as i32));
            let (seven, edge) = (_mm256_set1_epi32(7), _mm256_set1_epi32(BRICK_EDGE as i32));
            let div = |v| _mm256_srli_epi32::<3>(v);
            let rem = |v| _mm256_and_si256(v, seven);
            let b = _mm256_add_epi32(
                _mm256_mullo_epi32(
                    _mm256_add_epi32(_mm256_mullo_epi32(div(k), by), div(i[1])),
                    bx,
                ),
                div(i[0]),
            );
            let w = _mm256_add_epi32(
                _mm256_mullo_epi32(
                    _mm256_add_epi32(_mm256_mullo_epi32(rem(k), edge), rem(i[1])),
                    edge,
                ),
                rem(i[0]),
            );
            _mm256_storeu_si256(c.brick.as_mut_ptr().cast(), b);
            _mm256_storeu_si256(c.within.as_mut_ptr().cast(), w);
        }
        c
    }

    /// Bytes of [`crate::sample::Packed`] voxels per slice of a block (bricks hold `BRICK` slices of
    /// corners), for the memory plan.
    pub fn packed_bytes_per_slice(&self) -> u64 {
        let [bx, by] = self.bricks;
        (bx * by * BRICK_VOXELS * std::mem::size_of::<Vec4>()).div_ceil(BRICK) as u64
    }

    /// Where lower corner `(i, j, k)` (k from the block's first slice) lies among a
    /// block's bricked [`crate::sample::Packed`] voxels.
    #[inline(always)]
    pub fn brick_index(&self, i: usize, j: usize, k: usize) -> usize {
        let [ox, oy, oz] = &self.offsets;
        ox[i] + oy[j] + oz[k]
    }
}

/// The whole parts of three lanes in `[0, 2³¹)`, by one 4-wide conversion.
#[inline(always)]
fn trunc3(x: Vec3A) -> [i32; 3] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvtsi128_si32, _mm_cvttps_epi32, _mm_shuffle_epi32};
        // SAFETY: SSE2, which every x86-64 processor has; the lanes are in range, so the
        // conversion is exact (the same as `as i32`).
        unsafe {
            let v = _mm_cvttps_epi32(x.into());
            [
                _mm_cvtsi128_si32(v),
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<0x55>(v)),
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<0xaa>(v)),
            ]
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        [x.x as i32, x.y as i32, x.z as i32]
    }
}

/// The whole parts of four lanes in `[0, 2³¹)` (exactly `as i32`), by one 4-wide
/// conversion, and the same numbers as floats.
#[inline(always)]
pub(crate) fn trunc4(x: Vec4) -> ([i32; 4], Vec4) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvtepi32_ps, _mm_cvttps_epi32, _mm_storeu_si128};
        // SAFETY: SSE2, which every x86-64 processor has; the lanes are in range, so the
        // conversions are exact.
        unsafe {
            let v = _mm_cvttps_epi32(x.into());
            let mut i = [0i32; 4];
            _mm_storeu_si128(i.as_mut_ptr().cast(), v);
            (i, Vec4::from(_mm_cvtepi32_ps(v)))
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let i = x.to_array().map(|x| x as i32);
        (i, Vec4::from_array(i.map(|i| i as f32)))
    }
}

/// The ray parameter at which `q0 + dq · t` leaves `[lo, hi)` going forwards (∞ when it
/// never does).
#[inline]
pub(crate) fn exit_1d(lo: f32, hi: f32, q0: f32, dq: f32) -> f32 {
    let bound = if dq > 0.0 {
        hi
    } else if dq < 0.0 {
        lo
    } else {
        return f32::INFINITY;
    };
    if bound.is_finite() {
        (bound - q0) / dq
    } else {
        f32::INFINITY
    }
}
