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
