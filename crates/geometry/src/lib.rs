//! Geometric objects for the hybrid ray caster (paper §1: "triangles, polygons, spheres,
//! CSG objects ... an extendable interface for adding new object classes").
//!
//! [`Object`] is that interface: bounds, every surface crossing along a ray, and the
//! parameter intervals a ray spends inside the object (for solids: cutting objects and
//! CSG). The shapes here ([`Sphere`], [`Cuboid`], [`Plane`], [`Triangle`], [`Mesh`])
//! implement it; a new class is a new type implementing [`Object`], nothing else changes.
//! Objects know no materials: the scene pairs each object with one.

#![forbid(unsafe_code)]

mod csg;
mod load;
mod mesh;
mod placed;
mod shape;
mod shapes;

pub use csg::{combine, Csg, CsgOp};
pub use load::{load_mesh, MeshFileError};
pub use mesh::{Mesh, MeshError};
pub use placed::Placed;
pub use shape::{Absent, Shape};
pub use shapes::{
    intersect_triangle, Cuboid, Cylinder, Plane, Polygon, PolygonError, Sphere, Triangle,
};

use brewster_math::{Aabb, Ray, Vec2, Vec3};
use std::fmt::Debug;

/// Where a ray crosses a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// Ray parameter (distance from the ray origin).
    pub t: f32,
    /// Unit surface normal, pointing out of the object (not necessarily towards the ray).
    pub normal: Vec3,
    /// Surface coordinates for textures.
    pub uv: Vec2,
}

/// The interface every geometric object class implements.
pub trait Object: Send + Sync + Debug {
    /// A box containing the whole object (may be infinite for planes).
    fn bounds(&self) -> Aabb;

    /// Append every crossing of the ray with the surface for `t` in `(t_min, t_max)`, in
    /// any order.
    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>);

    /// The object as plain data, to ship it to a slave; `None` for object classes that
    /// cannot be described (the farm refuses scenes holding them).
    fn describe(&self) -> Option<Shape> {
        None
    }

    /// True for closed objects with an interior (usable as cutting objects and in CSG).
    fn is_solid(&self) -> bool {
        false
    }

    /// The ray's parameter intervals inside the solid, sorted and disjoint, for `t ≥ 0`.
    ///
    /// The default pairs up the sorted crossings on `(0, ∞)`, deciding by their parity
    /// whether the origin is inside; convex shapes override it with an exact answer.
    fn intervals(&self, ray: &Ray, out: &mut Vec<(f32, f32)>) {
        let mut hits = Vec::new();
        self.intersect(ray, 0.0, f32::INFINITY, &mut hits);
        hits.sort_by(|a, b| a.t.total_cmp(&b.t));
        let mut inside = hits.len() % 2 == 1;
        let mut start = 0.0;
        for h in &hits {
            if inside {
                out.push((start, h.t));
            } else {
                start = h.t;
            }
            inside = !inside;
        }
    }
}
