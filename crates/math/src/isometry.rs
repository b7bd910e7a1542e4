//! Rigid motions (rotations, reflections and translations): how an oblique volume's grid
//! sits in the world. They keep lengths, so a ray traced in either frame has the same
//! parameters and a volume's sample distance means the same millimetres in both.

use crate::{Mat3, Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// `p ↦ rotation · p + translation`, with an orthonormal `rotation` (determinant ±1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Isometry {
    /// Orthonormal linear part (a rotation, or a rotation with a reflection).
    pub rotation: Mat3,
    /// Translation applied after the rotation.
    pub translation: Vec3,
}

impl Default for Isometry {
    fn default() -> Self {
        Isometry::IDENTITY
    }
}

impl Isometry {
    /// The identity motion.
    pub const IDENTITY: Isometry = Isometry {
        rotation: Mat3::IDENTITY,
        translation: Vec3::ZERO,
    };

    /// The motion turning about `centre` by `rotation`: `p ↦ centre + rotation · (p − centre)`.
    pub fn about(centre: Vec3, rotation: Mat3) -> Isometry {
        Isometry {
            rotation,
            translation: centre - rotation * centre,
        }
    }

    /// True for the identity, bit for bit (callers skip the transform then).
    pub fn is_identity(&self) -> bool {
        self.rotation == Mat3::IDENTITY && self.translation == Vec3::ZERO
    }

    /// Where point `p` goes.
    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// Where direction `v` goes (no translation; normals too, the rotation being orthonormal).
    #[inline]
    pub fn vector(&self, v: Vec3) -> Vec3 {
        self.rotation * v
    }

    /// The inverse motion (the transpose undoes an orthonormal matrix).
    pub fn inverse(&self) -> Isometry {
        let r = self.rotation.transpose();
        Isometry {
            rotation: r,
            translation: -(r * self.translation),
        }
    }

    /// `self` after `first`: `p ↦ self(first(p))`.
    pub fn after(&self, first: &Isometry) -> Isometry {
        Isometry {
            rotation: self.rotation * first.rotation,
            translation: self.rotation * first.translation + self.translation,
        }
    }

    /// The motion as a homogeneous matrix.
    pub fn matrix(&self) -> Mat4 {
        Mat4::from_cols(
            self.rotation.x_axis.extend(0.0),
            self.rotation.y_axis.extend(0.0),
            self.rotation.z_axis.extend(0.0),
            self.translation.extend(1.0),
        )
    }

    /// How far `rotation` is from orthonormal: the largest entry of `RᵀR − I`.
    pub fn orthonormality_error(rotation: Mat3) -> f32 {
        let e = rotation.transpose() * rotation - Mat3::IDENTITY;
        e.to_cols_array().iter().fold(0.0f32, |m, v| m.max(v.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn oblique() -> Isometry {
        let r = Mat3::from_rotation_z(0.4) * Mat3::from_rotation_x(-0.7);
        // A reflection too: radiological storage order flips one axis.
        let r = r * Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0));
        Isometry {
            rotation: r,
            translation: Vec3::new(12.0, -40.0, 7.5),
        }
    }

    #[test]
    fn the_inverse_undoes_the_motion_and_lengths_are_kept() {
        let m = oblique();
        let p = Vec3::new(3.0, -8.0, 21.0);
        let q = Vec3::new(-5.0, 2.0, 0.5);
        let back = m.inverse().point(m.point(p));
        assert!((back - p).length() < 1e-4, "{back:?}");
        let d0 = (p - q).length();
        let d1 = (m.point(p) - m.point(q)).length();
        assert!((d0 - d1).abs() < 1e-4);
        assert!(Isometry::orthonormality_error(m.rotation) < 1e-6);
    }

    #[test]
    fn the_matrix_and_composition_agree_with_point() {
        let m = oblique();
        let n = Isometry::about(Vec3::new(1.0, 2.0, 3.0), Mat3::from_rotation_y(1.1));
        let p = Vec3::new(7.0, 0.25, -3.0);
        let a = m.after(&n).point(p);
        let b = m.point(n.point(p));
        let c = m.matrix().transform_point3(n.point(p));
        assert!((a - b).length() < 1e-4 && (b - c).length() < 1e-4);
        assert!(n
            .point(Vec3::new(1.0, 2.0, 3.0))
            .abs_diff_eq(Vec3::new(1.0, 2.0, 3.0), 1e-6));
        assert!(Isometry::IDENTITY.is_identity() && !m.is_identity());
    }
}
