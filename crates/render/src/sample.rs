//! Point queries on the resident window of the volume: reconstruction (nearest,
//! trilinear), the cell of a position, and gradients by central differences. Index-space
//! z is absolute; the window holds slices `z0 ..= z1`, and a query must stay within it
//! (a block's samples with their gradients need one slice beyond each end).

use crate::blocks::Window;
use crate::prepare::PreparedVolume;
use brewster_math::Vec3;
use brewster_scene::Interpolation;

/// Lower index, upper index and fraction along one axis of `n` voxels (clamped).
#[inline]
fn axis(x: f32, n: usize) -> (usize, usize, f32) {
    if n < 2 {
        return (0, 0, 0.0);
    }
    let x = x.clamp(0.0, (n - 1) as f32);
    let i = (x as usize).min(n - 2);
    (i, i + 1, x - i as f32)
}

impl PreparedVolume {
    /// Trilinear reconstruction of `data` (a window's slices from `z0`) at `q`.
    #[inline(always)]
    pub fn trilinear(&self, data: &[f32], z0: usize, q: Vec3) -> f32 {
        let [nx, ny, nz] = self.info.dims;
        let (x0, x1, fx) = axis(q.x, nx);
        let (y0, y1, fy) = axis(q.y, ny);
        let (z0a, z1a, fz) = axis(q.z, nz);
        debug_assert!(z0a >= z0, "sample below the resident window");
        let row = |y: usize, z: usize| (y + ny * (z - z0)) * nx;
        let (r00, r10, r01, r11) = (row(y0, z0a), row(y1, z0a), row(y0, z1a), row(y1, z1a));
        let l = |r: usize| {
            let a = data[r + x0];
            a + (data[r + x1] - a) * fx
        };
        let c00 = l(r00);
        let c10 = l(r10);
        let c01 = l(r01);
        let c11 = l(r11);
        let c0 = c00 + (c10 - c00) * fy;
        let c1 = c01 + (c11 - c01) * fy;
        c0 + (c1 - c0) * fz
    }

    /// The nearest voxel's value of `data` at `q`.
    #[inline]
    pub fn nearest(&self, data: &[f32], z0: usize, q: Vec3) -> f32 {
        let [nx, ny, nz] = self.info.dims;
        let c = |x: f32, n: usize| (x + 0.5).floor().clamp(0.0, (n - 1) as f32) as usize;
        data[c(q.x, nx) + nx * (c(q.y, ny) + ny * (c(q.z, nz) - z0))]
    }

    /// The reconstructed scalar value at `q`.
    #[inline]
    pub fn value(&self, w: &Window, q: Vec3) -> f32 {
        match self.interp {
            Interpolation::Nearest => self.nearest(&w.data, w.z0, q),
            Interpolation::Trilinear => self.trilinear(&w.data, w.z0, q),
        }
    }

    /// The scalar value and classification cell at `q`.
    #[inline]
    pub fn value_and_cell(&self, w: &Window, q: Vec3) -> (f32, u32) {
        let v = self.value(w, q);
        let c = match &w.labels {
            Some(l) => self.class.cell(self.nearest(l, w.z0, q)),
            None => self.class.cell(v),
        };
        (v, c)
    }

    /// Gradient of the scalar field at `q` per voxel step along each axis (central
    /// differences of the trilinear reconstruction, one voxel either side). Index space,
    /// so that "flat" means the same at every world scale; the world-space direction is
    /// this times `inv_spacing`.
    #[inline]
    pub fn gradient(&self, w: &Window, q: Vec3) -> Vec3 {
        let (d, z0) = (&w.data[..], w.z0);
        let gx = self.trilinear(d, z0, q + Vec3::X) - self.trilinear(d, z0, q - Vec3::X);
        let gy = self.trilinear(d, z0, q + Vec3::Y) - self.trilinear(d, z0, q - Vec3::Y);
        let gz = self.trilinear(d, z0, q + Vec3::Z) - self.trilinear(d, z0, q - Vec3::Z);
        Vec3::new(gx, gy, gz) * 0.5
    }

    /// True when the label volume, not the scalar, decides the material (boundaries
    /// between samples then sit at the midpoint).
    #[inline]
    pub fn midpoint_boundaries(&self) -> bool {
        self.has_labels || self.interp == Interpolation::Nearest || self.class.is_labels()
    }
}
