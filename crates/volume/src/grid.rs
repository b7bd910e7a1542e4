use crate::VolumeError;
use brewster_math::{Aabb, Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The scalar types a grid stores natively; other file types are converted to `F32`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ScalarType {
    /// Unsigned 8-bit.
    U8,
    /// Signed 16-bit (CT Hounsfield units, many MRIs).
    I16,
    /// Unsigned 16-bit.
    U16,
    /// 32-bit float.
    F32,
}

impl ScalarType {
    /// Bytes per voxel.
    pub fn size(self) -> usize {
        match self {
            ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::F32 => 4,
        }
    }
}

/// Voxel values, x fastest, then y, then z (the order of NIfTI, MetaImage and raw files).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ScalarData {
    /// Unsigned 8-bit voxels.
    U8(Vec<u8>),
    /// Signed 16-bit voxels.
    I16(Vec<i16>),
    /// Unsigned 16-bit voxels.
    U16(Vec<u16>),
    /// Float voxels.
    F32(Vec<f32>),
}

impl ScalarData {
    /// Number of voxels.
    pub fn len(&self) -> usize {
        match self {
            ScalarData::U8(v) => v.len(),
            ScalarData::I16(v) => v.len(),
            ScalarData::U16(v) => v.len(),
            ScalarData::F32(v) => v.len(),
        }
    }

    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The stored type.
    pub fn scalar_type(&self) -> ScalarType {
        match self {
            ScalarData::U8(_) => ScalarType::U8,
            ScalarData::I16(_) => ScalarType::I16,
            ScalarData::U16(_) => ScalarType::U16,
            ScalarData::F32(_) => ScalarType::F32,
        }
    }

    /// Voxel `i` as a float.
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        match self {
            ScalarData::U8(v) => v[i] as f32,
            ScalarData::I16(v) => v[i] as f32,
            ScalarData::U16(v) => v[i] as f32,
            ScalarData::F32(v) => v[i],
        }
    }

    /// Voxels `range` converted to floats, appended to `out`.
    pub fn extend_f32(&self, range: std::ops::Range<usize>, out: &mut Vec<f32>) {
        match self {
            ScalarData::U8(v) => out.extend(v[range].iter().map(|&x| x as f32)),
            ScalarData::I16(v) => out.extend(v[range].iter().map(|&x| x as f32)),
            ScalarData::U16(v) => out.extend(v[range].iter().map(|&x| x as f32)),
            ScalarData::F32(v) => out.extend_from_slice(&v[range]),
        }
    }
}

/// A voxel type as files and arrays hold it, and how a grid stores it: u8, i16, u16 and
/// f32 as they are, i8 widened to i16, bool as 0/1 bytes, the rest converted to f32.
pub trait Voxel: Copy {
    /// The type the grid keeps.
    type Stored: Copy + Default;
    /// The value as the grid keeps it.
    fn stored(self) -> Self::Stored;
    /// Grid storage of values already converted by [`Voxel::stored`].
    fn wrap(values: Vec<Self::Stored>) -> ScalarData;
    /// The value as a float (what rescaling multiplies).
    fn to_f32(self) -> f32;
}

macro_rules! voxel {
    ($($t:ty => $variant:ident as $s:ty),* $(,)?) => {$(
        impl Voxel for $t {
            type Stored = $s;
            fn stored(self) -> $s {
                self as $s
            }
            fn wrap(values: Vec<$s>) -> ScalarData {
                ScalarData::$variant(values)
            }
            fn to_f32(self) -> f32 {
                self as f32
            }
        }
    )*};
}

voxel!(
    u8 => U8 as u8,
    i8 => I16 as i16,
    i16 => I16 as i16,
    u16 => U16 as u16,
    i32 => F32 as f32,
    u32 => F32 as f32,
    i64 => F32 as f32,
    u64 => F32 as f32,
    f32 => F32 as f32,
    f64 => F32 as f32,
);

impl Voxel for bool {
    type Stored = u8;
    fn stored(self) -> u8 {
        u8::from(self)
    }
    fn wrap(values: Vec<u8>) -> ScalarData {
        ScalarData::U8(values)
    }
    fn to_f32(self) -> f32 {
        f32::from(u8::from(self))
    }
}

/// `value · slope + inter` in f32: how a file's (or array's) rescaling is applied.
#[inline]
pub fn rescaled<T: Voxel>(v: T, (slope, inter): (f32, f32)) -> f32 {
    v.to_f32() * slope + inter
}

impl ScalarData {
    /// Grid storage of `values` (x fastest), `value · slope + inter` applied in f32 when
    /// `scale` is given and not the identity (then stored as f32): the one conversion of
    /// file voxels and arrays alike, in a single pass.
    pub fn from_values<T: Voxel>(
        values: impl ExactSizeIterator<Item = T>,
        scale: Option<(f32, f32)>,
    ) -> ScalarData {
        match scale.filter(|&s| s != (1.0, 0.0)) {
            Some(s) => ScalarData::F32(values.map(|v| rescaled(v, s)).collect()),
            None => T::wrap(values.map(Voxel::stored).collect()),
        }
    }
}

/// A regular 3-D grid of scalar voxels with physical spacing (anisotropic is normal).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Voxel counts along x, y, z.
    pub dims: [usize; 3],
    /// Distance between neighbouring voxel centres along x, y, z (world units, e.g. mm).
    pub spacing: Vec3,
    /// World position of voxel (0, 0, 0).
    pub origin: Vec3,
    /// World directions of the index axes (columns, orthonormal; see [`crate::VolumeInfo`]).
    pub direction: Mat3,
    /// The voxels.
    pub data: ScalarData,
}

impl Grid {
    /// A grid from parts, checking that the sizes agree and the spacing is usable.
    pub fn new(
        dims: [usize; 3],
        spacing: Vec3,
        origin: Vec3,
        data: ScalarData,
        path: &Path,
    ) -> Result<Grid, VolumeError> {
        if dims.contains(&0) {
            return Err(VolumeError::format(
                path,
                format!("empty volume: dimensions {dims:?}"),
            ));
        }
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|v| v.checked_mul(dims[2]))
            .ok_or_else(|| VolumeError::format(path, format!("dimensions {dims:?} overflow")))?;
        if n != data.len() {
            return Err(VolumeError::format(
                path,
                format!(
                    "dimensions {dims:?} need {n} voxels, data has {}",
                    data.len()
                ),
            ));
        }
        if !(spacing.is_finite() && spacing.min_element() > 0.0) {
            return Err(VolumeError::format(
                path,
                format!("voxel spacing must be positive and finite, got {spacing:?}"),
            ));
        }
        if !origin.is_finite() {
            return Err(VolumeError::format(
                path,
                format!("origin {origin:?} is not finite"),
            ));
        }
        Ok(Grid {
            dims,
            spacing,
            origin,
            direction: Mat3::IDENTITY,
            data,
        })
    }

    /// The same voxels with their index axes pointing along `direction`'s columns;
    /// refused unless `direction` is orthonormal (a sheared grid cannot be traced in its
    /// own frame).
    pub fn with_direction(mut self, direction: Mat3, path: &Path) -> Result<Grid, VolumeError> {
        self.direction = crate::frame::check_direction(direction, path)?;
        Ok(self)
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the grid holds no voxel (never, for a grid built by [`Grid::new`]).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Flat index of voxel `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Voxel `(i, j, k)` as a float.
    #[inline]
    pub fn value(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data.get(self.index(i, j, k))
    }

    /// The box from the first voxel centre to the last (see [`VolumeInfo::bounds`]).
    pub fn bounds(&self) -> Aabb {
        crate::SliceSource::info(self).bounds()
    }

    /// Grid-frame point (`origin + index × spacing`) → continuous voxel index.
    #[inline]
    pub fn to_index(&self, p: Vec3) -> Vec3 {
        (p - self.origin) / self.spacing
    }

    /// Continuous voxel index → grid-frame point (the world point when the grid is
    /// axis-aligned; [`crate::VolumeInfo::index_to_world`] turns it otherwise).
    #[inline]
    pub fn to_world(&self, idx: Vec3) -> Vec3 {
        self.origin + idx * self.spacing
    }

    /// Smallest and largest voxel value (NaN voxels ignored).
    pub fn value_range(&self) -> (f32, f32) {
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for i in 0..self.len() {
            let v = self.data.get(i);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        if lo > hi {
            (0.0, 0.0)
        } else {
            (lo, hi)
        }
    }

    /// All voxels as floats (non-finite values become 0 so they can never poison a ray).
    pub fn to_f32(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.len());
        self.data.extend_f32(0..self.len(), &mut out);
        for v in &mut out {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
        out
    }
}
