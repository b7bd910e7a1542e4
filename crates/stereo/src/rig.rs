use brewster_math::{Mat4, Vec3, View};
use serde::{Deserialize, Serialize};

/// Which camera renders: the mono camera or one of the stereo fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Field {
    /// The original camera.
    Mono,
    /// The left eye.
    Left,
    /// The right eye.
    Right,
}

impl Field {
    /// −1 for the left eye, +1 for the right, 0 for mono.
    pub fn sign(self) -> f32 {
        match self {
            Field::Mono => 0.0,
            Field::Left => -1.0,
            Field::Right => 1.0,
        }
    }
}

/// Why a stereo system is refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StereoError {
    /// A length is not positive and finite.
    #[error("stereo '{0}' must be a positive length, got {1}")]
    Length(&'static str, f32),
    /// Eq. 9: an object this far in front of the screen would sit behind the viewer's eyes;
    /// the rays to it diverge.
    #[error("stereo object_distance {object} puts the scene at or behind the viewer (viewing distance {viewing}): rays would diverge")]
    Diverging {
        /// The object distance.
        object: f32,
        /// The viewing distance.
        viewing: f32,
    },
}

/// How a valid system stands against the comfort limit of eq. 10.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Limit {
    /// `|object_distance| < viewing_distance / 3`.
    Comfortable,
    /// Outside eq. 10: disparity may exceed what the eyes fuse; warn the user.
    BeyondFusion,
}

/// The stereo coordinate system of §4: physical viewing measures, all in one unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StereoSystem {
    /// Distance between the eyes (paper: 6.4 cm).
    pub eye_distance: f32,
    /// Distance from the eyes to the screen (paper: 76 cm).
    pub viewing_distance: f32,
    /// Width of the picture on the screen.
    pub screen_width: f32,
    /// Where the look-at point sits: > 0 behind the screen, 0 in it, < 0 in front.
    pub object_distance: f32,
}

impl Default for StereoSystem {
    fn default() -> Self {
        StereoSystem {
            eye_distance: 6.4,
            viewing_distance: 76.0,
            screen_width: 40.0,
            object_distance: 0.0,
        }
    }
}

impl StereoSystem {
    /// Check the measures (eq. 9 refuses, eq. 10 warns).
    pub fn check(&self) -> Result<Limit, StereoError> {
        for (name, v) in [
            ("eye_distance", self.eye_distance),
            ("viewing_distance", self.viewing_distance),
            ("screen_width", self.screen_width),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(StereoError::Length(name, v));
            }
        }
        if !self.object_distance.is_finite() || -self.object_distance >= self.viewing_distance {
            return Err(StereoError::Diverging {
                object: self.object_distance,
                viewing: self.viewing_distance,
            });
        }
        Ok(
            if self.object_distance.abs() < self.viewing_distance / 3.0 {
                Limit::Comfortable
            } else {
                Limit::BeyondFusion
            },
        )
    }

    /// Eq. 8: each camera's horizontal offset in screen pixels,
    /// `screen_width[px] · eye_distance / (screen_width[units] · 2)`.
    pub fn offset_x_pixels(&self, width_px: u32) -> f32 {
        width_px as f32 * self.eye_distance / (self.screen_width * 2.0)
    }

    /// Eq. 11: the depth offset in world units for a camera whose look-at point is
    /// `focal` away: `object_distance / viewing_distance · |D − M|`.
    pub fn offset_z(&self, focal: f32) -> f32 {
        self.object_distance / self.viewing_distance * focal
    }

    /// The camera of `field` derived from the mono view (eqs. 15–18): the scene moved by
    /// the depth offset (S1), the eye moved by ∓offset_x on the shared screen plane (the
    /// shear S2 is implied by keeping that plane). World scale cancels out: offsets are
    /// proportional to the focal length and pixel size of the mono view.
    pub fn field_view(&self, mono: &View, field: Field) -> View {
        self.field_view_with_offset(mono, field, self.offset_z(mono.focal))
    }

    /// The field camera during an animation: the depth offset follows the start condition
    /// (eqs. 12–14) instead of the current camera alone.
    pub fn animated_field_view(
        &self,
        mono: &View,
        fov_deg: f32,
        start: &StartCondition,
        field: Field,
    ) -> View {
        let z0 = self.offset_z(start.distance);
        self.field_view_with_offset(mono, field, start.offset_z(z0, mono.focal, fov_deg))
    }

    fn field_view_with_offset(&self, mono: &View, field: Field, offset_z: f32) -> View {
        if field == Field::Mono {
            return *mono;
        }
        let off_x = self.offset_x_pixels(mono.width) * mono.pixel_size * field.sign();
        let s1 = Mat4::from_translation(Vec3::new(0.0, 0.0, offset_z));
        let world_to_screen = s1 * mono.world_to_screen;
        let screen_to_world = world_to_screen.inverse();
        let eye_screen = Vec3::new(off_x, 0.0, -mono.focal);
        View {
            world_to_screen,
            screen_to_world,
            eye_screen,
            eye: screen_to_world.transform_point3(eye_screen),
            ..*mono
        }
    }

    /// Eq. 18 written out: the matrix `S2 · S1 · M_ws` of a field, after which the eye sits
    /// on the z axis and a point's screen position is `f · (x, y) / (z + f)`. Used to check
    /// [`StereoSystem::field_view`] against the paper's formulation.
    pub fn field_matrix(&self, mono: &View, field: Field) -> Mat4 {
        let off_x = self.offset_x_pixels(mono.width) * mono.pixel_size * field.sign();
        let s1 = Mat4::from_translation(Vec3::new(0.0, 0.0, self.offset_z(mono.focal)));
        // S2 (eq. 17): the shear x' = x + off_x · z / f takes the eye (off_x, 0, −f) onto
        // the axis and leaves the screen plane z = 0 where it is.
        let f = mono.focal;
        let s2 = Mat4::from_cols_array(&[
            1.0,
            0.0,
            0.0,
            0.0, //
            0.0,
            1.0,
            0.0,
            0.0, //
            off_x / f,
            0.0,
            1.0,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0,
        ]);
        s2 * s1 * mono.world_to_screen
    }

    /// Predicted parallax in pixels (right-field x − left-field x) of a point whose screen
    /// depth behind the screen plane is `z` (world units, in the field system).
    pub fn parallax_pixels(&self, mono: &View, z: f32) -> f32 {
        2.0 * self.offset_x_pixels(mono.width) * z / (z + mono.focal)
    }
}

/// The start condition of an animation (eqs. 12–14): camera distance `|D0 − M0|` and
/// viewing angle when the stereo system was defined.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartCondition {
    /// `|D0 − M0|`, world units.
    pub distance: f32,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
    /// Re-adjust the depth offset as the camera moves and zooms (`true`), or keep the
    /// start's offset (`false`: the scene then stays at a fixed distance from the screen
    /// and only changes size).
    pub readjust: bool,
}

impl StartCondition {
    /// The depth offset for a camera `distance` away with field of view `fov_deg`, given
    /// the start's offset `offset_z0`: eq. 12 scales it by `t1 = |D − M| / |D0 − M0|`
    /// (eq. 13); a zoom counts as the dolly of the same magnification,
    /// `tan(b/2) / tan(b0/2)` (our reading of the garbled eq. 14).
    pub fn offset_z(&self, offset_z0: f32, distance: f32, fov_deg: f32) -> f32 {
        if !self.readjust {
            return offset_z0;
        }
        let t1 = distance / self.distance.max(f32::MIN_POSITIVE);
        let zoom = (fov_deg.to_radians() * 0.5).tan() / (self.fov_deg.to_radians() * 0.5).tan();
        offset_z0 * t1 * zoom
    }
}
