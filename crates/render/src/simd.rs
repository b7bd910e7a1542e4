//! Four samples' three-component vectors in structure-of-arrays registers ([`Vec3x4`]),
//! for the lean loop's gradients, normals and colours and the transfer table's lookups.

use brewster_math::{BVec4A, Mat4, Vec3, Vec3A, Vec4};

/// Three-component vectors of four samples, one SIMD register per component (structure
/// of arrays): the lean loop's gradients, normals and colours, so that a dot product of
/// four samples is five operations rather than twenty. Every operation is the one the
/// one-sample code does, lane by lane in the same order (a dot product is
/// `(x·x' + y·y') + z·z'`, as glam's), so every lane keeps its bits.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Vec3x4 {
    pub x: Vec4,
    pub y: Vec4,
    pub z: Vec4,
}

impl Vec3x4 {
    pub const ZERO: Vec3x4 = Vec3x4 {
        x: Vec4::ZERO,
        y: Vec4::ZERO,
        z: Vec4::ZERO,
    };

    /// The same vector in every lane.
    #[inline(always)]
    pub fn splat(v: Vec3) -> Vec3x4 {
        Vec3x4 {
            x: Vec4::splat(v.x),
            y: Vec4::splat(v.y),
            z: Vec4::splat(v.z),
        }
    }

    /// The vectors of four `(w, x, y, z)` lanes (a packed voxel blend: value first), and
    /// their first components.
    #[inline(always)]
    pub fn from_wxyz(r: [Vec4; 4]) -> (Vec4, Vec3x4) {
        let t = Mat4::from_cols(r[0], r[1], r[2], r[3]).transpose();
        let v = Vec3x4 {
            x: t.y_axis,
            y: t.z_axis,
            z: t.w_axis,
        };
        (t.x_axis, v)
    }

    /// Four vectors, one per lane.
    #[inline(always)]
    pub fn from_lanes(v: [Vec3A; 4]) -> Vec3x4 {
        let [a, b, c, d] = v.map(widen);
        let t = Mat4::from_cols(a, b, c, d).transpose();
        Vec3x4 {
            x: t.x_axis,
            y: t.y_axis,
            z: t.z_axis,
        }
    }

    /// The four lanes' vectors.
    #[inline(always)]
    pub fn lanes(self) -> [Vec3A; 4] {
        let t = Mat4::from_cols(self.x, self.y, self.z, Vec4::ZERO).transpose();
        [t.x_axis, t.y_axis, t.z_axis, t.w_axis].map(Vec3A::from_vec4)
    }

    /// Each component times `s`.
    #[inline(always)]
    pub fn scale(self, s: Vec4) -> Vec3x4 {
        Vec3x4 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }

    /// Component by component with one vector for every lane.
    #[inline(always)]
    pub fn mul(self, v: Vec3) -> Vec3x4 {
        Vec3x4 {
            x: self.x * v.x,
            y: self.y * v.y,
            z: self.z * v.z,
        }
    }

    #[inline(always)]
    pub fn add(self, o: Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }

    #[inline(always)]
    pub fn sub(self, o: Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }

    /// Component by component with another lane's vectors.
    #[inline(always)]
    pub fn times(self, o: Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: self.x * o.x,
            y: self.y * o.y,
            z: self.z * o.z,
        }
    }

    /// Lane `l`'s vector.
    #[inline(always)]
    pub fn lane(self, l: usize) -> Vec3A {
        Vec3A::new(self.x[l], self.y[l], self.z[l])
    }

    /// `first` in lane 0, then lanes 0–2 (the lane before each lane).
    #[inline(always)]
    pub fn after(self, first: Vec3A) -> Vec3x4 {
        let shift = |f: f32, v: Vec4| Vec4::new(f, v.x, v.y, v.z);
        Vec3x4 {
            x: shift(first.x, self.x),
            y: shift(first.y, self.y),
            z: shift(first.z, self.z),
        }
    }

    /// Each lane's dot product with `d`.
    #[inline(always)]
    pub fn dot(self, d: Vec3) -> Vec4 {
        (self.x * d.x + self.y * d.y) + self.z * d.z
    }

    #[inline(always)]
    pub fn length_squared(self) -> Vec4 {
        (self.x * self.x + self.y * self.y) + self.z * self.z
    }

    /// `a` in the lanes of `mask`, `b` elsewhere.
    #[inline(always)]
    pub fn select(mask: BVec4A, a: Vec3x4, b: Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: Vec4::select(mask, a.x, b.x),
            y: Vec4::select(mask, a.y, b.y),
            z: Vec4::select(mask, a.z, b.z),
        }
    }
}

/// `v` in a 4-wide register (its fourth lane is of no use): on x86-64 the register it
/// is already in.
#[inline(always)]
fn widen(v: Vec3A) -> Vec4 {
    #[cfg(target_arch = "x86_64")]
    {
        Vec4::from(std::arch::x86_64::__m128::from(v))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        v.extend(0.0)
    }
}
