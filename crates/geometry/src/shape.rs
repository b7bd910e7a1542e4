//! Objects as plain data: what the farm ships to a slave, and the stand-in a slave keeps
//! for an object its region never sees.

use crate::{
    Csg, CsgOp, Cuboid, Cylinder, Mesh, Object, Plane, Polygon, Sphere, SurfaceHit, Triangle,
};
use brewster_math::{Aabb, Ray};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Every built-in object class as serialisable data ([`Object::describe`] and back).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Shape {
    /// A sphere.
    Sphere(Sphere),
    /// An axis-aligned box.
    Cuboid(Cuboid),
    /// An infinite plane.
    Plane(Plane),
    /// One triangle.
    Triangle(Triangle),
    /// A capped cylinder.
    Cylinder(Cylinder),
    /// A planar polygon.
    Polygon(Polygon),
    /// A triangle mesh with its hierarchy (shipped whole, so it is never rebuilt).
    Mesh(Mesh),
    /// A CSG combination.
    Csg {
        /// The operation.
        op: CsgOp,
        /// First operand.
        a: Box<Shape>,
        /// Second operand.
        b: Box<Shape>,
    },
}

impl Shape {
    /// The object this describes; it behaves exactly like the one described.
    pub fn into_object(self) -> Arc<dyn Object> {
        match self {
            Shape::Sphere(s) => Arc::new(s),
            Shape::Cuboid(s) => Arc::new(s),
            Shape::Plane(s) => Arc::new(s),
            Shape::Triangle(s) => Arc::new(s),
            Shape::Cylinder(s) => Arc::new(s),
            Shape::Polygon(s) => Arc::new(s),
            Shape::Mesh(s) => Arc::new(s),
            Shape::Csg { op, a, b } => Arc::new(Csg {
                op,
                a: a.into_object(),
                b: b.into_object(),
            }),
        }
    }
}

/// An object a slave was not sent because its region never sees it: the same bounds and
/// solidity (so bucketing and footprints are unchanged), no surface. If a ray ever asks
/// it for crossings, [`Absent::touched`] says so and the slave reports its result invalid
/// instead of sending a wrong pixel.
#[derive(Debug)]
pub struct Absent {
    bounds: Aabb,
    solid: bool,
    touched: AtomicBool,
}

impl Absent {
    /// A stand-in with these bounds and solidity.
    pub fn new(bounds: Aabb, solid: bool) -> Absent {
        Absent {
            bounds,
            solid,
            touched: AtomicBool::new(false),
        }
    }

    /// True once a ray has asked for the missing object's surface.
    pub fn touched(&self) -> bool {
        self.touched.load(Ordering::Relaxed)
    }
}

impl Object for Absent {
    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn intersect(&self, _ray: &Ray, _t_min: f32, _t_max: f32, _out: &mut Vec<SurfaceHit>) {
        self.touched.store(true, Ordering::Relaxed);
    }

    fn is_solid(&self) -> bool {
        self.solid
    }

    fn intervals(&self, _ray: &Ray, _out: &mut Vec<(f32, f32)>) {
        self.touched.store(true, Ordering::Relaxed);
    }
}
