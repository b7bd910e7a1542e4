//! The frame the renderer traces in: an oblique volume's grid frame (`origin + index ×
//! spacing`, axis-aligned), so blocks, BSP trees, footprints and the loading direction
//! stay in index space. The scene is given in the world (patient coordinates); for a
//! volume whose axes are turned, the view, the lights and every object are moved into
//! the grid frame by the inverse of its rigid placement — distances, and so every ray
//! parameter, step and opacity, are the same in both frames, and volume gradients,
//! computed in the grid frame, meet lights moved there. An axis-aligned volume's grid
//! frame is the world: nothing moves, not a bit changes.

use brewster_geometry::{Object, Placed};
use brewster_math::{Isometry, View};
use brewster_scene::{Light, LightKind, Scene, SceneObject};
use std::borrow::Cow;
use std::sync::Arc;

/// The motion between the world and the scene volume's grid frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct GridFrame {
    to_grid: Isometry,
    to_world: Isometry,
}

impl GridFrame {
    /// The scene's grid frame, or `None` when it is the world (no volume, or one whose
    /// axes are the world's).
    pub(crate) fn of(scene: &Scene) -> Option<GridFrame> {
        let to_world = scene.volume.as_ref()?.source.info().grid_to_world();
        (!to_world.is_identity()).then(|| GridFrame {
            to_grid: to_world.inverse(),
            to_world,
        })
    }

    /// A world view seen from the grid frame: the same rays, moved.
    pub(crate) fn view(&self, v: &View) -> View {
        View {
            world_to_screen: v.world_to_screen * self.to_world.matrix(),
            screen_to_world: self.to_grid.matrix() * v.screen_to_world,
            eye: self.to_grid.point(v.eye),
            ..*v
        }
    }

    fn light(&self, l: &Light) -> Light {
        let kind = match l.kind {
            LightKind::Directional { dir } => LightKind::Directional {
                dir: self.to_grid.vector(dir),
            },
            LightKind::Point { position } => LightKind::Point {
                position: self.to_grid.point(position),
            },
            LightKind::Headlight => LightKind::Headlight,
        };
        Light { kind, ..*l }
    }
}

/// Objects moved into a grid frame, kept across frames so that a moved object keeps its
/// identity (what the shadow-map cache compares) while the world object and the frame
/// stay the same.
#[derive(Default)]
pub(crate) struct Moved {
    frame: Option<GridFrame>,
    /// World object (held, so its address is not reused) and its moved twin.
    objects: Vec<(Arc<dyn Object>, Arc<dyn Object>)>,
}

impl Moved {
    fn object(&mut self, frame: GridFrame, o: &Arc<dyn Object>) -> Arc<dyn Object> {
        if self.frame != Some(frame) {
            self.frame = Some(frame);
            self.objects.clear();
        }
        if let Some((_, m)) = self.objects.iter().find(|(w, _)| Arc::ptr_eq(w, o)) {
            return m.clone();
        }
        let m: Arc<dyn Object> = Arc::new(Placed::new(o.clone(), frame.to_grid));
        self.objects.push((o.clone(), m.clone()));
        m
    }

    /// Forget objects no longer in `scene` (an animation that makes new objects each
    /// frame must not grow the list).
    fn retain(&mut self, scene: &Scene) {
        self.objects
            .retain(|(w, _)| scene.objects.iter().any(|o| Arc::ptr_eq(&o.object, w)));
    }
}

/// `scene` in the frame the renderer traces in (borrowed unchanged when that is the
/// world). `moved` keeps the moved objects from frame to frame.
pub(crate) fn in_grid_frame<'a>(scene: &'a Scene, moved: &mut Moved) -> Cow<'a, Scene> {
    let Some(frame) = GridFrame::of(scene) else {
        return Cow::Borrowed(scene);
    };
    moved.retain(scene);
    let objects = scene
        .objects
        .iter()
        .map(|o| SceneObject {
            object: moved.object(frame, &o.object),
            material: o.material,
            role: o.role.clone(),
        })
        .collect();
    let lights = scene.lights.iter().map(|l| frame.light(l)).collect();
    Cow::Owned(Scene {
        objects,
        lights,
        ..scene.clone()
    })
}

/// A world `view` of `scene` in the frame the renderer traces in.
pub(crate) fn view_in_grid_frame(scene: &Scene, view: &View) -> View {
    GridFrame::of(scene).map_or(*view, |f| f.view(view))
}
