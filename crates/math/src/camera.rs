//! The camera transform of the paper (§4): world → screen coordinates as
//! `M_ws = T2 · S · Rz · Ry · Rx · T1`.
//!
//! * `T1` moves the camera to the origin,
//! * `Rx`, `Ry` turn the viewing direction onto +z (angles from `atan2`, so no axis is
//!   singular),
//! * `Rz` aligns the data's "up" vector with screen +y — or, where up is parallel to the
//!   viewing direction, the "right" vector with screen +x — and adds the roll angle,
//! * `S` mirrors x: the screen basis is left-handed (x right, y up, z into the screen),
//! * `T2` moves everything by the focal length `f` so the screen plane is `z = 0`, the
//!   camera sits at `z = −f`, positive z is "CRT space" and negative z "viewer space".
//!
//! The screen plane passes through the look-at point, so `f = |at − from|`; stereo (eqs.
//! 15–18) shifts the eye inside this same screen system, which keeps both fields' axes
//! parallel (asymmetric frusta, never toed-in).

use crate::Ray;
use glam::{Mat4, Vec3, Vec4Swizzles};
use serde::{Deserialize, Serialize};

/// What a scene says about its camera; plain data, serialisable.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraDesc {
    /// Eye position (world units).
    pub from: Vec3,
    /// Look-at point; also the reference point `D` of the stereo system.
    pub at: Vec3,
    /// The data's "up" direction.
    pub up: Vec3,
    /// Fallback "right" direction used when `up` is parallel to the view direction.
    /// `None` picks the world axis least aligned with the view.
    pub right: Option<Vec3>,
    /// Vertical field of view in degrees.
    pub fov_deg: f32,
    /// Rotation of the image on the screen, degrees, counter-clockwise.
    pub roll_deg: f32,
    /// Perspective (rays from the eye, `fov_deg`) or orthographic (parallel rays).
    #[serde(default)]
    pub projection: Projection,
}

/// How rays leave the camera.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Projection {
    /// From the eye through each pixel of the screen plane, `fov_deg` apart top to bottom.
    #[default]
    Perspective,
    /// Parallel to the viewing direction, one from each pixel of the eye's plane: a
    /// picture `height` world units tall, the same size at every depth (no foreshortening,
    /// as radiologists measure on).
    Orthographic {
        /// World height of the view.
        height: f32,
    },
}

impl Default for CameraDesc {
    fn default() -> Self {
        CameraDesc {
            from: Vec3::new(0.0, -500.0, 0.0),
            at: Vec3::ZERO,
            up: Vec3::Z,
            right: None,
            fov_deg: 30.0,
            roll_deg: 0.0,
            projection: Projection::Perspective,
        }
    }
}

/// Why a camera cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraError {
    /// `from` and `at` coincide (or are not finite): there is no viewing direction.
    NoViewDirection,
    /// The field of view is outside (0°, 180°).
    BadFov(f32),
    /// Image width or height is zero.
    EmptyImage,
    /// An orthographic view's height is not a positive finite number.
    BadHeight(f32),
}

impl std::fmt::Display for CameraError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CameraError::NoViewDirection => {
                write!(f, "camera 'from' and 'at' must be distinct finite points")
            }
            CameraError::BadFov(v) => write!(f, "field of view {v}° is outside (0°, 180°)"),
            CameraError::EmptyImage => write!(f, "image width and height must be at least 1"),
            CameraError::BadHeight(h) => {
                write!(f, "orthographic view height {h} must be a positive number")
            }
        }
    }
}

impl std::error::Error for CameraError {}

/// A camera ready to cast rays for an image of `width × height` pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct View {
    /// World → screen (`M_ws`, eq. 5).
    pub world_to_screen: Mat4,
    /// Screen → world (`φ_sw`, eq. 7).
    pub screen_to_world: Mat4,
    /// Eye position in screen coordinates: `(0, 0, −f)` for a mono camera, shifted by the
    /// stereo offsets (eq. 15) for a field.
    pub eye_screen: Vec3,
    /// Eye position in world coordinates.
    pub eye: Vec3,
    /// Focal length `f`: eye-to-screen-plane distance, world units.
    pub focal: f32,
    /// Width of one pixel on the screen plane, world units.
    pub pixel_size: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Parallel rays ([`Projection::Orthographic`]): each starts on the eye's plane, a
    /// focal length before its pixel on the screen plane, and runs along the viewing axis.
    #[serde(default)]
    pub orthographic: bool,
}

fn rot_x(a: f32) -> Mat4 {
    Mat4::from_rotation_x(a)
}
fn rot_y(a: f32) -> Mat4 {
    Mat4::from_rotation_y(a)
}
fn rot_z(a: f32) -> Mat4 {
    Mat4::from_rotation_z(a)
}

impl CameraDesc {
    /// Build the view for an image of `width × height` pixels.
    pub fn view(&self, width: u32, height: u32) -> Result<View, CameraError> {
        if width == 0 || height == 0 {
            return Err(CameraError::EmptyImage);
        }
        let ortho = match self.projection {
            Projection::Perspective => None,
            Projection::Orthographic { height } => Some(height),
        };
        match ortho {
            Some(h) if !(h > 0.0 && h.is_finite()) => return Err(CameraError::BadHeight(h)),
            None if !(self.fov_deg > 0.0 && self.fov_deg < 180.0) => {
                return Err(CameraError::BadFov(self.fov_deg))
            }
            _ => {}
        }
        let delta = self.at - self.from;
        let f = delta.length();
        if !f.is_finite() || f <= 0.0 || !self.from.is_finite() {
            return Err(CameraError::NoViewDirection);
        }
        let d = delta / f;
        // Rx: rotate about x until the view direction has no y component.
        let ax = d.y.atan2(d.z);
        let rx = rot_x(ax);
        let d1 = rx.transform_vector3(d);
        // Ry: rotate about y until it points along +z.
        let ay = (-d1.x).atan2(d1.z);
        let ry = rot_y(ay);
        let ryx = ry * rx;
        // Rz: align "up" with +y (or "right" with screen +x, i.e. rotated −x before S).
        let up1 = ryx.transform_vector3(self.up.try_normalize().unwrap_or(Vec3::ZERO));
        let az = if up1.x.hypot(up1.y) > 1e-6 {
            up1.x.atan2(up1.y)
        } else {
            let right = self
                .right
                .and_then(|r| r.try_normalize())
                .filter(|r| r.cross(d).length() > 1e-6)
                .unwrap_or_else(|| fallback_right(d));
            let r1 = ryx.transform_vector3(right);
            r1.y.atan2(-r1.x)
        };
        // After the mirror S, a positive angle here turns the image clockwise; the roll turns
        // the camera counter-clockwise about its axis, so the image turns clockwise too.
        let rz = rot_z(az + self.roll_deg.to_radians());
        let t1 = Mat4::from_translation(-self.from);
        let s = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        let t2 = Mat4::from_translation(Vec3::new(0.0, 0.0, -f));
        let world_to_screen = t2 * s * rz * ryx * t1;
        let screen_to_world = world_to_screen.inverse();
        let pixel_size = match ortho {
            Some(h) => h / height as f32,
            None => 2.0 * f * (self.fov_deg.to_radians() * 0.5).tan() / height as f32,
        };
        Ok(View {
            world_to_screen,
            screen_to_world,
            eye_screen: Vec3::new(0.0, 0.0, -f),
            eye: self.from,
            focal: f,
            pixel_size,
            width,
            height,
            orthographic: ortho.is_some(),
        })
    }
}

/// A deterministic "right" vector for a view direction `d`: perpendicular to `d` and to
/// the world axis least aligned with it.
fn fallback_right(d: Vec3) -> Vec3 {
    let a = d.abs();
    let axis = if a.x <= a.y && a.x <= a.z {
        Vec3::X
    } else if a.y <= a.z {
        Vec3::Y
    } else {
        Vec3::Z
    };
    // A vector perpendicular to d, in the plane of d and the axis.
    (axis - d * d.dot(axis)).normalize()
}

impl View {
    /// Screen-plane point (screen coordinates, `z = 0`) of continuous pixel position
    /// `(px, py)`; pixel `(i, j)` has its centre at `(i + 0.5, j + 0.5)`, rows go down.
    #[inline]
    pub fn screen_point(&self, px: f32, py: f32) -> Vec3 {
        Vec3::new(
            (px - self.width as f32 * 0.5) * self.pixel_size,
            (self.height as f32 * 0.5 - py) * self.pixel_size,
            0.0,
        )
    }

    /// The world point of the screen plane at continuous pixel position `(px, py)`.
    #[inline]
    fn world_point(&self, px: f32, py: f32) -> Vec3 {
        self.screen_to_world
            .transform_point3(self.screen_point(px, py))
    }

    /// The unit direction of [`Self::ray`] through `(px, py)`, without the ray's
    /// reciprocals (for a guess at a neighbouring ray, which needs no slab tests).
    #[inline]
    pub fn dir(&self, px: f32, py: f32) -> Vec3 {
        Ray::direction(self.world_point(px, py) - self.origin(px, py))
    }

    /// Where the primary ray through `(px, py)` starts: the eye, or for an orthographic
    /// view the point of the eye's plane in front of the pixel.
    #[inline]
    pub fn origin(&self, px: f32, py: f32) -> Vec3 {
        if self.orthographic {
            let s = self.screen_point(px, py);
            self.screen_to_world
                .transform_point3(Vec3::new(s.x, s.y, self.eye_screen.z))
        } else {
            self.eye
        }
    }

    /// The primary ray through continuous pixel position `(px, py)`.
    #[inline]
    pub fn ray(&self, px: f32, py: f32) -> Ray {
        let o = self.origin(px, py);
        Ray::new(o, self.world_point(px, py) - o)
    }

    /// A point the rays leave from, for ordering blocks and objects nearest first: the
    /// eye, or for parallel rays a point far back along the viewing axis (so every ray
    /// meets the blocks in the same order).
    pub fn order_eye(&self) -> Vec3 {
        if self.orthographic {
            self.eye - self.forward() * (1e6 * self.focal.max(1.0))
        } else {
            self.eye
        }
    }

    /// A copy of this view with the eye moved to `eye_screen` (screen coordinates), the
    /// screen plane kept: the parallel-axis, asymmetric-frustum camera of eqs. 15–18.
    pub fn with_eye_screen(&self, eye_screen: Vec3) -> View {
        let eye = self.screen_to_world.transform_point3(eye_screen);
        View {
            eye_screen,
            eye,
            ..*self
        }
    }

    /// Project a world point: continuous pixel position and screen-space depth (distance
    /// in front of the eye along the viewing axis). `None` behind the eye.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        let ps = (self.world_to_screen * p.extend(1.0)).xyz();
        let e = self.eye_screen;
        let depth = ps.z - e.z;
        if depth <= 0.0 {
            return None;
        }
        let (x, y) = if self.orthographic {
            (ps.x, ps.y)
        } else {
            let s = -e.z / depth;
            (e.x + (ps.x - e.x) * s, e.y + (ps.y - e.y) * s)
        };
        Some((
            x / self.pixel_size + self.width as f32 * 0.5,
            self.height as f32 * 0.5 - y / self.pixel_size,
            depth,
        ))
    }

    /// The viewing direction in world coordinates.
    pub fn forward(&self) -> Vec3 {
        self.screen_to_world.transform_vector3(Vec3::Z).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(from: Vec3, at: Vec3, up: Vec3) -> CameraDesc {
        CameraDesc {
            from,
            at,
            up,
            ..CameraDesc::default()
        }
    }

    #[test]
    fn look_at_point_projects_to_image_centre_and_x_points_right() {
        let v = cam(Vec3::new(0.0, -500.0, 0.0), Vec3::ZERO, Vec3::Z)
            .view(100, 80)
            .unwrap();
        let (x, y, d) = v.project(Vec3::ZERO).unwrap();
        assert!((x - 50.0).abs() < 1e-3 && (y - 40.0).abs() < 1e-3);
        assert!((d - 500.0).abs() < 1e-3);
        let (xr, _, _) = v.project(Vec3::new(10.0, 0.0, 0.0)).unwrap();
        assert!(xr > 50.0, "world +x must appear to the right");
        let (_, yu, _) = v.project(Vec3::new(0.0, 0.0, 10.0)).unwrap();
        assert!(yu < 40.0, "world up must appear at the top");
    }

    #[test]
    fn screen_basis_is_left_handed_as_in_the_paper() {
        let v = cam(Vec3::new(3.0, -7.0, 2.0), Vec3::new(1.0, 1.0, 1.0), Vec3::Z)
            .view(64, 64)
            .unwrap();
        let m = v.world_to_screen;
        assert!(m.determinant() < 0.0);
        let p = m.transform_point3(Vec3::new(3.0, -7.0, 2.0));
        assert!((p - Vec3::new(0.0, 0.0, -v.focal)).length() < 1e-3);
    }

    #[test]
    fn up_parallel_to_view_uses_right_vector_and_stays_finite() {
        for d in [Vec3::Z, -Vec3::Z, Vec3::X, -Vec3::Y] {
            let v = cam(d * 100.0, Vec3::ZERO, d).view(8, 8).unwrap();
            assert!(v.world_to_screen.is_finite());
            let r = v.ray(4.5, 2.5);
            assert!(r.dir.is_finite());
        }
        let c = CameraDesc {
            right: Some(Vec3::X),
            ..cam(Vec3::new(0.0, 0.0, 100.0), Vec3::ZERO, Vec3::Z)
        };
        let v = c.view(10, 10).unwrap();
        let (x, _, _) = v.project(Vec3::new(5.0, 0.0, 0.0)).unwrap();
        assert!(x > 5.0, "the right vector points right on the screen");
    }

    /// A 200 × 150 view from an oblique camera.
    fn oblique() -> View {
        cam(
            Vec3::new(30.0, -200.0, 40.0),
            Vec3::new(5.0, 5.0, 5.0),
            Vec3::Z,
        )
        .view(200, 150)
        .unwrap()
    }

    #[test]
    fn ray_through_projected_point_hits_it() {
        let v = oblique();
        let p = Vec3::new(20.0, 10.0, -15.0);
        let (x, y, _) = v.project(p).unwrap();
        let r = v.ray(x, y);
        let t = (p - r.origin).dot(r.dir);
        assert!((r.at(t) - p).length() < 1e-3);
    }

    #[test]
    fn a_views_direction_is_its_rays_bit_for_bit() {
        let v = oblique();
        for (px, py) in [(0.5, 0.5), (100.25, 75.5), (199.5, 149.5), (-3.0, 400.0)] {
            let (r, d) = (v.ray(px, py), v.dir(px, py));
            assert_eq!(d, r.dir, "at {px}, {py}");
            assert_eq!(r.origin, v.eye);
        }
    }

    #[test]
    fn forward_is_the_view_direction_for_oblique_cameras() {
        for (from, at) in [
            (Vec3::new(-300.0, -470.0, 190.0), Vec3::new(0.0, -10.0, 5.0)),
            (Vec3::new(10.0, 20.0, -30.0), Vec3::new(-5.0, 7.0, 2.0)),
            (Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -1.0)),
        ] {
            let v = cam(from, at, Vec3::Z).view(32, 32).unwrap();
            let d = (at - from).normalize();
            assert!(
                (v.forward() - d).length() < 1e-5,
                "{:?} vs {d:?}",
                v.forward()
            );
            assert!((v.ray(16.0, 16.0).dir - d).length() < 1e-5);
            let up = v.screen_to_world.transform_vector3(Vec3::Y);
            assert!(up.dot(Vec3::Z) >= -1e-6, "screen up must not point down");
        }
    }

    #[test]
    fn roll_turns_the_image() {
        let mut c = cam(Vec3::new(0.0, -100.0, 0.0), Vec3::ZERO, Vec3::Z);
        c.roll_deg = 90.0;
        let v = c.view(100, 100).unwrap();
        let (x, y, _) = v.project(Vec3::new(0.0, 0.0, 10.0)).unwrap();
        assert!((y - 50.0).abs() < 1e-3 && (x - 50.0).abs() > 5.0);
    }

    #[test]
    fn degenerate_cameras_are_errors() {
        assert_eq!(
            cam(Vec3::ZERO, Vec3::ZERO, Vec3::Z).view(4, 4),
            Err(CameraError::NoViewDirection)
        );
        assert_eq!(
            CameraDesc::default().view(0, 4),
            Err(CameraError::EmptyImage)
        );
    }
}
