//! Geometric and display tests of the stereo system (paper §4–5).

use brewster_geometry::Sphere;
use brewster_math::{CameraDesc, Vec3, View};
use brewster_render::Renderer;
use brewster_scene::{Material, Role, Scene, SceneObject, Shading};
use brewster_stereo::display::{self, Glasses, Picture};
use brewster_stereo::{Field, Limit, StereoError, StereoSystem};
use std::sync::Arc;

fn mono(scale: f32) -> View {
    CameraDesc {
        from: Vec3::new(0.3, -500.0, 40.0) * scale,
        at: Vec3::new(0.0, 0.0, 10.0) * scale,
        up: Vec3::Z,
        ..CameraDesc::default()
    }
    .view(640, 480)
    .unwrap()
}

fn px(v: &View, p: Vec3) -> f32 {
    v.project(p).unwrap().0
}

#[test]
fn look_at_point_has_zero_parallax_at_object_distance_zero() {
    let s = StereoSystem::default();
    let m = mono(1.0);
    let d = Vec3::new(0.0, 0.0, 10.0);
    let (l, r) = (
        s.field_view(&m, Field::Left),
        s.field_view(&m, Field::Right),
    );
    assert!((px(&l, d) - px(&r, d)).abs() < 1e-3);
    assert!(
        (l.project(d).unwrap().1 - r.project(d).unwrap().1).abs() < 1e-3,
        "no vertical parallax"
    );
    // Behind the screen: right-field position right of the left one; in front: left of it.
    let fwd = m.forward();
    assert!(px(&r, d + fwd * 100.0) > px(&l, d + fwd * 100.0));
    assert!(px(&r, d - fwd * 100.0) < px(&l, d - fwd * 100.0));
}

#[test]
fn point_at_infinity_has_parallax_of_the_eye_distance_in_pixels() {
    let s = StereoSystem {
        eye_distance: 6.5,
        viewing_distance: 60.0,
        screen_width: 52.0,
        object_distance: 0.0,
    };
    let m = mono(1.0);
    let far = Vec3::new(0.0, 0.0, 10.0) + m.forward() * 1e7;
    let p = px(&s.field_view(&m, Field::Right), far) - px(&s.field_view(&m, Field::Left), far);
    let expect = 6.5 * 640.0 / 52.0;
    assert!(
        (p - expect).abs() < 0.01,
        "parallax {p}, eye distance {expect} px"
    );
    assert_eq!(2.0 * s.offset_x_pixels(640), expect);
}

#[test]
fn disparity_at_known_depth_matches_the_formula() {
    for od in [-20.0f32, 0.0, 15.0] {
        let s = StereoSystem {
            object_distance: od,
            ..StereoSystem::default()
        };
        let m = mono(1.0);
        let (l, r) = (
            s.field_view(&m, Field::Left),
            s.field_view(&m, Field::Right),
        );
        for depth in [-200.0f32, -50.0, 0.0, 80.0, 400.0] {
            let p = Vec3::new(0.0, 0.0, 10.0) + m.forward() * depth + Vec3::new(30.0, 0.0, -20.0);
            let z = l.world_to_screen.transform_point3(p).z;
            let measured = px(&r, p) - px(&l, p);
            let formula = s.parallax_pixels(&m, z);
            assert!(
                (measured - formula).abs() < 0.5,
                "od {od} depth {depth}: {measured} vs {formula}"
            );
        }
        // The look-at point moves behind the screen for od > 0 and in front for od < 0.
        let d = Vec3::new(0.0, 0.0, 10.0);
        let pd = px(&r, d) - px(&l, d);
        assert_eq!(
            pd.partial_cmp(&0.0).map(|o| o as i32),
            od.partial_cmp(&0.0).map(|o| o as i32),
            "od {od}: parallax {pd}"
        );
    }
}

#[test]
fn paper_matrices_eq18_agree_with_the_field_cameras() {
    let s = StereoSystem {
        object_distance: 12.0,
        ..StereoSystem::default()
    };
    let m = mono(1.0);
    for field in [Field::Left, Field::Right] {
        let v = s.field_view(&m, field);
        let mat = s.field_matrix(&m, field);
        for p in [Vec3::new(20.0, 30.0, -15.0), Vec3::new(-40.0, 100.0, 60.0)] {
            let q = mat.transform_point3(p);
            let x = q.x * m.focal / (q.z + m.focal) / m.pixel_size + 320.0;
            assert!(
                (x - px(&v, p)).abs() < 1e-2,
                "{field:?} {p}: {x} vs {}",
                px(&v, p)
            );
        }
    }
}

#[test]
fn world_scale_does_not_change_disparity() {
    let s = StereoSystem {
        object_distance: 10.0,
        ..StereoSystem::default()
    };
    let at_scale = |k: f32| {
        let m = mono(k);
        let p = (Vec3::new(0.0, 0.0, 10.0) + Vec3::new(25.0, 150.0, -30.0)) * k;
        px(&s.field_view(&m, Field::Right), p) - px(&s.field_view(&m, Field::Left), p)
    };
    let base = at_scale(1.0);
    for k in [1e-6f32, 1e6] {
        assert!(
            (at_scale(k) - base).abs() < 1e-2,
            "scale {k}: {} vs {base}",
            at_scale(k)
        );
    }
}

/// Render a small white sphere in both fields and return the x centroids of lit pixels.
fn rendered_disparity(s: &StereoSystem, scale: f32, centre: Vec3) -> f32 {
    let mut scene = Scene::default();
    let mut m = Material::new("white", Vec3::ONE, 1.0);
    m.shading = Shading::None;
    let m = scene.materials.add(m);
    scene.objects.push(SceneObject {
        object: Arc::new(Sphere {
            center: centre * scale,
            radius: 6.0 * scale,
        }),
        material: m,
        role: Role::Visible,
    });
    scene.camera = CameraDesc {
        from: Vec3::new(0.0, -500.0, 0.0) * scale,
        at: Vec3::ZERO,
        ..CameraDesc::default()
    };
    scene.settings.width = 320;
    scene.settings.height = 160;
    let mono = scene.camera.view(320, 160).unwrap();
    let mut r = Renderer::new(0).unwrap();
    let mut centroid = |f: Field| {
        let frame = r
            .render_view(&scene, &s.field_view(&mono, f), "field")
            .unwrap();
        let (mut sx, mut n) = (0.0f64, 0.0f64);
        for (i, a) in frame.alpha.iter().enumerate() {
            sx += (i % 320) as f64 * *a as f64;
            n += *a as f64;
        }
        (sx / n) as f32 + 0.5
    };
    centroid(Field::Right) - centroid(Field::Left)
}

#[test]
fn rendered_disparity_matches_formula_within_half_a_pixel_at_every_scale() {
    let s = StereoSystem {
        object_distance: 8.0,
        ..StereoSystem::default()
    };
    let centre = Vec3::new(10.0, 120.0, 5.0);
    let m = CameraDesc {
        from: Vec3::new(0.0, -500.0, 0.0),
        at: Vec3::ZERO,
        ..CameraDesc::default()
    }
    .view(320, 160)
    .unwrap();
    let z = s
        .field_view(&m, Field::Left)
        .world_to_screen
        .transform_point3(centre)
        .z;
    let formula = s.parallax_pixels(&m, z);
    for scale in [1e-6f32, 1.0, 1e6] {
        let d = rendered_disparity(&s, scale, centre);
        assert!(
            (d - formula).abs() < 0.5,
            "scale {scale}: rendered {d}, formula {formula}"
        );
    }
}

#[test]
fn limits_of_eq9_and_eq10() {
    let ok = StereoSystem::default();
    assert_eq!(ok.check(), Ok(Limit::Comfortable));
    let far = StereoSystem {
        object_distance: 30.0,
        ..ok
    };
    assert_eq!(far.check(), Ok(Limit::BeyondFusion));
    let behind_viewer = StereoSystem {
        object_distance: -76.0,
        ..ok
    };
    assert!(matches!(
        behind_viewer.check(),
        Err(StereoError::Diverging { .. })
    ));
    let bad = StereoSystem {
        screen_width: 0.0,
        ..ok
    };
    assert!(matches!(
        bad.check(),
        Err(StereoError::Length("screen_width", _))
    ));
}

fn pic(c: Vec3) -> Picture {
    Picture {
        width: 2,
        height: 1,
        color: vec![c, c * 0.5],
    }
}

#[test]
fn anaglyph_channels_come_from_the_right_fields() {
    let (l, r) = (pic(Vec3::new(0.9, 0.1, 0.2)), pic(Vec3::new(0.3, 0.6, 0.7)));
    let c = display::anaglyph_color(&l, &r).color[0];
    assert_eq!(c, Vec3::new(0.9, 0.6, 0.7));
    let yl = display::luminance(l.color[0]);
    let yr = display::luminance(r.color[0]);
    assert_eq!(
        display::anaglyph_gray(&l, &r, Glasses::RedGreen).color[0],
        Vec3::new(yl, yr, 0.0)
    );
    assert_eq!(
        display::anaglyph_gray(&l, &r, Glasses::RedCyan).color[0],
        Vec3::new(yl, yr, yr)
    );
    // Dubois: a left-only white image lights the red channel only (up to the small
    // negative terms, clamped).
    let black = pic(Vec3::ZERO);
    let d = display::anaglyph_dubois(&pic(Vec3::ONE), &black).color[0];
    assert!(d.x > 0.9 && d.y == 0.0 && d.z == 0.0, "{d:?}");
}

#[test]
fn cross_eyed_pair_is_wide_eyed_with_halves_swapped() {
    let (l, r) = (pic(Vec3::X), pic(Vec3::Y));
    let wide = display::wide_eyed(&l, &r, 3);
    let cross = display::cross_eyed(&l, &r, 3);
    assert_eq!(wide.width, 2 + 3 + 2);
    assert_eq!(&wide.color[..2], &l.color[..]);
    assert_eq!(&wide.color[5..], &r.color[..]);
    assert_eq!(&cross.color[..2], &wide.color[5..]);
    assert_eq!(&cross.color[5..], &wide.color[..2]);
    let tb = display::top_bottom(&l, &r);
    assert_eq!((tb.width, tb.height), (2, 2));
    assert_eq!(&tb.color[2..], &r.color[..]);
}

#[test]
fn animation_readjusts_the_depth_offset_with_camera_distance_and_zoom() {
    use brewster_stereo::StartCondition;
    let s = StereoSystem {
        object_distance: 12.0,
        ..StereoSystem::default()
    };
    let cam = |d: f32, fov: f32| {
        CameraDesc {
            from: Vec3::new(0.0, -d, 0.0),
            at: Vec3::ZERO,
            fov_deg: fov,
            ..CameraDesc::default()
        }
        .view(200, 100)
        .unwrap()
    };
    let start = StartCondition {
        distance: 500.0,
        fov_deg: 30.0,
        readjust: true,
    };
    let depth_of_d = |v: &View| v.world_to_screen.transform_point3(Vec3::ZERO).z;
    // At the start the animated camera is the plain one.
    let m0 = cam(500.0, 30.0);
    assert!(
        (depth_of_d(&s.animated_field_view(&m0, 30.0, &start, Field::Left))
            - depth_of_d(&s.field_view(&m0, Field::Left)))
        .abs()
            < 1e-3
    );
    // Half the distance: the depth offset halves (eq. 12, t1 = 1/2).
    let m1 = cam(250.0, 30.0);
    let z1 = depth_of_d(&s.animated_field_view(&m1, 30.0, &start, Field::Left));
    assert!((z1 - s.offset_z(500.0) * 0.5).abs() < 1e-3, "{z1}");
    // A zoom with the same magnification as that dolly gives the same offset.
    let fov = 2.0 * ((15f32.to_radians()).tan() * 0.5).atan().to_degrees();
    let m2 = cam(500.0, fov);
    let z2 = depth_of_d(&s.animated_field_view(&m2, fov, &start, Field::Left));
    assert!((z2 - z1).abs() < 1e-2, "zoom {z2} vs dolly {z1}");
    // Without re-adjustment the offset stays that of the start.
    let fixed = StartCondition {
        readjust: false,
        ..start
    };
    let z3 = depth_of_d(&s.animated_field_view(&m1, 30.0, &fixed, Field::Left));
    assert!((z3 - s.offset_z(500.0)).abs() < 1e-3);
}
