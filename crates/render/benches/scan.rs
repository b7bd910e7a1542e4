//! What the scanning pipeline's options cost: BSP trees on and off, block thickness, on
//! the demo and on a sparse volume (issue 3's "time saved" benchmark).
//!
//! `cargo bench -p brewster-render --bench scan`

use brewster_math::{CameraDesc, Vec3};
use brewster_render::{Renderer, ScanOptions};
use brewster_scene::{
    Classification, Interpolation, Light, LightKind, Material, Scene, VolumeLayer,
};
use brewster_volume::{Grid, Range, ScalarData};
use criterion::{criterion_group, criterion_main, Criterion};
use std::sync::Arc;

/// Twelve small blobs in an empty 192³ grid, 512×512.
fn sparse() -> Scene {
    let n = 192usize;
    let mut v = vec![0.0f32; n * n * n];
    let blobs: Vec<(f32, f32, f32, f32)> = (0..12)
        .map(|i| {
            let f = i as f32;
            (
                30.0 + (f * 37.0) % 130.0,
                30.0 + (f * 53.0) % 130.0,
                30.0 + (f * 71.0) % 130.0,
                6.0 + (f * 3.0) % 10.0,
            )
        })
        .collect();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32);
                let mut best = 0.0f32;
                for &(x, y, z, r) in &blobs {
                    best = best.max(100.0 + 20.0 * (r - (p - Vec3::new(x, y, z)).length()));
                }
                v[i + n * (j + n * k)] = best;
            }
        }
    }
    let mut s = Scene::default();
    let soft = s
        .materials
        .add(Material::new("soft", Vec3::new(0.9, 0.6, 0.4), 0.05));
    let hard = s.materials.add(Material::new("hard", Vec3::ONE, 0.8));
    s.volume = Some(VolumeLayer {
        source: Arc::new(Grid {
            dims: [n; 3],
            spacing: Vec3::ONE,
            origin: Vec3::ZERO,
            direction: brewster_math::Mat3::IDENTITY,
            data: ScalarData::F32(v),
        }),
        labels: None,
        classification: Classification::ranges(&[
            Range {
                from: 60.0,
                to: 150.0,
                material: soft,
            },
            Range {
                from: 150.0,
                to: 1e9,
                material: hard,
            },
        ]),
        interpolation: Interpolation::Trilinear,
    });
    s.lights.push(Light {
        kind: LightKind::Directional {
            dir: Vec3::new(1.0, 1.0, -1.0),
        },
        color: Vec3::ONE,
        intensity: 1.0,
        shadows: false,
    });
    s.camera = CameraDesc {
        from: Vec3::new(-250.0, -200.0, 350.0),
        at: Vec3::splat(96.0),
        ..CameraDesc::default()
    };
    s
}

fn scan(c: &mut Criterion) {
    let scenes = [("demo", brewster_scene::demo()), ("sparse", sparse())];
    let configs = [
        // (What `brewster render` runs: the whole volume resident, BSP, packed voxels.)
        ("in-core", ScanOptions::default()),
        (
            "one-block-no-bsp",
            ScanOptions {
                no_bsp: true,
                ..ScanOptions::default()
            },
        ),
        (
            "8-slice-no-bsp",
            ScanOptions {
                no_bsp: true,
                block_slices: Some(8),
                ..ScanOptions::default()
            },
        ),
        (
            "8-slice-bsp",
            ScanOptions {
                block_slices: Some(8),
                ..ScanOptions::default()
            },
        ),
        (
            "16-slice-bsp",
            ScanOptions {
                block_slices: Some(16),
                ..ScanOptions::default()
            },
        ),
    ];
    let mut g = c.benchmark_group("scan");
    g.sample_size(10);
    for (sname, scene) in &scenes {
        for (cname, o) in configs {
            let mut r = Renderer::new(0).expect("threads").with_options(o);
            let f = r.render(scene, "probe").expect("renders");
            eprintln!(
                "{sname}/{cname}: {} samples read, {} skipped",
                f.stats.volume_samples, f.stats.samples_skipped
            );
            g.bench_function(format!("{sname}/{cname}"), |b| {
                b.iter(|| r.render(scene, "bench").expect("render"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, scan);
criterion_main!(benches);
