//! The six anatomical views a radiologist names, as cameras around a volume's world box.

use brewster_math::{Aabb, CameraDesc, Vec3};
use brewster_volume::WorldFrame;

/// Where the eye is, seen from the patient.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AnatomicalView {
    /// In front of the face, superior up (the default).
    #[default]
    Anterior,
    /// Behind the head, superior up.
    Posterior,
    /// At the patient's left, superior up.
    Left,
    /// At the patient's right, superior up.
    Right,
    /// Above the head, anterior up.
    Superior,
    /// Below, anterior up.
    Inferior,
}

impl AnatomicalView {
    /// Unit vectors (in LPS) from the centre towards the eye, and the screen's up.
    fn lps(self) -> (Vec3, Vec3) {
        let (a, s) = (-Vec3::Y, Vec3::Z);
        match self {
            AnatomicalView::Anterior => (a, s),
            AnatomicalView::Posterior => (-a, s),
            AnatomicalView::Left => (Vec3::X, s),
            AnatomicalView::Right => (-Vec3::X, s),
            AnatomicalView::Superior => (s, a),
            AnatomicalView::Inferior => (-s, a),
        }
    }

    /// A camera of field of view `fov_deg` that sees all of `bounds` (world coordinates
    /// in `frame`) from this side.
    pub fn camera(self, bounds: &Aabb, frame: WorldFrame, fov_deg: f32) -> CameraDesc {
        let (eye, up) = self.lps();
        let m = frame.from_lps();
        let (eye, up) = (m * eye, m * up);
        let radius = bounds.size().length() * 0.5;
        let dist = radius / (fov_deg.to_radians() * 0.5).sin() * 1.02;
        CameraDesc {
            from: bounds.center() + eye * dist,
            at: bounds.center(),
            up,
            right: None,
            fov_deg,
            roll_deg: 0.0,
            projection: brewster_math::Projection::Perspective,
        }
    }
}

brewster_math::names!(AnatomicalView, "view", [
    AnatomicalView::Anterior => "anterior",
    AnatomicalView::Posterior => "posterior",
    AnatomicalView::Left => "left",
    AnatomicalView::Right => "right",
    AnatomicalView::Superior => "superior",
    AnatomicalView::Inferior => "inferior",
]);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_anterior_view_looks_at_the_face_with_the_patients_left_on_the_right() {
        let b = Aabb::new(Vec3::splat(-10.0), Vec3::splat(10.0));
        let c = AnatomicalView::Anterior.camera(&b, WorldFrame::Lps, 30.0);
        // LPS: anterior is −y, so the eye is at −y; screen right = forward × up = +x = L.
        assert!(c.from.y < -10.0 && c.from.x == 0.0 && c.up == Vec3::Z);
        let right = (c.at - c.from).normalize().cross(c.up);
        assert!(right.abs_diff_eq(Vec3::X, 1e-6));
        let r = AnatomicalView::Anterior.camera(&b, WorldFrame::Ras, 30.0);
        assert!(r.from.y > 10.0, "anterior is +y in RAS");
        for n in AnatomicalView::NAMES {
            assert_eq!(n.parse::<AnatomicalView>().unwrap().to_string(), *n);
        }
        assert!("front"
            .parse::<AnatomicalView>()
            .unwrap_err()
            .contains("anterior"));
    }
}
