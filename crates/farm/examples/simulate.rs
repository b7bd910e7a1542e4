//! The scheduler simulation of `docs/farm.md`: the partitioner's makespan for farms of
//! 2 to 1000 heterogeneous slaves, as a pure function of slave speeds, per-pixel costs
//! and per-job latencies (no sockets). The cost map is a real one: the side view of the
//! head phantom rendered here, stretched to a 4096² frame.
//!
//! `cargo run --release -p brewster-farm --example simulate`

use brewster_farm::partition::{simulate, Axis, CostMap};
use brewster_math::{CameraDesc, Vec3};
use std::sync::Arc;

mod common;
use common::u;

fn main() {
    let grid = Arc::new(brewster_volume::phantom::head([96, 118, 124], 1.9));
    let mut s = brewster_scene::demo_with(grid);
    s.settings.width = 512;
    s.settings.height = 512;
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -560.0, 5.0),
        at: Vec3::new(0.0, -10.0, 5.0),
        up: Vec3::Z,
        fov_deg: 32.0,
        ..s.camera
    };
    let frame = brewster_render::Renderer::new(0)
        .expect("threads")
        .render(&s, "cost")
        .expect("render");
    let mut small = CostMap::uniform(512, 512);
    small.paste(&brewster_render::Region::full(512, 512), &frame.cost);
    let map = small.upsample(4096, 4096);
    let total: f64 = map.cost.iter().map(|&c| c as f64).sum();
    // Work units per second of one slave of speed 1: one core of this machine.
    let unit_speed = {
        let units: f64 = small.cost.iter().map(|&c| c as f64).sum();
        units / frame.stats.wall_s / 2.0
    };
    println!(
        "cost map: 4096² from a 512² render, {:.3e} units; one core ≈ {:.3e} units/s",
        total, unit_speed
    );
    println!();
    println!("| slaves | speeds | latency | ideal (s) | speed-aware makespan (s) | efficiency | equal split (s) | efficiency | speed-aware, ±20 % speed error (s) |");
    println!("|---:|---|---|---:|---:|---:|---:|---:|---:|");
    for &n in &[2usize, 4, 16, 100, 1000] {
        for (label, spread) in [("equal", 0.0), ("0.25–4×", 1.0)] {
            // Speeds log-uniform over [1/4, 4] × one core, latencies 1–20 ms.
            let speeds: Vec<f64> = (0..n)
                .map(|i| unit_speed * 4f64.powf(spread * (2.0 * u(i as u64, 1) - 1.0)))
                .collect();
            let lat: Vec<f64> = (0..n).map(|i| 0.001 + 0.019 * u(i as u64, 2)).collect();
            let aware = simulate(&map, &speeds, &lat, Axis::Rows);
            // The makespan of a split planned with `planned` speeds, run at the true ones.
            let run_at_true_speeds = |planned: &[f64]| {
                let r = brewster_farm::partition::partition(&map, planned, Axis::Rows);
                r.iter()
                    .zip(speeds.iter().zip(&lat))
                    .map(|(r, (&v, &l))| {
                        if r.pixels() == 0 {
                            0.0
                        } else {
                            l + map.sum(r) / v
                        }
                    })
                    .fold(0.0, f64::max)
            };
            // The baseline: every slave the same share, whatever its speed.
            let equal = run_at_true_speeds(&vec![1.0; n]);
            // Speeds known only within ±20 %.
            let est: Vec<f64> = speeds
                .iter()
                .enumerate()
                .map(|(i, v)| v * (0.8 + 0.4 * u(i as u64, 3)))
                .collect();
            let noisy = run_at_true_speeds(&est);
            println!(
                "| {n} | {label} | 1–20 ms | {:.3} | {:.3} | {:.0} % | {:.3} | {:.0} % | {:.3} |",
                aware.ideal,
                aware.makespan,
                100.0 * aware.ideal / aware.makespan,
                equal,
                100.0 * aware.ideal / equal,
                noisy
            );
        }
    }
}
