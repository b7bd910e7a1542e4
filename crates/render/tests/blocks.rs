//! The scanning pipeline's promise (paper §3.2–3.4): blocks of any thickness, every
//! loading order the camera implies and any number of z-buffer passes give the same
//! image, bit for bit, as one pass over a resident volume.

mod common;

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

/// One block, one pass, no BSP: the plain ray caster over a resident volume, the image
/// every other way of scanning must give bit for bit.
fn one_block(s: &Scene) -> Frame {
    let f = render(
        s,
        ScanOptions {
            no_bsp: true,
            ..ScanOptions::default()
        },
    );
    assert_eq!(f.stats.blocks_loaded, 1);
    f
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
        let reference = one_block(&s);
        assert_eq!(reference.stats.samples_skipped, 0);
        let reference_bits = bits(&reference);
        for (slices, rows, no_bsp) in [
            (None, None, false),
            (Some(2), None, true),
            (Some(2), None, false),
            (Some(8), None, false),
            (Some(3), Some(7), true),
            (Some(2), Some(1), false),
            (Some(1000), Some(13), false),
        ] {
            let o = ScanOptions {
                block_slices: slices,
                pass_rows: rows,
                no_bsp,
                ..ScanOptions::default()
            };
            let f = render(&s, o);
            let whole = slices.is_some_and(|n| n >= 72);
            assert_eq!(
                f.stats.loading_direction,
                if whole { "ascending" } else { dir },
                "{dir}"
            );
            assert!(bits(&f) == reference_bits, "{dir}: {o:?} differs");
            if no_bsp {
                assert_eq!(f.stats.volume_samples, reference.stats.volume_samples);
            } else {
                assert!(f.stats.volume_samples <= reference.stats.volume_samples);
            }
            // Each object is tested at most once per ray (a ray ended by an opaque surface
            // never tests the buckets behind it).
            assert!(f.stats.geometry_tests <= reference.stats.geometry_tests);
            if slices == Some(2) {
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
    let reference = bits(&render(
        &s,
        ScanOptions {
            no_bsp: true,
            ..ScanOptions::default()
        },
    ));
    // 56×68 slices are 15 KiB of floats (and 60 KiB more packed: value and
    // differences). 200 KiB holds a few float slices and part of the z-buffer, too
    // little to pack blocks; 64 MiB holds the volume and its packed blocks.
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
    assert_eq!(f.stats.blocks_packed, 0, "no room to pack");
    assert!(bits(&f) == reference);
    let f = render(
        &s,
        ScanOptions {
            memory_budget: Some(64 << 20),
            ..ScanOptions::default()
        },
    );
    assert!(f.stats.blocks_packed > 0, "room to pack");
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

/// Integer voxels (a scanner's) are packed in half precision, 8 bytes a voxel, and give
/// the same bits as the unpacked volume, through the lean loop and the general one; the
/// demo's fractional voxels stay in single precision.
#[test]
fn integer_voxels_are_packed_in_half_precision_with_the_same_bits() {
    let mut grid = brewster_volume::phantom::head([56, 68, 72], 3.2);
    let brewster_volume::ScalarData::F32(v) = &mut grid.data else {
        panic!("the phantom is f32");
    };
    v.iter_mut().for_each(|x| *x = x.round());
    let mut s = brewster_scene::demo_with(Arc::new(grid));
    s.settings.width = 72;
    s.settings.height = 60;
    s.camera = scene(Vec3::new(-230.0, -500.0, 300.0)).camera;
    let unpacked = render(
        &s,
        ScanOptions {
            memory_budget: Some(200 * 1024),
            ..ScanOptions::default()
        },
    );
    assert_eq!(unpacked.stats.blocks_packed, 0, "no room to pack");
    for no_lean in [false, true] {
        let f = render(
            &s,
            ScanOptions {
                no_lean,
                ..ScanOptions::default()
            },
        );
        assert!(f.stats.blocks_packed > 0);
        let half = if brewster_render::isa::fast() {
            f.stats.blocks_packed
        } else {
            0
        };
        assert_eq!(f.stats.blocks_packed_half, half, "integer voxels");
        assert!(bits(&f) == bits(&unpacked), "lean loop off: {no_lean}");
    }
    let demo = render(
        &scene(Vec3::new(-230.0, -500.0, 300.0)),
        ScanOptions::default(),
    );
    assert!(demo.stats.blocks_packed > 0);
    assert_eq!(demo.stats.blocks_packed_half, 0, "fractional voxels");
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

/// A sparse volume: a few small blobs in a large empty grid.
fn sparse() -> Scene {
    use brewster_scene::{Classification, Interpolation, Light, LightKind, Material, VolumeLayer};
    use brewster_volume::{Grid, Range, ScalarData};
    let n = 96usize;
    let mut v = vec![0.0f32; n * n * n];
    let blobs = [
        (20.0, 30.0, 40.0, 6.0),
        (70.0, 60.0, 25.0, 9.0),
        (50.0, 50.0, 75.0, 5.0),
    ];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32);
                for (x, y, z, r) in blobs {
                    let d = r - (p - Vec3::new(x, y, z)).length();
                    v[i + n * (j + n * k)] = v[i + n * (j + n * k)].max(100.0 + 20.0 * d);
                }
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
        from: Vec3::new(-150.0, -120.0, 200.0),
        at: Vec3::splat(48.0),
        ..CameraDesc::default()
    };
    s.settings.width = 80;
    s.settings.height = 80;
    s
}

#[test]
fn sparse_volume_renders_identically_with_and_without_the_bsp_and_reads_far_fewer_voxels() {
    let s = sparse();
    let off = render(
        &s,
        ScanOptions {
            no_bsp: true,
            ..ScanOptions::default()
        },
    );
    let on = render(&s, ScanOptions::default());
    assert!(bits(&on) == bits(&off), "BSP on and off differ");
    assert!(on.stats.bsp_nodes > 0);
    assert!(on.stats.samples_skipped > 0);
    assert!(
        on.stats.volume_samples * 4 < off.stats.volume_samples,
        "BSP read {} samples, without {}",
        on.stats.volume_samples,
        off.stats.volume_samples
    );
    assert!(off.alpha.iter().any(|&a| a > 0.5), "the blobs are in view");
    // Nearest-neighbour reconstruction and streamed blocks keep the promise too.
    let mut n = s.clone();
    if let Some(v) = n.volume.as_mut() {
        v.interpolation = brewster_scene::Interpolation::Nearest;
    }
    let a = render(
        &n,
        ScanOptions {
            no_bsp: true,
            ..ScanOptions::default()
        },
    );
    let b = render(
        &n,
        ScanOptions {
            block_slices: Some(2),
            ..ScanOptions::default()
        },
    );
    assert!(bits(&a) == bits(&b));
}

#[test]
fn no_block_is_loaded_once_every_pixel_has_ended() {
    use brewster_geometry::Cuboid;
    use brewster_math::Aabb;
    use brewster_scene::{Material, Role, SceneObject};
    // An opaque wall between the camera and the head covers the whole image: every ray
    // ends on it, in the first block, and the remaining blocks are never loaded.
    let mut s = scene(Vec3::new(0.0, 0.0, 400.0));
    s.camera.up = Vec3::Y;
    let wall = s.materials.add(Material::new("wall", Vec3::ONE, 1.0));
    s.objects.push(SceneObject {
        object: Arc::new(Cuboid {
            aabb: Aabb::new(Vec3::new(-1e4, -1e4, 200.0), Vec3::new(1e4, 1e4, 210.0)),
        }),
        material: wall,
        role: Role::Visible,
    });
    let f = render(
        &s,
        ScanOptions {
            block_slices: Some(2),
            ..ScanOptions::default()
        },
    );
    assert_eq!(
        f.stats.blocks_loaded, 1,
        "only the block nearest the camera"
    );
    assert_eq!(f.stats.volume_samples, 0);
    assert!(f.alpha.iter().all(|&a| a == 1.0));
}

#[test]
fn bsp_object_lists_find_the_same_objects_with_fewer_checks() {
    use brewster_geometry::{Cuboid, Sphere};
    use brewster_math::Aabb;
    use brewster_scene::{Material, Role, SceneObject};
    let mut s = scene(Vec3::new(-230.0, -500.0, 300.0));
    let red = s
        .materials
        .add(Material::new("red", Vec3::new(0.9, 0.1, 0.1), 0.6));
    let brain = s.materials.id("brain").unwrap();
    // Forty small spheres inside and around the head, and two cutting boxes.
    for i in 0..40 {
        let f = i as f32;
        let c = Vec3::new(
            (f * 37.0) % 180.0 - 90.0,
            (f * 53.0) % 200.0 - 100.0,
            (f * 71.0) % 220.0 - 110.0,
        );
        s.objects.push(SceneObject {
            object: Arc::new(Sphere {
                center: c,
                radius: 6.0 + (f % 5.0),
            }),
            material: red,
            role: Role::Visible,
        });
    }
    for (lo, hi) in [
        (Vec3::new(10.0, -90.0, -20.0), Vec3::new(60.0, -30.0, 40.0)),
        (Vec3::new(-70.0, 0.0, 0.0), Vec3::new(-20.0, 60.0, 90.0)),
    ] {
        s.objects.push(SceneObject {
            object: Arc::new(Cuboid {
                aabb: Aabb::new(lo, hi),
            }),
            material: red,
            role: Role::Cutting {
                allow: vec![brain],
                visible: false,
            },
        });
    }
    let reference = render(
        &s,
        ScanOptions {
            no_bsp: true,
            ..ScanOptions::default()
        },
    );
    for slices in [2, 8] {
        let with_lists = render(
            &s,
            ScanOptions {
                block_slices: Some(slices),
                ..ScanOptions::default()
            },
        );
        let without = render(
            &s,
            ScanOptions {
                block_slices: Some(slices),
                no_bsp: true,
                ..ScanOptions::default()
            },
        );
        assert!(
            bits(&with_lists) == bits(&reference),
            "{slices}-slice blocks with object lists differ"
        );
        assert!(bits(&without) == bits(&reference));
        assert_eq!(
            with_lists.stats.geometry_tests, without.stats.geometry_tests,
            "the same objects are tested"
        );
        assert!(
            with_lists.stats.object_checks < without.stats.object_checks,
            "{} vs {}",
            with_lists.stats.object_checks,
            without.stats.object_checks
        );
    }
}

/// The lean sample loop (batches of samples shaded and composited side by side, material
/// boundaries crossed inside the march) gives the same bits as the general loop, sample
/// by sample: on the demo scene (range classification, a cutting sphere, a visible
/// sphere and a tube), under a directional light (shaded four lanes to a register), a
/// point light (lane by lane) and a headlight, unshadowed, and the directional and point
/// lights casting shadows through a deep shadow map and through exact shadow rays (each
/// lane scaled by its visibility), with ranges and with a transfer function (two cells,
/// the crossings between them) read at the samples and pre-integrated, thread counts
/// aside; where the lean loop runs, it
/// leaves the samples in invisible tissue unread that lie at corners whose voxels are
/// all invisible.
#[test]
fn the_lean_loop_gives_the_general_loops_bits() {
    use brewster_scene::{Light, LightKind, ShadowMethod};
    let base = scene(Vec3::new(-230.0, -500.0, 300.0));
    let directional = LightKind::Directional {
        dir: Vec3::new(0.5, 0.8, -0.6).normalize(),
    };
    let point = LightKind::Point {
        position: Vec3::new(-300.0, -400.0, 200.0),
    };
    let lights = [
        (directional, None),
        (point, None),
        (LightKind::Headlight, None),
        (directional, Some(ShadowMethod::Map)),
        (point, Some(ShadowMethod::Map)),
        (directional, Some(ShadowMethod::Rays)),
        (point, Some(ShadowMethod::Rays)),
    ];
    for (l, (kind, shadows)) in lights.into_iter().enumerate() {
        for (with_tf, pre) in [(false, false), (true, false), (true, true)] {
            let mut s = base.clone();
            s.settings.preintegration = pre;
            s.lights = vec![Light {
                kind,
                shadows: shadows.is_some(),
                ..Light::headlight()
            }];
            if let Some(method) = shadows {
                s.settings.shadows.method = method;
            }
            if with_tf {
                common::demo_transfer(&mut s);
            }
            let general = render(
                &s,
                ScanOptions {
                    no_lean: true,
                    ..ScanOptions::default()
                },
            );
            let lean = render(&s, ScanOptions::default());
            assert!(
                general.stats.volume_samples > 1000,
                "light {l}: the volume is seen"
            );
            // The same samples, but those at corners whose voxels all lie in an
            // invisible cell are not read (without the lean loop the blocks have no
            // corner masks, and every sample outside empty space is read); most of them
            // are the lean loop's, where the scene lets it run.
            let (read, all) = (lean.stats.volume_samples, general.stats.volume_samples);
            let most = if shadows == Some(ShadowMethod::Rays) {
                all
            } else {
                all * 3 / 4
            };
            assert!(
                read < most,
                "light {l}, transfer {with_tf}, pre-integrated {pre}: {read} of {all} read"
            );
            assert_eq!(lean.stats.shadow_rays, general.stats.shadow_rays);
            if shadows == Some(ShadowMethod::Rays) {
                assert!(general.stats.shadow_rays > 1000, "light {l}: shadow rays");
            }
            assert!(
                bits(&lean) == bits(&general),
                "light {l}, transfer {with_tf}, pre-integrated {pre}: differs"
            );
        }
    }
}

/// The demo head with a clip plane removing the half towards the camera, seen from
/// above, below and the side (the three loading directions).
fn clipped(from: Vec3, normal: Vec3, offset: f32) -> Scene {
    use brewster_scene::{Role, SceneObject};
    let mut s = scene(from);
    let towards = (s.camera.at - from).normalize();
    s.objects.push(SceneObject {
        object: Arc::new(brewster_geometry::Plane {
            point: s.camera.at + towards * offset,
            normal: normal.normalize(),
        }),
        material: 0,
        role: Role::Cutting {
            allow: vec![],
            visible: false,
        },
    });
    s
}

const CAMERAS: [Vec3; 3] = [
    Vec3::new(-230.0, -500.0, 300.0),
    Vec3::new(-150.0, -400.0, -350.0),
    Vec3::new(-420.0, -300.0, 10.0),
];

/// Rays jump across a clip plane's far side (paper §3.5's skipping, for space that
/// cutting objects empty): at the block where the removed stretch ends they take its
/// last sample, and at a block it only passes through they read nothing and carry no
/// sample on. Every block thickness, pass count and both sample loops still give the
/// one-block image, with the demo's own cutting sphere, its sphere and tube.
#[test]
fn a_clip_planes_far_side_is_skipped_with_the_same_bits_at_every_block_thickness() {
    for from in CAMERAS {
        let towards = (Vec3::new(0.0, -10.0, 5.0) - from).normalize();
        // Tilted against the view, through the head a little behind its centre.
        let s = clipped(from, towards + Vec3::new(0.25, -0.2, 0.15), 8.0);
        let reference = one_block(&s);
        assert!(
            reference.alpha.iter().filter(|&&a| a > 0.0).count() > 200,
            "{from}: the kept half shows"
        );
        let reference_bits = bits(&reference);
        for (slices, rows, no_bsp, no_lean) in [
            (None, None, false, false),
            (Some(2), None, false, false),
            (Some(2), None, true, true),
            (Some(3), Some(7), true, false),
            (Some(8), None, false, true),
            (Some(5), Some(1), false, false),
        ] {
            let o = ScanOptions {
                block_slices: slices,
                pass_rows: rows,
                no_bsp,
                no_lean,
                ..ScanOptions::default()
            };
            let f = render(&s, o);
            assert!(bits(&f) == reference_bits, "{from}: {o:?} differs");
        }
    }
}

/// A clip plane that removes the whole volume (and the demo's geometry with it): no
/// voxel is read at any block thickness, however many blocks a ray passes through.
#[test]
fn a_clip_plane_removing_the_whole_volume_reads_no_voxel() {
    for from in CAMERAS {
        let towards = (Vec3::new(0.0, -10.0, 5.0) - from).normalize();
        let s = clipped(from, towards, 1000.0);
        for slices in [None, Some(2), Some(7)] {
            let f = render(
                &s,
                ScanOptions {
                    block_slices: slices,
                    ..ScanOptions::default()
                },
            );
            assert!(f.stats.rays > 1000, "{from}: rays cross the volume's box");
            assert_eq!(f.stats.volume_samples, 0, "{from}, {slices:?}-slice blocks");
            assert!(f.alpha.iter().all(|&a| a == 0.0), "{from}: nothing is left");
        }
    }
}
