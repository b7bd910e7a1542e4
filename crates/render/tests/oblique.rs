//! Volumes in their patient frame: oblique, mirrored and anisotropic grids render where
//! their headers put them. A ball of voxels, aimed at through its world position, sits
//! at the image centre; an oblique ball of voxels and a geometric sphere at the same
//! world point have the same silhouette within a voxel; lights and geometry keep their
//! world meaning.

use brewster_geometry::Sphere;
use brewster_math::{CameraDesc, Mat3, Vec3};
use brewster_render::{Frame, Renderer};
use brewster_scene::{
    Classification, Grid, Interpolation, Light, Material, Role, Scene, SceneObject, VolumeLayer,
};
use brewster_volume::load::{load, LoadOptions};
use brewster_volume::{Range, ScalarData, SliceSource};
use std::path::Path;
use std::sync::Arc;

/// A scene with `source` classified opaque above `threshold`, seen from `from` at `at`.
fn scene(source: Arc<dyn SliceSource>, threshold: f32, from: Vec3, at: Vec3, px: u32) -> Scene {
    let mut s = Scene::default();
    let m = s.materials.add(Material::new("ball", Vec3::ONE, 1.0));
    s.volume = Some(VolumeLayer {
        source,
        labels: None,
        classification: Classification::ranges(&[Range {
            from: threshold,
            to: f32::INFINITY,
            material: m,
        }]),
        interpolation: Interpolation::Trilinear,
    });
    s.camera = CameraDesc {
        from,
        at,
        up: Vec3::new(0.1, 0.2, 1.0),
        fov_deg: 20.0,
        ..CameraDesc::default()
    };
    s.settings.width = px;
    s.settings.height = px;
    s.settings.step = 0.25;
    s
}

/// Pixels more than half covered.
fn mask(f: &Frame) -> Vec<bool> {
    f.alpha.iter().map(|&a| a > 0.5).collect()
}

/// Centroid and area of a mask.
fn centroid(m: &[bool], w: u32) -> (f32, f32, usize) {
    let (mut x, mut y, mut n) = (0.0, 0.0, 0usize);
    for (i, _) in m.iter().enumerate().filter(|(_, &b)| b) {
        x += (i as u32 % w) as f32;
        y += (i as u32 / w) as f32;
        n += 1;
    }
    (x / n.max(1) as f32, y / n.max(1) as f32, n)
}

fn coords() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../volume/tests/data/coords")
}

#[test]
fn a_render_aimed_at_a_balls_world_position_sees_it_at_the_centre() {
    let text = std::fs::read_to_string(coords().join("expected.json")).unwrap();
    let cases: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (name, case) in cases.as_object().unwrap() {
        let grid = load(&coords().join(name), &LoadOptions::default()).unwrap();
        let b: Vec<f32> = case["ball"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        let at = grid.info().index_to_world(Vec3::new(b[0], b[1], b[2]));
        let from = at + Vec3::new(60.0, -150.0, 80.0);
        let s = scene(Arc::new(grid), 500.0, from, at, 48);
        let f = Renderer::new(2).unwrap().render(&s, name).unwrap();
        let (x, y, n) = centroid(&mask(&f), f.width);
        assert!(n > 10, "{name}: the ball covers {n} pixels");
        let c = (f.width as f32 - 1.0) / 2.0;
        assert!(
            (x - c).abs() <= 1.0 && (y - c).abs() <= 1.0,
            "{name}: the ball's silhouette is centred at ({x:.2}, {y:.2}), not ({c}, {c})"
        );
    }
}

/// A 36³ grid turned by `direction` about its origin whose values fall linearly through
/// 128 at distance `r` from the world point `c` (so the 128 isosurface is that sphere).
fn ball_grid(direction: Mat3, spacing: Vec3, origin: Vec3, c: Vec3, r: f32) -> Grid {
    let n = 36;
    let mut info = brewster_volume::VolumeInfo::aligned([n; 3], spacing, origin);
    info.direction = direction;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = info.index_to_world(Vec3::new(i as f32, j as f32, k as f32));
                v.push((128.0 + 20.0 * (r - (p - c).length())).clamp(0.0, 255.0));
            }
        }
    }
    Grid::new(
        [n; 3],
        spacing,
        origin,
        ScalarData::F32(v),
        Path::new("ball"),
    )
    .unwrap()
    .with_direction(direction, Path::new("ball"))
    .unwrap()
}

/// The world position of the middle of [`ball_grid`]'s grid.
fn middle(direction: Mat3, spacing: Vec3, origin: Vec3) -> Vec3 {
    let mut info = brewster_volume::VolumeInfo::aligned([36; 3], spacing, origin);
    info.direction = direction;
    info.index_to_world(Vec3::splat(17.5))
}

#[test]
fn an_oblique_ball_of_voxels_coincides_with_a_sphere_at_its_world_point() {
    let spacing = Vec3::new(1.1, 0.9, 1.4);
    let origin = Vec3::new(-40.0, 25.0, 10.0);
    let turned = Mat3::from_rotation_z(0.7) * Mat3::from_rotation_x(-0.45);
    let mirrored = turned * Mat3::from_diagonal(Vec3::new(1.0, -1.0, 1.0));
    for (what, direction) in [
        ("axis-aligned", Mat3::IDENTITY),
        ("turned", turned),
        ("mirrored", mirrored),
    ] {
        let mid = middle(direction, spacing, origin);
        let r = 9.0;
        let grid = ball_grid(direction, spacing, origin, mid, r);
        let from = mid + Vec3::new(-70.0, -160.0, 55.0);
        let px = 64;
        let vol = scene(Arc::new(grid), 128.0, from, mid, px);
        let mut geo = vol.clone();
        geo.volume = None;
        let m = geo.materials.add(Material::new("sphere", Vec3::ONE, 1.0));
        geo.objects.push(SceneObject {
            object: Arc::new(Sphere {
                center: mid,
                radius: r,
            }),
            material: m,
            role: Role::Visible,
        });
        let mut renderer = Renderer::new(2).unwrap();
        let fv = renderer.render(&vol, "volume").unwrap();
        let fg = renderer.render(&geo, "sphere").unwrap();
        let (a, b) = (mask(&fv), mask(&fg));
        let (xa, ya, na) = centroid(&a, px);
        let (xb, yb, nb) = centroid(&b, px);
        // One voxel (the largest spacing) in pixels at the ball's distance.
        let view = vol.camera.view(px, px).unwrap();
        let voxel = spacing.max_element() / (view.pixel_size * (mid - from).length() / view.focal);
        let (ra, rb) = (
            (na as f32 / std::f32::consts::PI).sqrt(),
            (nb as f32 / std::f32::consts::PI).sqrt(),
        );
        assert!(nb > 150, "{what}: the sphere covers {nb} pixels");
        assert!(
            (xa - xb).hypot(ya - yb) <= voxel && (ra - rb).abs() <= voxel,
            "{what}: ball at ({xa:.2}, {ya:.2}) radius {ra:.2} px, sphere at ({xb:.2}, {yb:.2}) \
             radius {rb:.2} px, a voxel is {voxel:.2} px"
        );
        let differ = a.iter().zip(&b).filter(|(p, q)| p != q).count() as f32;
        let perimeter = 2.0 * std::f32::consts::PI * rb;
        assert!(
            differ <= perimeter * voxel,
            "{what}: {differ} pixels differ along a {perimeter:.0}-pixel outline"
        );
    }
}

#[test]
fn a_directional_light_lights_the_same_side_of_a_turned_volume() {
    // The ball of an oblique grid lit from the world's front right (+x, −y): its +x half
    // is the brighter, whatever the grid's axes.
    let spacing = Vec3::splat(1.0);
    let origin = Vec3::ZERO;
    let direction = Mat3::from_rotation_y(2.4) * Mat3::from_rotation_z(-1.1);
    let mid = middle(direction, spacing, origin);
    let grid = ball_grid(direction, spacing, origin, mid, 10.0);
    let mut s = scene(Arc::new(grid), 128.0, mid - Vec3::Y * 200.0, mid, 48);
    s.camera.up = Vec3::Z;
    s.lights = vec![Light {
        kind: brewster_scene::LightKind::Directional {
            dir: Vec3::new(-1.0, 1.0, 0.0).normalize(),
        },
        ..Light::headlight()
    }];
    let f = Renderer::new(2).unwrap().render(&s, "lit").unwrap();
    let w = f.width as usize;
    let half = |right: bool| -> f32 {
        f.color
            .iter()
            .enumerate()
            .filter(|(i, _)| ((i % w) >= w / 2) == right)
            .map(|(_, c)| c.x)
            .sum()
    };
    // The camera looks along +y with z up, so screen right is +x.
    assert!(
        half(true) > 1.5 * half(false),
        "{} vs {}",
        half(true),
        half(false)
    );
}
