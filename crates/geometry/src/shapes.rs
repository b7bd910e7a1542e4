//! The elementary object classes.

use crate::{Object, SurfaceHit};
use brewster_math::{Aabb, Ray, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// A sphere.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Centre.
    pub center: Vec3,
    /// Radius (> 0).
    pub radius: f32,
}

impl Sphere {
    /// The two roots of the ray–sphere quadratic, computed stably: the discriminant from
    /// the distance of the centre to the ray line (no catastrophic cancellation for far
    /// or huge spheres) and the smaller root from `c / q`.
    fn roots(&self, ray: &Ray) -> Option<(f32, f32)> {
        let oc = ray.origin - self.center;
        let b = oc.dot(ray.dir);
        let f = oc - ray.dir * b;
        let r2 = self.radius * self.radius;
        let disc = r2 - f.length_squared();
        if disc < 0.0 {
            return None;
        }
        let c = oc.length_squared() - r2;
        let q = -b - b.signum() * disc.sqrt();
        if q == 0.0 {
            return Some((0.0, 0.0));
        }
        let (t0, t1) = (c / q, q);
        Some(if t0 <= t1 { (t0, t1) } else { (t1, t0) })
    }

    fn hit(&self, ray: &Ray, t: f32) -> SurfaceHit {
        let n = ((ray.at(t) - self.center) / self.radius).normalize_or_zero();
        let uv = Vec2::new(
            0.5 + n.y.atan2(n.x) / std::f32::consts::TAU,
            0.5 + n.z.clamp(-1.0, 1.0).asin() / std::f32::consts::PI,
        );
        SurfaceHit { t, normal: n, uv }
    }
}

impl Object for Sphere {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Sphere(*self))
    }

    fn bounds(&self) -> Aabb {
        Aabb::new(
            self.center - Vec3::splat(self.radius),
            self.center + Vec3::splat(self.radius),
        )
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        if let Some((t0, t1)) = self.roots(ray) {
            for t in [t0, t1] {
                if t > t_min && t < t_max {
                    out.push(self.hit(ray, t));
                }
            }
        }
    }

    fn is_solid(&self) -> bool {
        true
    }

    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        if let Some((t0, t1)) = self.roots(ray) {
            if t1 > 0.0 {
                out.push((t0.max(0.0), t1));
            }
        }
    }
}

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cuboid {
    /// The box.
    pub aabb: Aabb,
}

impl Cuboid {
    fn normal_at(&self, p: Vec3) -> Vec3 {
        let c = self.aabb.center();
        let h = self.aabb.size() * 0.5;
        let d = (p - c) / h.max(Vec3::splat(f32::MIN_POSITIVE));
        let a = d.abs();
        if a.x >= a.y && a.x >= a.z {
            Vec3::new(d.x.signum(), 0.0, 0.0)
        } else if a.y >= a.z {
            Vec3::new(0.0, d.y.signum(), 0.0)
        } else {
            Vec3::new(0.0, 0.0, d.z.signum())
        }
    }
}

impl Object for Cuboid {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Cuboid(*self))
    }

    fn bounds(&self) -> Aabb {
        self.aabb
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        if let Some((t0, t1)) = self.aabb.clip(ray) {
            for t in [t0, t1] {
                if t > t_min && t < t_max && t.is_finite() {
                    let p = ray.at(t);
                    let n = self.normal_at(p);
                    let s = self.aabb.size().max(Vec3::splat(f32::MIN_POSITIVE));
                    let q = (p - self.aabb.min) / s;
                    let uv = if n.x != 0.0 {
                        Vec2::new(q.y, q.z)
                    } else if n.y != 0.0 {
                        Vec2::new(q.x, q.z)
                    } else {
                        Vec2::new(q.x, q.y)
                    };
                    out.push(SurfaceHit { t, normal: n, uv });
                }
            }
        }
    }

    fn is_solid(&self) -> bool {
        true
    }

    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        if let Some((t0, t1)) = self.aabb.clip(ray) {
            if t1 > 0.0 {
                out.push((t0.max(0.0), t1));
            }
        }
    }
}

/// An infinite plane through `point` with unit `normal`; as a solid, the half-space the
/// normal points away from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// A point on the plane.
    pub point: Vec3,
    /// Unit normal (the outside).
    pub normal: Vec3,
}

impl Object for Plane {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Plane(*self))
    }

    fn bounds(&self) -> Aabb {
        Aabb::new(Vec3::splat(f32::NEG_INFINITY), Vec3::splat(f32::INFINITY))
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        let den = ray.dir.dot(self.normal);
        if den == 0.0 {
            return;
        }
        let t = (self.point - ray.origin).dot(self.normal) / den;
        if t > t_min && t < t_max && t.is_finite() {
            let p = ray.at(t) - self.point;
            let u = self.normal.any_orthonormal_vector();
            let v = self.normal.cross(u);
            out.push(SurfaceHit {
                t,
                normal: self.normal,
                uv: Vec2::new(p.dot(u), p.dot(v)),
            });
        }
    }

    fn is_solid(&self) -> bool {
        true
    }

    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        let s0 = (ray.origin - self.point).dot(self.normal);
        let den = ray.dir.dot(self.normal);
        let t = if den != 0.0 { -s0 / den } else { f32::NAN };
        let inside0 = s0 < 0.0;
        match (inside0, t > 0.0) {
            (true, true) => out.push((0.0, t)),
            (true, false) => out.push((0.0, f32::INFINITY)),
            (false, true) => out.push((t, f32::INFINITY)),
            (false, false) => {}
        }
    }
}

/// A single triangle (one-sided geometry, two-sided shading).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Triangle {
    /// Corners, counter-clockwise seen from the front.
    pub v: [Vec3; 3],
}

impl Object for Triangle {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Triangle(*self))
    }

    fn bounds(&self) -> Aabb {
        Aabb::new(self.v[0], self.v[1]).grow(self.v[2])
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        if let Some((t, b1, b2)) = intersect_triangle(ray, self.v[0], self.v[1], self.v[2]) {
            if t > t_min && t < t_max {
                let n = (self.v[1] - self.v[0])
                    .cross(self.v[2] - self.v[0])
                    .normalize_or_zero();
                out.push(SurfaceHit {
                    t,
                    normal: n,
                    uv: Vec2::new(b1, b2),
                });
            }
        }
    }
}

/// Watertight ray–triangle intersection (Woop, Benthin & Wald, JCGT 2013): no ray slips
/// through a shared edge or vertex. Returns `(t, b1, b2)` with barycentrics of `b`, `c`.
pub fn intersect_triangle(ray: &Ray, a: Vec3, b: Vec3, c: Vec3) -> Option<(f32, f32, f32)> {
    let d = ray.dir;
    let ad = d.abs();
    let kz = if ad.x >= ad.y && ad.x >= ad.z {
        0
    } else if ad.y >= ad.z {
        1
    } else {
        2
    };
    let mut kx = (kz + 1) % 3;
    let mut ky = (kx + 1) % 3;
    if d[kz] < 0.0 {
        std::mem::swap(&mut kx, &mut ky);
    }
    let sx = d[kx] / d[kz];
    let sy = d[ky] / d[kz];
    let sz = 1.0 / d[kz];
    let (pa, pb, pc) = (a - ray.origin, b - ray.origin, c - ray.origin);
    let ax = pa[kx] - sx * pa[kz];
    let ay = pa[ky] - sy * pa[kz];
    let bx = pb[kx] - sx * pb[kz];
    let by = pb[ky] - sy * pb[kz];
    let cx = pc[kx] - sx * pc[kz];
    let cy = pc[ky] - sy * pc[kz];
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        // Fall back to double precision on edges, as the paper recommends.
        let (ax, ay, bx, by, cx, cy) = (
            ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
        );
        u = (cx * by - cy * bx) as f32;
        v = (ax * cy - ay * cx) as f32;
        w = (bx * ay - by * ax) as f32;
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let az = sz * pa[kz];
    let bz = sz * pb[kz];
    let cz = sz * pc[kz];
    let t = (u * az + v * bz + w * cz) / det;
    if !t.is_finite() {
        return None;
    }
    Some((t, v / det, w / det))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_centre_ray_hits_at_distance_minus_and_plus_radius() {
        let s = Sphere {
            center: Vec3::new(0.0, 0.0, 10.0),
            radius: 2.0,
        };
        let r = Ray::new(Vec3::ZERO, Vec3::Z);
        let mut hits = Vec::new();
        s.intersect(&r, 0.0, f32::INFINITY, &mut hits);
        let mut t: Vec<f32> = hits.iter().map(|h| h.t).collect();
        t.sort_by(f32::total_cmp);
        assert_eq!(t, vec![8.0, 12.0]);
        let mut iv = Vec::new();
        s.intervals(&r, &mut iv);
        assert_eq!(iv, vec![(8.0, 12.0)]);
    }

    #[test]
    fn huge_far_sphere_is_hit_accurately() {
        let s = Sphere {
            center: Vec3::new(0.0, 0.0, 1.0e6),
            radius: 1.0e5,
        };
        let r = Ray::new(Vec3::ZERO, Vec3::Z);
        let (t0, t1) = s.roots(&r).unwrap();
        assert!((t0 - 9.0e5).abs() < 1.0 && (t1 - 1.1e6).abs() < 1.0);
    }

    #[test]
    fn ray_from_inside_a_box_has_interval_from_zero() {
        let b = Cuboid {
            aabb: Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0)),
        };
        let mut iv = Vec::new();
        b.intervals(&Ray::new(Vec3::ZERO, Vec3::X), &mut iv);
        assert_eq!(iv, vec![(0.0, 1.0)]);
    }

    #[test]
    fn half_space_plane_intervals() {
        let p = Plane {
            point: Vec3::ZERO,
            normal: Vec3::Z,
        };
        let mut iv = Vec::new();
        p.intervals(&Ray::new(Vec3::new(0.0, 0.0, 5.0), -Vec3::Z), &mut iv);
        assert_eq!(iv, vec![(5.0, f32::INFINITY)]);
    }

    #[test]
    fn triangle_hit_and_barycentrics() {
        let tri = Triangle {
            v: [Vec3::ZERO, Vec3::X, Vec3::Y],
        };
        let r = Ray::new(Vec3::new(0.25, 0.25, -1.0), Vec3::Z);
        let (t, b1, b2) = intersect_triangle(&r, tri.v[0], tri.v[1], tri.v[2]).unwrap();
        assert!((t - 1.0).abs() < 1e-6 && (b1 - 0.25).abs() < 1e-6 && (b2 - 0.25).abs() < 1e-6);
    }

    proptest::proptest! {
        /// Two triangles sharing an edge: a ray through the edge's interior hits at least
        /// one of them (watertightness).
        #[test]
        fn no_ray_slips_through_a_shared_edge(s in 0.0f32..1.0, ox in -2.0f32..2.0, oy in -2.0f32..2.0) {
            let (a, b) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.3));
            let c1 = Vec3::new(1.0, -0.5, 0.1);
            let c2 = Vec3::new(-0.2, 1.0, -0.2);
            let p = a + (b - a) * s;
            let o = Vec3::new(ox, oy, -3.0);
            let r = Ray::new(o, p - o);
            let h1 = intersect_triangle(&r, a, b, c1).is_some();
            let h2 = intersect_triangle(&r, a, c2, b).is_some();
            proptest::prop_assert!(h1 || h2);
        }
    }
}

/// A finite cylinder with flat caps, from `a` to `b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    /// Centre of the first cap.
    pub a: Vec3,
    /// Centre of the second cap.
    pub b: Vec3,
    /// Radius.
    pub radius: f32,
}

impl Cylinder {
    /// The ray's inside interval (unclipped) and which surface bounds each end:
    /// `true` for the side, `false` for a cap.
    fn span(&self, ray: &Ray) -> Option<((f64, bool), (f64, bool))> {
        let axis = (self.b - self.a).as_dvec3();
        let h = axis.length();
        if h == 0.0 || self.radius <= 0.0 {
            return None;
        }
        let u = axis / h;
        let (o, d) = ((ray.origin - self.a).as_dvec3(), ray.dir.as_dvec3());
        let (ou, du) = (o.dot(u), d.dot(u));
        let (op, dp) = (o - u * ou, d - u * du);
        let r = self.radius as f64;
        // Side: |op + t·dp| = r, solved like the sphere (distance of the axis to the ray).
        let side = {
            let a = dp.length_squared();
            if a == 0.0 {
                if op.length_squared() <= r * r {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    return None;
                }
            } else {
                let b = op.dot(dp) / a;
                let f = op - dp * b;
                let disc = (r * r - f.length_squared()) / a;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                (-b - s, -b + s)
            }
        };
        let caps = if du == 0.0 {
            if (0.0..=h).contains(&ou) {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                return None;
            }
        } else {
            let (t0, t1) = (-ou / du, (h - ou) / du);
            if t0 <= t1 {
                (t0, t1)
            } else {
                (t1, t0)
            }
        };
        let start = if side.0 >= caps.0 {
            (side.0, true)
        } else {
            (caps.0, false)
        };
        let end = if side.1 <= caps.1 {
            (side.1, true)
        } else {
            (caps.1, false)
        };
        (start.0 < end.0).then_some((start, end))
    }

    fn hit(&self, ray: &Ray, t: f64, side: bool) -> SurfaceHit {
        let axis = (self.b - self.a).normalize_or_zero();
        let p = ray.at(t as f32);
        let along = (p - self.a).dot(axis);
        let normal = if side {
            (p - self.a - axis * along).normalize_or_zero()
        } else if along > 0.5 * (self.b - self.a).length() {
            axis
        } else {
            -axis
        };
        let h = (self.b - self.a).length().max(f32::MIN_POSITIVE);
        SurfaceHit {
            t: t as f32,
            normal,
            uv: Vec2::new(0.0, along / h),
        }
    }
}

impl Object for Cylinder {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Cylinder(*self))
    }

    fn bounds(&self) -> Aabb {
        let r = Vec3::splat(self.radius);
        Aabb::new(self.a.min(self.b) - r, self.a.max(self.b) + r)
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        if let Some((s, e)) = self.span(ray) {
            for (t, side) in [s, e] {
                let tf = t as f32;
                if tf > t_min && tf < t_max && tf.is_finite() {
                    out.push(self.hit(ray, t, side));
                }
            }
        }
    }

    fn is_solid(&self) -> bool {
        true
    }

    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        if let Some(((s, _), (e, _))) = self.span(ray) {
            let (s, e) = (s as f32, e as f32);
            if e > 0.0 {
                out.push((s.max(0.0), e));
            }
        }
    }
}

/// Why a polygon cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum PolygonError {
    /// Fewer than three corners, or all on a line.
    Degenerate,
    /// The corners do not lie in one plane (distance of the farthest, relative to size).
    NotPlanar(f32),
}

impl std::fmt::Display for PolygonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PolygonError::Degenerate => write!(f, "a polygon needs three corners not on one line"),
            PolygonError::NotPlanar(d) => write!(
                f,
                "polygon corners are not in one plane (off by {d:.3} of its size)"
            ),
        }
    }
}

impl std::error::Error for PolygonError {}

/// A planar polygon, convex or concave (even–odd rule), one-sided geometry with two-sided
/// shading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polygon {
    points: Vec<Vec3>,
    normal: Vec3,
    u: Vec3,
    v: Vec3,
    flat: Vec<Vec2>,
}

impl Polygon {
    /// A polygon through `points` (in order).
    pub fn new(points: Vec<Vec3>) -> Result<Polygon, PolygonError> {
        if points.len() < 3 || points.iter().any(|p| !p.is_finite()) {
            return Err(PolygonError::Degenerate);
        }
        // Newell's normal: robust for concave polygons.
        let mut n = Vec3::ZERO;
        for i in 0..points.len() {
            let (p, q) = (points[i], points[(i + 1) % points.len()]);
            n += Vec3::new(
                (p.y - q.y) * (p.z + q.z),
                (p.z - q.z) * (p.x + q.x),
                (p.x - q.x) * (p.y + q.y),
            );
        }
        let normal = n.try_normalize().ok_or(PolygonError::Degenerate)?;
        let size = points
            .iter()
            .fold(Aabb::EMPTY, |b, &p| b.grow(p))
            .size()
            .max_element();
        let off = points
            .iter()
            .map(|&p| (p - points[0]).dot(normal).abs())
            .fold(0.0, f32::max);
        if off > 1e-4 * size {
            return Err(PolygonError::NotPlanar(off / size));
        }
        let u = normal.any_orthonormal_vector();
        let v = normal.cross(u);
        let flat = points
            .iter()
            .map(|&p| Vec2::new((p - points[0]).dot(u), (p - points[0]).dot(v)))
            .collect();
        Ok(Polygon {
            points,
            normal,
            u,
            v,
            flat,
        })
    }

    /// Even–odd point-in-polygon test in the plane.
    fn contains(&self, p: Vec2) -> bool {
        let mut inside = false;
        let n = self.flat.len();
        for i in 0..n {
            let (a, b) = (self.flat[i], self.flat[(i + n - 1) % n]);
            if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
                inside = !inside;
            }
        }
        inside
    }
}

impl Object for Polygon {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Polygon(self.clone()))
    }

    fn bounds(&self) -> Aabb {
        self.points.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p))
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        let den = ray.dir.dot(self.normal);
        if den == 0.0 {
            return;
        }
        let t = (self.points[0] - ray.origin).dot(self.normal) / den;
        if !(t > t_min && t < t_max && t.is_finite()) {
            return;
        }
        let q = ray.at(t) - self.points[0];
        let p = Vec2::new(q.dot(self.u), q.dot(self.v));
        if self.contains(p) {
            out.push(SurfaceHit {
                t,
                normal: self.normal,
                uv: p,
            });
        }
    }
}

#[cfg(test)]
mod more_tests {
    use super::*;

    #[test]
    fn cylinder_side_and_caps() {
        let c = Cylinder {
            a: Vec3::ZERO,
            b: Vec3::new(0.0, 0.0, 10.0),
            radius: 2.0,
        };
        let mut iv = Vec::new();
        c.intervals(&Ray::new(Vec3::new(-10.0, 0.0, 5.0), Vec3::X), &mut iv);
        assert_eq!(iv, vec![(8.0, 12.0)]);
        iv.clear();
        c.intervals(&Ray::new(Vec3::new(1.0, 0.0, -5.0), Vec3::Z), &mut iv);
        assert_eq!(iv, vec![(5.0, 15.0)]);
        let mut h = Vec::new();
        c.intersect(
            &Ray::new(Vec3::new(1.0, 0.0, -5.0), Vec3::Z),
            0.0,
            f32::INFINITY,
            &mut h,
        );
        assert_eq!(h[0].normal, -Vec3::Z);
        assert_eq!(h[1].normal, Vec3::Z);
        iv.clear();
        c.intervals(&Ray::new(Vec3::new(3.0, 0.0, -5.0), Vec3::Z), &mut iv);
        assert!(iv.is_empty(), "parallel ray outside the radius misses");
    }

    #[test]
    fn concave_polygon_has_a_notch() {
        // An L shape in z = 0.
        let l = Polygon::new(vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(4.0, 0.0, 0.0),
            Vec3::new(4.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(1.0, 4.0, 0.0),
            Vec3::new(0.0, 4.0, 0.0),
        ])
        .unwrap();
        let hit = |x: f32, y: f32| {
            let mut h = Vec::new();
            l.intersect(
                &Ray::new(Vec3::new(x, y, 5.0), -Vec3::Z),
                0.0,
                f32::INFINITY,
                &mut h,
            );
            h.len()
        };
        assert_eq!(hit(0.5, 0.5), 1);
        assert_eq!(hit(3.0, 0.5), 1);
        assert_eq!(hit(3.0, 3.0), 0, "the notch");
        assert_eq!(
            Polygon::new(vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0]),
            Err(PolygonError::Degenerate)
        );
        assert!(matches!(
            Polygon::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.5)]),
            Err(PolygonError::NotPlanar(_))
        ));
    }
}
