//! Image-quality settings (paper §3.2–3.5): anti-aliasing, shadows, depth cueing,
//! interleaved scanning, logo inserts, gradients and boundary emphasis. Every one is
//! opt-in: the defaults cost nothing (DESIGN §2 "effects are opt-in").

use brewster_math::Vec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// How the samples along a ray make the pixel: composited front to back (the default,
/// emission and absorption), or projected — the largest, smallest or mean value along
/// the ray, shown through the classification's colour and opacity of that value (MIP,
/// MinIP and average-intensity projections, as radiology viewers have them). Opaque
/// geometry in front of the volume still hides it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Blend {
    /// Emission and absorption, front to back.
    #[default]
    Composite,
    /// Maximum intensity projection.
    Maximum,
    /// Minimum intensity projection.
    Minimum,
    /// Mean intensity along the ray (a simulated radiograph).
    Average,
}

brewster_math::names!(Blend, "blend mode", [
    Blend::Composite => "composite",
    Blend::Maximum => "mip",
    Blend::Minimum => "minip",
    Blend::Average => "average",
]);

/// How many rays a pixel gets and where in the pixel they start (paper §3.4: "jittered
/// ray-casting, adaptive oversampling and a discrete subsampling method"). Every method
/// is deterministic: sample positions depend only on pixel, sample index and seed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Antialias {
    /// One ray through the pixel centre.
    #[default]
    None,
    /// Stratified Monte Carlo: `samples` rays, one per cell of a near-square grid of
    /// strata, each at a hashed position inside its stratum.
    Jittered {
        /// Rays per pixel.
        samples: u32,
    },
    /// A centre ray per pixel; where a pixel differs from a neighbour by more than
    /// `threshold` (largest channel of colour or coverage), a 2×2 grid, then 4×4, … up to
    /// `levels` subdivisions, each only where the previous level's rays still differ.
    Adaptive {
        /// Largest allowed difference before subdividing.
        threshold: f32,
        /// Subdivision levels (1: up to 2×2 rays, 2: up to 4×4, …).
        levels: u32,
    },
    /// A fixed `n × n` grid of rays per pixel, averaged (a box filter).
    Subsample {
        /// Rays per side.
        n: u32,
    },
}

/// The anti-aliasing method by name, without its parameters: the word flags and scripts
/// use (`--antialias jittered:16`, `#{ method: "jittered", samples: 16 }`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AntialiasMethod {
    /// [`Antialias::None`].
    None,
    /// [`Antialias::Jittered`].
    Jittered,
    /// [`Antialias::Adaptive`].
    Adaptive,
    /// [`Antialias::Subsample`].
    Subsample,
}

brewster_math::names!(AntialiasMethod, "anti-aliasing method", [
    AntialiasMethod::None => "none",
    AntialiasMethod::Jittered => "jittered",
    AntialiasMethod::Adaptive => "adaptive",
    AntialiasMethod::Subsample => "subsample",
]);

impl Antialias {
    /// The method, without its parameters.
    pub fn method(&self) -> AntialiasMethod {
        match self {
            Antialias::None => AntialiasMethod::None,
            Antialias::Jittered { .. } => AntialiasMethod::Jittered,
            Antialias::Adaptive { .. } => AntialiasMethod::Adaptive,
            Antialias::Subsample { .. } => AntialiasMethod::Subsample,
        }
    }

    /// The most rays any pixel may get.
    pub fn max_rays(&self) -> u32 {
        match *self {
            Antialias::None => 1,
            Antialias::Jittered { samples } => samples,
            Antialias::Adaptive { levels, .. } => {
                1 + (1..=levels).map(|l| 1u32 << (2 * l)).sum::<u32>()
            }
            Antialias::Subsample { n } => n * n,
        }
    }
}

/// How shadows of shadow-casting lights are found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ShadowMethod {
    /// Deep shadow maps built by Shadow_Calculation before the scan: the transmittance
    /// towards the light through volume and geometry, per texel at `depth_bins` depths.
    #[default]
    Map,
    /// An exact shadow ray per shaded point (the reference; needs the whole volume).
    Rays,
}

brewster_math::names!(ShadowMethod, "shadow method", [
    ShadowMethod::Map => "map",
    ShadowMethod::Rays => "rays",
]);

/// Shadow settings, used by lights with `shadows: true`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShadowSettings {
    /// Maps or exact rays.
    pub method: ShadowMethod,
    /// Map texels per side.
    pub resolution: u32,
    /// Transmittance samples along each texel's ray. Fine by default (1024): a dense
    /// surface's fall-off must lie within a bin or shading shows bands a bin apart;
    /// compression keeps only the knots the function needs, so fine bins cost little.
    pub depth_bins: u32,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings {
            method: ShadowMethod::Map,
            resolution: 256,
            depth_bins: 1024,
        }
    }
}

/// Depth cueing: brightness falls linearly from 1 at `near` to `min` at `far` (distance
/// along the ray), a monocular depth cue (paper §5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepthCue {
    /// Distance where dimming starts.
    pub near: f32,
    /// Distance where it reaches `min`.
    pub far: f32,
    /// Brightness factor from `far` on, in `[0, 1]`.
    pub min: f32,
}

impl DepthCue {
    /// The brightness factor at distance `t`.
    #[inline]
    pub fn factor(&self, t: f32) -> f32 {
        let u = ((t - self.near) / (self.far - self.near)).clamp(0.0, 1.0);
        1.0 + (self.min - 1.0) * u
    }
}

/// Interleaved scanning with interpolation (a preview mode, paper §3.1): only pixels on
/// a lattice of spacing `every` are traced; a lattice cell whose corners differ by more
/// than `threshold` is traced in full, the others are interpolated bilinearly.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interleave {
    /// Lattice spacing in pixels (≥ 2).
    pub every: u32,
    /// Largest corner difference that is still interpolated (∞: interpolate everything).
    pub threshold: f32,
}

/// An image in linear RGBA, row by row from the top (a logo insert or a texture).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Picture {
    /// Where it came from (for messages).
    pub name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGBA texels (straight alpha).
    pub texels: Vec<[f32; 4]>,
}

impl Picture {
    /// The texel at integer coordinates, clamped to the picture.
    #[inline]
    pub fn texel(&self, x: i64, y: i64) -> [f32; 4] {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        self.texels[y * self.width as usize + x]
    }

    /// Bilinear lookup at texture coordinates `(u, v)` in `[0, 1]`, repeating outside,
    /// `v = 0` at the bottom (the OBJ convention).
    pub fn sample(&self, u: f32, v: f32) -> [f32; 4] {
        let fx = (u - u.floor()) * self.width as f32 - 0.5;
        let fy = (1.0 - (v - v.floor())) * self.height as f32 - 0.5;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        let wrap = |i: i64, n: u32| i.rem_euclid(n as i64);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let t = |x: i64, y: i64| self.texel(wrap(x, self.width), wrap(y, self.height));
        let (a, b, c, d) = (t(x0, y0), t(x0 + 1, y0), t(x0, y0 + 1), t(x0 + 1, y0 + 1));
        let mut out = [0.0; 4];
        for i in 0..4 {
            let top = a[i] + (b[i] - a[i]) * ax;
            let bot = c[i] + (d[i] - c[i]) * ax;
            out[i] = top + (bot - top) * ay;
        }
        out
    }
}

/// An opaque logo insert: a picture composited over the finished image at `(x, y)` (its
/// top-left pixel). Pixels under fully opaque texels are never traced (Z_Buffer_Irrelevant).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Logo {
    /// The picture.
    pub picture: Arc<Picture>,
    /// Column of its left edge.
    pub x: i32,
    /// Row of its top edge.
    pub y: i32,
}

/// How volume gradients (shading normals) are estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Gradient {
    /// Central differences of the reconstruction, one voxel either side.
    #[default]
    Central,
    /// The 3×3×3 Sobel operator at the eight surrounding voxels, interpolated
    /// trilinearly (smoother on noisy data).
    Sobel,
    /// The analytic derivative of the cubic B-spline reconstruction.
    Cubic,
}

brewster_math::names!(Gradient, "gradient", [
    Gradient::Central => "central",
    Gradient::Sobel => "sobel",
    Gradient::Cubic => "cubic",
]);

/// Levoy's boundary emphasis: a sample's opacity is scaled by
/// `1 − strength + strength · min(1, |∇f| / reference)`, so homogeneous interiors fade
/// and boundaries between tissues stand out where thresholds alone cannot separate them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoundaryEmphasis {
    /// How much of the opacity depends on the gradient, in `[0, 1]`.
    pub strength: f32,
    /// Gradient magnitude (value change per voxel) that keeps the full opacity.
    pub reference: f32,
}

impl BoundaryEmphasis {
    /// The opacity factor for a gradient magnitude per voxel.
    #[inline]
    pub fn factor(&self, g: f32) -> f32 {
        1.0 - self.strength + self.strength * (g / self.reference).min(1.0)
    }
}

/// A surface texture (multiplies the material colour).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Texture {
    /// A procedural checkerboard over the surface's `(u, v)`: `scale` squares per unit,
    /// alternating the material colour and `color`.
    Checker {
        /// Squares per unit of `u` and `v`.
        scale: f32,
        /// The second colour (linear RGB).
        color: Vec3,
    },
    /// An image mapped by the surface's `(u, v)` (meshes: their vertex UVs).
    Image(Arc<Picture>),
}

impl Texture {
    /// The colour at `(u, v)` for a material of colour `base`.
    #[inline]
    pub fn color(&self, base: Vec3, u: f32, v: f32) -> Vec3 {
        match self {
            Texture::Checker { scale, color } => {
                let (a, b) = ((u * scale).floor() as i64, (v * scale).floor() as i64);
                if (a + b).rem_euclid(2) == 0 {
                    base
                } else {
                    *color
                }
            }
            Texture::Image(p) => {
                let t = p.sample(u, v);
                base * Vec3::new(t[0], t[1], t[2])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_cue_and_emphasis_factors() {
        let d = DepthCue {
            near: 10.0,
            far: 20.0,
            min: 0.25,
        };
        assert_eq!(d.factor(5.0), 1.0);
        assert_eq!(d.factor(15.0), 0.625);
        assert_eq!(d.factor(50.0), 0.25);
        let b = BoundaryEmphasis {
            strength: 0.8,
            reference: 10.0,
        };
        assert!((b.factor(0.0) - 0.2).abs() < 1e-6);
        assert!((b.factor(5.0) - 0.6).abs() < 1e-6);
        assert_eq!(b.factor(100.0), 1.0);
    }

    #[test]
    fn checker_alternates_and_picture_repeats() {
        let t = Texture::Checker {
            scale: 2.0,
            color: Vec3::ZERO,
        };
        assert_eq!(t.color(Vec3::ONE, 0.1, 0.1), Vec3::ONE);
        assert_eq!(t.color(Vec3::ONE, 0.6, 0.1), Vec3::ZERO);
        assert_eq!(t.color(Vec3::ONE, -0.1, 0.1), Vec3::ZERO);
        let p = Picture {
            name: "p".into(),
            width: 2,
            height: 1,
            texels: vec![[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0]],
        };
        // Texel centres at u = 0.25 and 0.75.
        assert_eq!(p.sample(0.25, 0.5), [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(p.sample(1.75, 0.5), [0.0, 1.0, 0.0, 1.0]);
        let mid = p.sample(0.5, 0.5);
        assert!((mid[0] - 0.5).abs() < 1e-6 && (mid[1] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn adaptive_ray_budget() {
        assert_eq!(
            Antialias::Adaptive {
                threshold: 0.1,
                levels: 2
            }
            .max_rays(),
            1 + 4 + 16
        );
        assert_eq!(Antialias::Subsample { n: 3 }.max_rays(), 9);
    }
}
