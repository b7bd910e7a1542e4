//! Hard cases stay numerically stable (DESIGN §3): scenes that put rays exactly on slice
//! planes, faces and axes, cameras inside the data, degenerate volumes, extreme spacing
//! and world scales, degenerate up vectors and images. Each must render without NaN or
//! infinity, change by no more than a tolerance when the camera moves by 1e-6 of the
//! scene size (true silhouettes excluded), and look the same at every world scale.

use brewster_geometry::{Cuboid, Sphere, Triangle};
use brewster_math::{Aabb, CameraDesc, Vec3};
use brewster_render::{Frame, Renderer};
use brewster_scene::{
    Classification, Grid, Interpolation, Light, LightKind, Material, Role, Scene, SceneObject,
    VolumeLayer,
};
use brewster_volume::{classify::Range, ScalarData};
use std::path::Path;
use std::sync::Arc;

/// Objects of a case with their material ids.
type Objects = Vec<(Arc<dyn brewster_geometry::Object>, usize)>;

/// Per case, the largest colour or coverage change allowed off silhouettes when the
/// camera moves by 1e-6 of the scene size, and at other world scales: about four times
/// what each measured, at most 0.03 (the tolerance once shared by all) unless the
/// measurement itself is near it (the renders are deterministic, so these are
/// reproducible; a case's own bound catches a regression a shared one would hide).
const BOUNDS: &[(&str, f32, f32)] = &[
    ("outside, oblique", 1.9e-3, 1.2e-5),
    ("camera inside the volume", 8.4e-5, 3.4e-6),
    ("camera inside a sphere", 2.6e-4, 7.4e-6),
    ("camera exactly on a slice plane", 3.3e-4, 8.7e-6),
    ("view along +x", 6.3e-5, 3.9e-6),
    ("view along −y", 5.5e-5, 5.8e-6),
    ("view along +z", 3.0e-2, 3.0e-2),
    ("45° view", 2.3e-4, 9.1e-6),
    ("up parallel to the view", 8.2e-4, 3.0e-2),
    ("single-slice volume", 3.2e-2, 3.1e-5),
    ("1×1×N volume", 1.0e-6, 1.0e-6),
    ("N×1×1 volume", 1.0e-6, 1.0e-6),
    ("spacing 0.1 × 0.1 × 10", 6.3e-4, 7.0e-6),
    ("geometry on the volume's faces", 1.0e-6, 1.0e-6),
    ("sheet one voxel thick", 2.0e-4, 1.3e-5),
    ("1×1 image", 2.5e-5, 1.0e-6),
    ("4096×16 image", 1.0e-6, 1.0e-6),
];

/// The bounds of case `name`.
fn bounds(name: &str) -> (f32, f32) {
    let (_, n, s) = BOUNDS
        .iter()
        .find(|(c, _, _)| *c == name)
        .unwrap_or_else(|| panic!("{name}: no bounds in BOUNDS"));
    (*n, *s)
}

/// The knobs of one hard case, at world scale 1 (everything is multiplied by `scale`).
#[derive(Clone)]
struct Case {
    name: &'static str,
    dims: [usize; 3],
    spacing: Vec3,
    /// Voxel value at index (i, j, k).
    field: fn([usize; 3], [usize; 3]) -> f32,
    from: Vec3,
    at: Vec3,
    up: Vec3,
    size: (u32, u32),
    objects: fn(&Aabb) -> Objects,
}

/// A smooth ball of value 200 falling to 0, centred in the grid.
fn ball(ijk: [usize; 3], dims: [usize; 3]) -> f32 {
    let mut r2 = 0.0;
    for a in 0..3 {
        let c = (dims[a] as f32 - 1.0) / 2.0;
        let d = if dims[a] > 1 {
            (ijk[a] as f32 - c) / (c + 0.5)
        } else {
            0.0
        };
        r2 += d * d;
    }
    (255.0 * (1.0 - r2)).clamp(0.0, 255.0)
}

/// One slice (the middle one) of value 200, the rest empty: a sheet one voxel thick.
fn sheet(ijk: [usize; 3], dims: [usize; 3]) -> f32 {
    if ijk[2] == dims[2] / 2 {
        200.0
    } else {
        0.0
    }
}

fn none(_: &Aabb) -> Objects {
    Vec::new()
}

/// An opaque sphere beside the volume and a glassy box through it.
fn hybrid(b: &Aabb) -> Objects {
    let c = b.center();
    let e = b.size();
    vec![
        (
            Arc::new(Sphere {
                center: c + Vec3::new(e.x * 0.6, 0.0, 0.0),
                radius: 0.2 * e.max_element(),
            }),
            3,
        ),
        (
            Arc::new(Cuboid {
                aabb: Aabb::new(c - e * 0.2, c + e * 0.2),
            }),
            4,
        ),
    ]
}

/// Geometry exactly on the volume's faces: a glassy box equal to its bounds and an
/// opaque triangle in its lowest face.
fn on_faces(b: &Aabb) -> Objects {
    let (lo, hi) = (b.min, b.max);
    vec![
        (Arc::new(Cuboid { aabb: *b }), 4),
        (
            Arc::new(Triangle {
                v: [lo, Vec3::new(hi.x, lo.y, lo.z), Vec3::new(lo.x, hi.y, lo.z)],
            }),
            3,
        ),
    ]
}

fn base(name: &'static str) -> Case {
    Case {
        name,
        dims: [24, 20, 16],
        spacing: Vec3::ONE,
        field: ball,
        from: Vec3::new(16.0, -24.0, 12.0),
        at: Vec3::ZERO,
        up: Vec3::Z,
        size: (64, 56),
        objects: hybrid,
    }
}

fn cases() -> Vec<Case> {
    vec![
        base("outside, oblique"),
        Case {
            from: Vec3::new(2.0, 1.5, 1.0),
            at: Vec3::new(10.0, 8.0, 3.0),
            ..base("camera inside the volume")
        },
        Case {
            from: Vec3::new(19.0, 0.5, 0.5),
            at: Vec3::ZERO,
            ..base("camera inside a sphere")
        },
        Case {
            from: Vec3::new(-30.0, -3.0, -7.5 + 5.0),
            at: Vec3::new(0.0, 0.0, -7.5 + 5.0),
            ..base("camera exactly on a slice plane")
        },
        Case {
            from: Vec3::new(-34.0, 0.0, 0.0),
            ..base("view along +x")
        },
        Case {
            from: Vec3::new(0.0, 34.0, 0.0),
            ..base("view along −y")
        },
        Case {
            from: Vec3::new(0.0, 0.0, -34.0),
            up: Vec3::Y,
            ..base("view along +z")
        },
        Case {
            from: Vec3::new(20.0, 20.0, 20.0),
            ..base("45° view")
        },
        Case {
            from: Vec3::new(0.0, 0.0, 34.0),
            up: Vec3::new(0.0, 0.0, -1.0),
            ..base("up parallel to the view")
        },
        Case {
            dims: [16, 16, 1],
            from: Vec3::new(10.0, -15.0, 12.0),
            ..base("single-slice volume")
        },
        Case {
            dims: [1, 1, 24],
            from: Vec3::new(4.0, -6.0, 1.0),
            objects: none,
            ..base("1×1×N volume")
        },
        Case {
            dims: [24, 1, 1],
            from: Vec3::new(1.0, -6.0, 4.0),
            objects: none,
            ..base("N×1×1 volume")
        },
        Case {
            dims: [40, 40, 4],
            spacing: Vec3::new(0.1, 0.1, 10.0),
            from: Vec3::new(3.0, -4.5, 20.0),
            up: Vec3::Y,
            objects: none,
            ..base("spacing 0.1 × 0.1 × 10")
        },
        Case {
            objects: on_faces,
            ..base("geometry on the volume's faces")
        },
        Case {
            dims: [16, 16, 9],
            field: sheet,
            from: Vec3::new(10.0, -15.0, 6.0),
            objects: none,
            ..base("sheet one voxel thick")
        },
        Case {
            size: (1, 1),
            ..base("1×1 image")
        },
        Case {
            size: (4096, 16),
            from: Vec3::new(0.0, -60.0, 0.0),
            ..base("4096×16 image")
        },
    ]
}

fn scene(c: &Case, scale: f32) -> Scene {
    let n = c.dims.iter().product::<usize>();
    let mut data = Vec::with_capacity(n);
    for k in 0..c.dims[2] {
        for j in 0..c.dims[1] {
            for i in 0..c.dims[0] {
                data.push((c.field)([i, j, k], c.dims) as u8);
            }
        }
    }
    let spacing = c.spacing * scale;
    let extent = Vec3::new(
        (c.dims[0] as f32 - 1.0) * c.spacing.x,
        (c.dims[1] as f32 - 1.0) * c.spacing.y,
        (c.dims[2] as f32 - 1.0) * c.spacing.z,
    );
    let origin = -extent * 0.5 * scale;
    let grid = Grid::new(
        c.dims,
        spacing,
        origin,
        ScalarData::U8(data),
        Path::new("hard case"),
    )
    .unwrap();
    let bounds = brewster_scene::SliceSource::info(&grid).bounds();
    let mut s = Scene::default();
    let mut m = |name: &str, color: Vec3, opacity: f32| {
        let mut mat = Material::new(name, color, opacity);
        // Opacity per unit distance scales with the world, so the picture does not.
        mat.unit_distance = scale;
        s.materials.add(mat)
    };
    let soft = m("soft", Vec3::new(0.9, 0.6, 0.5), 0.08);
    let hard = m("hard", Vec3::new(0.9, 0.9, 0.8), 0.5);
    let _pad = m("pad", Vec3::ONE, 0.0);
    m("opaque", Vec3::new(0.3, 0.45, 0.9), 1.0);
    m("glass", Vec3::new(0.6, 0.9, 0.7), 0.25);
    s.volume = Some(VolumeLayer {
        source: Arc::new(grid),
        labels: None,
        classification: Classification::ranges(&[
            Range {
                from: 30.0,
                to: 150.0,
                material: soft,
            },
            Range {
                from: 150.0,
                to: 256.0,
                material: hard,
            },
        ]),
        interpolation: Interpolation::Trilinear,
    });
    for (o, mat) in (c.objects)(&bounds) {
        s.objects.push(SceneObject {
            object: o,
            material: mat as u16,
            role: Role::Visible,
        });
    }
    s.lights = vec![
        Light {
            kind: LightKind::Directional {
                dir: Vec3::new(0.4, 0.7, -0.6),
            },
            color: Vec3::ONE,
            intensity: 0.8,
            shadows: false,
        },
        Light::headlight(),
    ];
    s.camera = CameraDesc {
        from: c.from * scale,
        at: c.at * scale,
        up: c.up,
        fov_deg: 40.0,
        ..CameraDesc::default()
    };
    s.settings.width = c.size.0;
    s.settings.height = c.size.1;
    s.settings.background = Vec3::new(0.05, 0.05, 0.08);
    // (Edges are found from depth jumps of 5 %: with the camera inside the volume a
    // jittered start, up to a step, is that much of every depth.)
    s.settings.jitter = false;
    s
}

fn render(s: &Scene) -> Frame {
    Renderer::new(2).unwrap().render(s, "hard").unwrap()
}

fn finite(f: &Frame, what: &str) {
    for (i, (c, a)) in f.color.iter().zip(&f.alpha).enumerate() {
        assert!(
            c.is_finite() && a.is_finite(),
            "{what}: pixel {i} is {c:?} / {a}"
        );
        assert!(!f.depth[i].is_nan(), "{what}: pixel {i} has NaN depth");
    }
}

/// Pixels next to a discontinuity of `f`: coverage jumps by more than `alpha`, depth
/// jumps, a hit beside a miss, or a strong colour edge.
fn edges(f: &Frame, alpha: f32) -> Vec<bool> {
    let (w, h) = (f.width as i64, f.height as i64);
    let at = |x: i64, y: i64| (y * w + x) as usize;
    let mut mask = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let p = at(x, y);
            'n: for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let q = at(nx, ny);
                    let (d0, d1) = (f.depth[p], f.depth[q]);
                    let jump = d0.is_finite() != d1.is_finite()
                        || (d0.is_finite() && (d0 - d1).abs() > 0.05 * d0.abs().max(d1.abs()))
                        || (f.alpha[p] - f.alpha[q]).abs() > alpha
                        || (f.color[p] - f.color[q]).abs().max_element() > 0.25;
                    if jump {
                        mask[p] = true;
                        break 'n;
                    }
                }
            }
        }
    }
    mask
}

/// The true silhouettes of a scene: the edges of its objects (found in a render of the
/// objects alone, where even a faint glass edge is a coverage jump) and of its volume
/// (a render of the volume alone), and strong edges of the whole picture.
fn silhouettes(s: &Scene, reference: &Frame) -> Vec<bool> {
    let mut geo = s.clone();
    geo.volume = None;
    let mut vol = s.clone();
    vol.objects.clear();
    let (g, v) = (render(&geo), render(&vol));
    let (a, b, c) = (edges(&g, 0.02), edges(&v, 0.2), edges(reference, 0.2));
    (0..a.len()).map(|i| a[i] || b[i] || c[i]).collect()
}

/// Largest change off the silhouettes, and how many covered (non-background) pixels
/// were compared.
fn difference(edge: &[bool], reference: &Frame, other: &Frame, tol: f32) -> (f32, usize) {
    let mut worst = 0.0f32;
    let mut n = 0;
    for (p, &on_edge) in edge.iter().enumerate() {
        if on_edge {
            continue;
        }
        if reference.alpha[p] > 0.01 {
            n += 1;
        }
        let d = (reference.color[p] - other.color[p])
            .abs()
            .max_element()
            .max((reference.alpha[p] - other.alpha[p]).abs());
        if d > tol && std::env::var_os("HARD_DEBUG").is_some() {
            eprintln!(
                "pixel ({}, {}): {:?} a {} z {} vs {:?} a {} z {}",
                p as u32 % reference.width,
                p as u32 / reference.width,
                reference.color[p],
                reference.alpha[p],
                reference.depth[p],
                other.color[p],
                other.alpha[p],
                other.depth[p]
            );
        }
        worst = worst.max(d);
    }
    (worst, n)
}

#[test]
fn hard_cases_are_finite_stable_and_scale_free() {
    let mut report = Vec::new();
    for c in cases() {
        let (nudge_bound, scale_bound) = bounds(c.name);
        let s1 = scene(&c, 1.0);
        let reference = render(&s1);
        finite(&reference, c.name);
        let edge = silhouettes(&s1, &reference);
        // Move the camera (eye and target) by 1e-6 of the scene size.
        let mut moved = scene(&c, 1.0);
        let nudge = Vec3::new(0.6, -0.48, 0.64) * 1e-6 * 60.0;
        moved.camera.from += nudge;
        moved.camera.at += nudge;
        let m = render(&moved);
        finite(&m, c.name);
        let (d, n) = difference(&edge, &reference, &m, nudge_bound);
        assert!(
            d <= nudge_bound,
            "{}: moving the camera by 1e-6 changed a pixel by {d} (bound {nudge_bound})",
            c.name
        );
        let mut worst_scale = 0.0f32;
        for scale in [1e-6f32, 1e-3, 1e3, 1e6] {
            let f = render(&scene(&c, scale));
            finite(&f, c.name);
            let (d, _) = difference(&edge, &reference, &f, scale_bound);
            assert!(
                d <= scale_bound,
                "{}: at world scale {scale:e} a pixel differs by {d} (bound {scale_bound})",
                c.name
            );
            worst_scale = worst_scale.max(d);
        }
        let covered = reference.alpha.iter().filter(|&&a| a > 0.01).count();
        // The comparison is not vacuous: most of what is drawn is compared.
        if covered > 50 {
            assert!(
                n * 3 >= covered,
                "{}: only {n} of {covered} covered pixels compared",
                c.name
            );
        }
        report.push(format!(
            "{:32} {covered:6} px covered, {n:6} compared: nudge {d:.2e}, scales {worst_scale:.2e}",
            c.name
        ));
    }
    println!("{}", report.join("\n"));
}
