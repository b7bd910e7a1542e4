//! The orthographic camera: parallel rays, so a sphere's silhouette is `2r / pixel` pixels
//! across at any distance and anywhere in the picture; a volume seen through it is the
//! same picture by every thread count and block size (the determinism rule).

use brewster_geometry::Sphere;
use brewster_math::{CameraDesc, Projection, Vec3};
use brewster_render::Renderer;
use brewster_scene::{Material, Role, Scene, SceneObject};
use std::sync::Arc;

mod common;

/// A scene of one opaque sphere of radius `r` at `c`, seen along +y by an orthographic
/// camera `height` tall from `distance` before `c`.
fn sphere_scene(c: Vec3, r: f32, at: Vec3, distance: f32, height: f32, px: u32) -> Scene {
    let mut s = Scene::default();
    let m = s.materials.add(Material::new("ball", Vec3::ONE, 1.0));
    s.objects.push(SceneObject {
        object: Arc::new(Sphere {
            center: c,
            radius: r,
        }),
        material: m,
        role: Role::Visible,
    });
    s.camera = CameraDesc {
        from: at - Vec3::Y * distance,
        at,
        up: Vec3::Z,
        projection: Projection::Orthographic { height },
        ..CameraDesc::default()
    };
    s.settings.width = px;
    s.settings.height = px;
    s
}

/// Pixels of the sphere (coverage over one half) in each row and column through its
/// centre's pixel.
fn extent(s: &Scene) -> (usize, usize, usize) {
    let f = Renderer::new(2).unwrap().render(s, "o").unwrap();
    let w = s.settings.width as usize;
    let covered: Vec<bool> = f.alpha.iter().map(|&a| a > 0.5).collect();
    let area = covered.iter().filter(|&&c| c).count();
    let (sx, sy) = covered
        .iter()
        .enumerate()
        .filter(|(_, &c)| c)
        .fold((0, 0), |(x, y), (i, _)| (x + i % w, y + i / w));
    let (cx, cy) = (sx / area.max(1), sy / area.max(1));
    let row = (0..w).filter(|&x| covered[cy * w + x]).count();
    let col = (0..covered.len() / w)
        .filter(|&y| covered[y * w + cx])
        .count();
    (row, col, area)
}

#[test]
fn a_spheres_silhouette_has_its_true_size_at_every_distance_and_place() {
    // 100 world units over 100 pixels: a radius of 20 is 40 pixels across.
    let at = Vec3::new(0.0, 0.0, 0.0);
    for (distance, c) in [
        (100.0, Vec3::ZERO),
        (1000.0, Vec3::ZERO),
        (100.0, Vec3::new(25.0, 30.0, -20.0)),
        (100.0, Vec3::new(0.0, -50.0, 0.0)),
    ] {
        let (row, col, area) = extent(&sphere_scene(c, 20.0, at, distance, 100.0, 100));
        assert!(
            (39..=41).contains(&row),
            "row {row} at distance {distance}, {c}"
        );
        assert!(
            (39..=41).contains(&col),
            "column {col} at distance {distance}, {c}"
        );
        // π r² pixels, within the edge's pixels.
        let disc = std::f32::consts::PI * 400.0;
        assert!(
            (area as f32 - disc).abs() < 2.0 * std::f32::consts::PI * 20.0,
            "area {area}"
        );
    }
    // A perspective camera at the same place, its screen plane as tall, sees the sphere
    // halfway to it larger: 2 · 100 · tan(asin(20 / 50)) = 87 pixels.
    let mut s = sphere_scene(Vec3::new(0.0, -50.0, 0.0), 20.0, at, 100.0, 100.0, 100);
    s.camera.projection = Projection::Perspective;
    s.camera.fov_deg = 2.0 * (0.5f32).atan().to_degrees();
    let (row, _, _) = extent(&s);
    assert!((86..=89).contains(&row), "perspective row {row}");
}

#[test]
fn an_orthographic_volume_render_is_the_same_for_every_thread_count_and_block_size() {
    let mut s = brewster_scene::demo();
    s.camera.projection = Projection::Orthographic { height: 320.0 };
    s.settings.width = 64;
    s.settings.height = 56;
    let reference = common::same_bits_for_threads_blocks_and_streaming(&s);
    assert!(reference.alpha.iter().any(|&a| a > 0.5), "nothing rendered");
}
