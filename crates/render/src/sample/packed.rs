//! Packed blocks: each voxel as `(value, Δx, Δy, Δz)` in bricks, single or half
//! precision ([`Packed`]), and the blends that read them — one 4-wide trilinear blend
//! gives value and central gradient together; half-precision pairs along x
//! ([`HalfPairs`]) in the x86-64-v3 kernels.

use super::*;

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
/// have just read (in x-fastest rows of the whole block they leave each row after a few
/// samples). The apron costs (9/8)³ = 1.42 × the memory.
#[derive(Debug)]
pub(crate) struct Packed {
    /// First and last slice held (a block's `p_j ..= p_{j+1}`: every corner of the
    /// samples it owns).
    pub z0: usize,
    pub z1: usize,
    voxels: Vec<Vec4>,
    /// The same numbers as half-precision floats, 8 bytes a voxel instead of 16, where
    /// every one of them is one exactly ([`Packed::halves`]; `voxels` is then empty):
    /// half the cache lines from beyond the L2 cache, the same bits.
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

impl PreparedVolume {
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
}
