//! Helpers shared by the render crate's test files.

use brewster_render::{Frame, Renderer, ScanOptions};
use brewster_scene::Scene;

/// Render `scene` with two threads, then with one thread, with 4-slice blocks and with a
/// 1 MiB memory budget (streaming, several passes), and assert that every one gives the
/// same colour, coverage and depth bits (the determinism rule). Returns the first frame.
#[allow(dead_code)]
pub fn same_bits_for_threads_blocks_and_streaming(scene: &Scene) -> Frame {
    let reference = Renderer::new(2).unwrap().render(scene, "same").unwrap();
    for (threads, opts) in [
        (1, ScanOptions::default()),
        (
            2,
            ScanOptions {
                block_slices: Some(4),
                ..ScanOptions::default()
            },
        ),
        (
            2,
            ScanOptions {
                memory_budget: Some(1 << 20),
                ..ScanOptions::default()
            },
        ),
    ] {
        let f = Renderer::new(threads)
            .unwrap()
            .with_options(opts)
            .render(scene, "same")
            .unwrap();
        assert!(
            f.color == reference.color && f.alpha == reference.alpha && f.depth == reference.depth,
            "{threads} threads, {opts:?}"
        );
    }
    reference
}

/// Render `scene` whole, then as a `cols × rows` tiling of regions by one-thread
/// renderers (as slaves render them, with the whole frame's shadow maps), and assert that
/// every tile has the whole frame's colour, coverage and depth bits.
#[allow(dead_code)]
pub fn same_bits_in_tiles(scene: &Scene, cols: u32, rows: u32) {
    use brewster_render::Region;
    let (w, h) = (scene.settings.width, scene.settings.height);
    let view = scene.camera.view(w, h).unwrap();
    let mut whole = Renderer::new(2).unwrap();
    let full = whole.render(scene, "whole").unwrap();
    let maps = whole.shadow_maps();
    for ty in 0..rows {
        for tx in 0..cols {
            let r = Region {
                x0: w * tx / cols,
                y0: h * ty / rows,
                x1: w * (tx + 1) / cols,
                y1: h * (ty + 1) / rows,
            };
            let mut slave = Renderer::new(1).unwrap();
            slave.install_shadow_maps(scene, &maps);
            let f = slave.render_region(scene, &view, r, "tile").unwrap();
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    let p = ((y - r.y0) * r.width() + (x - r.x0)) as usize;
                    let q = (y * w + x) as usize;
                    assert!(
                        f.color[p].to_array().map(f32::to_bits)
                            == full.color[q].to_array().map(f32::to_bits)
                            && f.alpha[p].to_bits() == full.alpha[q].to_bits()
                            && f.depth[p].to_bits() == full.depth[q].to_bits(),
                        "tile {r:?} differs at pixel ({x}, {y})"
                    );
                }
            }
        }
    }
}

/// The reference scene of the VTK comparison (`scenes/bench-head.rhai`: Colin27 through
/// a transfer function, whose equidistant samples show rings) at `size`², as shipped.
#[allow(dead_code)]
pub fn bench_head(size: u32) -> Scene {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    assert!(
        root.join("data/mricron/ch2.nii.gz").exists(),
        "data missing: run scripts/fetch-sample-data.sh"
    );
    let program = brewster_script::run_file(
        &root.join("scenes/bench-head.rhai"),
        &brewster_script::Limits::default(),
    )
    .unwrap();
    let mut s = program.frames[0].scene.clone();
    s.settings.width = size;
    s.settings.height = size;
    s
}

/// Root mean square difference of two pictures' linear colours (over channels).
#[allow(dead_code)]
pub fn rmse(a: &[brewster_math::Vec3], b: &[brewster_math::Vec3]) -> f64 {
    let sum: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length_squared() as f64 / 3.0)
        .sum();
    (sum / a.len() as f64).sqrt()
}

/// A transfer function for the demo's phantom (two visible stretches, a ramp between):
/// its volume classified by it, as the skin (`the demo's material`).
#[allow(dead_code)]
pub fn demo_transfer(s: &mut Scene) {
    let skin = s.materials.id("skin").expect("the demo's skin");
    let tf = brewster_scene::Transfer::new(
        vec![
            (30.0, 0.0),
            (45.0, 0.08),
            (120.0, 0.1),
            (130.0, 0.6),
            (256.0, 0.6),
        ],
        vec![(0.0, [0.9, 0.7, 0.6]), (130.0, [1.0, 0.9, 0.85])],
        1.0,
    )
    .expect("a valid transfer function");
    s.volume.as_mut().expect("a volume").classification =
        brewster_scene::Classification::transfer(tf, skin);
}
