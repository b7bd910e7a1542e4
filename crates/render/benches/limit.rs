//! The limit (issue 9): the sample loop on a resident block against what the machine
//! allows. One thread throughout, so the figures are per core:
//! - `sample_loop/*`: a dense 128³ volume filling the view, one block, every sample read
//!   and classified; unlit (value + cell + compositing) and lit (plus gradient, normal and
//!   Phong) — samples per second per core;
//! - `bandwidth/read`: summing a 256 MiB array of f32 — the memory read bandwidth a core
//!   gets, the bound for a loop that would stream voxels from memory.
//!
//! `cargo bench -p brewster-render --bench limit`; figures go into docs/performance.md.

use brewster_math::{CameraDesc, Vec3};
use brewster_render::{Renderer, ScanOptions};
use brewster_scene::{Classification, Grid, Interpolation, Material, Scene, Shading, VolumeLayer};
use brewster_volume::{Range, ScalarData};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use std::sync::Arc;

/// A dense, smooth volume seen face on: every ray crosses all 128 slices.
fn dense(lit: bool) -> Scene {
    let n = 128usize;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (x, y, z) = (i as f32, j as f32, k as f32);
                v.push(
                    100.0 + 40.0 * (x * 0.11).sin() * (y * 0.07).cos() + 20.0 * (z * 0.05).sin(),
                );
            }
        }
    }
    let mut s = Scene::default();
    let mut m = Material::new("tissue", Vec3::new(0.9, 0.7, 0.6), 0.002);
    if !lit {
        m.shading = Shading::None;
    }
    let m = s.materials.add(m);
    s.volume = Some(VolumeLayer {
        source: Arc::new(Grid {
            dims: [n; 3],
            spacing: Vec3::ONE,
            origin: Vec3::ZERO,
            direction: brewster_math::Mat3::IDENTITY,
            data: ScalarData::F32(v),
        }),
        labels: None,
        classification: Classification::ranges(&[Range {
            from: 0.0,
            to: f32::INFINITY,
            material: m,
        }]),
        interpolation: Interpolation::Trilinear,
    });
    s.camera = CameraDesc {
        from: Vec3::new(63.5, 63.5, -400.0),
        at: Vec3::new(63.5, 63.5, 63.5),
        up: Vec3::Y,
        fov_deg: 12.0,
        ..CameraDesc::default()
    };
    s.settings.width = 256;
    s.settings.height = 256;
    s.settings.min_transmittance = 0.0;
    s
}

fn sample_loop(c: &mut Criterion) {
    let mut g = c.benchmark_group("sample_loop");
    g.sample_size(10);
    // One thread, no empty space to skip; the whole volume as one block (each ray runs
    // through all of it before the next: the cache sees the volume) or the in-core plan's
    // 16-slice blocks (every ray crosses one block before any enters the next).
    for (lit, slices) in [(false, 128), (true, 128), (false, 16), (true, 16)] {
        let scene = dense(lit);
        let mut r = Renderer::new(1).expect("pool").with_options(ScanOptions {
            block_slices: Some(slices),
            no_bsp: true,
            ..ScanOptions::default()
        });
        let name = format!(
            "{}_{}_slice_blocks",
            if lit { "lit" } else { "unlit" },
            slices
        );
        let probe = r.render(&scene, "probe").expect("renders");
        eprintln!(
            "sample loop ({name}): {} volume samples per frame, {:.3} s",
            probe.stats.volume_samples, probe.stats.wall_s
        );
        g.throughput(Throughput::Elements(probe.stats.volume_samples));
        g.bench_function(&name, |b| {
            b.iter(|| r.render(&scene, "bench").expect("render"))
        });
    }
    g.finish();
}

fn bandwidth(c: &mut Criterion) {
    let n = 64 << 20; // 256 MiB of f32
    let v: Vec<f32> = (0..n).map(|i| (i % 1000) as f32).collect();
    let mut g = c.benchmark_group("bandwidth");
    g.sample_size(10);
    g.throughput(Throughput::Bytes((n * 4) as u64));
    g.bench_function("read", |b| {
        b.iter(|| {
            // Eight accumulators so the adds do not serialise; the compiler vectorises it.
            let mut acc = [0.0f32; 8];
            for ch in v.chunks_exact(8) {
                for k in 0..8 {
                    acc[k] += ch[k];
                }
            }
            black_box(acc.iter().sum::<f32>())
        })
    });
    g.finish();
}

criterion_group!(benches, sample_loop, bandwidth);
criterion_main!(benches);
