//! Projections (`set("blend", "mip" | "minip" | "average")`): through an axis-aligned
//! orthographic view with nearest interpolation, each pixel shows the maximum, minimum
//! or mean of the voxels along its axis, exactly; opaque geometry in front of the volume
//! hides it; skipping by the BSP's value ranges reads fewer voxels without changing a
//! bit; the determinism rule holds.

mod common;

use brewster_geometry::Cuboid;
use brewster_math::{Aabb, CameraDesc, Projection, Vec3};
use brewster_render::{Renderer, ScanOptions};
use brewster_scene::{
    Blend, Classification, Grid, Interpolation, Material, Role, Scene, SceneObject, Shading,
    Transfer, VolumeLayer,
};
use brewster_volume::ScalarData;
use std::sync::Arc;

/// `nx × ny × nz` voxels of pseudo-random whole values in 0..=255 (a hash of the index).
fn noise(nx: usize, ny: usize, nz: usize) -> Grid {
    let v = (0..nx * ny * nz)
        .map(|i| {
            let h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
            (h % 256) as f32
        })
        .collect();
    Grid {
        dims: [nx, ny, nz],
        spacing: Vec3::ONE,
        origin: Vec3::ZERO,
        direction: brewster_math::Mat3::IDENTITY,
        data: ScalarData::F32(v),
    }
}

const N: [usize; 3] = [24, 10, 9];

/// The noise volume through a grey ramp (value / 255, fully opaque), nearest voxels,
/// seen along +x by an orthographic camera whose pixels sit on the voxel columns and
/// whose samples, one voxel apart, fall on the voxel centres (the volume's box is that of
/// its voxel centres: the first and the last centre are its faces).
fn scene(blend: Blend) -> Scene {
    let mut s = Scene::default();
    let mut m = Material::new("grey", Vec3::ONE, 1.0);
    m.shading = Shading::None;
    let m = s.materials.add(m);
    let tf = Transfer::new(
        vec![(0.0, 1.0), (255.0, 1.0)],
        vec![(0.0, [0.0, 0.0, 0.0]), (255.0, [1.0, 1.0, 1.0])],
        1.0,
    )
    .unwrap();
    s.volume = Some(VolumeLayer {
        source: Arc::new(noise(N[0], N[1], N[2])),
        labels: None,
        classification: Classification::transfer(tf, m),
        interpolation: Interpolation::Nearest,
    });
    // Pixel (i, j) looks along the voxel column y = N[1] − 1 − i, z = N[2] − 1 − j (right
    // on the picture is −y, looking along +x with z up).
    let (cy, cz) = ((N[1] as f32 - 1.0) * 0.5, (N[2] as f32 - 1.0) * 0.5);
    s.camera = CameraDesc {
        from: Vec3::new(-20.0, cy, cz),
        at: Vec3::new(0.0, cy, cz),
        up: Vec3::Z,
        projection: Projection::Orthographic {
            height: N[2] as f32,
        },
        ..CameraDesc::default()
    };
    s.settings.width = N[1] as u32;
    s.settings.height = N[2] as u32;
    s.settings.step = 1.0;
    s.settings.min_transmittance = 0.0;
    s.settings.jitter = false;
    s.settings.blend = blend;
    s
}

/// The pixels whose rays run inside the volume's box, not along its faces.
fn interior() -> impl Iterator<Item = (usize, usize)> {
    (1..N[2] - 1).flat_map(|j| (1..N[1] - 1).map(move |i| (i, j)))
}

/// The voxels along pixel `(i, j)`'s column.
fn column(g: &Grid, i: usize, j: usize) -> Vec<f32> {
    let ScalarData::F32(v) = &g.data else {
        unreachable!()
    };
    let (y, z) = (N[1] - 1 - i, N[2] - 1 - j);
    (0..N[0]).map(|x| v[x + N[0] * (y + N[1] * z)]).collect()
}

#[test]
fn axis_aligned_projections_are_the_columns_maximum_minimum_and_mean() {
    let g = noise(N[0], N[1], N[2]);
    for blend in [Blend::Maximum, Blend::Minimum, Blend::Average] {
        let f = Renderer::new(2)
            .unwrap()
            .render(&scene(blend), "p")
            .unwrap();
        for (i, j) in interior() {
            let c = column(&g, i, j);
            let want = match blend {
                Blend::Maximum => c.iter().cloned().fold(f32::MIN, f32::max) as f64,
                Blend::Minimum => c.iter().cloned().fold(f32::MAX, f32::min) as f64,
                _ => c.iter().map(|&v| v as f64).sum::<f64>() / c.len() as f64,
            };
            let p = j * N[1] + i;
            // Fully opaque (1 − 10⁻⁷ as the transfer function stores it): the value
            // shown is the colour's grey.
            let got = f.color[p].x as f64 * 255.0 / f.alpha[p] as f64;
            let tolerance = if blend == Blend::Average { 1e-3 } else { 1e-4 };
            assert!(
                (got - want).abs() < tolerance,
                "{blend}: pixel ({i}, {j}) shows {got}, the column's value is {want}"
            );
            if blend != Blend::Average {
                assert_eq!((got.round() - want).abs(), 0.0, "{blend} ({i}, {j})");
            }
        }
    }
}

#[test]
fn opaque_geometry_in_front_hides_the_projection_and_behind_it_is_hidden() {
    let mut s = scene(Blend::Maximum);
    let mut wall = Material::new("wall", Vec3::new(0.2, 0.4, 0.9), 1.0);
    wall.shading = Shading::None;
    let wall = s.materials.add(wall);
    // A slab covering the left half of the picture in front of the volume, and one
    // covering all of it behind.
    for (lo, hi) in [
        (Vec3::new(-5.0, 4.5, -1.0), Vec3::new(-4.0, 11.0, 10.0)),
        (Vec3::new(40.0, -1.0, -1.0), Vec3::new(41.0, 11.0, 10.0)),
    ] {
        s.objects.push(SceneObject {
            object: Arc::new(Cuboid {
                aabb: Aabb::new(lo, hi),
            }),
            material: wall,
            role: Role::Visible,
        });
    }
    let plain = Renderer::new(1)
        .unwrap()
        .render(&scene(Blend::Maximum), "p")
        .unwrap();
    let f = Renderer::new(1).unwrap().render(&s, "p").unwrap();
    for (i, j) in interior() {
        let p = j * N[1] + i;
        if i <= 4 {
            assert!(
                (f.color[p] - Vec3::new(0.2, 0.4, 0.9)).abs().max_element() < 1e-6,
                "({i}, {j}): {:?}",
                f.color[p]
            );
        } else {
            // The projection (opaque) in front of the wall behind it.
            assert!(
                (f.color[p] - plain.color[p]).abs().max_element() < 1e-4,
                "({i}, {j}): {:?} vs {:?}",
                f.color[p],
                plain.color[p]
            );
        }
    }
}

#[test]
fn skipping_by_value_ranges_reads_less_and_changes_nothing() {
    // A real-sized case: the demo's phantom, from an oblique angle.
    for blend in [Blend::Maximum, Blend::Minimum] {
        let mut s = brewster_scene::demo();
        s.settings.width = 64;
        s.settings.height = 48;
        s.settings.blend = blend;
        let skipping = Renderer::new(2).unwrap().render(&s, "s").unwrap();
        let reading = Renderer::new(2)
            .unwrap()
            .with_options(ScanOptions {
                no_bsp: true,
                ..ScanOptions::default()
            })
            .render(&s, "s")
            .unwrap();
        assert!(
            skipping.color == reading.color && skipping.depth == reading.depth,
            "{blend}"
        );
        assert!(
            skipping.stats.volume_samples * 2 < reading.stats.volume_samples,
            "{blend}: {} read with skipping, {} without",
            skipping.stats.volume_samples,
            reading.stats.volume_samples
        );
        common::same_bits_for_threads_blocks_and_streaming(&s);
        common::same_bits_in_tiles(&s, 3, 2);
    }
}
