//! What the page asks of the scene besides frames: the histogram, the materials and
//! presets, the anatomical views, a picked point, the status.

use super::*;

impl Viewer {
    /// The world point under pixel (x, y) of the last full frame, if a surface or
    /// opaque tissue is there.
    pub(crate) fn pick(&self, x: f32, y: f32) -> Option<Vec3> {
        let shown = lock(&self.shown);
        let s = shown.as_ref()?;
        let (px, py) = (x.floor(), y.floor());
        if px < 0.0 || py < 0.0 || px >= s.view.width as f32 || py >= s.view.height as f32 {
            return None;
        }
        let d = s.depth[(py as u32 * s.view.width + px as u32) as usize];
        d.is_finite().then(|| s.view.ray(px + 0.5, py + 0.5).at(d))
    }

    /// The volume's histogram (256 bins), computed on first use.
    pub(crate) fn histogram(&self) -> Result<brewster_scene::ValueHistogram, String> {
        self.histogram
            .get_or_init(|| {
                let Some(layer) = &self.base.scene.volume else {
                    return Err("the scene has no volume".into());
                };
                brewster_scene::value_histogram(layer.source.as_ref(), 256)
                    .map_err(|e| e.to_string())
            })
            .clone()
    }

    /// `/api/status`.
    pub(crate) fn status(&self) -> serde_json::Value {
        let c = &self.counters;
        let last = *lock(&self.last);
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        serde_json::json!({
            "mode": self.mode,
            "input": self.input.path,
            "uptime_s": self.started.elapsed().as_secs_f64(),
            "requests": get(&c.requests),
            "rendered": get(&c.rendered),
            "cancelled": get(&c.cancelled),
            "cancel_ms": {
                "last": get(&c.cancel_us_last) as f64 / 1000.0,
                "max": get(&c.cancel_us_max) as f64 / 1000.0,
            },
            "superseded": get(&c.superseded),
            "failed": get(&c.failed),
            "rendering": get(&c.rendering),
            "max_rendering": get(&c.max_rendering),
            "last": last.map(|(w, h, s, q)| serde_json::json!({
                "width": w, "height": h, "seconds": s, "quality": q,
            })),
            "animation": *lock(&self.animation),
            "kernels": brewster_render::isa::name(),
            "farm": lock(&self.farm_report).as_ref().map(|r| {
                // The slaves and the last frame's split (the whole history stays out).
                let fields = r["fields"].as_array().map_or(0, Vec::len);
                serde_json::json!({
                    "slaves": r["slaves"],
                    "frames": fields,
                    "last": r["fields"].as_array().and_then(|f| f.last()).cloned(),
                })
            }),
        })
    }

    /// The six anatomical views of the scene's data, for the page's keys.
    pub(crate) fn anatomical_views(&self) -> serde_json::Value {
        let scene = &self.base.scene;
        let bounds = match &scene.volume {
            Some(v) => v.source.info().world_bounds(),
            None => scene
                .objects
                .iter()
                .map(|o| o.object.bounds())
                .filter(|b| b.size().is_finite())
                .fold(None, |a: Option<brewster_math::Aabb>, b| {
                    Some(a.map_or(b, |a| a.union(&b)))
                })
                .unwrap_or(brewster_math::Aabb::new(
                    Vec3::splat(-100.0),
                    Vec3::splat(100.0),
                )),
        };
        let fov = lock(&self.view).camera.fov;
        let mut out = serde_json::Map::new();
        for side in brewster_scene::AnatomicalView::NAMES {
            if let Ok(v) = side.parse::<brewster_scene::AnatomicalView>() {
                let c = v.camera(&bounds, scene.world, fov);
                out.insert(
                    (*side).to_owned(),
                    serde_json::to_value(brewster_script::ViewCamera::of(&c)).unwrap_or_default(),
                );
            }
        }
        serde_json::Value::Object(out)
    }

    /// What the page needs besides the view: the scene's materials and the presets.
    pub(crate) fn scene_info(&self) -> serde_json::Value {
        // The materials of the view as edited so far, none hidden (a transfer function
        // set in the viewer brings its own).
        let mut unhidden = lock(&self.view).clone();
        unhidden.materials.clear();
        let current = unhidden
            .apply(&self.base)
            .unwrap_or_else(|_| self.base.clone());
        let s = &current.scene;
        // Materials something shows: a visible object, a visible cut's surface, the
        // volume's classes (not the invisible material of a cut).
        let on_objects = |id| {
            s.objects.iter().any(|o| {
                o.material == id
                    && matches!(
                        o.role,
                        brewster_scene::Role::Visible
                            | brewster_scene::Role::Cutting { visible: true, .. }
                    )
            })
        };
        let in_volume: Vec<_> = s
            .volume
            .as_ref()
            .map(|v| v.classification.materials().collect())
            .unwrap_or_default();
        let materials: Vec<_> = s
            .materials
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(id, _)| {
                let id = *id as brewster_scene::MaterialId;
                on_objects(id) || in_volume.contains(&id)
            })
            .map(|(id, m)| {
                // A transfer function's material: its opacity is a factor (1: as is).
                let tf = s.volume.as_ref().is_some_and(|v| {
                    v.classification.transfer_function().is_some()
                        && in_volume.contains(&(id as brewster_scene::MaterialId))
                });
                serde_json::json!({
                    "name": m.name,
                    "opacity": if tf { 1.0 } else { m.opacity },
                    "factor": tf,
                })
            })
            .collect();
        let transfer = self
            .base
            .scene
            .volume
            .as_ref()
            .and_then(|v| v.classification.transfer_function().cloned());
        serde_json::json!({
            "materials": materials,
            "volume": s.volume.as_ref().map(|v| {
                let b = v.source.info().world_bounds();
                serde_json::json!({"min": b.min, "max": b.max})
            }),
            "transfer": transfer,
            "presets": brewster_scene::Preset::NAMES,
            "blends": brewster_scene::Blend::NAMES,
            "mode": self.mode,
        })
    }

    /// The transfer function of `preset` for the scene's volume.
    pub(crate) fn preset(&self, name: &str) -> Result<brewster_scene::Transfer, String> {
        let preset = name.parse::<brewster_scene::Preset>()?;
        let layer = self
            .base
            .scene
            .volume
            .as_ref()
            .ok_or("the scene has no volume")?;
        let mut db = brewster_scene::MaterialDb::default();
        let c = brewster_scene::classify_by_preset(layer.source.as_ref(), preset, &mut db)
            .map_err(|e| e.to_string())?;
        c.transfer_function()
            .cloned()
            .ok_or_else(|| format!("preset {name} makes no transfer function"))
    }
}
