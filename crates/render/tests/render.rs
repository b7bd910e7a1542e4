//! Rendering tests with known answers: Beer–Lambert transmittance, determinism across
//! thread counts, cutting objects, surface compositing, "only what the scene calls for".

use brewster_geometry::{Cuboid, Sphere};
use brewster_math::{Aabb, CameraDesc, Vec3};
use brewster_render::{Frame, Renderer, StageState};
use brewster_scene::{
    Classification, Grid, Interpolation, Light, Material, Role, Scene, SceneObject, Shading,
    VolumeLayer,
};
use brewster_volume::{Range, ScalarData};
use std::sync::Arc;

/// A volume whose value is the signed distance to a sphere of radius `r` (positive inside).
fn sphere_volume(n: usize, r: f32) -> Grid {
    let c = (n - 1) as f32 * 0.5;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32) - Vec3::splat(c);
                v.push(r - p.length());
            }
        }
    }
    Grid {
        dims: [n; 3],
        spacing: Vec3::ONE,
        origin: Vec3::splat(-c),
        direction: brewster_math::Mat3::IDENTITY,
        data: ScalarData::F32(v),
    }
}

/// Unshaded homogeneous material of extinction `sigma`.
fn homogeneous(scene: &mut Scene, sigma: f32) -> u16 {
    let mut m = Material::new("medium", Vec3::ONE, 1.0 - (-sigma).exp());
    m.shading = Shading::None;
    scene.materials.add(m)
}

fn sphere_scene(sigma: f32, r: f32, step: f32, from: Vec3) -> Scene {
    let mut s = Scene::default();
    let m = homogeneous(&mut s, sigma);
    s.volume = Some(VolumeLayer {
        source: Arc::new(sphere_volume(64, r)),
        labels: None,
        classification: Classification::ranges(&[Range {
            from: 0.0,
            to: f32::INFINITY,
            material: m,
        }]),
        interpolation: Interpolation::Trilinear,
    });
    s.camera = CameraDesc {
        from,
        at: Vec3::ZERO,
        ..CameraDesc::default()
    };
    s.settings.width = 33;
    s.settings.height = 33;
    s.settings.step = step;
    s.settings.min_transmittance = 0.0;
    s
}

fn centre(f: &Frame) -> usize {
    (f.height / 2 * f.width + f.width / 2) as usize
}

#[test]
fn homogeneous_sphere_centre_transmittance_is_beer_lambert() {
    let (sigma, r) = (0.05f32, 20.0f32);
    for from in [
        Vec3::new(0.0, -200.0, 0.0),
        Vec3::new(130.0, -110.0, 70.0),
        Vec3::new(-60.0, 35.0, 170.0),
    ] {
        let s = sphere_scene(sigma, r, 0.25, from);
        let f = Renderer::new(1).unwrap().render(&s, "sphere").unwrap();
        let t = 1.0 - f.alpha[centre(&f)];
        let expect = (-2.0 * sigma * r).exp();
        assert!(
            (t - expect).abs() < 1e-3,
            "from {from:?}: T = {t}, exp(-2σr) = {expect}"
        );
        // Unshaded white emission: colour = 1 − T over a black background.
        assert!((f.color[centre(&f)].x - (1.0 - t)).abs() < 1e-4);
    }
}

#[test]
fn output_is_bit_identical_for_one_and_two_threads() {
    let scene = demo_small();
    let a = Renderer::new(1).unwrap().render(&scene, "a").unwrap();
    let b = Renderer::new(2).unwrap().render(&scene, "b").unwrap();
    let bits = |f: &Frame| {
        f.color
            .iter()
            .flat_map(|c| c.to_array().map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(
        a.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
        b.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(a.stats.volume_samples, b.stats.volume_samples);
    assert!(a.stats.volume_samples > 0 && a.stats.geometry_tests > 0);
}

/// The demo scene on a coarser phantom, at a small size.
fn demo_small() -> Scene {
    let mut s =
        brewster_scene::demo_with(Arc::new(brewster_volume::phantom::head([72, 88, 92], 2.5)));
    s.settings.width = 96;
    s.settings.height = 80;
    s
}

#[test]
fn up_parallel_to_view_direction_gives_no_nan() {
    for (from, up) in [
        (Vec3::new(0.0, 0.0, 400.0), Vec3::Z),
        (Vec3::new(0.0, 0.0, -400.0), Vec3::Z),
        (Vec3::new(0.0, -400.0, 0.0), Vec3::NEG_Y),
    ] {
        let mut s = demo_small();
        s.camera = CameraDesc {
            from,
            at: Vec3::ZERO,
            up,
            ..CameraDesc::default()
        };
        let f = Renderer::new(0).unwrap().render(&s, "up").unwrap();
        assert!(
            f.color.iter().all(|c| c.is_finite()),
            "NaN with up {up:?} from {from:?}"
        );
        assert!(f.alpha.iter().all(|a| a.is_finite()));
        assert!(f.alpha.iter().any(|&a| a > 0.5), "the head must be in view");
    }
}

#[test]
fn volume_only_scene_does_no_geometry_tests_and_geometry_only_no_volume_samples() {
    let s = sphere_scene(0.05, 20.0, 0.5, Vec3::new(0.0, -200.0, 0.0));
    let f = Renderer::new(0).unwrap().render(&s, "v").unwrap();
    assert_eq!(f.stats.geometry_tests, 0);
    assert!(f.stats.volume_samples > 0);

    let mut g = Scene::default();
    let m = g.materials.add(Material::new("red", Vec3::X, 1.0));
    g.objects.push(SceneObject {
        object: Arc::new(Sphere {
            center: Vec3::ZERO,
            radius: 10.0,
        }),
        material: m,
        role: Role::Visible,
    });
    g.lights.push(Light::headlight());
    g.camera = CameraDesc {
        from: Vec3::new(0.0, -100.0, 0.0),
        ..CameraDesc::default()
    };
    g.settings.width = 32;
    g.settings.height = 32;
    let f = Renderer::new(0).unwrap().render(&g, "g").unwrap();
    assert_eq!(f.stats.volume_samples, 0);
    assert!(f.stats.geometry_tests > 0);
    assert_eq!(f.stats.stages["shadow_calculation"], StageState::Skipped);
    // Headlight on a sphere facing the eye: ambient + diffuse + specular at the centre.
    let c = f.color[centre(&f)];
    assert!(c.x > 0.95 && c.y > 0.1, "centre {c:?}");
}

#[test]
fn transparent_surface_composites_over_opaque_one() {
    let mut s = Scene::default();
    let mut glass = Material::new("glass", Vec3::new(0.0, 0.0, 1.0), 0.25);
    glass.shading = Shading::None;
    let glass = s.materials.add(glass);
    let mut wall = Material::new("wall", Vec3::new(1.0, 0.0, 0.0), 1.0);
    wall.shading = Shading::None;
    let wall = s.materials.add(wall);
    // A thin glass box (two crossings) in front of an opaque wall.
    s.objects.push(SceneObject {
        object: Arc::new(Cuboid {
            aabb: Aabb::new(Vec3::new(-50.0, -10.0, -50.0), Vec3::new(50.0, -5.0, 50.0)),
        }),
        material: glass,
        role: Role::Visible,
    });
    s.objects.push(SceneObject {
        object: Arc::new(Cuboid {
            aabb: Aabb::new(Vec3::new(-50.0, 0.0, -50.0), Vec3::new(50.0, 5.0, 50.0)),
        }),
        material: wall,
        role: Role::Visible,
    });
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -100.0, 0.0),
        fov_deg: 10.0,
        ..CameraDesc::default()
    };
    s.settings.width = 8;
    s.settings.height = 8;
    let f = Renderer::new(1).unwrap().render(&s, "glass").unwrap();
    let c = f.color[centre(&f)];
    // Two glass crossings of 0.25 each, then the wall: blue 0.25 + 0.75·0.25, red 0.75².
    assert!((c.z - (0.25 + 0.75 * 0.25)).abs() < 1e-6, "{c:?}");
    assert!((c.x - 0.5625).abs() < 1e-6, "{c:?}");
    assert_eq!(f.alpha[centre(&f)], 1.0);
}

#[test]
fn cutting_object_removes_disallowed_volume_exactly() {
    let mut s = sphere_scene(0.05, 20.0, 0.25, Vec3::new(0.0, -200.0, 0.0));
    let cut = s.materials.add(Material::new("cutter", Vec3::ONE, 0.0));
    // An invisible cutting box over the left half of the image that allows nothing.
    s.objects.push(SceneObject {
        object: Arc::new(Cuboid {
            aabb: Aabb::new(
                Vec3::new(-100.0, -100.0, -100.0),
                Vec3::new(0.0, 100.0, 100.0),
            ),
        }),
        material: cut,
        role: Role::Cutting {
            allow: vec![],
            visible: false,
        },
    });
    s.settings.width = 32;
    let f = Renderer::new(1).unwrap().render(&s, "cut").unwrap();
    let row = (f.height / 2 * f.width) as usize;
    // World −x is screen left for a camera at −y looking +y with up +z.
    assert_eq!(f.alpha[row + 12], 0.0, "left half is cut away");
    assert!(f.alpha[row + 20] > 0.5, "right half remains");
    // The centre column straddles the cut plane x = 0: inside the cut only x > 0 remains.
    let allowing = {
        let mut s2 = s.clone();
        let m = s2.materials.id("medium").unwrap();
        if let Role::Cutting { allow, .. } = &mut s2.objects[0].role {
            allow.push(m);
        }
        Renderer::new(1).unwrap().render(&s2, "allow").unwrap()
    };
    let mut uncut = s.clone();
    uncut.objects.clear();
    let plain = Renderer::new(1).unwrap().render(&uncut, "p").unwrap();
    assert_eq!(
        allowing.alpha[row + 12].to_bits(),
        plain.alpha[row + 12].to_bits()
    );
}

#[test]
fn invalid_settings_are_errors_not_panics() {
    let mut s = demo_small();
    s.settings.step = 0.0;
    assert!(Renderer::new(1)
        .unwrap()
        .render(&s, "x")
        .unwrap_err()
        .to_string()
        .contains("step"));
    let mut s = demo_small();
    s.camera.at = s.camera.from;
    assert!(Renderer::new(1).unwrap().render(&s, "x").is_err());
}

#[test]
fn second_frame_of_unchanged_volume_reuses_global_update() {
    let s = demo_small();
    let mut r = Renderer::new(0).unwrap();
    let a = r.render(&s, "a").unwrap();
    let b = r.render(&s, "b").unwrap();
    assert_eq!(a.stats.stages["global_update"], StageState::Ran);
    assert_eq!(b.stats.stages["global_update"], StageState::Reused);
    assert_eq!(a.color, b.color);
}

#[test]
fn label_volume_decides_material_with_nearest_labels() {
    // Labels: 2 in voxels x = 10..=29 of a 40³ grid, else 0; the scalar grid is flat.
    let n = 40usize;
    let mut labels = vec![0.0f32; n * n * n];
    for k in 0..n {
        for j in 0..n {
            for i in 10..30 {
                labels[i + n * (j + n * k)] = 2.0;
            }
        }
    }
    let grid = |d: Vec<f32>| {
        Arc::new(Grid {
            dims: [n; 3],
            spacing: Vec3::ONE,
            origin: Vec3::ZERO,
            direction: brewster_math::Mat3::IDENTITY,
            data: ScalarData::F32(d),
        })
    };
    let mut s = Scene::default();
    let sigma = 0.04;
    let m = homogeneous(&mut s, sigma);
    s.volume = Some(VolumeLayer {
        source: grid(vec![0.0; n * n * n]),
        labels: Some(grid(labels)),
        classification: Classification::labels(vec![0, 0, m]),
        interpolation: Interpolation::Trilinear,
    });
    // Look along +x through the middle of the slab of label 2.
    s.camera = CameraDesc {
        from: Vec3::new(-100.0, 19.5, 19.5),
        at: Vec3::new(19.5, 19.5, 19.5),
        ..CameraDesc::default()
    };
    s.settings.width = 9;
    s.settings.height = 9;
    s.settings.step = 0.25;
    s.settings.min_transmittance = 0.0;
    let f = Renderer::new(1).unwrap().render(&s, "labels").unwrap();
    let t = 1.0 - f.alpha[centre(&f)];
    // Nearest-label boundaries at x = 9.5 and 29.5: 20 voxels, each boundary within a step.
    let (lo, hi) = (
        (-sigma * (20.0 + 0.25)).exp(),
        (-sigma * (20.0 - 0.25)).exp(),
    );
    assert!(
        t >= lo - 1e-6 && t <= hi + 1e-6,
        "T = {t}, expected in [{lo}, {hi}]"
    );
}

#[test]
fn cutting_object_removes_disallowed_geometry_too() {
    // A red sphere half inside an invisible cutting box that allows nothing: the part of
    // the sphere inside the box is gone (rays see through to the blue wall behind it).
    let mut s = Scene::default();
    let mut red = Material::new("red", Vec3::X, 1.0);
    red.shading = Shading::None;
    let red = s.materials.add(red);
    let mut blue = Material::new("blue", Vec3::Z, 1.0);
    blue.shading = Shading::None;
    let blue = s.materials.add(blue);
    let cut = s.materials.add(Material::new("cut", Vec3::ONE, 0.0));
    s.objects.push(SceneObject {
        object: Arc::new(Sphere {
            center: Vec3::ZERO,
            radius: 20.0,
        }),
        material: red,
        role: Role::Visible,
    });
    s.objects.push(SceneObject {
        object: Arc::new(Cuboid {
            aabb: Aabb::new(
                Vec3::new(-100.0, -100.0, -100.0),
                Vec3::new(0.0, 100.0, 100.0),
            ),
        }),
        material: cut,
        role: Role::Cutting {
            allow: vec![blue],
            visible: false,
        },
    });
    s.objects.push(SceneObject {
        object: Arc::new(Cuboid {
            aabb: Aabb::new(
                Vec3::new(-100.0, 50.0, -100.0),
                Vec3::new(100.0, 60.0, 100.0),
            ),
        }),
        material: blue,
        role: Role::Visible,
    });
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -200.0, 0.0),
        ..CameraDesc::default()
    };
    s.settings.width = 32;
    s.settings.height = 32;
    let f = Renderer::new(1)
        .unwrap()
        .render(&s, "cut-geometry")
        .unwrap();
    let row = (16 * 32) as usize;
    assert_eq!(
        f.color[row + 12],
        Vec3::Z,
        "inside the cut: the sphere is gone, the wall shows"
    );
    assert_eq!(
        f.color[row + 20],
        Vec3::X,
        "outside the cut: the sphere remains"
    );
}
