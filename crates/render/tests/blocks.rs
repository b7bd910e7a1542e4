//! The scanning pipeline's promise (paper §3.2–3.4): blocks of any thickness, every
//! loading order the camera implies and any number of z-buffer passes give the same
//! image, bit for bit, as one pass over a resident volume.

use brewster_math::{CameraDesc, Vec3};
use brewster_render::{Frame, Renderer, ScanOptions};
use brewster_scene::Scene;
use std::sync::Arc;

fn scene(from: Vec3) -> Scene {
    let mut s =
        brewster_scene::demo_with(Arc::new(brewster_volume::phantom::head([56, 68, 72], 3.2)));
    s.settings.width = 72;
    s.settings.height = 60;
    s.camera = CameraDesc {
        from,
        at: Vec3::new(0.0, -10.0, 5.0),
        fov_deg: 40.0,
        ..s.camera
    };
    s
}

fn render(s: &Scene, o: ScanOptions) -> Frame {
    Renderer::new(2)
        .unwrap()
        .with_options(o)
        .render(s, "f")
        .unwrap()
}

fn bits(f: &Frame) -> Vec<u32> {
    f.color
        .iter()
        .flat_map(|c| c.to_array())
        .chain(f.depth.iter().copied())
        .chain(f.alpha.iter().copied())
        .map(f32::to_bits)
        .collect()
}

#[test]
fn every_block_thickness_loading_direction_and_pass_count_gives_the_same_bits() {
    let cameras = [
        ("descending", Vec3::new(-230.0, -500.0, 300.0)),
        ("ascending", Vec3::new(-150.0, -400.0, -350.0)),
        ("centre-outwards", Vec3::new(-420.0, -300.0, 10.0)),
    ];
    for (dir, from) in cameras {
        let s = scene(from);
        let reference = render(&s, ScanOptions::default());
        assert_eq!(reference.stats.blocks_loaded, 1);
        let reference_bits = bits(&reference);
        for (slices, rows) in [
            (2, None),
            (8, None),
            (3, Some(7)),
            (2, Some(1)),
            (1000, Some(13)),
        ] {
            let f = render(
                &s,
                ScanOptions {
                    block_slices: Some(slices),
                    pass_rows: rows,
                    ..ScanOptions::default()
                },
            );
            assert_eq!(
                f.stats.loading_direction,
                if slices >= 72 { "ascending" } else { dir },
                "{dir}"
            );
            assert!(
                bits(&f) == reference_bits,
                "{dir}: {slices}-slice blocks, rows per pass {rows:?} differ"
            );
            assert_eq!(f.stats.volume_samples, reference.stats.volume_samples);
            // Each object is tested at most once per ray (a ray ended by an opaque surface
            // never tests the buckets behind it).
            assert!(f.stats.geometry_tests <= reference.stats.geometry_tests);
            if slices == 2 {
                assert!(
                    f.stats.peak_resident_slices <= 4,
                    "two-slice blocks keep at most four slices resident"
                );
            }
            if let Some(r) = rows {
                assert_eq!(f.stats.passes, 60u32.div_ceil(r));
            }
        }
    }
}

#[test]
fn a_memory_budget_picks_blocks_and_passes_and_changes_nothing() {
    let s = scene(Vec3::new(-230.0, -500.0, 300.0));
    let reference = bits(&render(&s, ScanOptions::default()));
    // 56×68 float slices are 15 KiB; 200 KiB holds a few slices and part of the z-buffer.
    let f = render(
        &s,
        ScanOptions {
            memory_budget: Some(200 * 1024),
            ..ScanOptions::default()
        },
    );
    assert!(
        f.stats.passes > 1,
        "the z-buffer does not fit: several passes"
    );
    assert!(f.stats.block_slices < 72, "the volume does not fit: blocks");
    assert!(bits(&f) == reference);
    let tiny = Renderer::new(1)
        .unwrap()
        .with_options(ScanOptions {
            memory_budget: Some(1000),
            ..ScanOptions::default()
        })
        .render(&s, "f");
    assert!(tiny.unwrap_err().to_string().contains("memory budget"));
}

#[test]
fn blocks_outside_the_footprint_scan_fewer_pixels() {
    let s = scene(Vec3::new(-230.0, -500.0, 300.0));
    let f = render(
        &s,
        ScanOptions {
            block_slices: Some(4),
            ..ScanOptions::default()
        },
    );
    let whole = (72 * 60) as u64 * f.stats.blocks_loaded;
    assert!(
        f.stats.footprint_pixels < whole / 2,
        "{} of {whole}",
        f.stats.footprint_pixels
    );
}
