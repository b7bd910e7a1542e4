//! An object moved rigidly: how a renderer tracing in an oblique volume's grid frame sees
//! geometry given in the world. Rays go into the object's frame, normals come back; the
//! motion keeps lengths, so ray parameters are the same in both frames.

use crate::{Object, SurfaceHit};
use brewster_math::{Aabb, Isometry, Ray, Vec3};
use std::sync::Arc;

/// `object`, moved by `to_scene` (its frame → the frame rays arrive in).
#[derive(Debug)]
pub struct Placed {
    object: Arc<dyn Object>,
    to_object: Isometry,
    to_scene: Isometry,
    bounds: Aabb,
}

impl Placed {
    /// The object as seen after the motion `to_scene`.
    pub fn new(object: Arc<dyn Object>, to_scene: Isometry) -> Placed {
        let b = object.bounds();
        let bounds = if b.min.is_finite() && b.max.is_finite() {
            b.corners()
                .iter()
                .fold(Aabb::EMPTY, |acc, &c| acc.grow(to_scene.point(c)))
        } else if b.is_empty() {
            Aabb::EMPTY
        } else {
            Aabb::new(Vec3::splat(f32::NEG_INFINITY), Vec3::splat(f32::INFINITY))
        };
        Placed {
            object,
            to_object: to_scene.inverse(),
            to_scene,
            bounds,
        }
    }

    fn local(&self, ray: &Ray) -> Ray {
        Ray::new(
            self.to_object.point(ray.origin),
            self.to_object.vector(ray.dir),
        )
    }
}

impl Object for Placed {
    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        let first = out.len();
        self.object.intersect(&self.local(ray), t_min, t_max, out);
        for h in &mut out[first..] {
            h.normal = self.to_scene.vector(h.normal);
        }
    }

    fn is_solid(&self) -> bool {
        self.object.is_solid()
    }

    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        self.object.intervals(&self.local(ray), out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cuboid, Sphere};
    use brewster_math::Mat3;

    #[test]
    fn a_turned_box_is_crossed_where_the_turn_puts_it() {
        // A box 10 long in x, turned 90° about z and moved: it now spans 10 in y.
        let b: Arc<dyn Object> = Arc::new(Cuboid {
            aabb: Aabb::new(Vec3::new(-5.0, -1.0, -1.0), Vec3::new(5.0, 1.0, 1.0)),
        });
        let m = Isometry {
            rotation: Mat3::from_rotation_z(std::f32::consts::FRAC_PI_2),
            translation: Vec3::new(0.0, 0.0, 20.0),
        };
        let p = Placed::new(b, m);
        let ray = Ray::new(Vec3::new(0.0, -50.0, 20.0), Vec3::Y);
        let mut hits = Vec::new();
        p.intersect(&ray, 0.0, f32::INFINITY, &mut hits);
        hits.sort_by(|a, c| a.t.total_cmp(&c.t));
        assert_eq!(hits.len(), 2);
        assert!((hits[0].t - 45.0).abs() < 1e-4 && (hits[1].t - 55.0).abs() < 1e-4);
        assert!(
            hits[0].normal.abs_diff_eq(-Vec3::Y, 1e-5),
            "{:?}",
            hits[0].normal
        );
        let mut iv = Vec::new();
        p.intervals(&ray, &mut iv);
        assert_eq!(iv.len(), 1);
        assert!((iv[0].1 - iv[0].0 - 10.0).abs() < 1e-4);
        assert!((p.bounds().size() - Vec3::new(2.0, 10.0, 2.0)).length() < 1e-4);
        // A reflection keeps a sphere a sphere at the mirrored place.
        let s: Arc<dyn Object> = Arc::new(Sphere {
            center: Vec3::new(3.0, 0.0, 0.0),
            radius: 1.0,
        });
        let mirror = Isometry {
            rotation: Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0)),
            translation: Vec3::ZERO,
        };
        let ps = Placed::new(s, mirror);
        let mut hits = Vec::new();
        ps.intersect(
            &Ray::new(Vec3::ZERO, -Vec3::X),
            0.0,
            f32::INFINITY,
            &mut hits,
        );
        hits.sort_by(|a, c| a.t.total_cmp(&c.t));
        assert!((hits[0].t - 2.0).abs() < 1e-5);
        assert!(hits[0].normal.abs_diff_eq(Vec3::X, 1e-5));
    }
}
