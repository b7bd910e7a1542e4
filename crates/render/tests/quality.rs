//! Image quality with known answers (issue 5): integration order, shadows through a
//! homogeneous slab (exact rays and deep shadow maps), shadow-map reuse, anti-aliasing
//! that does not depend on the tiling and converges, interleaving, logo inserts, cubic
//! reconstruction, boundary emphasis, depth cueing and textures.

use brewster_geometry::{Cuboid, Sphere};
use brewster_math::{Aabb, CameraDesc, Vec3};
use brewster_render::{Frame, Region, Renderer, StageState};
use brewster_scene::{
    Antialias, BoundaryEmphasis, Classification, DepthCue, Gradient, Grid, Interleave,
    Interpolation, Light, LightKind, Logo, Material, Picture, Role, Scene, SceneObject, Shading,
    ShadowMethod, Texture, VolumeLayer,
};
use brewster_volume::{Range, ScalarData};
use std::sync::Arc;

fn grid(dims: [usize; 3], origin: Vec3, f: impl Fn(Vec3) -> f32) -> Grid {
    let mut v = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                v.push(f(origin + Vec3::new(i as f32, j as f32, k as f32)));
            }
        }
    }
    Grid {
        dims,
        spacing: Vec3::ONE,
        origin,
        direction: brewster_math::Mat3::IDENTITY,
        data: ScalarData::F32(v),
    }
}

fn unlit(s: &mut Scene, name: &str, color: Vec3, opacity: f32) -> u16 {
    let mut m = Material::new(name, color, opacity);
    m.shading = Shading::None;
    s.materials.add(m)
}

fn above(s: &mut Scene, g: Grid, m: u16, threshold: f32) {
    s.volume = Some(VolumeLayer {
        source: Arc::new(g),
        labels: None,
        classification: Classification::ranges(&[Range {
            from: threshold,
            to: f32::INFINITY,
            material: m,
        }]),
        interpolation: Interpolation::Trilinear,
    });
}

fn object(s: &mut Scene, o: impl brewster_geometry::Object + 'static, m: u16) {
    s.objects.push(SceneObject {
        object: Arc::new(o),
        material: m,
        role: Role::Visible,
    });
}

fn bits(f: &Frame) -> Vec<u32> {
    f.color
        .iter()
        .flat_map(|c| c.to_array())
        .chain(f.alpha.iter().copied())
        .chain(f.depth.iter().copied())
        .map(f32::to_bits)
        .collect()
}

fn rmse(a: &Frame, b: &Frame) -> f64 {
    let s: f64 = a
        .color
        .iter()
        .zip(&b.color)
        .map(|(x, y)| ((*x - *y).length_squared()) as f64)
        .sum();
    (s / (3 * a.color.len()) as f64).sqrt()
}

/// The whole frame assembled from `render_region` over an irregular tiling.
fn tiled(s: &Scene, threads: usize) -> Frame {
    let (w, h) = (s.settings.width, s.settings.height);
    let view = s.camera.view(w, h).unwrap();
    let mut r = Renderer::new(threads).unwrap();
    let mut whole = r.render(s, "whole").unwrap();
    let cuts_x = [0, w / 3, w / 3 + 1, w];
    let cuts_y = [0, h / 2 - 3, h];
    for a in cuts_x.windows(2) {
        for b in cuts_y.windows(2) {
            let reg = Region {
                x0: a[0],
                y0: b[0],
                x1: a[1],
                y1: b[1],
            };
            if reg.pixels() == 0 {
                continue;
            }
            let part = r.render_region(s, &view, reg, "tile").unwrap();
            for y in reg.y0..reg.y1 {
                for x in reg.x0..reg.x1 {
                    let p = ((y - reg.y0) * reg.width() + (x - reg.x0)) as usize;
                    let q = (y * w + x) as usize;
                    whole.color[q] = part.color[p];
                    whole.alpha[q] = part.alpha[p];
                    whole.depth[q] = part.depth[p];
                }
            }
        }
    }
    whole
}

/// A homogeneous ball (signed distance, positive inside) in front of the camera.
fn ball(step: f32, sigma: f32) -> Scene {
    let mut s = Scene::default();
    let m = unlit(&mut s, "medium", Vec3::ONE, 1.0 - (-sigma).exp());
    above(
        &mut s,
        grid([48; 3], Vec3::splat(-23.5), |p| 20.0 - p.length()),
        m,
        0.0,
    );
    s.camera = CameraDesc {
        from: Vec3::new(3.1, -120.0, 2.3),
        at: Vec3::new(3.1, 0.0, 2.3),
        fov_deg: 22.0,
        ..CameraDesc::default()
    };
    s.settings.width = 40;
    s.settings.height = 40;
    s.settings.step = step;
    s.settings.min_transmittance = 0.0;
    // (These tests measure equidistant sampling itself: samples from the eye, not
    // jittered.)
    s.settings.jitter = false;
    s
}

#[test]
fn transmittance_error_falls_with_the_step_at_second_order() {
    let coverage = |step: f32| -> Vec<f32> {
        Renderer::new(2)
            .unwrap()
            .render(&ball(step, 0.08), "b")
            .unwrap()
            .alpha
    };
    let reference = coverage(1.0 / 64.0);
    let e: Vec<f64> = [1.0, 0.5, 0.25]
        .iter()
        .map(|&h| {
            let c = coverage(h);
            let sum: f64 = c
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs() as f64)
                .sum();
            sum / c.len() as f64
        })
        .collect();
    eprintln!("step 1, 1/2, 1/4: mean absolute coverage error {e:?}");
    // Homogeneous segments are integrated exactly; the error is where boundaries are
    // placed between samples by linear interpolation: second order in the step.
    for w in e.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (2.8..=6.0).contains(&ratio),
            "error ratio {ratio} for halving the step: {e:?}"
        );
    }
}

/// A homogeneous slab of thickness 10 (σ = 0.05) above an opaque white floor, lit from
/// straight above; the camera sees the floor beneath the slab from the side, below it.
fn slab_scene(method: ShadowMethod) -> Scene {
    let mut s = Scene::default();
    let m = unlit(&mut s, "slab", Vec3::ONE, 1.0 - (-0.05f32).exp());
    // Voxels z = 10..=19 hold 1: with the threshold at ½ the boundaries sit half-way
    // between voxels, so the slab is exactly 10 units thick.
    above(
        &mut s,
        grid([40, 40, 30], Vec3::new(-20.0, -20.0, 0.0), |p| {
            if (10.0..=19.0).contains(&p.z) {
                1.0
            } else {
                0.0
            }
        }),
        m,
        0.5,
    );
    let mut floor = Material::new("floor", Vec3::ONE, 1.0);
    floor.ambient = 0.0;
    floor.diffuse = 1.0;
    floor.specular = 0.0;
    let floor = s.materials.add(floor);
    object(
        &mut s,
        Cuboid {
            aabb: Aabb::new(Vec3::new(-60.0, -60.0, -2.0), Vec3::new(60.0, 60.0, -0.5)),
        },
        floor,
    );
    s.lights = vec![Light {
        kind: LightKind::Directional { dir: Vec3::NEG_Z },
        color: Vec3::ONE,
        intensity: 1.0,
        shadows: true,
    }];
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -90.0, 4.0),
        at: Vec3::new(0.0, 0.0, -0.5),
        fov_deg: 20.0,
        ..CameraDesc::default()
    };
    s.settings.width = 48;
    s.settings.height = 48;
    s.settings.min_transmittance = 0.0;
    s.settings.shadows.method = method;
    s
}

/// The floor's brightness at the image centre (under the middle of the slab).
fn floor_light(s: &Scene) -> (f32, Frame) {
    let f = Renderer::new(2).unwrap().render(s, "slab").unwrap();
    let c = f.color[(f.height / 2 * f.width + f.width / 2) as usize];
    (c.x, f)
}

#[test]
fn a_point_behind_a_homogeneous_slab_receives_beer_lambert_light() {
    let want = (-0.05f32 * 10.0).exp();
    let (rays, f) = floor_light(&slab_scene(ShadowMethod::Rays));
    assert!((rays - want).abs() < 1e-3, "exact rays: {rays} vs {want}");
    assert!(f.stats.shadow_rays > 0);
    assert_eq!(f.stats.stages["shadow_calculation"], StageState::Ran);
    eprintln!(
        "slab: exact rays {rays}, want {want}, error {:.2e}",
        (rays - want).abs()
    );
    let (map, f) = floor_light(&slab_scene(ShadowMethod::Map));
    eprintln!("slab: shadow map {map}, error {:.2e}", (map - want).abs());
    // Stated bound for maps: 16-bit texels and linear depth bins, the floor lying in a
    // constant stretch of the transmittance: 2e-3.
    assert!((map - want).abs() < 2e-3, "shadow map: {map} vs {want}");
    assert_eq!(f.stats.shadow_maps_built, 1);
    assert_eq!(f.stats.shadow_rays, 0);
    // Without shadows the floor is fully lit.
    let mut s = slab_scene(ShadowMethod::Map);
    s.lights[0].shadows = false;
    let (lit, f) = floor_light(&s);
    assert!((lit - 1.0).abs() < 1e-6, "{lit}");
    assert_eq!(f.stats.stages["shadow_calculation"], StageState::Skipped);
    assert_eq!(f.stats.shadow_texel_rays, 0);
}

#[test]
fn an_opaque_and_a_half_transparent_occluder_cast_full_and_half_shadows() {
    for (opacity, want) in [(1.0, 0.0), (0.5, 0.25)] {
        for method in [ShadowMethod::Rays, ShadowMethod::Map] {
            let mut s = slab_scene(method);
            s.volume = None;
            let glass = unlit(&mut s, "occluder", Vec3::ONE, opacity);
            // A sphere: a ray from the floor crosses its surface twice.
            object(
                &mut s,
                Sphere {
                    center: Vec3::new(0.0, 0.0, 15.0),
                    radius: 8.0,
                },
                glass,
            );
            let (got, _) = floor_light(&s);
            assert!(
                (got - want).abs() < 2e-3,
                "{method:?} opacity {opacity}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn a_camera_only_animation_builds_its_shadow_maps_once() {
    let mut r = Renderer::new(2).unwrap();
    let base = slab_scene(ShadowMethod::Map);
    let mut built = 0;
    let mut first = None;
    for i in 0..10 {
        let mut s = base.clone();
        s.camera.from = Vec3::new(10.0 * (i as f32 * 0.3).sin(), -90.0, 4.0 + i as f32);
        let f = r.render(&s, "orbit").unwrap();
        built += f.stats.shadow_maps_built;
        let want = if i == 0 {
            StageState::Ran
        } else {
            StageState::Reused
        };
        assert_eq!(f.stats.stages["shadow_calculation"], want, "frame {i}");
        if i == 0 {
            first = Some(f);
        }
    }
    assert_eq!(built, 1);
    // The reused map gives the same pixels as a fresh renderer would.
    let fresh = Renderer::new(1).unwrap().render(&base, "fresh").unwrap();
    assert_eq!(bits(&fresh), bits(&first.unwrap()));
    // Moving the light rebuilds.
    let mut s = base.clone();
    s.lights[0].kind = LightKind::Directional {
        dir: Vec3::new(0.1, 0.0, -1.0),
    };
    let f = r.render(&s, "moved").unwrap();
    assert_eq!(f.stats.shadow_maps_built, 1);
}

/// Hard edges: an opaque box and sphere over a background, lit, with shadows.
fn edges(aa: Antialias) -> Scene {
    let mut s = Scene::default();
    let a = s
        .materials
        .add(Material::new("a", Vec3::new(0.9, 0.4, 0.2), 1.0));
    let b = s
        .materials
        .add(Material::new("b", Vec3::new(0.2, 0.5, 0.9), 1.0));
    object(
        &mut s,
        Cuboid {
            aabb: Aabb::new(Vec3::new(-20.0, -5.0, -20.0), Vec3::new(3.0, 5.0, 7.0)),
        },
        a,
    );
    object(
        &mut s,
        Sphere {
            center: Vec3::new(8.0, -12.0, 4.0),
            radius: 9.0,
        },
        b,
    );
    s.lights = vec![Light {
        kind: LightKind::Point {
            position: Vec3::new(60.0, -80.0, 70.0),
        },
        color: Vec3::ONE,
        intensity: 1.0,
        shadows: true,
    }];
    s.camera = CameraDesc {
        from: Vec3::new(25.0, -100.0, 30.0),
        at: Vec3::ZERO,
        fov_deg: 30.0,
        roll_deg: 7.0,
        ..CameraDesc::default()
    };
    s.settings.width = 37;
    s.settings.height = 29;
    s.settings.background = Vec3::new(0.1, 0.1, 0.1);
    s.settings.antialias = aa;
    s.settings.seed = 3;
    s
}

#[test]
fn every_sampling_method_gives_the_same_bits_for_any_tiling_and_thread_count() {
    let methods = [
        Antialias::Jittered { samples: 8 },
        Antialias::Adaptive {
            threshold: 0.05,
            levels: 2,
        },
        Antialias::Subsample { n: 3 },
    ];
    for aa in methods {
        let s = edges(aa);
        let whole = Renderer::new(1).unwrap().render(&s, "whole").unwrap();
        assert_eq!(bits(&whole), bits(&tiled(&s, 2)), "{aa:?}");
    }
    // Interleaving and a logo too, over a volume with shadows from a map.
    let mut s = slab_scene(ShadowMethod::Map);
    s.settings.interleave = Some(Interleave {
        every: 4,
        threshold: 0.02,
    });
    s.settings.logo = Some(logo(7, 5, 1.0));
    let whole = Renderer::new(1).unwrap().render(&s, "whole").unwrap();
    assert_eq!(bits(&whole), bits(&tiled(&s, 2)), "interleaved");
    let mut s = slab_scene(ShadowMethod::Map);
    s.settings.antialias = Antialias::Adaptive {
        threshold: 0.02,
        levels: 1,
    };
    let whole = Renderer::new(1).unwrap().render(&s, "whole").unwrap();
    assert_eq!(bits(&whole), bits(&tiled(&s, 2)), "adaptive over volume");
}

#[test]
fn anti_aliasing_error_falls_as_samples_increase() {
    let reference = Renderer::new(2)
        .unwrap()
        .render(&edges(Antialias::Subsample { n: 16 }), "ref")
        .unwrap();
    let err = |aa| {
        rmse(
            &Renderer::new(2).unwrap().render(&edges(aa), "x").unwrap(),
            &reference,
        )
    };
    let jittered: Vec<f64> = [1, 4, 16, 64]
        .iter()
        .map(|&n| err(Antialias::Jittered { samples: n }))
        .collect();
    let grid: Vec<f64> = [1, 2, 4]
        .iter()
        .map(|&n| err(Antialias::Subsample { n }))
        .collect();
    eprintln!("jittered 1/4/16/64: {jittered:?}; subsample 1/2/4: {grid:?}");
    for e in [&jittered, &grid] {
        for w in e.windows(2) {
            assert!(w[1] < w[0] * 0.8, "{e:?}");
        }
    }
    // Adaptive oversampling spends rays only at edges and comes close to 4×4.
    let f = Renderer::new(2)
        .unwrap()
        .render(
            &edges(Antialias::Adaptive {
                threshold: 0.02,
                levels: 2,
            }),
            "adaptive",
        )
        .unwrap();
    let pixels = (f.width * f.height) as u64;
    assert!(f.stats.refined_pixels > 0 && f.stats.refined_pixels < pixels / 2);
    assert!(
        f.stats.rays_cast < pixels * 16 / 2,
        "{} rays",
        f.stats.rays_cast
    );
    let e = rmse(&f, &reference);
    assert!(
        e < jittered[1],
        "adaptive {e} vs jittered 4 {}",
        jittered[1]
    );
}

fn logo(w: u32, h: u32, alpha: f32) -> Logo {
    Logo {
        picture: Arc::new(Picture {
            name: "logo".into(),
            width: w,
            height: h,
            texels: vec![[1.0, 0.0, 1.0, alpha]; (w * h) as usize],
        }),
        x: 3,
        y: 2,
    }
}

#[test]
fn pixels_under_an_opaque_logo_are_never_traced() {
    let mut s = edges(Antialias::None);
    let plain = Renderer::new(2).unwrap().render(&s, "plain").unwrap();
    s.settings.logo = Some(logo(10, 6, 1.0));
    let f = Renderer::new(2).unwrap().render(&s, "logo").unwrap();
    assert_eq!(f.stats.logo_pixels, 60);
    assert_eq!(f.stats.rays_cast, plain.stats.rays_cast - 60);
    assert_eq!(f.stats.stages["z_buffer_irrelevant"], StageState::Ran);
    for y in 0..f.height {
        for x in 0..f.width {
            let p = (y * f.width + x) as usize;
            let under = (3..13).contains(&x) && (2..8).contains(&y);
            if under {
                assert_eq!(f.color[p], Vec3::new(1.0, 0.0, 1.0));
            } else {
                assert_eq!(f.color[p], plain.color[p]);
            }
        }
    }
    // A half-transparent logo is traced underneath and blended.
    s.settings.logo = Some(logo(10, 6, 0.5));
    let f = Renderer::new(2).unwrap().render(&s, "half").unwrap();
    assert_eq!(f.stats.rays_cast, plain.stats.rays_cast);
    let p = (4 * f.width + 5) as usize;
    let want = Vec3::new(1.0, 0.0, 1.0) * 0.5 + plain.color[p] * 0.5;
    assert!((f.color[p] - want).length() < 1e-6);
}

#[test]
fn interleaved_scanning_traces_a_fraction_and_stays_close() {
    let mut s = ball(0.5, 0.08);
    s.settings.width = 96;
    s.settings.height = 96;
    let full = Renderer::new(2).unwrap().render(&s, "full").unwrap();
    s.settings.interleave = Some(Interleave {
        every: 4,
        threshold: 0.05,
    });
    let f = Renderer::new(2).unwrap().render(&s, "il").unwrap();
    let pixels = 96 * 96;
    eprintln!(
        "interleaved: {} of {pixels} traced, {} interpolated, rmse {}",
        f.stats.rays_cast,
        f.stats.pixels_interpolated,
        rmse(&f, &full)
    );
    assert!(f.stats.rays_cast < pixels / 2);
    assert_eq!(f.stats.rays_cast + f.stats.pixels_interpolated, pixels);
    assert!(rmse(&f, &full) < 0.01);
    // Threshold 0 traces every cell that is not perfectly flat: the same picture.
    s.settings.interleave = Some(Interleave {
        every: 4,
        threshold: 0.0,
    });
    let exact = Renderer::new(2).unwrap().render(&s, "il0").unwrap();
    assert!(rmse(&exact, &full) < 1e-6);
}

#[test]
fn cubic_reconstruction_and_its_gradient_reproduce_a_linear_ramp() {
    // A ramp along z lit from +z: with exact gradients every sample's normal is ±z and
    // the cubic picture equals the trilinear one (both reconstruct a linear field
    // exactly inside the volume).
    let mut pics = Vec::new();
    for (interp, gradient) in [
        (Interpolation::Trilinear, Gradient::Central),
        (Interpolation::Cubic, Gradient::Cubic),
        (Interpolation::Cubic, Gradient::Central),
        (Interpolation::Trilinear, Gradient::Sobel),
    ] {
        let mut s = Scene::default();
        let mut m = Material::new("m", Vec3::ONE, 0.02);
        m.specular = 0.0;
        let m = s.materials.add(m);
        above(
            &mut s,
            grid([24, 24, 24], Vec3::splat(-11.5), |p| p.z + 50.0),
            m,
            45.0,
        );
        s.volume.as_mut().unwrap().interpolation = interp;
        s.settings.gradient = gradient;
        s.lights = vec![Light {
            kind: LightKind::Directional { dir: Vec3::NEG_Z },
            color: Vec3::ONE,
            intensity: 1.0,
            shadows: false,
        }];
        s.camera = CameraDesc {
            from: Vec3::new(0.0, -60.0, 0.0),
            at: Vec3::ZERO,
            fov_deg: 12.0,
            ..CameraDesc::default()
        };
        s.settings.width = 16;
        s.settings.height = 16;
        pics.push(Renderer::new(2).unwrap().render(&s, "ramp").unwrap());
    }
    for p in &pics[1..] {
        let d = rmse(p, &pics[0]);
        assert!(d < 2e-4, "{d}");
    }
}

#[test]
fn boundary_emphasis_fades_homogeneous_interiors_and_keeps_boundaries() {
    let plain = Renderer::new(2)
        .unwrap()
        .render(&ball(0.5, 0.08), "plain")
        .unwrap();
    let mut s = ball(0.5, 0.08);
    s.settings.boundary = Some(BoundaryEmphasis {
        strength: 0.0,
        reference: 1.0,
    });
    let zero = Renderer::new(2).unwrap().render(&s, "zero").unwrap();
    let diff = rmse(&zero, &plain);
    assert!(diff < 1e-6, "strength 0 changes nothing: {diff}");
    // The ball's field is a distance: gradient 1 per voxel everywhere, so a reference of
    // 2 halves every opacity at full strength; a reference of ½ keeps it.
    for (reference, factor) in [(2.0f32, 0.5f32), (0.5, 1.0)] {
        s.settings.boundary = Some(BoundaryEmphasis {
            strength: 1.0,
            reference,
        });
        let f = Renderer::new(2).unwrap().render(&s, "emph").unwrap();
        let c = (f.height / 2 * f.width + f.width / 2) as usize;
        let (t0, t1) = (1.0 - plain.alpha[c], 1.0 - f.alpha[c]);
        // T = exp(−σ·d) → exp(−factor·σ·d).
        let want = t0.powf(factor);
        assert!(
            (t1 - want).abs() < 2e-3,
            "reference {reference}: {t1} vs {want}"
        );
    }
}

#[test]
fn depth_cue_dims_with_distance_as_specified() {
    let mut s = Scene::default();
    let m = unlit(&mut s, "white", Vec3::ONE, 1.0);
    object(
        &mut s,
        Cuboid {
            aabb: Aabb::new(Vec3::new(-50.0, 0.0, -50.0), Vec3::new(50.0, 1.0, 50.0)),
        },
        m,
    );
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -100.0, 0.0),
        at: Vec3::ZERO,
        fov_deg: 5.0,
        ..CameraDesc::default()
    };
    s.settings.width = 9;
    s.settings.height = 9;
    for (near, far, min, want) in [
        (50.0, 150.0, 0.2, 0.6),
        (200.0, 300.0, 0.2, 1.0),
        (10.0, 20.0, 0.3, 0.3),
    ] {
        s.settings.depth_cue = Some(DepthCue { near, far, min });
        let f = Renderer::new(1).unwrap().render(&s, "cue").unwrap();
        let c = f.color[40];
        assert!(
            (c.x - want).abs() < 1e-4,
            "{near}..{far}: {} vs {want}",
            c.x
        );
    }
}

#[test]
fn a_checker_texture_alternates_on_a_surface() {
    let mut s = Scene::default();
    let mut m = Material::new("board", Vec3::ONE, 1.0);
    m.shading = Shading::None;
    m.texture = Some(Texture::Checker {
        scale: 8.0,
        color: Vec3::new(1.0, 0.0, 0.0),
    });
    let m = s.materials.add(m);
    object(
        &mut s,
        Cuboid {
            aabb: Aabb::new(Vec3::new(-40.0, 0.0, -40.0), Vec3::new(40.0, 1.0, 40.0)),
        },
        m,
    );
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -100.0, 0.0),
        at: Vec3::ZERO,
        fov_deg: 40.0,
        ..CameraDesc::default()
    };
    s.settings.width = 64;
    s.settings.height = 64;
    let f = Renderer::new(2).unwrap().render(&s, "checker").unwrap();
    let white = f.color.iter().filter(|c| **c == Vec3::ONE).count();
    let red = f
        .color
        .iter()
        .filter(|c| **c == Vec3::new(1.0, 0.0, 0.0))
        .count();
    assert!(white > 1000 && red > 1000, "white {white} red {red}");
}

#[test]
fn an_image_texture_follows_a_meshs_uvs() {
    // A quad facing the camera, u from 0 (left) to 1 (right); the picture is red on its
    // left half and green on its right.
    let mut s = Scene::default();
    let mut m = Material::new("picture", Vec3::ONE, 1.0);
    m.shading = Shading::None;
    m.texture = Some(Texture::Image(Arc::new(Picture {
        name: "halves".into(),
        width: 4,
        height: 1,
        texels: vec![
            [1.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0, 1.0],
            [0.0, 1.0, 0.0, 1.0],
        ],
    })));
    let m = s.materials.add(m);
    let p = |x: f32, z: f32| Vec3::new(x, 0.0, z);
    let quad = brewster_geometry::Mesh::new(
        vec![
            p(-10.0, -10.0),
            p(10.0, -10.0),
            p(10.0, 10.0),
            p(-10.0, 10.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
        None,
        Some(vec![
            brewster_math::Vec2::new(0.0, 0.0),
            brewster_math::Vec2::new(1.0, 0.0),
            brewster_math::Vec2::new(1.0, 1.0),
            brewster_math::Vec2::new(0.0, 1.0),
        ]),
    )
    .unwrap();
    object(&mut s, quad, m);
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -100.0, 0.0),
        at: Vec3::ZERO,
        fov_deg: 10.0,
        ..CameraDesc::default()
    };
    s.settings.width = 16;
    s.settings.height = 8;
    let f = Renderer::new(1).unwrap().render(&s, "uv").unwrap();
    // The quad spans columns 3½ to 12½; columns 5 and 10 lie at u ≈ 0.22 and 0.78.
    let left = f.color[(4 * 16 + 5) as usize];
    let right = f.color[(4 * 16 + 10) as usize];
    assert!(left.x > 0.99 && left.y < 0.01, "{left:?}");
    assert!(right.y > 0.99 && right.x < 0.01, "{right:?}");
}

#[test]
fn a_transfer_function_slab_behind_a_clip_plane_is_beer_lambert() {
    // A homogeneous value 100 everywhere; the transfer function gives opacity 0.3 per
    // 2 units there (σ = −ln 0.7 / 2). A clip plane removes everything beyond y = 10, so
    // the ray crosses the volume from y = −20 to y = 10: 30 units.
    let mut s = Scene::default();
    let mut m = Material::new("tf", Vec3::ONE, 1.0);
    m.shading = Shading::None;
    let m = s.materials.add(m);
    let g = grid([40, 40, 40], Vec3::splat(-19.5), |_| 100.0);
    s.volume = Some(VolumeLayer {
        source: Arc::new(g),
        labels: None,
        classification: Classification::transfer(
            brewster_volume::Transfer::new(
                vec![(0.0, 0.0), (50.0, 0.0), (60.0, 0.3)],
                vec![(0.0, [1.0, 0.5, 0.25])],
                2.0,
            )
            .unwrap(),
            m,
        ),
        interpolation: Interpolation::Trilinear,
    });
    s.objects.push(SceneObject {
        object: Arc::new(brewster_geometry::Plane {
            point: Vec3::new(0.0, 10.0, 0.0),
            normal: Vec3::NEG_Y,
        }),
        material: 0,
        role: Role::Cutting {
            allow: vec![],
            visible: false,
        },
    });
    s.camera = CameraDesc {
        from: Vec3::new(0.0, -100.0, 0.0),
        at: Vec3::ZERO,
        fov_deg: 5.0,
        ..CameraDesc::default()
    };
    s.settings.width = 9;
    s.settings.height = 9;
    s.settings.min_transmittance = 0.0;
    s.settings.step = 0.5;
    // From −y the ray leaves the kept part into the removed one; from +y it crosses
    // the removed part first. Either way 30 units count, and the samples in the removed
    // part are skipped, not read (the volume is 40 units deep: 80 samples per ray).
    for from in [Vec3::new(0.0, -100.0, 0.0), Vec3::new(0.0, 100.0, 0.0)] {
        s.camera.from = from;
        let f = Renderer::new(1).unwrap().render(&s, "tf").unwrap();
        let c = 40;
        let sigma = -(0.7f32).ln() / 2.0;
        let want = (-sigma * 30.0).exp();
        let t = 1.0 - f.alpha[c];
        assert!((t - want).abs() < 1e-3, "from {from}: {t} vs {want}");
        // Emission: the colour times the coverage.
        let col = f.color[c];
        assert!(
            (col.x - f.alpha[c]).abs() < 1e-3 && (col.y - 0.5 * f.alpha[c]).abs() < 1e-3,
            "{col:?}"
        );
        let per_ray = f.stats.volume_samples as f32 / f.stats.rays as f32;
        assert!(
            per_ray < 30.0 / 0.5 + 4.0,
            "from {from}: {per_ray} samples read per ray"
        );
    }
}
