use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A ray `origin + t · dir` with a unit direction, so `t` is a distance in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point (the eye for primary rays).
    pub origin: Vec3,
    /// Unit direction.
    pub dir: Vec3,
    /// `1 / dir` per component (±∞ for zero components), for slab tests.
    pub inv_dir: Vec3,
}

impl Ray {
    /// A ray from `origin` along `dir` (normalised here; a zero `dir` gives +z).
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        let dir = Ray::direction(dir);
        Ray {
            origin,
            dir,
            inv_dir: Vec3::ONE / dir,
        }
    }

    /// The unit direction of a ray along `dir` (+z where `dir` has none).
    #[inline]
    pub fn direction(dir: Vec3) -> Vec3 {
        dir.try_normalize().unwrap_or(Vec3::Z)
    }

    /// The point at distance `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// An axis-aligned box `[min, max]` (inclusive). `min > max` on any axis means empty.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (the identity of [`Aabb::union`]).
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// A box from two corners in any order.
    pub fn new(a: Vec3, b: Vec3) -> Aabb {
        Aabb {
            min: a.min(b),
            max: a.max(b),
        }
    }

    /// True when the box holds no point.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// Smallest box holding both.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// The box both hold (empty when they do not meet).
    pub fn intersection(&self, o: &Aabb) -> Aabb {
        let b = Aabb {
            min: self.min.max(o.min),
            max: self.max.min(o.max),
        };
        if b.is_empty() {
            Aabb::EMPTY
        } else {
            b
        }
    }

    /// Smallest box holding `self` and `p`.
    pub fn grow(&self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The box grown by `d` on every side.
    pub fn expand(&self, d: f32) -> Aabb {
        Aabb {
            min: self.min - Vec3::splat(d),
            max: self.max + Vec3::splat(d),
        }
    }

    /// Centre point.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Edge lengths.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// The eight corners.
    pub fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            Vec3::new(a.x, a.y, a.z),
            Vec3::new(b.x, a.y, a.z),
            Vec3::new(a.x, b.y, a.z),
            Vec3::new(b.x, b.y, a.z),
            Vec3::new(a.x, a.y, b.z),
            Vec3::new(b.x, a.y, b.z),
            Vec3::new(a.x, b.y, b.z),
            Vec3::new(b.x, b.y, b.z),
        ]
    }

    /// True when `p` lies inside or on the boundary.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Clip the ray to the box: the parameter interval `[t0, t1]` inside it, or `None`.
    ///
    /// Robust for zero direction components (the ray then lies in or outside the slab,
    /// decided by its origin, never NaN) and for rays on faces, edges and corners (faces
    /// count as inside).
    pub fn clip(&self, ray: &Ray) -> Option<(f32, f32)> {
        if self.is_empty() {
            return None;
        }
        let mut t0 = f32::NEG_INFINITY;
        let mut t1 = f32::INFINITY;
        for axis in 0..3 {
            let o = ray.origin[axis];
            let d = ray.dir[axis];
            let (lo, hi) = (self.min[axis], self.max[axis]);
            if d == 0.0 {
                if o < lo || o > hi {
                    return None;
                }
                continue;
            }
            let inv = ray.inv_dir[axis];
            let (mut a, mut b) = ((lo - o) * inv, (hi - o) * inv);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_axis_aligned_ray_through_unit_box() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let r = Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z);
        assert_eq!(b.clip(&r), Some((1.0, 2.0)));
    }

    #[test]
    fn clip_ray_on_face_counts_as_inside_and_has_no_nan() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let r = Ray::new(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        let (t0, t1) = b.clip(&r).unwrap();
        assert_eq!((t0, t1), (1.0, 2.0));
        let miss = Ray::new(Vec3::new(-1e-6, 0.5, -1.0), Vec3::Z);
        assert_eq!(b.clip(&miss), None);
    }

    proptest::proptest! {
        #[test]
        fn clip_interval_endpoints_lie_on_the_box(
            ox in -3.0f32..3.0, oy in -3.0f32..3.0, oz in -3.0f32..3.0,
            dx in -1.0f32..1.0, dy in -1.0f32..1.0, dz in -1.0f32..1.0,
        ) {
            let b = Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0));
            let r = Ray::new(Vec3::new(ox, oy, oz), Vec3::new(dx, dy, dz));
            if let Some((t0, t1)) = b.clip(&r) {
                proptest::prop_assert!(t0.is_finite() || t0 == f32::NEG_INFINITY);
                proptest::prop_assert!(t0 <= t1);
                for t in [t0, t1] {
                    if t.is_finite() {
                        proptest::prop_assert!(b.expand(1e-4).contains(r.at(t)));
                    }
                }
            }
        }
    }
}
