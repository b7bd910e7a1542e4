//! Saved views: a frame of a scene (the embedded demo, a volume file's automatic scene or
//! one frame of a script) with an interactive viewer's changes — camera, image size,
//! transfer function, materials, clip plane, light, quality, stereo. `brewster view`
//! renders [`SavedView::apply`] of its base; the scene it saves is
//! [`SavedView::to_script`], whose `render_view(#{ … })` runs the same `apply` on the
//! same base. One function makes both pictures, so they are the same bytes.

use crate::{FrameDesc, Limits, ScriptError};
use brewster_math::{CameraDesc, Projection, Vec3};
use brewster_scene::{
    Antialias, Blend, Classification, LightKind, Material, Preset, Role, Scene, SceneObject,
    StereoDesc, Transfer,
};
use brewster_volume::load::{self, LoadOptions};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What a saved view starts from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewInput {
    /// A scene script or a volume file; absent: the embedded demo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// Of a script's frames, which one (counted from 0).
    #[serde(default)]
    pub frame: usize,
    /// A volume file's transfer-function preset (`--preset`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// A volume file's camera side (`--view`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub side: Option<String>,
}

/// The camera, in `camera()`'s words.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewCamera {
    /// Eye position.
    pub from: Vec3,
    /// Look-at point.
    pub at: Vec3,
    /// Up direction.
    pub up: Vec3,
    /// Vertical field of view, degrees (perspective).
    pub fov: f32,
    /// Image rotation, degrees.
    #[serde(default)]
    pub roll: f32,
    /// World height of an orthographic view; absent: perspective.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f32>,
}

impl ViewCamera {
    /// The camera of `c` (its automatic `right` is kept by [`ViewCamera::desc`]).
    pub fn of(c: &CameraDesc) -> ViewCamera {
        ViewCamera {
            from: c.from,
            at: c.at,
            up: c.up,
            fov: c.fov_deg,
            roll: c.roll_deg,
            height: match c.projection {
                Projection::Perspective => None,
                Projection::Orthographic { height } => Some(height),
            },
        }
    }

    /// This camera over `base` (whose `right` fallback it keeps).
    pub fn desc(&self, base: &CameraDesc) -> CameraDesc {
        CameraDesc {
            from: self.from,
            at: self.at,
            up: self.up,
            right: base.right,
            fov_deg: self.fov,
            roll_deg: self.roll,
            projection: match self.height {
                None => Projection::Perspective,
                Some(height) => Projection::Orthographic { height },
            },
        }
    }
}

/// A material's visibility and opacity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialEdit {
    /// The material's name.
    pub name: String,
    /// Shown at all.
    pub visible: bool,
    /// Its opacity (`material()`'s), replacing the scene's; for the material of a
    /// transfer function, a factor on the function's opacities.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<f32>,
}

/// A clip plane: keeps the half-space `normal` points into.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewClip {
    /// A point of the plane.
    pub point: Vec3,
    /// Its normal.
    pub normal: Vec3,
}

/// A frame of a scene with a viewer's changes: every picture-changing choice the viewer
/// offers, held in full (not as differences), so a saved view needs nothing else.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavedView {
    /// The frame the view starts from.
    pub input: ViewInput,
    /// The frame's file name (`render(name)`'s).
    #[serde(default = "view_name")]
    pub name: String,
    /// The camera.
    pub camera: ViewCamera,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Volume sample distance, voxels.
    pub step: f32,
    /// Anti-aliasing.
    pub antialias: Antialias,
    /// Jittered sampling.
    pub jitter: bool,
    /// Pre-integrated transfer functions.
    pub preintegration: bool,
    /// `"composite"`, `"mip"`, `"minip"` or `"average"`.
    pub blend: String,
    /// Whether lights cast shadows (`false` turns every light's off; `true` keeps the
    /// scene's and makes an edited light cast them).
    pub shadows: bool,
    /// The direction the first light travels, replacing it by a directional light.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub light: Option<Vec3>,
    /// The volume's transfer function, replacing its classification.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transfer: Option<Transfer>,
    /// Materials shown, hidden or made more or less opaque.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub materials: Vec<MaterialEdit>,
    /// A clip plane added to the scene's cuts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<ViewClip>,
    /// A colour anaglyph of the scene's stereo system (or the default one).
    pub stereo: bool,
}

fn view_name() -> String {
    "view".to_owned()
}

/// The material a transfer function edited into a scene without one gets.
pub const TRANSFER_MATERIAL: &str = "transfer";

impl SavedView {
    /// The view of `base` unchanged.
    pub fn of(input: ViewInput, base: &FrameDesc) -> SavedView {
        let s = &base.scene;
        SavedView {
            input,
            name: view_name(),
            camera: ViewCamera::of(&s.camera),
            width: s.settings.width,
            height: s.settings.height,
            step: s.settings.step,
            antialias: s.settings.antialias,
            jitter: s.settings.jitter,
            preintegration: s.settings.preintegration,
            blend: s.settings.blend.name().to_owned(),
            shadows: s.lights.iter().any(|l| l.shadows),
            light: None,
            transfer: None,
            materials: Vec::new(),
            clip: None,
            stereo: base.stereo.is_some(),
        }
    }

    /// The frame `base` becomes with this view's changes. Errors name the change.
    pub fn apply(&self, base: &FrameDesc) -> Result<FrameDesc, String> {
        let mut scene: Scene = base.scene.clone();
        let set = &mut scene.settings;
        set.width = self.width;
        set.height = self.height;
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(format!(
                "step {}: must be a positive number of voxels",
                self.step
            ));
        }
        set.step = self.step;
        set.antialias = self.antialias;
        set.jitter = self.jitter;
        set.preintegration = self.preintegration;
        set.blend = self.blend.parse::<Blend>()?;
        scene.camera = self.camera.desc(&base.scene.camera);
        scene
            .camera
            .view(2, 2)
            .map_err(|e| format!("camera: {e}"))?;
        if let Some(dir) = self.light {
            let dir = dir
                .try_normalize()
                .ok_or("light: the direction must not be zero")?;
            let first = scene
                .lights
                .first_mut()
                .ok_or("light: the scene has no light to turn")?;
            first.kind = LightKind::Directional { dir };
            first.shadows = self.shadows;
        }
        if !self.shadows {
            scene.lights.iter_mut().for_each(|l| l.shadows = false);
        }
        if let Some(tf) = &self.transfer {
            let tf = Transfer::new(tf.opacity.clone(), tf.color.clone(), tf.unit_distance)
                .map_err(|e| format!("transfer: {e}"))?;
            let layer = scene
                .volume
                .as_mut()
                .ok_or("transfer: the scene has no volume")?;
            let material = match layer.classification.transfer_function() {
                Some(_) => layer.classification.materials().next(),
                None => None,
            };
            let material = match material {
                Some(m) => m,
                None => scene
                    .materials
                    .add(Material::new(TRANSFER_MATERIAL, Vec3::ONE, 1.0)),
            };
            layer.classification = Classification::transfer(tf, material);
        }
        for m in &self.materials {
            let id = scene
                .materials
                .id(m.name.as_str())
                .filter(|&id| id != brewster_scene::EMPTY)
                .ok_or_else(|| format!("materials: unknown material '{}'", m.name))?;
            if let Some(o) = m.opacity {
                if !(0.0..=1.0).contains(&o) {
                    return Err(format!(
                        "materials: '{}' opacity {o}: must be in [0, 1]",
                        m.name
                    ));
                }
            }
            let layer = scene.volume.as_mut();
            match layer {
                // A transfer function's own opacities carry its material's: the edit
                // scales them.
                Some(l)
                    if l.classification.transfer_function().is_some()
                        && l.classification.materials().any(|c| c == id) =>
                {
                    if let Some(o) = m.opacity {
                        l.classification = l.classification.opacity_scaled(o);
                    }
                }
                _ => {
                    if let Some(o) = m.opacity {
                        let mut mat = scene.materials.get(id).clone();
                        mat.opacity = o;
                        scene.materials.add(mat);
                    }
                }
            }
            if !m.visible {
                if let Some(l) = scene.volume.as_mut() {
                    l.classification = l.classification.without(id);
                }
                scene
                    .objects
                    .retain(|o| !(o.material == id && o.role == Role::Visible));
            }
        }
        if let Some(c) = self.clip {
            let normal = c
                .normal
                .try_normalize()
                .ok_or("clip: the normal must not be zero")?;
            scene.objects.push(SceneObject {
                object: Arc::new(brewster_geometry::Plane {
                    point: c.point,
                    normal,
                }),
                material: brewster_scene::EMPTY,
                role: Role::Cutting {
                    allow: Vec::new(),
                    visible: false,
                },
            });
        }
        scene.validate().map_err(|e| e.to_string())?;
        let stereo = match (self.stereo, &base.stereo) {
            (false, _) => None,
            (true, Some(s)) => Some(StereoDesc {
                mode: brewster_scene::StereoMode::AnaglyphColor,
                ..s.clone()
            }),
            (true, None) => Some(StereoDesc::default()),
        };
        Ok(FrameDesc {
            name: self.name.clone(),
            index: 0,
            scene,
            stereo,
        })
    }

    /// A scene script that renders this view: `brewster render` of it writes the bytes
    /// the viewer showed. `note` goes into its comment (where and when it was saved).
    pub fn to_script(&self, note: &str) -> String {
        let value = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        let mut out = String::new();
        for line in note.lines() {
            out.push_str("// ");
            out.push_str(line);
            out.push('\n');
        }
        out.push_str("render_view(");
        rhai_literal(&value, 0, &mut out);
        out.push_str(");\n");
        out
    }

    /// The frame this view starts from, loaded as `brewster render` loads its input:
    /// the demo, a volume file's automatic scene, or frame `input.frame` of a script.
    pub fn base(input: &ViewInput, limits: &Limits) -> Result<FrameDesc, ScriptError> {
        let here = |path: &Path, message: String| ScriptError {
            file: path.to_owned(),
            line: 0,
            col: 0,
            message,
        };
        let Some(path) = &input.path else {
            return Ok(FrameDesc {
                name: view_name(),
                index: 0,
                scene: brewster_scene::demo(),
                stereo: None,
            });
        };
        if path.extension().is_some_and(|e| e == "rhai") {
            let program = crate::run_file(path, limits)?;
            let n = program.frames.len();
            return program.frames.into_iter().nth(input.frame).ok_or_else(|| {
                here(
                    path,
                    format!(
                        "the script renders {n} frames; frame {} is not one",
                        input.frame
                    ),
                )
            });
        }
        let preset = match &input.preset {
            Some(p) => p.parse::<Preset>().map_err(|e| here(path, e))?,
            None => Preset::default(),
        };
        let side = match &input.side {
            Some(s) => s
                .parse::<brewster_scene::AnatomicalView>()
                .map_err(|e| here(path, e))?,
            None => brewster_scene::AnatomicalView::default(),
        };
        let opts = LoadOptions::default();
        let failed = |e: brewster_volume::VolumeError| here(path, e.to_string());
        // As `brewster render` does: streamed where the voxels would not fit in half the
        // available memory (the same pixels either way).
        let fits = load::peek(path, &opts)
            .map_err(failed)?
            .and_then(|info| load::streaming_budget(&info, load::memory_available()))
            .is_none();
        let source: Arc<dyn brewster_scene::SliceSource> = if fits {
            Arc::new(load::load(path, &opts).map_err(failed)?)
        } else {
            load::open(path, &opts, &load::InflateCache::default()).map_err(failed)?
        };
        let scene = brewster_scene::auto_scene(source, side, preset).map_err(failed)?;
        Ok(FrameDesc {
            name: view_name(),
            index: 0,
            scene,
            stereo: None,
        })
    }
}

/// `v` as a Rhai literal (`#{ key: value }` maps, arrays, strings, numbers), indented by
/// `depth` levels. Numbers are written as serde_json writes an `f64`: the shortest text
/// that reads back as the same `f64`, so every `f32` of the view comes back exactly.
fn rhai_literal(v: &serde_json::Value, depth: usize, out: &mut String) {
    use serde_json::Value as J;
    let pad = |d: usize| "    ".repeat(d);
    match v {
        J::Null => out.push_str("()"),
        J::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        J::Number(n) => {
            let text = n.to_string();
            out.push_str(&text);
            // Rhai reads `1` as an integer: a float field keeps its point.
            if n.is_f64() && !text.contains(['.', 'e', 'E']) {
                out.push_str(".0");
            }
        }
        J::String(s) => out.push_str(&serde_json::to_string(s).unwrap_or_default()),
        J::Array(a) => {
            let flat = a.iter().all(|x| !x.is_object() && !x.is_array())
                || a.iter().all(|x| {
                    x.as_array()
                        .is_some_and(|i| i.iter().all(|y| !y.is_object()))
                });
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                if !flat {
                    out.push('\n');
                    out.push_str(&pad(depth + 1));
                }
                rhai_literal(x, depth + 1, out);
            }
            if !flat && !a.is_empty() {
                out.push('\n');
                out.push_str(&pad(depth));
            }
            out.push(']');
        }
        J::Object(m) => {
            out.push_str("#{");
            for (i, (k, x)) in m.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push('\n');
                out.push_str(&pad(depth + 1));
                let plain = k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                    && !k.starts_with(|c: char| c.is_ascii_digit());
                if plain {
                    out.push_str(k);
                } else {
                    out.push_str(&serde_json::to_string(k).unwrap_or_default());
                }
                out.push_str(": ");
                rhai_literal(x, depth + 1, out);
            }
            if !m.is_empty() {
                out.push('\n');
                out.push_str(&pad(depth));
            }
            out.push('}');
        }
    }
}
