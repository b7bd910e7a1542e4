//! Helpers shared by the render crate's test files.

use brewster_render::{Frame, Renderer, ScanOptions};
use brewster_scene::Scene;

/// Render `scene` with two threads, then with one thread, with 4-slice blocks and with a
/// 1 MiB memory budget (streaming, several passes), and assert that every one gives the
/// same colour, coverage and depth bits (the determinism rule). Returns the first frame.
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
