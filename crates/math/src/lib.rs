//! Geometry-free maths shared by every Brewster crate.
//!
//! * [`Ray`] and [`Aabb`] (robust slab clipping),
//! * [`View`]: the paper's camera transform `T2 · S · Rz · Ry · Rx · T1` (§4, eqs. 4–7),
//!   built from a [`CameraDesc`] with the "up"/"right" alignment rule,
//! * [`hash`]: the deterministic random source addressed by (frame, field, pixel, sample),
//! * [`Isometry`]: the rigid motion placing an oblique volume's grid in the world,
//! * [`exp`]: `e^x` with the same bits on every machine (opacities of volume segments).
//!
//! New numeric kernels that several crates need go here; anything that knows about voxels,
//! shapes or materials does not.

pub mod camera;
mod exp;
pub mod hash;
mod isometry;
mod names;
mod ray;

pub use camera::{CameraDesc, Projection, View};
pub use exp::{exp, exp_lanes};
pub use glam::{BVec4A, Mat3, Mat4, UVec3, Vec2, Vec3, Vec3A, Vec4};
pub use isometry::Isometry;
pub use ray::{Aabb, Ray};

/// Linear interpolation `a + (b − a)·t`.
#[inline]
pub fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}
