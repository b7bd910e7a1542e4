//! Reconstruction from the resident window: nearest, trilinear and cubic B-spline values,
//! the cell of a position, and gradients (central differences, Sobel, the B-spline's
//! derivative).

use super::*;

/// Cubic B-spline weights of the four voxels `i − 1 ..= i + 2` at fraction `f`.
#[inline(always)]
fn bspline(f: f32) -> [f32; 4] {
    let g = 1.0 - f;
    let f2 = f * f;
    let f3 = f2 * f;
    [
        g * g * g * (1.0 / 6.0),
        (3.0 * f3 - 6.0 * f2 + 4.0) * (1.0 / 6.0),
        (-3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0) * (1.0 / 6.0),
        f3 * (1.0 / 6.0),
    ]
}

/// Derivatives of the B-spline weights with respect to `f`.
#[inline(always)]
fn bspline_d(f: f32) -> [f32; 4] {
    let g = 1.0 - f;
    [
        -0.5 * g * g,
        1.5 * f * f - 2.0 * f,
        -1.5 * f * f + f + 0.5,
        0.5 * f * f,
    ]
}

/// The four clamped voxel indices `i − 1 ..= i + 2` and the fraction of `x` along an
/// axis of `n` voxels.
#[inline(always)]
fn stencil(x: f32, n: usize) -> ([usize; 4], f32) {
    if n < 2 {
        return ([0; 4], 0.0);
    }
    let x = x.clamp(0.0, (n - 1) as f32);
    let i = (x as i32 as usize).min(n - 2);
    let c = |k: isize| (i as isize + k).clamp(0, n as isize - 1) as usize;
    ([c(-1), c(0), c(1), c(2)], x - i as f32)
}

impl PreparedVolume {
    /// Trilinear reconstruction of `data` (a window's slices from `z0`) at `q`.
    #[inline(always)]
    pub fn trilinear(&self, data: &[f32], z0: usize, q: Vec3) -> f32 {
        let [nx, ny, _] = self.info.dims;
        let [ax, ay, az] = self.axes;
        let (x0, x1, fx) = ax.at(q.x);
        let (y0, y1, fy) = ay.at(q.y);
        let (z0a, z1a, fz) = az.at(q.z);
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

    /// Trilinear value and central-difference gradient (per voxel step) at `q` from a
    /// block's [`Packed`] voxels: the same numbers as [`Self::trilinear`] and
    /// [`Self::gradient`] with [`Gradient::Central`].
    #[inline(always)]
    pub fn value_gradient(&self, p: &Packed, q: Vec3) -> (f32, Vec3) {
        let r = self.blend(p, q.into());
        (r.x, (Vec3A::new(r.y, r.z, r.w) * 0.5).into())
    }

    /// The nearest voxel's value of `data` at `q`.
    #[inline]
    pub fn nearest(&self, data: &[f32], z0: usize, q: Vec3) -> f32 {
        let [nx, ny, nz] = self.info.dims;
        let c = |x: f32, n: usize| (x + 0.5).floor().clamp(0.0, (n - 1) as f32) as i32 as usize;
        data[c(q.x, nx) + nx * (c(q.y, ny) + ny * (c(q.z, nz) - z0))]
    }

    /// Cubic B-spline reconstruction of `data` at `q`, and with `deriv` its gradient per
    /// voxel step (the analytic derivative of the same spline).
    #[inline]
    pub fn cubic(&self, data: &[f32], z0: usize, q: Vec3, deriv: bool) -> (f32, Vec3) {
        let [nx, ny, nz] = self.info.dims;
        let (ix, fx) = stencil(q.x, nx);
        let (iy, fy) = stencil(q.y, ny);
        let (iz, fz) = stencil(q.z, nz);
        debug_assert!(iz[0] >= z0, "stencil below the resident window");
        let (wx, wy, wz) = (bspline(fx), bspline(fy), bspline(fz));
        let (dx, dy, dz) = if deriv {
            (bspline_d(fx), bspline_d(fy), bspline_d(fz))
        } else {
            ([0.0; 4], [0.0; 4], [0.0; 4])
        };
        let (mut v, mut g) = (0.0f32, Vec3::ZERO);
        for c in 0..4 {
            let mut vz = 0.0f32;
            let mut gz = Vec3::ZERO;
            for b in 0..4 {
                let r = (iy[b] + ny * (iz[c] - z0)) * nx;
                let row = [
                    data[r + ix[0]],
                    data[r + ix[1]],
                    data[r + ix[2]],
                    data[r + ix[3]],
                ];
                let vx = row[0] * wx[0] + row[1] * wx[1] + row[2] * wx[2] + row[3] * wx[3];
                vz += vx * wy[b];
                if deriv {
                    let gx = row[0] * dx[0] + row[1] * dx[1] + row[2] * dx[2] + row[3] * dx[3];
                    gz += Vec3::new(gx * wy[b], vx * dy[b], vx * wy[b]);
                }
            }
            v += vz * wz[c];
            if deriv {
                g += Vec3::new(gz.x * wz[c], gz.y * wz[c], gz.z * dz[c]);
            }
        }
        (v, g)
    }

    /// The reconstructed scalar value at `q`.
    #[inline]
    pub fn value(&self, w: &Window, q: Vec3) -> f32 {
        match self.interp {
            Interpolation::Nearest => self.nearest(&w.data, w.z0, q),
            Interpolation::Trilinear => self.trilinear(&w.data, w.z0, q),
            Interpolation::Cubic => self.cubic(&w.data, w.z0, q, false).0,
        }
    }

    /// The classification cell at `q`, where the reconstructed value is `v`: the label
    /// volume's nearest label when there is one, else the value's cell.
    #[inline]
    pub fn cell_at(&self, w: &Window, q: Vec3, v: f32) -> u32 {
        match &w.labels {
            Some(l) => self.class.cell(self.nearest(l, w.z0, q)),
            None => self.class.cell(v),
        }
    }

    /// Gradient of the scalar field at `q` per voxel step along each axis, by the chosen
    /// estimator. Index space, so that "flat" means the same at every world scale; the
    /// world-space direction is this times `inv_spacing`.
    #[inline]
    pub fn gradient(&self, w: &Window, q: Vec3, kind: Gradient) -> Vec3 {
        match kind {
            Gradient::Central => self.central(w, q),
            Gradient::Sobel => self.sobel(w, q),
            Gradient::Cubic => self.cubic(&w.data, w.z0, q, true).1,
        }
    }

    /// The 3-D Sobel operator at voxel `(x, y, z)` (clamped at the volume's faces),
    /// normalised to value change per voxel.
    #[inline]
    fn sobel_at(&self, data: &[f32], z0: usize, x: usize, y: usize, z: usize) -> Vec3 {
        let [nx, ny, nz] = self.info.dims;
        let c = |i: usize, k: isize, n: usize| (i as isize + k).clamp(0, n as isize - 1) as usize;
        // Smoothing weights 1, 2, 1 across, derivative −1, 0, 1 along; sum of |weights|
        // per side is 16, so dividing by 32 gives the change per voxel.
        const S: [f32; 3] = [1.0, 2.0, 1.0];
        let mut g = Vec3::ZERO;
        for (kz, sz) in S.iter().enumerate() {
            let zz = c(z, kz as isize - 1, nz) - z0;
            for (ky, sy) in S.iter().enumerate() {
                let yy = c(y, ky as isize - 1, ny);
                let r = (yy + ny * zz) * nx;
                let (a, m, b) = (data[r + c(x, -1, nx)], data[r + x], data[r + c(x, 1, nx)]);
                let dz = (kz as f32 - 1.0) * sy;
                let dy = (ky as f32 - 1.0) * sz;
                g.x += (b - a) * sy * sz;
                let sum = a + 2.0 * m + b;
                g.y += dy * sum;
                g.z += dz * sum;
            }
        }
        g / 32.0
    }

    /// Sobel gradients at the eight voxels around `q`, blended trilinearly.
    #[inline]
    fn sobel(&self, w: &Window, q: Vec3) -> Vec3 {
        let [ax, ay, az] = self.axes;
        let (x0, x1, fx) = ax.at(q.x);
        let (y0, y1, fy) = ay.at(q.y);
        let (zl, zh, fz) = az.at(q.z);
        let g = |x, y, z| self.sobel_at(&w.data, w.z0, x, y, z);
        let lx = |y, z| {
            let a = g(x0, y, z);
            a + (g(x1, y, z) - a) * fx
        };
        let ly = |z| {
            let a = lx(y0, z);
            a + (lx(y1, z) - a) * fy
        };
        let a = ly(zl);
        a + (ly(zh) - a) * fz
    }

    /// Central differences of the reconstruction, one voxel either side (of a cubic
    /// reconstruction: its derivative).
    #[inline]
    fn central(&self, w: &Window, q: Vec3) -> Vec3 {
        if self.interp == Interpolation::Cubic {
            // Differences of the spline a voxel either side would reach beyond the
            // resident window; its own derivative needs only the stencil.
            return self.cubic(&w.data, w.z0, q, true).1;
        }
        self.central_trilinear(&w.data, w.z0, q)
    }

    /// Central differences of the trilinear reconstruction at `q`: since trilinear
    /// interpolation is linear in the voxels, `f(q + eₓ) − f(q − eₓ)` is the trilinear
    /// blend, with `q`'s own weights, of the voxels' central differences; so the gradient
    /// needs the 8 voxels around `q` and the 24 beyond their faces (32 reads, not 48).
    /// Differences at the volume's faces are one-sided.
    #[inline]
    fn central_trilinear(&self, data: &[f32], z0: usize, q: Vec3) -> Vec3 {
        let [nx, ny, nz] = self.info.dims;
        let [ax, ay, az] = self.axes;
        let (x0, x1, fx) = ax.at(q.x);
        let (y0, y1, fy) = ay.at(q.y);
        let (za, zb, fz) = az.at(q.z);
        let (xm, xp) = (x0.saturating_sub(1), (x1 + 1).min(nx - 1));
        let (ym, yp) = (y0.saturating_sub(1), (y1 + 1).min(ny - 1));
        let (zm, zp) = (za.saturating_sub(1).max(z0), (zb + 1).min(nz - 1));
        let at = |x: usize, y: usize, z: usize| data[x + nx * (y + ny * (z - z0))];
        // The 8 voxels around q: c[z][y][x].
        let c = [
            [
                [at(x0, y0, za), at(x1, y0, za)],
                [at(x0, y1, za), at(x1, y1, za)],
            ],
            [
                [at(x0, y0, zb), at(x1, y0, zb)],
                [at(x0, y1, zb), at(x1, y1, zb)],
            ],
        ];
        let lerp = |a: f32, b: f32, f: f32| a + (b - a) * f;
        // Blend 8 corner values d[z][y][x] with q's weights.
        let blend = |d: [[[f32; 2]; 2]; 2]| {
            let y0v = lerp(
                lerp(d[0][0][0], d[0][0][1], fx),
                lerp(d[0][1][0], d[0][1][1], fx),
                fy,
            );
            let y1v = lerp(
                lerp(d[1][0][0], d[1][0][1], fx),
                lerp(d[1][1][0], d[1][1][1], fx),
                fy,
            );
            lerp(y0v, y1v, fz)
        };
        let zs = [za, zb];
        let ys = [y0, y1];
        let mut dx = [[[0.0; 2]; 2]; 2];
        let mut dy = [[[0.0; 2]; 2]; 2];
        let mut dz = [[[0.0; 2]; 2]; 2];
        for k in 0..2 {
            for j in 0..2 {
                // Along x: corner x0 differs x1 − (x0 − 1), corner x1 differs (x1 + 1) − x0.
                dx[k][j][0] = c[k][j][1] - at(xm, ys[j], zs[k]);
                dx[k][j][1] = at(xp, ys[j], zs[k]) - c[k][j][0];
            }
        }
        let xs = [x0, x1];
        for k in 0..2 {
            for i in 0..2 {
                dy[k][0][i] = c[k][1][i] - at(xs[i], ym, zs[k]);
                dy[k][1][i] = at(xs[i], yp, zs[k]) - c[k][0][i];
            }
        }
        for j in 0..2 {
            for i in 0..2 {
                dz[0][j][i] = c[1][j][i] - at(xs[i], ys[j], zm);
                dz[1][j][i] = at(xs[i], ys[j], zp) - c[0][j][i];
            }
        }
        Vec3::new(blend(dx), blend(dy), blend(dz)) * 0.5
    }

    /// True when the label volume, not the scalar, decides the material (boundaries
    /// between samples then sit at the midpoint).
    #[inline]
    pub fn midpoint_boundaries(&self) -> bool {
        self.has_labels || self.interp == Interpolation::Nearest || self.class.is_labels()
    }
}
