//! What a frame is made of, as plain data: the [`MaterialDb`] shared by volume and
//! geometry (paper §2: "optical material properties are stored in the same data base"),
//! the classified [`VolumeLayer`], [`SceneObject`]s (visible or cutting), [`Light`]s, the
//! camera and the [`Settings`]. Nothing here renders; `brewster-render` consumes a
//! [`Scene`]. The embedded demo scene is built by [`demo`].

#![forbid(unsafe_code)]

mod anatomy;
mod demo;
mod material;
mod presets;
mod quality;

pub use anatomy::AnatomicalView;
pub use demo::{auto_scene, classify_by_preset, demo, demo_with, value_histogram, ValueHistogram};
pub use material::{Material, MaterialDb, Shading};
pub use presets::{percentiles, Preset};
pub use quality::{
    Antialias, AntialiasMethod, Blend, BoundaryEmphasis, DepthCue, Gradient, Interleave, Logo,
    Picture, ShadowMethod, ShadowSettings, Texture,
};

pub use brewster_math::CameraDesc;
pub use brewster_volume::WorldFrame;
pub use brewster_volume::{
    Classification, Grid, Interpolation, MaterialId, SliceSource, Transfer, VolumeInfo, EMPTY,
};

use brewster_geometry::Object;
use brewster_math::Vec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A classified volume: scalar data for values and gradients, optionally a separate
/// label volume that decides the material.
#[derive(Clone, Debug)]
pub struct VolumeLayer {
    /// The scalar voxels (in memory or streamed from a file, slice by slice).
    pub source: Arc<dyn SliceSource>,
    /// A label volume of the same dimensions; when present it is classified instead of
    /// `source` (nearest label), and `source` still supplies the shading gradients.
    pub labels: Option<Arc<dyn SliceSource>>,
    /// Values (or labels) → materials.
    pub classification: Classification,
    /// Reconstruction between voxels.
    pub interpolation: Interpolation,
}

/// What an object does in the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Role {
    /// A visible surface with the object's material.
    Visible,
    /// A cutting object (paper §1): inside it only the listed materials exist, in volume
    /// and geometry alike; `visible` also draws its surface with its material.
    Cutting {
        /// Materials allowed to remain inside.
        allow: Vec<MaterialId>,
        /// Draw the cutting object's own surface.
        visible: bool,
    },
}

/// A geometric object with its material and role.
#[derive(Clone, Debug)]
pub struct SceneObject {
    /// The shape.
    pub object: Arc<dyn Object>,
    /// Its surface material.
    pub material: MaterialId,
    /// Visible or cutting.
    pub role: Role,
}

/// Where a light comes from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LightKind {
    /// Parallel light travelling along `dir`.
    Directional {
        /// Direction the light travels.
        dir: Vec3,
    },
    /// A point light.
    Point {
        /// Its position.
        position: Vec3,
    },
    /// A directional light from the eye along the viewing ray (VTK's headlight).
    Headlight,
}

/// A light source.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Kind and placement.
    pub kind: LightKind,
    /// Linear RGB colour.
    pub color: Vec3,
    /// Scale of `color`.
    pub intensity: f32,
    /// Whether the light casts shadows (Shadow_Calculation runs only if one does).
    pub shadows: bool,
}

impl Light {
    /// True when the light casts shadows that can be seen (a headlight's fall behind
    /// what it lights, so it never casts any).
    pub fn casts_shadows(&self) -> bool {
        self.shadows && self.kind != LightKind::Headlight
    }

    /// A white headlight of intensity 1 without shadows: the light used when a scene
    /// names none.
    pub fn headlight() -> Light {
        Light {
            kind: LightKind::Headlight,
            color: Vec3::ONE,
            intensity: 1.0,
            shadows: false,
        }
    }
}

/// How pixel values are encoded on output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Encoding {
    /// sRGB transfer curve (the default: internal colour is linear).
    #[default]
    Srgb,
    /// Linear values written as they are (matches VTK's output).
    Linear,
}

/// Image and integration settings; every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Linear RGB background.
    pub background: Vec3,
    /// Volume sample distance in voxels (of the smallest spacing).
    pub step: f32,
    /// A ray ends when its transmittance falls below this (the transparency limit).
    pub min_transmittance: f32,
    /// Output encoding.
    pub encoding: Encoding,
    /// Rays per pixel and where they start.
    #[serde(default)]
    pub antialias: Antialias,
    /// Seed of the jittered sample positions (a pixel's rays depend only on it, the pixel
    /// and the sample index).
    #[serde(default)]
    pub seed: u64,
    /// Jittered sampling (on by default): each primary ray's samples start at a hashed
    /// fraction of a step (of pixel, ray and `seed`), so the rings of equidistant sampling
    /// become fine noise.
    #[serde(default = "on")]
    pub jitter: bool,
    /// Pre-integrated classification (on by default): a transfer function's slab between
    /// two samples integrated over the values between them, not read at the samples
    /// alone, and lit at its middle as well as its ends.
    #[serde(default = "on")]
    pub preintegration: bool,
    /// Compositing or a projection (MIP, MinIP, average).
    #[serde(default)]
    pub blend: Blend,
    /// How shadow-casting lights find their shadows.
    #[serde(default)]
    pub shadows: ShadowSettings,
    /// Depth cueing, if any.
    #[serde(default)]
    pub depth_cue: Option<DepthCue>,
    /// Interleaved scanning (preview), if any.
    #[serde(default)]
    pub interleave: Option<Interleave>,
    /// An opaque logo insert, if any.
    #[serde(default)]
    pub logo: Option<Logo>,
    /// Gradient estimator for volume shading.
    #[serde(default)]
    pub gradient: Gradient,
    /// Levoy's boundary emphasis, if any.
    #[serde(default)]
    pub boundary: Option<BoundaryEmphasis>,
}

/// `true`, for settings that are on unless turned off.
fn on() -> bool {
    true
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            width: 512,
            height: 512,
            background: Vec3::ZERO,
            step: 0.5,
            min_transmittance: 1.0 / 512.0,
            encoding: Encoding::Srgb,
            antialias: Antialias::None,
            seed: 0,
            jitter: true,
            preintegration: true,
            blend: Blend::Composite,
            shadows: ShadowSettings::default(),
            depth_cue: None,
            interleave: None,
            logo: None,
            gradient: Gradient::Central,
            boundary: None,
        }
    }
}

/// How the two fields of a stereo frame are shown (paper §5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum StereoMode {
    /// Both fields as their own files (`NAME_left.png`, `NAME_right.png`).
    Separate,
    /// Both fields as files, and a video showing L, R, L, R … (shutter glasses).
    FrameSequential,
    /// A random-dot single-image stereogram from the depth (eq. 19).
    Autostereogram,
    /// A textured single-image stereogram.
    AutostereogramTexture,
    /// A multi-picture object (`NAME.mpo`) holding both fields.
    Mpo,
    /// Grey anaglyph for red/cyan glasses.
    AnaglyphGray,
    /// Grey anaglyph for red/green glasses.
    AnaglyphGrayRg,
    /// Colour anaglyph: red from the left field, green and blue from the right.
    #[default]
    AnaglyphColor,
    /// Dubois' least-squares colour anaglyph.
    AnaglyphDubois,
    /// The two fields side by side for parallel viewing.
    WideEyed,
    /// The two fields swapped for crossed viewing.
    CrossEyed,
    /// Left and right halves of one picture.
    SideBySide,
    /// Top and bottom halves of one picture.
    TopBottom,
}

brewster_math::names!(StereoMode, "stereo mode", [
    StereoMode::Separate => "separate",
    StereoMode::FrameSequential => "frame-sequential",
    StereoMode::Autostereogram => "autostereogram",
    StereoMode::AutostereogramTexture => "autostereogram-texture",
    StereoMode::Mpo => "mpo",
    StereoMode::AnaglyphGray => "anaglyph-gray",
    StereoMode::AnaglyphGrayRg => "anaglyph-gray-rg",
    StereoMode::AnaglyphColor => "anaglyph-color",
    StereoMode::AnaglyphDubois => "anaglyph-dubois",
    StereoMode::WideEyed => "wide-eyed",
    StereoMode::CrossEyed => "cross-eyed",
    StereoMode::SideBySide => "side-by-side",
    StereoMode::TopBottom => "top-bottom",
]);

/// A scene's stereo request (paper §4), as plain data: lengths in one unit of the user's
/// choice; the screen width in pixels is the image width.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StereoDesc {
    /// Distance between the eyes.
    pub eye_distance: f32,
    /// Distance from the eyes to the screen.
    pub viewing_distance: f32,
    /// Width of the picture on the screen.
    pub screen_width: f32,
    /// Where the look-at point sits: > 0 behind the screen, 0 in it, < 0 in front.
    pub object_distance: f32,
    /// Display method.
    pub mode: StereoMode,
    /// Animation start condition (eqs. 12–14): camera distance `|D0 − M0|` and field of
    /// view when `stereo` was called with `readjust`, and whether to re-adjust.
    pub start: Option<(f32, f32, bool)>,
}

impl Default for StereoDesc {
    fn default() -> Self {
        StereoDesc {
            eye_distance: 6.4,
            viewing_distance: 76.0,
            screen_width: 40.0,
            object_distance: 0.0,
            mode: StereoMode::AnaglyphColor,
            start: None,
        }
    }
}

/// Why a scene cannot be rendered.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SceneError {
    /// A setting is out of its domain.
    #[error("setting '{name}' = {value}: {why}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        why: &'static str,
    },
    /// An object or classification refers to a material id that does not exist.
    #[error("material id {0} is not in the material database")]
    UnknownMaterial(MaterialId),
    /// Label volume and scalar volume differ in size.
    #[error("label volume is {labels:?} voxels, the scalar volume {grid:?}")]
    LabelDims {
        /// Label dims.
        labels: [usize; 3],
        /// Scalar dims.
        grid: [usize; 3],
    },
}

/// Everything one frame needs.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// The shared material database.
    pub materials: MaterialDb,
    /// The volume, if any.
    pub volume: Option<VolumeLayer>,
    /// Geometric objects.
    pub objects: Vec<SceneObject>,
    /// Light sources.
    pub lights: Vec<Light>,
    /// The camera.
    pub camera: CameraDesc,
    /// Image and integration settings.
    pub settings: Settings,
    /// The patient frame world coordinates are in (where anterior, left and superior
    /// lie: what a viewer's anatomical views turn to). Rendering does not read it.
    pub world: WorldFrame,
}

impl Scene {
    /// Check every setting and reference; the renderer relies on this.
    pub fn validate(&self) -> Result<(), SceneError> {
        let s = &self.settings;
        let bad = |name, value: String, why| Err(SceneError::Setting { name, value, why });
        if s.width == 0 || s.height == 0 || s.width > 65536 || s.height > 65536 {
            return bad(
                "image",
                format!("{}×{}", s.width, s.height),
                "1 to 65536 pixels a side",
            );
        }
        if !(s.step.is_finite() && s.step > 0.0) {
            return bad(
                "step",
                s.step.to_string(),
                "must be a positive number of voxels",
            );
        }
        if !(0.0..1.0).contains(&s.min_transmittance) {
            return bad(
                "min_transmittance",
                s.min_transmittance.to_string(),
                "must be in [0, 1)",
            );
        }
        if !s.background.is_finite() {
            return bad(
                "background",
                format!("{:?}", s.background),
                "must be finite",
            );
        }
        self.validate_quality()?;
        let n = self.materials.len() as MaterialId;
        for o in &self.objects {
            if o.material >= n {
                return Err(SceneError::UnknownMaterial(o.material));
            }
            if let Role::Cutting { allow, .. } = &o.role {
                if let Some(&m) = allow.iter().find(|&&m| m >= n) {
                    return Err(SceneError::UnknownMaterial(m));
                }
            }
        }
        if let Some(v) = &self.volume {
            if let Some(m) = v.classification.materials().find(|&m| m >= n) {
                return Err(SceneError::UnknownMaterial(m));
            }
            if let Some(l) = &v.labels {
                let (ld, gd) = (l.info().dims, v.source.info().dims);
                if ld != gd {
                    return Err(SceneError::LabelDims {
                        labels: ld,
                        grid: gd,
                    });
                }
            }
        }
        Ok(())
    }

    /// Check the image-quality settings.
    fn validate_quality(&self) -> Result<(), SceneError> {
        let s = &self.settings;
        let bad = |name, value: String, why| Err(SceneError::Setting { name, value, why });
        match s.antialias {
            Antialias::None => {}
            Antialias::Jittered { samples } if !(1..=1024).contains(&samples) => {
                return bad(
                    "antialias samples",
                    samples.to_string(),
                    "1 to 1024 rays per pixel",
                )
            }
            Antialias::Subsample { n } if !(1..=32).contains(&n) => {
                return bad("antialias n", n.to_string(), "1 to 32 rays per side")
            }
            Antialias::Adaptive { threshold, levels } => {
                if !(1..=4).contains(&levels) {
                    return bad(
                        "antialias levels",
                        levels.to_string(),
                        "1 to 4 subdivisions",
                    );
                }
                if !(threshold >= 0.0 && threshold.is_finite()) {
                    return bad(
                        "antialias threshold",
                        threshold.to_string(),
                        "must be a finite number ≥ 0",
                    );
                }
            }
            _ => {}
        }
        let sh = &s.shadows;
        if !(8..=8192).contains(&sh.resolution) {
            return bad(
                "shadow resolution",
                sh.resolution.to_string(),
                "8 to 8192 texels a side",
            );
        }
        if !(2..=4096).contains(&sh.depth_bins) {
            return bad(
                "shadow depth_bins",
                sh.depth_bins.to_string(),
                "2 to 4096 depths",
            );
        }
        if let Some(d) = &s.depth_cue {
            if !(d.near.is_finite() && d.far.is_finite() && d.far > d.near) {
                return bad(
                    "depth_cue",
                    format!("near {} far {}", d.near, d.far),
                    "needs finite near < far",
                );
            }
            if !(0.0..=1.0).contains(&d.min) {
                return bad("depth_cue min", d.min.to_string(), "must be in [0, 1]");
            }
        }
        if let Some(i) = &s.interleave {
            if !(2..=64).contains(&i.every) {
                return bad("interleave every", i.every.to_string(), "2 to 64 pixels");
            }
            if i.threshold.is_nan() || i.threshold < 0.0 {
                return bad(
                    "interleave threshold",
                    i.threshold.to_string(),
                    "must be ≥ 0",
                );
            }
            if s.antialias != Antialias::None {
                return bad(
                    "interleave",
                    format!("{:?}", s.antialias),
                    "interleaved scanning is a preview: turn anti-aliasing off",
                );
            }
        }
        if let Some(l) = &s.logo {
            let p = &l.picture;
            if p.width == 0 || p.height == 0 || p.texels.len() != (p.width * p.height) as usize {
                return bad("logo", p.name.clone(), "the picture is empty or malformed");
            }
        }
        if let Some(b) = &s.boundary {
            if !(0.0..=1.0).contains(&b.strength) {
                return bad(
                    "boundary strength",
                    b.strength.to_string(),
                    "must be in [0, 1]",
                );
            }
            if !(b.reference > 0.0 && b.reference.is_finite()) {
                return bad("boundary reference", b.reference.to_string(), "must be > 0");
            }
        }
        Ok(())
    }
}
