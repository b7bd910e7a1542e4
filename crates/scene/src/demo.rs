//! Scenes Brewster builds by itself: the embedded demo and the automatic scene for a bare
//! volume file.

use crate::{
    AnatomicalView, Light, LightKind, Material, Preset, Role, Scene, SceneObject, VolumeLayer,
};
use brewster_geometry::{Mesh, Sphere};
use brewster_math::{CameraDesc, Vec3};
use brewster_volume::{
    classify, phantom, Classification, Grid, Interpolation, Range, SliceSource, VolumeError,
    WorldFrame,
};
use std::sync::Arc;

/// The embedded demo (DESIGN §1.1): the procedural head phantom with skin, skull and
/// brain; a cutting sphere that removes skin and skull over the left forehead but keeps
/// the brain; an opaque implant sphere and a probe (a triangle mesh) beside the head; one
/// directional light.
pub fn demo() -> Scene {
    demo_with(Arc::new(phantom::default_head()))
}

/// The demo around a given phantom grid (tests use smaller grids).
pub fn demo_with(grid: Arc<Grid>) -> Scene {
    let mut s = Scene::default();
    let db = &mut s.materials;
    let mut skin = Material::new("skin", Vec3::new(0.93, 0.62, 0.48), 0.16);
    skin.specular = 0.1;
    let skin = db.add(skin);
    let mut bone = Material::new("bone", Vec3::new(0.92, 0.88, 0.78), 0.7);
    bone.specular = 0.3;
    let bone = db.add(bone);
    let mut brain = Material::new("brain", Vec3::new(0.85, 0.52, 0.55), 0.9);
    brain.specular = 0.25;
    brain.shininess = 30.0;
    let brain = db.add(brain);
    let mut metal = Material::new("implant", Vec3::new(0.25, 0.42, 0.85), 1.0);
    metal.specular = 0.6;
    metal.shininess = 60.0;
    let metal = db.add(metal);
    let mut steel = Material::new("probe", Vec3::new(0.75, 0.76, 0.8), 1.0);
    steel.specular = 0.8;
    steel.shininess = 80.0;
    let steel = db.add(steel);
    let cut = db.add(Material::new("cut", Vec3::ONE, 0.0));

    let [e0, e1, e2, e3] = phantom::EDGES;
    s.volume = Some(VolumeLayer {
        source: grid,
        labels: None,
        classification: Classification::ranges(&[
            Range {
                from: e0,
                to: e1,
                material: skin,
            },
            Range {
                from: e1,
                to: e2,
                material: bone,
            },
            Range {
                from: e2,
                to: e3,
                material: brain,
            },
        ]),
        interpolation: Interpolation::Trilinear,
    });
    // The cutting object: a sphere opening the skull over the left forehead.
    s.objects.push(SceneObject {
        object: Arc::new(Sphere {
            center: Vec3::new(-48.0, -52.0, 62.0),
            radius: 55.0,
        }),
        material: cut,
        role: Role::Cutting {
            allow: vec![brain],
            visible: false,
        },
    });
    s.objects.push(SceneObject {
        object: Arc::new(Sphere {
            center: Vec3::new(125.0, -40.0, -40.0),
            radius: 26.0,
        }),
        material: metal,
        role: Role::Visible,
    });
    let probe = Mesh::tube(
        Vec3::new(-150.0, -150.0, 150.0),
        Vec3::new(-52.0, -58.0, 58.0),
        3.5,
        24,
    )
    .expect("a valid tube");
    s.objects.push(SceneObject {
        object: Arc::new(probe),
        material: steel,
        role: Role::Visible,
    });
    s.lights.push(Light {
        kind: LightKind::Directional {
            dir: Vec3::new(0.5, 0.8, -0.6).normalize(),
        },
        color: Vec3::ONE,
        intensity: 1.0,
        shadows: true,
    });
    s.camera = CameraDesc {
        from: Vec3::new(-230.0, -500.0, 170.0),
        at: Vec3::new(0.0, -10.0, 5.0),
        up: Vec3::Z,
        right: None,
        fov_deg: 34.0,
        roll_deg: 0.0,
        projection: brewster_math::Projection::Perspective,
    };
    s.settings.background = Vec3::new(0.02, 0.025, 0.04);
    s
}

/// A scene for a bare volume file: three-class Otsu thresholds on the histogram give a
/// semi-transparent "tissue" and a denser "dense" material; a camera on the `view` side
/// framing the volume's world box (LPS); a headlight. A `preset` other than
/// [`Preset::Auto`] replaces the two materials by its transfer function.
pub fn auto_scene(
    source: Arc<dyn SliceSource>,
    view: AnatomicalView,
    preset: Preset,
) -> Result<Scene, VolumeError> {
    let info = source.info();
    let world_box = info.world_bounds();
    let mut s = Scene::default();
    let classification = classify_by_preset(source.as_ref(), preset, &mut s.materials)?;
    s.volume = Some(VolumeLayer {
        labels: None,
        classification,
        interpolation: Interpolation::Trilinear,
        source,
    });
    s.camera = view.camera(&world_box, WorldFrame::Lps, 30.0);
    s.lights.push(Light::headlight());
    Ok(s)
}

/// A volume's values in `counts.len()` equal bins from `min` to `max` (both 0 for a
/// volume without values; the largest value in the last bin).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ValueHistogram {
    /// The smallest value.
    pub min: f32,
    /// The largest value.
    pub max: f32,
    /// Voxels per bin.
    pub counts: Vec<u64>,
}

/// The histogram of `source`'s values in `bins` bins (two passes over its slices: the
/// range, then the counts): what the presets' percentiles and Otsu thresholds, and a
/// viewer's transfer-function editor, read.
pub fn value_histogram(
    source: &dyn SliceSource,
    bins: usize,
) -> Result<ValueHistogram, VolumeError> {
    let info = source.info();
    let bins = bins.max(1);
    let mut slice = Vec::with_capacity(info.slice_len());
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for k in 0..info.dims[2] {
        slice.clear();
        source.read_slice(k, &mut slice)?;
        for &v in &slice {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo > hi {
        (lo, hi) = (0.0, 0.0);
    }
    let mut counts = vec![0u64; bins];
    let scale = if hi > lo {
        bins as f32 / (hi - lo)
    } else {
        0.0
    };
    for k in 0..info.dims[2] {
        slice.clear();
        source.read_slice(k, &mut slice)?;
        for &v in &slice {
            counts[(((v - lo) * scale) as usize).min(bins - 1)] += 1;
        }
    }
    Ok(ValueHistogram {
        min: lo,
        max: hi,
        counts,
    })
}

/// A volume's classification by `preset`, from its value histogram: the preset's
/// transfer function (MR presets stretched to the 1st–99th percentile), or for
/// [`Preset::Auto`] three-class Otsu thresholds giving a translucent "tissue" and a
/// denser "dense" material. New materials go into `materials`.
pub fn classify_by_preset(
    source: &dyn SliceSource,
    preset: Preset,
    materials: &mut crate::MaterialDb,
) -> Result<Classification, VolumeError> {
    let info = source.info();
    let bins = 256usize;
    let ValueHistogram {
        min: lo,
        max: hi,
        counts: hist,
    } = value_histogram(source, bins)?;
    let spacing = info.spacing.min_element();
    let top = hi + (hi - lo) / bins as f32;
    let p = crate::presets::percentiles(&hist, lo, top, &[0.01, 0.99]);
    let classification = match preset.classification(materials, spacing, (p[0], p[1])) {
        Some(c) => c,
        None => {
            let (t1, t2) = classify::otsu3(&hist, lo, top);
            let mut tissue = Material::new("tissue", Vec3::new(0.9, 0.72, 0.6), 0.08);
            tissue.unit_distance = spacing;
            let tissue = materials.add(tissue);
            let mut dense = Material::new("dense", Vec3::new(1.0, 0.96, 0.9), 0.6);
            dense.unit_distance = spacing;
            dense.specular = 0.3;
            let dense = materials.add(dense);
            Classification::ranges(&[
                Range {
                    from: t1,
                    to: t2,
                    material: tissue,
                },
                Range {
                    from: t2,
                    to: f32::INFINITY,
                    material: dense,
                },
            ])
        }
    };
    Ok(classification)
}
