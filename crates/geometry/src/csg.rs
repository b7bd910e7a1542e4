//! Constructive solid geometry on rays (paper §1: "CSG objects"): the intervals a ray
//! spends inside each operand are combined by union, intersection or difference, and the
//! combined solid's surface crossings are the operands' crossings at the new interval
//! ends. Operands must be closed solids.

use crate::{Object, SurfaceHit};
use brewster_math::{Aabb, Ray};
use std::sync::Arc;

/// How two solids combine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum CsgOp {
    /// Inside either.
    Union,
    /// Inside both.
    Intersection,
    /// Inside the first and not the second.
    Difference,
}

/// A CSG combination of two solids.
#[derive(Clone, Debug)]
pub struct Csg {
    /// The operation.
    pub op: CsgOp,
    /// First operand.
    pub a: Arc<dyn Object>,
    /// Second operand.
    pub b: Arc<dyn Object>,
}

/// Combine two sorted, disjoint interval lists.
pub fn combine(op: CsgOp, a: &[(f32, f32)], b: &[(f32, f32)], out: &mut Vec<(f32, f32)>) {
    // Sweep over all boundaries, tracking inside-ness of each operand.
    let mut events: Vec<(f32, u8, bool)> = Vec::with_capacity(2 * (a.len() + b.len()));
    for &(s, e) in a {
        events.push((s, 0, true));
        events.push((e, 0, false));
    }
    for &(s, e) in b {
        events.push((s, 1, true));
        events.push((e, 1, false));
    }
    // At equal t, exits before entries: touching intervals do not merge into a point.
    events.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.2.cmp(&y.2)));
    let (mut ia, mut ib) = (false, false);
    let inside = |ia: bool, ib: bool| match op {
        CsgOp::Union => ia || ib,
        CsgOp::Intersection => ia && ib,
        CsgOp::Difference => ia && !ib,
    };
    let mut start = None;
    let mut i = 0;
    while i < events.len() {
        let t = events[i].0;
        while i < events.len() && events[i].0 == t {
            let (_, who, enter) = events[i];
            if who == 0 {
                ia = enter;
            } else {
                ib = enter;
            }
            i += 1;
        }
        let now = inside(ia, ib);
        match (start, now) {
            (None, true) => start = Some(t),
            (Some(s), false) => {
                if t > s {
                    out.push((s, t));
                }
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, f32::INFINITY));
    }
}

impl Object for Csg {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Csg {
            op: self.op,
            a: Box::new(self.a.describe()?),
            b: Box::new(self.b.describe()?),
        })
    }

    fn bounds(&self) -> Aabb {
        let (a, b) = (self.a.bounds(), self.b.bounds());
        match self.op {
            CsgOp::Union => a.union(&b),
            CsgOp::Intersection => Aabb {
                min: a.min.max(b.min),
                max: a.max.min(b.max),
            },
            CsgOp::Difference => a,
        }
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        let mut iv = Vec::new();
        self.intervals(ray, &mut iv);
        if iv.is_empty() {
            return;
        }
        let mut ha = Vec::new();
        let mut hb = Vec::new();
        self.a.intersect(ray, 0.0, f32::INFINITY, &mut ha);
        self.b.intersect(ray, 0.0, f32::INFINITY, &mut hb);
        let flip_b = self.op == CsgOp::Difference;
        let find = |t: f32| -> Option<SurfaceHit> {
            if let Some(h) = ha.iter().find(|h| h.t == t) {
                return Some(*h);
            }
            hb.iter().find(|h| h.t == t).map(|h| SurfaceHit {
                normal: if flip_b { -h.normal } else { h.normal },
                ..*h
            })
        };
        for &(s, e) in &iv {
            for t in [s, e] {
                if t > t_min && t < t_max && t.is_finite() {
                    if let Some(h) = find(t) {
                        out.push(h);
                    }
                }
            }
        }
    }

    fn is_solid(&self) -> bool {
        true
    }

    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        let mut a = Vec::new();
        let mut b = Vec::new();
        self.a.intervals(ray, &mut a);
        self.b.intervals(ray, &mut b);
        combine(self.op, &a, &b, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cuboid, Sphere};
    use brewster_math::Vec3;

    fn iv(op: CsgOp, a: &[(f32, f32)], b: &[(f32, f32)]) -> Vec<(f32, f32)> {
        let mut out = Vec::new();
        combine(op, a, b, &mut out);
        out
    }

    #[test]
    fn interval_arithmetic_by_hand() {
        let a = [(1.0, 5.0), (8.0, 10.0)];
        let b = [(3.0, 9.0)];
        assert_eq!(iv(CsgOp::Union, &a, &b), vec![(1.0, 10.0)]);
        assert_eq!(
            iv(CsgOp::Intersection, &a, &b),
            vec![(3.0, 5.0), (8.0, 9.0)]
        );
        assert_eq!(iv(CsgOp::Difference, &a, &b), vec![(1.0, 3.0), (9.0, 10.0)]);
        assert_eq!(iv(CsgOp::Difference, &b, &a), vec![(5.0, 8.0)]);
    }

    #[test]
    fn coincident_surfaces_leave_no_slivers() {
        // Touching intervals: the union joins them, the intersection is empty.
        assert_eq!(
            iv(CsgOp::Union, &[(1.0, 2.0)], &[(2.0, 3.0)]),
            vec![(1.0, 3.0)]
        );
        assert_eq!(
            iv(CsgOp::Intersection, &[(1.0, 2.0)], &[(2.0, 3.0)]),
            vec![]
        );
        // Identical intervals: difference empty, union and intersection the same.
        assert_eq!(iv(CsgOp::Difference, &[(1.0, 2.0)], &[(1.0, 2.0)]), vec![]);
        assert_eq!(
            iv(CsgOp::Intersection, &[(1.0, 2.0)], &[(1.0, 2.0)]),
            vec![(1.0, 2.0)]
        );
    }

    #[test]
    fn sphere_minus_box_along_a_ray() {
        let s: Arc<dyn Object> = Arc::new(Sphere {
            center: Vec3::ZERO,
            radius: 5.0,
        });
        let b: Arc<dyn Object> = Arc::new(Cuboid {
            aabb: Aabb::new(Vec3::new(-1.0, -10.0, -10.0), Vec3::new(1.0, 10.0, 10.0)),
        });
        let c = Csg {
            op: CsgOp::Difference,
            a: s,
            b,
        };
        let r = Ray::new(Vec3::new(-20.0, 0.0, 0.0), Vec3::X);
        let mut out = Vec::new();
        c.intervals(&r, &mut out);
        assert_eq!(out, vec![(15.0, 19.0), (21.0, 25.0)]);
        let mut hits = Vec::new();
        c.intersect(&r, 0.0, f32::INFINITY, &mut hits);
        let t: Vec<f32> = hits.iter().map(|h| h.t).collect();
        assert_eq!(t, vec![15.0, 19.0, 21.0, 25.0]);
        // The cut faces' normals point out of the remaining solid, into the gap.
        assert_eq!(hits[1].normal, Vec3::X);
        assert_eq!(hits[2].normal, -Vec3::X);
    }
}
