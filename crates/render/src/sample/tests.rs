//! The reconstructions against their definitions, packed blocks against the general
//! path, the lattice's eight-wide corners against one at a time.

use super::*;
use crate::lattice::{Axis, Lattice};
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
fn volume_of(dims: [usize; 3], seed: u32, value: impl Fn(f32) -> f32) -> (PreparedVolume, Window) {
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
        let plan = crate::slabs::BlockPlan::new(nz, gaps);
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
        prop_assert_eq!(!packed.is_half(), !(integer && crate::isa::fast()));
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
        assert_eq!(p.is_half(), half, "values ±{top}");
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
