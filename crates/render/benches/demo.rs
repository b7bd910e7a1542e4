//! The embedded demo at 512×512: rays per second and volume samples per second.
//!
//! `cargo bench -p brewster-render --bench demo`; figures go into docs/performance.md.

use brewster_render::Renderer;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn demo(c: &mut Criterion) {
    let scene = brewster_scene::demo();
    let mut renderer = Renderer::new(0).expect("thread pool");
    let probe = renderer.render(&scene, "probe").expect("demo renders");
    eprintln!(
        "demo 512x512 on {} threads: {} rays, {} volume samples, {} geometry tests per frame",
        renderer.threads(),
        probe.stats.rays,
        probe.stats.volume_samples,
        probe.stats.geometry_tests
    );
    let mut g = c.benchmark_group("demo_512");
    g.sample_size(10);
    g.throughput(Throughput::Elements(probe.stats.rays));
    g.bench_function("rays", |b| {
        b.iter(|| renderer.render(&scene, "bench").expect("render"))
    });
    g.throughput(Throughput::Elements(probe.stats.volume_samples));
    g.bench_function("volume_samples", |b| {
        b.iter(|| renderer.render(&scene, "bench").expect("render"))
    });
    g.finish();
}

criterion_group!(benches, demo);
criterion_main!(benches);
