//! A slave's promise (paper §3.1, DESIGN §5): a region rendered on its own, from only the
//! data `region_needs` names, is bit-identical to the same pixels of the whole frame.

use brewster_math::{CameraDesc, Vec3};
use brewster_render::{
    region_needs, shadow_layouts, shadow_region_needs, shadow_tiles, Frame, Region, Renderer,
    ScanOptions, ShadowMap,
};
use brewster_scene::{Scene, SliceSource, VolumeInfo};
use brewster_volume::{Grid, VolumeError};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// A volume of which only some slices are present; reading another is an error, so a
/// region that needs data it was not given fails loudly.
#[derive(Debug)]
struct Partial {
    grid: Arc<Grid>,
    present: Vec<bool>,
    reads: AtomicUsize,
}

impl SliceSource for Partial {
    fn info(&self) -> VolumeInfo {
        self.grid.info()
    }
    fn read_slice(&self, k: usize, out: &mut Vec<f32>) -> Result<(), VolumeError> {
        if !self.present[k] {
            return Err(VolumeError::Unsupported {
                path: "partial".into(),
                what: format!("slice {k} was not shipped"),
            });
        }
        self.reads.fetch_add(1, Ordering::Relaxed);
        self.grid.read_slice(k, out)
    }
    fn in_memory(&self) -> bool {
        true
    }
}

fn scene(from: Vec3) -> (Scene, Arc<Grid>) {
    let grid = Arc::new(brewster_volume::phantom::head([56, 68, 72], 3.2));
    let mut s = brewster_scene::demo_with(grid.clone());
    s.settings.width = 80;
    s.settings.height = 64;
    s.camera = CameraDesc {
        from,
        at: Vec3::new(0.0, -10.0, 5.0),
        fov_deg: 40.0,
        ..s.camera
    };
    (s, grid)
}

fn bits(f: &Frame, r: Region, full: &Frame) -> (Vec<u32>, Vec<u32>) {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for y in r.y0..r.y1 {
        for x in r.x0..r.x1 {
            let p = ((y - r.y0) * r.width() + (x - r.x0)) as usize;
            let q = (y * full.width + x) as usize;
            a.extend(f.color[p].to_array().map(f32::to_bits));
            a.extend([f.alpha[p].to_bits(), f.depth[p].to_bits()]);
            b.extend(full.color[q].to_array().map(f32::to_bits));
            b.extend([full.alpha[q].to_bits(), full.depth[q].to_bits()]);
        }
    }
    (a, b)
}

#[test]
fn regions_from_only_their_needed_slices_match_the_whole_frame_bit_for_bit() {
    // Side view (slabs stacked on screen) and a view from above (every region sees all).
    for from in [
        Vec3::new(-420.0, -300.0, 10.0),
        Vec3::new(-150.0, -200.0, 450.0),
    ] {
        let (s, grid) = scene(from);
        let view = s.camera.view(80, 64).unwrap();
        let mut whole = Renderer::new(2).unwrap();
        let full = whole.render(&s, "full").unwrap();
        // The demo's light casts shadows: a region is rendered with the whole map.
        let maps = whole.shadow_maps();
        assert_eq!(maps.len(), 1);
        let regions = [
            Region {
                x0: 0,
                y0: 0,
                x1: 80,
                y1: 20,
            },
            Region {
                x0: 0,
                y0: 20,
                x1: 33,
                y1: 64,
            },
            Region {
                x0: 33,
                y0: 20,
                x1: 80,
                y1: 64,
            },
            Region {
                x0: 79,
                y0: 63,
                x1: 80,
                y1: 64,
            },
        ];
        for o in [
            ScanOptions::default(),
            ScanOptions {
                block_slices: Some(5),
                ..ScanOptions::default()
            },
        ] {
            let needs = region_needs(&s, &view, &regions, &o).unwrap();
            for (r, need) in regions.iter().zip(&needs) {
                let mut present = vec![false; 72];
                for &z in &need.slices {
                    present[z] = true;
                }
                let partial = Arc::new(Partial {
                    grid: grid.clone(),
                    present,
                    reads: AtomicUsize::new(0),
                });
                let mut part = s.clone();
                part.volume.as_mut().unwrap().source = partial.clone();
                let mut slave = Renderer::new(1).unwrap().with_options(o);
                // Without the master's map a region refuses to render rather than guess.
                assert!(matches!(
                    slave.render_region(&part, &view, *r, "part"),
                    Err(brewster_render::RenderError::ShadowMapMissing(0))
                ));
                slave.install_shadow_maps(&part, &maps);
                let f = slave.render_region(&part, &view, *r, "part").unwrap();
                assert_eq!((f.width, f.height), (r.width(), r.height()));
                let (a, b) = bits(&f, *r, &full);
                assert!(
                    a == b,
                    "region {r:?} from {from:?} differs from the whole frame"
                );
                assert_eq!(
                    f.stats.stages["global_relocate"],
                    brewster_render::StageState::Ran
                );
                assert!(partial.reads.load(Ordering::Relaxed) > 0 || need.slices.is_empty());
            }
        }
        // Seen from the side, a strip of rows needs only part of the volume.
        if from.z.abs() < 100.0 {
            let top = region_needs(&s, &view, &regions[..1], &ScanOptions::default()).unwrap();
            assert!(top[0].slices.len() < 72, "{} slices", top[0].slices.len());
        }
    }
}

#[test]
fn a_shadow_map_split_among_regions_from_only_their_slices_is_bit_identical() {
    let (s, grid) = scene(Vec3::new(-420.0, -300.0, 10.0));
    let layouts = shadow_layouts(&s);
    assert_eq!(layouts.len(), 1);
    let layout = &layouts[0];
    let res = layout.view.width;
    let mut whole = Renderer::new(2).unwrap();
    let full = whole.render(&s, "full").unwrap();
    let map = whole.shadow_maps()[0].1.clone();
    let regions = [
        Region {
            x0: 0,
            y0: 0,
            x1: res,
            y1: res / 3,
        },
        Region {
            x0: 0,
            y0: res / 3,
            x1: res / 2 + 7,
            y1: res,
        },
        Region {
            x0: res / 2 + 7,
            y0: res / 3,
            x1: res,
            y1: res,
        },
    ];
    let o = ScanOptions::default();
    let needs = shadow_region_needs(&s, layout, &regions, &o).unwrap();
    let mut parts = Vec::new();
    for (r, need) in regions.iter().zip(&needs) {
        let mut present = vec![false; 72];
        for &z in &need.slices {
            present[z] = true;
        }
        let mut part = s.clone();
        part.volume.as_mut().unwrap().source = Arc::new(Partial {
            grid: grid.clone(),
            present,
            reads: AtomicUsize::new(0),
        });
        parts.push(
            Renderer::new(1)
                .unwrap()
                .render_shadow_region(&part, layout, *r)
                .unwrap(),
        );
    }
    assert!(
        needs.iter().any(|n| n.slices.len() < 72),
        "some part of the map needs less than all"
    );
    let assembled = ShadowMap::assemble(layout, &parts).unwrap();
    assert!(
        assembled == *map,
        "assembled map differs from the stand-alone map"
    );
    // Parts that overlap or leave a gap are refused.
    assert!(ShadowMap::assemble(layout, &parts[..2]).is_err());
    let twice = [
        parts[0].clone(),
        parts[0].clone(),
        parts[1].clone(),
        parts[2].clone(),
    ];
    assert!(ShadowMap::assemble(layout, &twice).is_err());
    // Rendering with the assembled map gives the stand-alone frame.
    let mut slave = Renderer::new(1).unwrap();
    slave.install_shadow_maps(&s, &[(layout.light, Arc::new(assembled.clone()))]);
    let view = s.camera.view(80, 64).unwrap();
    let r = Region::full(80, 64);
    let f = slave.render_region(&s, &view, r, "part").unwrap();
    let (a, b) = bits(&f, r, &full);
    assert!(a == b);
    assert_eq!(
        f.stats.stages["shadow_calculation"],
        brewster_render::StageState::Reused
    );
    // A region needs only the tiles `shadow_tiles` names: with just those it is
    // bit-identical; with none of them it refuses.
    let mut fewer = false;
    for r in [
        Region {
            x0: 0,
            y0: 0,
            x1: 30,
            y1: 20,
        },
        Region {
            x0: 30,
            y0: 10,
            x1: 80,
            y1: 64,
        },
        Region {
            x0: 60,
            y0: 50,
            x1: 61,
            y1: 51,
        },
    ] {
        let tiles = shadow_tiles(&s, &view, r, layout);
        eprintln!("{r:?}: {} of {} tiles", tiles.len(), assembled.tiles.len());
        fewer |= tiles.len() < assembled.tiles.len();
        let mut sparse = ShadowMap::empty(layout);
        for &t in &tiles {
            assert!(sparse.insert(t, assembled.tiles[t as usize].clone().unwrap()));
        }
        let mut slave = Renderer::new(1).unwrap();
        slave.install_shadow_maps(&s, &[(layout.light, Arc::new(sparse))]);
        let f = slave.render_region(&s, &view, r, "part").unwrap();
        let (a, b) = bits(&f, r, &full);
        assert!(
            a == b,
            "{r:?} with {} of {} tiles",
            tiles.len(),
            assembled.tiles.len()
        );
        if r.pixels() > 100 {
            let mut slave = Renderer::new(1).unwrap();
            slave.install_shadow_maps(&s, &[(layout.light, Arc::new(ShadowMap::empty(layout)))]);
            let e = slave.render_region(&s, &view, r, "part");
            assert!(
                matches!(e, Err(brewster_render::RenderError::ShadowTileMissing(0))),
                "{r:?}"
            );
        }
    }
    assert!(fewer, "a small region needs fewer tiles than the whole map");
}

#[test]
fn the_cost_map_is_deterministic_and_follows_the_work() {
    let (s, _) = scene(Vec3::new(-420.0, -300.0, 10.0));
    let a = Renderer::new(1).unwrap().render(&s, "a").unwrap();
    let b = Renderer::new(2).unwrap().render(&s, "b").unwrap();
    assert_eq!(a.cost, b.cost);
    // Background pixels cost nothing; pixels through the head cost several block visits.
    let corner = a.cost[0];
    let centre = a.cost[(32 * 80 + 40) as usize];
    assert_eq!(corner, 0);
    assert!(centre > 40, "centre cost {centre}");
}

#[test]
fn a_region_outside_the_image_is_an_error() {
    let (s, _) = scene(Vec3::new(-420.0, -300.0, 10.0));
    let view = s.camera.view(80, 64).unwrap();
    let r = Region {
        x0: 70,
        y0: 0,
        x1: 90,
        y1: 10,
    };
    let e = Renderer::new(1)
        .unwrap()
        .render_region(&s, &view, r, "x")
        .unwrap_err();
    assert!(e.to_string().contains("not inside"), "{e}");
}

#[test]
fn a_region_rendered_with_the_whole_volume_in_core_matches_the_whole_frame_bit_for_bit() {
    let (mut s, _) = scene(Vec3::new(-420.0, -300.0, 10.0));
    s.settings.antialias = brewster_scene::Antialias::Adaptive {
        threshold: 0.03,
        levels: 2,
    };
    let view = s.camera.view(80, 64).unwrap();
    let full = Renderer::new(2).unwrap().render(&s, "full").unwrap();
    // A fresh renderer per region: each builds its own shadow map, as a slave does.
    for r in [
        Region {
            x0: 0,
            y0: 0,
            x1: 80,
            y1: 23,
        },
        Region {
            x0: 17,
            y0: 23,
            x1: 61,
            y1: 64,
        },
        Region {
            x0: 79,
            y0: 0,
            x1: 80,
            y1: 1,
        },
    ] {
        let part = Renderer::new(1)
            .unwrap()
            .render_region_whole(&s, &view, r, "part")
            .unwrap();
        assert_eq!((part.width, part.height), (r.width(), r.height()));
        let (a, b) = bits(&part, r, &full);
        assert!(a == b, "region {r:?} differs from the whole frame");
    }
}
