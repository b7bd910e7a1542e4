//! Stereoscopic visualisation (paper §4 and §5; DESIGN §4).
//!
//! [`StereoSystem`] holds the physical viewing measures (eye distance, viewing distance,
//! screen width, object distance, in any one unit) and turns a mono [`View`] into the two
//! field cameras of eqs. 8–18: eyes shifted symmetrically along screen x, the scene moved
//! by the depth offset, a shared screen plane — parallel axes and asymmetric frusta,
//! never toed-in. `display.rs` combines two rendered fields into the display formats.
//! Everything here is a pure function of its inputs.

#![forbid(unsafe_code)]

pub mod autostereo;
pub mod display;
mod rig;

pub use brewster_math::View;
pub use rig::{Field, Limit, StartCondition, StereoError, StereoSystem};

/// Render both fields of a stereo frame in one call: the left and right cameras of
/// `system` derived from the scene's camera (re-adjusted from `start` in an animation).
pub fn render_fields(
    renderer: &mut brewster_render::Renderer,
    scene: &brewster_scene::Scene,
    system: &StereoSystem,
    start: Option<&StartCondition>,
    name: &str,
) -> Result<(brewster_render::Frame, brewster_render::Frame), brewster_render::RenderError> {
    let s = &scene.settings;
    let mono = scene.camera.view(s.width, s.height)?;
    let view = |field| match start {
        Some(st) => system.animated_field_view(&mono, scene.camera.fov_deg, st, field),
        None => system.field_view(&mono, field),
    };
    let left = renderer.render_view(scene, &view(Field::Left), &format!("{name}_left"))?;
    let right = renderer.render_view(scene, &view(Field::Right), &format!("{name}_right"))?;
    Ok((left, right))
}
