//! Point queries on the resident window of the volume: reconstruction (nearest,
//! trilinear, cubic B-spline), the cell of a position, and gradients (central
//! differences, Sobel, the B-spline's derivative). Index-space z is absolute; the window
//! holds slices `z0 ..= z1`, and a query must stay within it (a block's samples with
//! their gradients need one slice beyond each end: every stencil here reaches from
//! `floor(q) − 1` to `floor(q) + 2`).

use crate::blocks::Window;
use crate::prepare::PreparedVolume;
use brewster_math::{Vec3, Vec3A, Vec4};
use brewster_scene::{Gradient, Interpolation};
use rayon::prelude::*;

/// A block's voxels packed with their central differences: `(value, Δx, Δy, Δz)` per
/// voxel, where `Δx = v(x + 1) − v(x − 1)` (one-sided at the volume's faces). Trilinear
/// interpolation is linear in the voxels, so one 4-wide blend of the 8 voxels around a
/// sample gives its value and its central-difference gradient together: 8 reads
/// instead of 40, and bit-identical to [`PreparedVolume::trilinear`] and
/// [`PreparedVolume::gradient`] with [`Gradient::Central`] (the same operations on the
/// same numbers, lane by lane). Built once per block and volume and kept while they are.
///
/// The voxels lie in bricks of `BRICK`³ lower corners with a one-voxel apron (9³ voxels,
/// [`Lattice::brick_index`]), so a sample's eight voxels are in one brick and its rows and
/// slices a few hundred bytes apart: rays that march along x or across slices, and their
/// neighbours a voxel away, then read memory that is near what they and their neighbours
/// have just read. In x-fastest rows of the whole block they had left each row after a
/// few samples, for a row 3 kB and a slice 600 kB away (a view of Colin27 from the side:
/// 16 % faster bricked; 3 % slower for the reference scene, whose rays march along y).
/// The apron costs (9/8)³ = 1.42 × the memory.
#[derive(Debug)]
pub(crate) struct Packed {
    /// First and last slice held (a block's `p_j ..= p_{j+1}`: every corner of the
    /// samples it owns).
    pub z0: usize,
    pub z1: usize,
    voxels: Vec<Vec4>,
    /// The same numbers as half-precision floats, 8 bytes a voxel instead of 16, where
    /// every one of them is one exactly ([`Packed::halves`]; `voxels` is then empty): a
    /// side view of Colin27 (integer values) reads 2.6 × fewer cache lines from beyond
    /// the L2 cache and is 6–10 % faster, the reference scene 2.5 %, the same bits.
    half: Vec<u64>,
    /// Lower corners below this index have all eight voxels in the pack (its length less
    /// the reach from a lower corner to the upper one), worked out once for
    /// [`PreparedVolume::blend_corner`]'s one bounds check.
    corners: usize,
}

impl Packed {
    /// Pack slices `z0 ..= z1` from window `w`, which must also hold the slice beyond
    /// each end that the volume has.
    pub fn build(vol: &PreparedVolume, w: &Window, z0: usize, z1: usize) -> Packed {
        let [nx, ny, nz] = vol.info.dims;
        debug_assert!(z0.saturating_sub(1) >= w.z0 && (z1 + 1).min(nz - 1) <= w.z1);
        // Brick by brick, in parallel (each voxel depends only on the window): a brick
        // holds its lower corners' voxels and the apron beyond them, so a brick's edge
        // voxels are also the next brick's first (and, beyond the grid's edge, repeat
        // the last voxel: no sample reads them).
        let [bx, by] = vol.lattice.bricks;
        let bz = (z1 - z0).max(1).div_ceil(BRICK);
        let n = bx * by * bz * BRICK_VOXELS;
        let reach: usize = vol.lattice.brick_steps.iter().sum();
        let corners = n.saturating_sub(reach);
        // The slices a block's voxels and differences come from.
        let (za, zb) = (z0.saturating_sub(1), (z1 + 1).min(nz - 1));
        let slices = &w.data[(za - w.z0) * nx * ny..(zb - w.z0 + 1) * nx * ny];
        // Zeroed pages from the allocator, filled once (`vec![Vec4::ZERO; n]` writes every
        // element first: a tenth of a first frame).
        if Self::halves(slices) {
            let mut half: Vec<u64> = bytemuck::zeroed_vec(n);
            // SAFETY: half-precision packs are made only where the x86-64-v3 kernels run
            // (`halves`), on a processor with F16C.
            Self::fill(vol, w, (z0, z1), &mut half, |b, out| unsafe {
                to_half(b, out)
            });
            return Packed {
                z0,
                z1,
                voxels: Vec::new(),
                half,
                corners,
            };
        }
        let mut voxels: Vec<Vec4> = bytemuck::zeroed_vec(n);
        Self::fill(vol, w, (z0, z1), &mut voxels, |b, out| {
            out.copy_from_slice(b)
        });
        Packed {
            z0,
            z1,
            voxels,
            half: Vec::new(),
            corners,
        }
    }

    /// Whether half-precision floats hold a block's numbers exactly, its voxels' values
    /// being `values`: integers of at most 1024 in magnitude (so their differences are
    /// integers of at most 2048, which half precision has all of), where the x86-64-v3
    /// kernels run ([`crate::isa::fast`]: they read them with F16C).
    fn halves(values: &[f32]) -> bool {
        crate::isa::fast()
            && values
                .par_chunks(1 << 16)
                // (A whole number: `as` truncates; `round` is a library call on baseline
                // x86-64.)
                .all(|c| {
                    c.iter()
                        .all(|&v| v.abs() <= 1024.0 && (v as i32) as f32 == v)
                })
    }

    /// Fill `out` brick by brick with the block's voxels `(value, Δx, Δy, Δz)`, each
    /// brick stored as `store` makes it (from a brick's worth of voxels into its part of
    /// `out`).
    fn fill<T: Send>(
        vol: &PreparedVolume,
        w: &Window,
        (z0, z1): (usize, usize),
        out: &mut [T],
        store: impl Fn(&[Vec4], &mut [T]) + Sync,
    ) {
        let [nx, ny, nz] = vol.info.dims;
        let row = |y: usize, z: usize| {
            let at = (y + ny * (z - w.z0)) * nx;
            &w.data[at..at + nx]
        };
        let [bx, by] = vol.lattice.bricks;
        out.par_chunks_mut(BRICK_VOXELS)
            .enumerate()
            .for_each(|(b, stored)| {
                let mut brick = [Vec4::ZERO; BRICK_VOXELS];
                let (cx, cy, cz) = (b % bx, (b / bx) % by, b / (bx * by));
                for lz in 0..BRICK_EDGE {
                    let z = (z0 + cz * BRICK + lz).min(z1);
                    for ly in 0..BRICK_EDGE {
                        let y = (cy * BRICK + ly).min(ny - 1);
                        let c = row(y, z);
                        let (ym, yp) = (row(y.saturating_sub(1), z), row((y + 1).min(ny - 1), z));
                        let (zm, zp) = (row(y, z.saturating_sub(1)), row(y, (z + 1).min(nz - 1)));
                        let at = BRICK_EDGE * (ly + BRICK_EDGE * lz);
                        let out = &mut brick[at..at + BRICK_EDGE];
                        let x0 = cx * BRICK;
                        if x0 >= 1 && x0 + BRICK_EDGE < nx {
                            // Inside the volume's faces (most rows): neighbours from
                            // sliding windows, no clamping.
                            let inner = out
                                .iter_mut()
                                .zip(c[x0 - 1..].windows(3))
                                .zip(ym[x0..].iter().zip(&yp[x0..]))
                                .zip(zm[x0..].iter().zip(&zp[x0..]));
                            for (((o, v), (ym, yp)), (zm, zp)) in inner {
                                *o = Vec4::new(v[1], v[2] - v[0], yp - ym, zp - zm);
                            }
                            continue;
                        }
                        for (lx, o) in out.iter_mut().enumerate() {
                            let x = (x0 + lx).min(nx - 1);
                            // Central differences, one-sided at the volume's faces.
                            let dx = match x {
                                _ if nx == 1 => 0.0,
                                0 => c[1] - c[0],
                                x if x == nx - 1 => c[x] - c[x - 1],
                                x => c[x + 1] - c[x - 1],
                            };
                            *o = Vec4::new(c[x], dx, yp[x] - ym[x], zp[x] - zm[x]);
                        }
                    }
                }
                store(&brick, stored);
            });
    }

    /// Whether the voxels are held in half precision.
    pub fn is_half(&self) -> bool {
        !self.half.is_empty()
    }

    /// Memory held.
    pub fn bytes(&self) -> u64 {
        (self.voxels.len() * std::mem::size_of::<Vec4>() + self.half.len() * 8) as u64
    }
}

/// Voxels `b` as half-precision floats into `out`, four to a `u64` (F16C's conversion,
/// rounded to nearest; exact where [`Packed::halves`] says so).
///
/// # Safety
/// The processor has AVX2, FMA and F16C (half-precision packs are made only there).
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
)]
unsafe fn to_half(b: &[Vec4], out: &mut [u64]) {
    use std::arch::x86_64::{_mm_cvtps_ph, _mm_cvtsi128_si64, _MM_FROUND_TO_NEAREST_INT};
    for (o, &v) in out.iter_mut().zip(b) {
        *o = _mm_cvtsi128_si64(_mm_cvtps_ph::<_MM_FROUND_TO_NEAREST_INT>(v.into())) as u64;
    }
}

/// Without x86-64 no block is packed in half precision ([`Packed::halves`]).
#[cfg(not(target_arch = "x86_64"))]
unsafe fn to_half(_: &[Vec4], _: &mut [u64]) {
    unreachable!("half-precision packs need F16C")
}

/// Four half-precision floats as `v`'s lanes (F16C).
///
/// # Safety
/// `h` points into a pack; the caller runs where the processor has F16C (the x86-64-v3
/// kernels, [`crate::isa::fast`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
)]
#[inline]
unsafe fn from_half(h: *const u64) -> Vec4 {
    use std::arch::x86_64::{__m128i, _mm_cvtph_ps, _mm_loadl_epi64};
    // SAFETY: as the caller vouches.
    unsafe { Vec4::from(_mm_cvtph_ps(_mm_loadl_epi64(h as *const __m128i))) }
}

/// A block's half-precision voxels whose neighbours along x lie side by side
/// ([`PreparedVolume::half_pairs`]): [`PreparedVolume::blend_corner`] without its choice of
/// storage per sample.
#[derive(Clone, Copy, Debug)]
pub(crate) struct HalfPairs<'a> {
    half: &'a [u64],
    /// As [`Packed`]'s: lower corners below it have all eight voxels in `half`.
    corners: usize,
    /// Voxels from a lower corner to the upper one along y and z.
    dy: usize,
    dz: usize,
}

impl HalfPairs<'_> {
    /// [`PreparedVolume::blend_corner`]: the same bits.
    ///
    /// # Safety
    /// The caller runs where the processor has AVX2 and F16C (the x86-64-v3 kernels:
    /// half-precision pairs exist only there).
    #[inline(always)]
    pub unsafe fn blend(&self, base: usize, f: Vec3A) -> Vec4 {
        // As `blend_corner`'s one check: every voxel read is at most `base + 1 + dy + dz`.
        assert!(base < self.corners, "sample outside the packed block");
        #[cfg(target_arch = "x86_64")]
        // SAFETY: voxels `base + o` and `base + o + 1` for `o` in 0, dy, dz and dz + dy
        // are at most `base + 1 + dy + dz`, below the pack's length (checked above); the
        // instructions are the caller's to vouch for.
        return unsafe { blend_half_pairs(self.half.as_ptr().add(base), f, self.dy, self.dz) };
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("half-precision pairs need AVX2 and F16C (corner {base}, fractions {f})")
    }
}

/// [`PreparedVolume::blend8`] of half-precision voxels from `h`, whose neighbours along x
/// lie side by side (`dx` = 1): each of the four voxel rows' pair is one 16-byte read, and
/// two rows' blends along x, then the two halves' along y, go through one 8-wide
/// instruction each — the same operations lane for lane (`a + (b − a) · f`, along x, y,
/// then z), so the same bits, in about 28 instructions instead of 40 (the blend is a fifth
/// of the lean loop's).
///
/// # Safety
/// The voxels `h + o` and `h + o + 1` for `o` in 0, `dy`, `dz` and `dz + dy` must be in
/// one allocation; the processor must have AVX2 and F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
)]
#[inline]
unsafe fn blend_half_pairs(h: *const u64, f: Vec3A, dy: usize, dz: usize) -> Vec4 {
    use std::arch::x86_64::*;
    // SAFETY: the reads are of the voxels the caller vouches for, and so are the
    // instructions.
    unsafe {
        let row = |o: usize| _mm_loadu_si128(h.add(o) as *const __m128i);
        let (r00, r10, r01, r11) = (row(0), row(dy), row(dz), row(dz + dy));
        // Rows (y0, z0) and (y0, z1) side by side, their x-lower voxels in `a0` and
        // x-upper ones in `b0`; rows (y1, z0) and (y1, z1) in `a1` and `b1`.
        let a0 = _mm256_cvtph_ps(_mm_unpacklo_epi64(r00, r01));
        let b0 = _mm256_cvtph_ps(_mm_unpackhi_epi64(r00, r01));
        let a1 = _mm256_cvtph_ps(_mm_unpacklo_epi64(r10, r11));
        let b1 = _mm256_cvtph_ps(_mm_unpackhi_epi64(r10, r11));
        let l = |a, b, f| _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), f));
        let fx = _mm256_set1_ps(f.x);
        // [c00 | c01] and [c10 | c11], then [c0 | c1].
        let (c0, c1) = (l(a0, b0, fx), l(a1, b1, fx));
        let d = l(c0, c1, _mm256_set1_ps(f.y));
        let (lo, hi) = (_mm256_castps256_ps128(d), _mm256_extractf128_ps::<1>(d));
        Vec4::from(_mm_add_ps(
            lo,
            _mm_mul_ps(_mm_sub_ps(hi, lo), _mm_set1_ps(f.z)),
        ))
    }
}

/// Cubic B-spline weights of the four voxels `i − 1 ..= i + 2` at fraction `f`.
#[inline(always)]
fn bspline(f: f32) -> [f32; 4] {
    let g = 1.0 - f;
    let f2 = f * f;
    let f3 = f2 * f;
    [
        g * g * g * (1.0 / 6.0),
        (3.0 * f3 - 6.0 * f2 + 4.0) * (1.0 / 6.0),
        (-3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0) * (1.0 / 6.0),
        f3 * (1.0 / 6.0),
    ]
}

/// Derivatives of the B-spline weights with respect to `f`.
#[inline(always)]
fn bspline_d(f: f32) -> [f32; 4] {
    let g = 1.0 - f;
    [
        -0.5 * g * g,
        1.5 * f * f - 2.0 * f,
        -1.5 * f * f + f + 0.5,
        0.5 * f * f,
    ]
}

/// The four clamped voxel indices `i − 1 ..= i + 2` and the fraction of `x` along an
/// axis of `n` voxels.
#[inline(always)]
fn stencil(x: f32, n: usize) -> ([usize; 4], f32) {
    if n < 2 {
        return ([0; 4], 0.0);
    }
    let x = x.clamp(0.0, (n - 1) as f32);
    let i = (x as i32 as usize).min(n - 2);
    let c = |k: isize| (i as isize + k).clamp(0, n as isize - 1) as usize;
    ([c(-1), c(0), c(1), c(2)], x - i as f32)
}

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
    bricks: [usize; 2],
    /// Per axis, lower corner → its part of the bricked index ([`Self::brick_index`]
    /// as three table reads and two additions: the divisions, remainders and products
    /// per sample had cost the reference scene 8 %).
    offsets: [std::sync::Arc<[usize]>; 3],
    /// Voxels from a lower corner to the upper one along x, y and z inside a brick of
    /// [`Packed`] voxels (0 on a one-voxel axis, whose only voxel is both corners).
    pub brick_steps: [usize; 3],
}

/// Eight samples' lower corners ([`Lattice::corners8`]), lane by lane: what
/// [`Lattice::corner_ij`] gives one sample.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Corners8 {
    /// The corner's brick in the block and its place in the brick: the index among the
    /// block's [`Packed`] voxels is `brick · BRICK_VOXELS + within` ([`Self::base`]). (A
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

/// Lower corners per brick edge of [`Packed`] voxels.
const BRICK: usize = 8;
// (`Lattice::corners8_avx2` divides by it with a shift and a mask.)
const _: () = assert!(BRICK == 8);
/// Voxels per brick edge: a brick's corners and the one-voxel apron beyond them, so that
/// a sample's eight voxels lie in one brick.
const BRICK_EDGE: usize = BRICK + 1;
/// Voxels per brick.
const BRICK_VOXELS: usize = BRICK_EDGE * BRICK_EDGE * BRICK_EDGE;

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

    /// The lower corner of index-space `q` as an index among the bricked [`Packed`]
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
    fn corners8_one_by_one(&self, q: &[[f32; 8]; 3], z0: usize) -> Corners8 {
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

    /// Bytes of [`Packed`] voxels per slice of a block (bricks hold `BRICK` slices of
    /// corners), for the memory plan.
    pub fn packed_bytes_per_slice(&self) -> u64 {
        let [bx, by] = self.bricks;
        (bx * by * BRICK_VOXELS * std::mem::size_of::<Vec4>()).div_ceil(BRICK) as u64
    }

    /// Where lower corner `(i, j, k)` (k from the block's first slice) lies among a
    /// block's bricked [`Packed`] voxels.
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

impl PreparedVolume {
    /// Trilinear reconstruction of `data` (a window's slices from `z0`) at `q`.
    #[inline(always)]
    pub fn trilinear(&self, data: &[f32], z0: usize, q: Vec3) -> f32 {
        let [nx, ny, _] = self.info.dims;
        let [ax, ay, az] = self.axes;
        let (x0, x1, fx) = ax.at(q.x);
        let (y0, y1, fy) = ay.at(q.y);
        let (z0a, z1a, fz) = az.at(q.z);
        debug_assert!(z0a >= z0, "sample below the resident window");
        let row = |y: usize, z: usize| (y + ny * (z - z0)) * nx;
        let (r00, r10, r01, r11) = (row(y0, z0a), row(y1, z0a), row(y0, z1a), row(y1, z1a));
        let l = |r: usize| {
            let a = data[r + x0];
            a + (data[r + x1] - a) * fx
        };
        let c00 = l(r00);
        let c10 = l(r10);
        let c01 = l(r01);
        let c11 = l(r11);
        let c0 = c00 + (c10 - c00) * fy;
        let c1 = c01 + (c11 - c01) * fy;
        c0 + (c1 - c0) * fz
    }

    /// Trilinear value and central-difference gradient (per voxel step) at `q` from a
    /// block's [`Packed`] voxels: the same numbers as [`Self::trilinear`] and
    /// [`Self::gradient`] with [`Gradient::Central`].
    #[inline(always)]
    pub fn value_gradient(&self, p: &Packed, q: Vec3) -> (f32, Vec3) {
        let r = self.blend(p, q.into());
        (r.x, (Vec3A::new(r.y, r.z, r.w) * 0.5).into())
    }

    /// The trilinear blend of the packed voxels around `q`: the value, then the central
    /// differences across two voxel steps (half of them is the gradient), as the lean
    /// loop takes them.
    #[inline(always)]
    pub fn blend(&self, p: &Packed, q: Vec3A) -> Vec4 {
        debug_assert!(
            {
                let (za, zb, _) = self.axes[2].at(q.z);
                za >= p.z0 && zb <= p.z1
            },
            "sample outside the packed block"
        );
        let (base, f) = self.lattice.corner(q, p.z0);
        self.blend_corner(p, base, f)
    }

    /// [`Self::blend`] from the lower corner `base` and fractions `f` that
    /// [`Lattice::corner`] gives. Half-precision packs are read by an x86-64-v3 kernel
    /// ([`Self::blend_half`]), inlined where the caller is compiled for x86-64-v3 (the
    /// lean loop's copy, `Tracer::march_lean_v3`) and called elsewhere.
    #[inline(always)]
    pub fn blend_corner(&self, p: &Packed, base: usize, f: Vec3A) -> Vec4 {
        #[cfg(target_arch = "x86_64")]
        if p.is_half() {
            // SAFETY: half-precision packs are made only where the x86-64-v3 kernels run
            // (`Packed::halves`), on a processor with AVX2, FMA and F16C.
            return unsafe { self.blend_half(p, base, f) };
        }
        self.blend_f32(p, base, f)
    }

    /// The blend of a half-precision pack: pairwise where x-neighbours lie side by side,
    /// else voxel by voxel through F16C.
    ///
    /// # Safety
    /// The processor has AVX2 and F16C.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(
        enable = "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2"
    )]
    #[inline]
    unsafe fn blend_half(&self, p: &Packed, base: usize, f: Vec3A) -> Vec4 {
        if let Some(pairs) = self.half_pairs(p) {
            // SAFETY: as the caller vouches.
            return unsafe { pairs.blend(base, f) };
        }
        let [dx, dy, dz] = self.lattice.brick_steps;
        // One comparison for all eight reads: every index read is `base` plus a sum of
        // some of dx, dy and dz, so at most `base + dx + dy + dz`.
        assert!(base < p.corners, "sample outside the packed block");
        let h = p.half.as_ptr();
        // SAFETY: as in `blend_f32`, in `p.half`; F16C as the caller vouches.
        Self::blend8(f, [dx, dy, dz], |i| unsafe { from_half(h.add(base + i)) })
    }

    /// The blend of a single-precision pack.
    #[inline(always)]
    fn blend_f32(&self, p: &Packed, base: usize, f: Vec3A) -> Vec4 {
        let [dx, dy, dz] = self.lattice.brick_steps;
        // One comparison for all eight reads: every index read is `base` plus a sum of
        // some of dx, dy and dz, so at most `base + dx + dy + dz`.
        assert!(base < p.corners, "sample outside the packed block");
        let v = p.voxels.as_ptr();
        Self::blend8(f, [dx, dy, dz], |i| {
            debug_assert!(i <= dx + dy + dz);
            // SAFETY: `base + i <= base + dx + dy + dz` is below the pack's length
            // (`p.corners`, checked above).
            unsafe { *v.add(base + i) }
        })
    }

    /// Block `p`'s voxels as [`HalfPairs`], where they are held that way: in half
    /// precision (only where the x86-64-v3 kernels run), x-neighbours side by side.
    /// (Asked once per run, so that each sample's blend does not choose again.)
    #[inline(always)]
    pub fn half_pairs<'a>(&self, p: &'a Packed) -> Option<HalfPairs<'a>> {
        let [dx, dy, dz] = self.lattice.brick_steps;
        (p.is_half() && dx == 1).then_some(HalfPairs {
            half: &p.half,
            corners: p.corners,
            dy,
            dz,
        })
    }

    /// Ask for the cache lines of the eight voxels at lower corner `base` ahead of their
    /// reads: the four voxel rows' first lines, which hold the pairs along x but where a
    /// pair straddles two (prefetches into the L2 cache; nothing is read, nothing can
    /// fault).
    #[inline(always)]
    pub fn prefetch_corner(&self, p: &Packed, base: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
            let [_, dy, dz] = self.lattice.brick_steps;
            let (ptr, size) = if p.is_half() {
                (p.half.as_ptr() as *const i8, 8)
            } else {
                (p.voxels.as_ptr() as *const i8, 16)
            };
            for o in [0, dy, dz, dy + dz] {
                // SAFETY: a prefetch reads nothing and never faults; the address is only
                // worked out (`wrapping_add`), not dereferenced.
                unsafe { _mm_prefetch(ptr.wrapping_add((base + o) * size), _MM_HINT_T1) };
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (p, base);
    }

    /// The trilinear blend at fractions `f` of the eight voxels `at(0)`, `at(dx)`, …,
    /// `at(dz + dy + dx)` (the same operations whichever way they are stored).
    #[inline(always)]
    fn blend8(f: Vec3A, [dx, dy, dz]: [usize; 3], at: impl Fn(usize) -> Vec4) -> Vec4 {
        let (fx, fy, fz) = (f.x, f.y, f.z);
        let l = |a: Vec4, b: Vec4, f: f32| a + (b - a) * f;
        let c00 = l(at(0), at(dx), fx);
        let c10 = l(at(dy), at(dy + dx), fx);
        let c01 = l(at(dz), at(dz + dx), fx);
        let c11 = l(at(dz + dy), at(dz + dy + dx), fx);
        let c0 = l(c00, c10, fy);
        let c1 = l(c01, c11, fy);
        l(c0, c1, fz)
    }

    /// True when [`Packed`] blocks reproduce this volume's reconstruction and gradient
    /// `kind` (trilinear values, central differences).
    #[inline]
    pub fn packable(&self, kind: Gradient) -> bool {
        self.interp == Interpolation::Trilinear && kind == Gradient::Central
    }

    /// The nearest voxel's value of `data` at `q`.
    #[inline]
    pub fn nearest(&self, data: &[f32], z0: usize, q: Vec3) -> f32 {
        let [nx, ny, nz] = self.info.dims;
        let c = |x: f32, n: usize| (x + 0.5).floor().clamp(0.0, (n - 1) as f32) as i32 as usize;
        data[c(q.x, nx) + nx * (c(q.y, ny) + ny * (c(q.z, nz) - z0))]
    }

    /// Cubic B-spline reconstruction of `data` at `q`, and with `deriv` its gradient per
    /// voxel step (the analytic derivative of the same spline).
    #[inline]
    pub fn cubic(&self, data: &[f32], z0: usize, q: Vec3, deriv: bool) -> (f32, Vec3) {
        let [nx, ny, nz] = self.info.dims;
        let (ix, fx) = stencil(q.x, nx);
        let (iy, fy) = stencil(q.y, ny);
        let (iz, fz) = stencil(q.z, nz);
        debug_assert!(iz[0] >= z0, "stencil below the resident window");
        let (wx, wy, wz) = (bspline(fx), bspline(fy), bspline(fz));
        let (dx, dy, dz) = if deriv {
            (bspline_d(fx), bspline_d(fy), bspline_d(fz))
        } else {
            ([0.0; 4], [0.0; 4], [0.0; 4])
        };
        let (mut v, mut g) = (0.0f32, Vec3::ZERO);
        for c in 0..4 {
            let mut vz = 0.0f32;
            let mut gz = Vec3::ZERO;
            for b in 0..4 {
                let r = (iy[b] + ny * (iz[c] - z0)) * nx;
                let row = [
                    data[r + ix[0]],
                    data[r + ix[1]],
                    data[r + ix[2]],
                    data[r + ix[3]],
                ];
                let vx = row[0] * wx[0] + row[1] * wx[1] + row[2] * wx[2] + row[3] * wx[3];
                vz += vx * wy[b];
                if deriv {
                    let gx = row[0] * dx[0] + row[1] * dx[1] + row[2] * dx[2] + row[3] * dx[3];
                    gz += Vec3::new(gx * wy[b], vx * dy[b], vx * wy[b]);
                }
            }
            v += vz * wz[c];
            if deriv {
                g += Vec3::new(gz.x * wz[c], gz.y * wz[c], gz.z * dz[c]);
            }
        }
        (v, g)
    }

    /// The reconstructed scalar value at `q`.
    #[inline]
    pub fn value(&self, w: &Window, q: Vec3) -> f32 {
        match self.interp {
            Interpolation::Nearest => self.nearest(&w.data, w.z0, q),
            Interpolation::Trilinear => self.trilinear(&w.data, w.z0, q),
            Interpolation::Cubic => self.cubic(&w.data, w.z0, q, false).0,
        }
    }

    /// The classification cell at `q`, where the reconstructed value is `v`: the label
    /// volume's nearest label when there is one, else the value's cell.
    #[inline]
    pub fn cell_at(&self, w: &Window, q: Vec3, v: f32) -> u32 {
        match &w.labels {
            Some(l) => self.class.cell(self.nearest(l, w.z0, q)),
            None => self.class.cell(v),
        }
    }

    /// Gradient of the scalar field at `q` per voxel step along each axis, by the chosen
    /// estimator. Index space, so that "flat" means the same at every world scale; the
    /// world-space direction is this times `inv_spacing`.
    #[inline]
    pub fn gradient(&self, w: &Window, q: Vec3, kind: Gradient) -> Vec3 {
        match kind {
            Gradient::Central => self.central(w, q),
            Gradient::Sobel => self.sobel(w, q),
            Gradient::Cubic => self.cubic(&w.data, w.z0, q, true).1,
        }
    }

    /// The 3-D Sobel operator at voxel `(x, y, z)` (clamped at the volume's faces),
    /// normalised to value change per voxel.
    #[inline]
    fn sobel_at(&self, data: &[f32], z0: usize, x: usize, y: usize, z: usize) -> Vec3 {
        let [nx, ny, nz] = self.info.dims;
        let c = |i: usize, k: isize, n: usize| (i as isize + k).clamp(0, n as isize - 1) as usize;
        // Smoothing weights 1, 2, 1 across, derivative −1, 0, 1 along; sum of |weights|
        // per side is 16, so dividing by 32 gives the change per voxel.
        const S: [f32; 3] = [1.0, 2.0, 1.0];
        let mut g = Vec3::ZERO;
        for (kz, sz) in S.iter().enumerate() {
            let zz = c(z, kz as isize - 1, nz) - z0;
            for (ky, sy) in S.iter().enumerate() {
                let yy = c(y, ky as isize - 1, ny);
                let r = (yy + ny * zz) * nx;
                let (a, m, b) = (data[r + c(x, -1, nx)], data[r + x], data[r + c(x, 1, nx)]);
                let dz = (kz as f32 - 1.0) * sy;
                let dy = (ky as f32 - 1.0) * sz;
                g.x += (b - a) * sy * sz;
                let sum = a + 2.0 * m + b;
                g.y += dy * sum;
                g.z += dz * sum;
            }
        }
        g / 32.0
    }

    /// Sobel gradients at the eight voxels around `q`, blended trilinearly.
    #[inline]
    fn sobel(&self, w: &Window, q: Vec3) -> Vec3 {
        let [ax, ay, az] = self.axes;
        let (x0, x1, fx) = ax.at(q.x);
        let (y0, y1, fy) = ay.at(q.y);
        let (zl, zh, fz) = az.at(q.z);
        let g = |x, y, z| self.sobel_at(&w.data, w.z0, x, y, z);
        let lx = |y, z| {
            let a = g(x0, y, z);
            a + (g(x1, y, z) - a) * fx
        };
        let ly = |z| {
            let a = lx(y0, z);
            a + (lx(y1, z) - a) * fy
        };
        let a = ly(zl);
        a + (ly(zh) - a) * fz
    }

    /// Central differences of the reconstruction, one voxel either side (of a cubic
    /// reconstruction: its derivative).
    #[inline]
    fn central(&self, w: &Window, q: Vec3) -> Vec3 {
        if self.interp == Interpolation::Cubic {
            // Differences of the spline a voxel either side would reach beyond the
            // resident window; its own derivative needs only the stencil.
            return self.cubic(&w.data, w.z0, q, true).1;
        }
        self.central_trilinear(&w.data, w.z0, q)
    }

    /// Central differences of the trilinear reconstruction at `q`: since trilinear
    /// interpolation is linear in the voxels, `f(q + eₓ) − f(q − eₓ)` is the trilinear
    /// blend, with `q`'s own weights, of the voxels' central differences; so the gradient
    /// needs the 8 voxels around `q` and the 24 beyond their faces (32 reads, not 48).
    /// Differences at the volume's faces are one-sided.
    #[inline]
    fn central_trilinear(&self, data: &[f32], z0: usize, q: Vec3) -> Vec3 {
        let [nx, ny, nz] = self.info.dims;
        let [ax, ay, az] = self.axes;
        let (x0, x1, fx) = ax.at(q.x);
        let (y0, y1, fy) = ay.at(q.y);
        let (za, zb, fz) = az.at(q.z);
        let (xm, xp) = (x0.saturating_sub(1), (x1 + 1).min(nx - 1));
        let (ym, yp) = (y0.saturating_sub(1), (y1 + 1).min(ny - 1));
        let (zm, zp) = (za.saturating_sub(1).max(z0), (zb + 1).min(nz - 1));
        let at = |x: usize, y: usize, z: usize| data[x + nx * (y + ny * (z - z0))];
        // The 8 voxels around q: c[z][y][x].
        let c = [
            [
                [at(x0, y0, za), at(x1, y0, za)],
                [at(x0, y1, za), at(x1, y1, za)],
            ],
            [
                [at(x0, y0, zb), at(x1, y0, zb)],
                [at(x0, y1, zb), at(x1, y1, zb)],
            ],
        ];
        let lerp = |a: f32, b: f32, f: f32| a + (b - a) * f;
        // Blend 8 corner values d[z][y][x] with q's weights.
        let blend = |d: [[[f32; 2]; 2]; 2]| {
            let y0v = lerp(
                lerp(d[0][0][0], d[0][0][1], fx),
                lerp(d[0][1][0], d[0][1][1], fx),
                fy,
            );
            let y1v = lerp(
                lerp(d[1][0][0], d[1][0][1], fx),
                lerp(d[1][1][0], d[1][1][1], fx),
                fy,
            );
            lerp(y0v, y1v, fz)
        };
        let zs = [za, zb];
        let ys = [y0, y1];
        let mut dx = [[[0.0; 2]; 2]; 2];
        let mut dy = [[[0.0; 2]; 2]; 2];
        let mut dz = [[[0.0; 2]; 2]; 2];
        for k in 0..2 {
            for j in 0..2 {
                // Along x: corner x0 differs x1 − (x0 − 1), corner x1 differs (x1 + 1) − x0.
                dx[k][j][0] = c[k][j][1] - at(xm, ys[j], zs[k]);
                dx[k][j][1] = at(xp, ys[j], zs[k]) - c[k][j][0];
            }
        }
        let xs = [x0, x1];
        for k in 0..2 {
            for i in 0..2 {
                dy[k][0][i] = c[k][1][i] - at(xs[i], ym, zs[k]);
                dy[k][1][i] = at(xs[i], yp, zs[k]) - c[k][0][i];
            }
        }
        for j in 0..2 {
            for i in 0..2 {
                dz[0][j][i] = c[1][j][i] - at(xs[i], ys[j], zm);
                dz[1][j][i] = at(xs[i], ys[j], zp) - c[0][j][i];
            }
        }
        Vec3::new(blend(dx), blend(dy), blend(dz)) * 0.5
    }

    /// True when the label volume, not the scalar, decides the material (boundaries
    /// between samples then sit at the midpoint).
    #[inline]
    pub fn midpoint_boundaries(&self) -> bool {
        self.has_labels || self.interp == Interpolation::Nearest || self.class.is_labels()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::prepare::volume_key;
    use brewster_scene::{Classification, Scene, VolumeLayer};
    use brewster_volume::{Grid, Range, ScalarData};
    use proptest::prelude::*;
    use std::sync::Arc;

    /// A prepared volume of `dims` with pseudo-random voxels in [−20, 80), and all its
    /// slices.
    fn volume(dims: [usize; 3], seed: u32) -> (PreparedVolume, Window) {
        volume_of(dims, seed, |v| v * 100.0 - 20.0)
    }

    /// [`volume`] with the voxels `value` makes of uniform numbers in [0, 1).
    fn volume_of(
        dims: [usize; 3],
        seed: u32,
        value: impl Fn(f32) -> f32,
    ) -> (PreparedVolume, Window) {
        let n = dims.iter().product::<usize>();
        let data: Vec<f32> = (0..n as u32)
            .map(|i| value(brewster_math::hash::uniform(seed as u64, 0, i as u64, 7, 0)))
            .collect();
        prepared(dims, Vec3::new(0.7, 1.0, 2.5), data)
    }

    /// A prepared volume of `data` (x fastest), visible from 30 up, and all its slices.
    pub(crate) fn prepared(
        dims: [usize; 3],
        spacing: Vec3,
        data: Vec<f32>,
    ) -> (PreparedVolume, Window) {
        let s = Scene {
            volume: Some(VolumeLayer {
                source: Arc::new(Grid {
                    dims,
                    spacing,
                    origin: Vec3::ZERO,
                    direction: brewster_math::Mat3::IDENTITY,
                    data: ScalarData::F32(data.clone()),
                }),
                labels: None,
                classification: Classification::ranges(&[Range {
                    from: 30.0,
                    to: f32::INFINITY,
                    material: 0,
                }]),
                interpolation: Interpolation::Trilinear,
            }),
            ..Scene::default()
        };
        let key = volume_key(&s, 0.5).expect("volume");
        let v = PreparedVolume::new(&s, &[], 0.5, key).expect("volume");
        let w = Window {
            z0: 0,
            z1: dims[2] - 1,
            data,
            labels: None,
        };
        (v, w)
    }

    /// Coordinates that test the clamps: ordinary ones, the axis's ends, beyond them,
    /// −0, infinities and NaN.
    fn coordinate() -> impl Strategy<Value = f32> {
        prop_oneof![
            4 => -3.0f32..32.0,
            1 => prop::sample::select(vec![
                0.0f32, -0.0, 1.0, 5.0, 6.0, 7.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN,
                -1e-30, 1e30,
            ]),
        ]
    }

    proptest! {
        /// The lattice finds every axis's lower corner and fraction exactly as that
        /// axis's [`Axis::at`] does (bit for bit, NaN, −0 and infinities included), for
        /// axes of one voxel and more, and the BSP's 2-D cell of the sample.
        #[test]
        fn a_lattice_corner_is_each_axis_at(
            dims in prop::array::uniform3(1usize..30),
            q in prop::array::uniform3(coordinate()),
        ) {
            let lattice = Lattice::new(dims);
            let (base, f) = lattice.corner(Vec3A::from_array(q), 0);
            let at: Vec<_> = (0..3).map(|a| Axis::new(dims[a]).at(q[a])).collect();
            // The corner's index among bricks of 8³ corners with their 9³ voxels.
            let (b, l) = (|a: usize| at[a].0 / 8, |a: usize| at[a].0 % 8);
            let bricks = [(dims[0].max(2) - 2) / 8 + 1, (dims[1].max(2) - 2) / 8 + 1];
            let brick = (b(2) * bricks[1] + b(1)) * bricks[0] + b(0);
            prop_assert_eq!(base, brick * 729 + l(0) + 9 * (l(1) + 9 * l(2)));
            prop_assert_eq!(
                [f.x.to_bits(), f.y.to_bits(), f.z.to_bits()],
                [at[0].2.to_bits(), at[1].2.to_bits(), at[2].2.to_bits()]
            );
            let steps = [at[0].1 - at[0].0, (at[1].1 - at[1].0) * 9, (at[2].1 - at[2].0) * 81];
            prop_assert_eq!(lattice.brick_steps, steps);
            // Its x and y indices are the BSP's 2-D cell (what the lean loop's empty-space
            // test reads).
            let (_, _, [i, j, _]) = lattice.corner_ij(Vec3A::from_array(q), 0);
            prop_assert_eq!([i, j], [crate::bsp::cell_of(q[0], dims[0]), crate::bsp::cell_of(q[1], dims[1])]);
        }

        /// Eight samples' corners side by side are each sample's own, bit for bit (NaN,
        /// −0 and infinities included), and where a sample lies at or above the block's
        /// first slice its index is [`Lattice::corner_ij`]'s.
        #[test]
        fn eight_corners_at_once_are_each_samples_own(
            dims in prop::array::uniform3(1usize..40),
            q in prop::array::uniform3(prop::array::uniform8(coordinate())),
            z0 in 0usize..30,
        ) {
            let lattice = Lattice::new(dims);
            let z0 = z0.min(dims[2].saturating_sub(2));
            // The x-86-64-v3 kernel where the processor has it (else the portable one,
            // which this compares with itself).
            let wide = if crate::isa::fast() {
                lattice.corners8::<true>(&q, z0)
            } else {
                lattice.corners8::<false>(&q, z0)
            };
            let one = lattice.corners8_one_by_one(&q, z0);
            prop_assert_eq!(wide.brick, one.brick);
            prop_assert_eq!(wide.within, one.within);
            prop_assert_eq!(wide.ijk, one.ijk);
            prop_assert_eq!(wide.f.map(|f| f.map(f32::to_bits)), one.f.map(|f| f.map(f32::to_bits)));
            for l in 0..8 {
                let at = Vec3A::new(q[0][l], q[1][l], q[2][l]);
                let (_, f, ijk) = lattice.corner_ij(at, 0);
                prop_assert_eq!(wide.ijk.map(|a| a[l]), ijk);
                prop_assert_eq!(wide.f(l).to_array().map(f32::to_bits), f.to_array().map(f32::to_bits));
                if ijk[2] as usize >= z0 {
                    prop_assert_eq!(wide.base(l), lattice.corner_ij(at, z0).0, "lane {}", l);
                }
            }
        }

        /// A block's packed voxels give exactly (bit for bit) the trilinear value and the
        /// central-difference gradient the unpacked window gives, inside and at the faces,
        /// for volumes one voxel thin along any axis, across several bricks, and for a
        /// block packed from its own window (one slice beyond each end) as for the whole
        /// volume; in single and half precision (the latter pairwise, [`HalfPairs`], where
        /// x has more than one voxel).
        #[test]
        fn packed_blocks_reproduce_trilinear_values_and_central_gradients_exactly(
            nx in 1usize..22, ny in 1usize..22, nz in 1usize..24, seed in 0u32..1000,
            fx in -0.2f32..1.2, fy in -0.2f32..1.2, gaps in 1usize..4, block in 0usize..8,
            integer in any::<bool>(),
        ) {
            // Integers of up to 1024 in magnitude are packed in half precision (where the
            // build has F16C), other values in single precision.
            let (v, full) = if integer {
                volume_of([nx, ny, nz], seed, |v| (v * 2048.0 - 1024.0).round())
            } else {
                volume([nx, ny, nz], seed)
            };
            let plan = crate::blocks::BlockPlan::new(nz, gaps);
            let j = block % plan.len();
            let (z0, z1) = (plan.planes[j], plan.planes[j + 1]);
            // The block's own window, as a streamed block holds it.
            let (wa, wb) = (z0.saturating_sub(1), (z1 + 1).min(nz - 1));
            let n = nx * ny;
            let window = Window {
                z0: wa,
                z1: wb,
                data: full.data[wa * n..(wb + 1) * n].to_vec(),
                labels: None,
            };
            let packed = Packed::build(&v, &window, z0, z1);
            prop_assert_eq!(packed.half.is_empty(), !(integer && crate::isa::fast()));
            for k in 0..=8 {
                let fz = k as f32 / 8.0;
                let qz = z0 as f32 + fz * (z1 - z0) as f32;
                if !plan.slab(j).owns(qz) {
                    continue; // the next block's
                }
                let q = Vec3::new(fx * (nx - 1) as f32, fy * (ny - 1) as f32, qz);
                let (value, g) = v.value_gradient(&packed, q);
                prop_assert_eq!(value.to_bits(), v.trilinear(&full.data, 0, q).to_bits());
                let want = v.gradient(&full, q, Gradient::Central);
                prop_assert_eq!(
                    [g.x.to_bits(), g.y.to_bits(), g.z.to_bits()],
                    [want.x.to_bits(), want.y.to_bits(), want.z.to_bits()],
                    "at {:?}: {:?} vs {:?}", q, g, want
                );
            }
        }
    }

    /// Half precision only where it is exact: integers up to 1024 in magnitude (their
    /// differences up to 2048), not 1025 or a fraction.
    #[test]
    fn only_exact_numbers_are_packed_in_half_precision() {
        let f16c = crate::isa::fast();
        for (top, half) in [(1024.0, f16c), (1025.0, false), (1023.5, false)] {
            let (v, w) = volume_of([9, 7, 5], 3, |u| if u < 0.5 { -top } else { top });
            let p = Packed::build(&v, &w, 0, 4);
            assert_eq!(!p.half.is_empty(), half, "values ±{top}");
            let q = Vec3::new(3.3, 2.7, 1.5);
            let (value, g) = v.value_gradient(&p, q);
            assert_eq!(
                value.to_bits(),
                v.trilinear(&w.data, 0, q).to_bits(),
                "±{top}"
            );
            let want = v.gradient(&w, q, Gradient::Central);
            assert_eq!(
                g.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits)
            );
        }
    }
}
