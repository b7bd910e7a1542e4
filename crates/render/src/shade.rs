//! Shading models: unlit emission and Phong, for volume samples (two-sided, normals from
//! gradients) and surfaces (normals facing the viewer). A light's direct part is scaled
//! by its visibility (shadows, from Shadow_Calculation's maps or exact rays).

use crate::prepare::{LightDir, MaterialInfo, PreparedLight};
use brewster_math::Vec3;

/// Gradient magnitudes below this (per world unit) give no usable normal.
const MIN_GRADIENT: f32 = 1e-6;

/// The colour a material of albedo `base` emits at world point `p` with unit normal `n`
/// (if any), seen along `-view_dir`. `two_sided` lights both faces (volume samples).
/// `visibility(light, towards_light)` is the fraction of the light reaching `p`; it is
/// asked only where the light would contribute.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn shade(
    m: &MaterialInfo,
    base: Vec3,
    n: Option<Vec3>,
    view_dir: Vec3,
    p: Vec3,
    lights: &[PreparedLight],
    two_sided: bool,
    visibility: impl Fn(&PreparedLight, Vec3) -> f32,
) -> Vec3 {
    if !m.phong {
        return base;
    }
    let to_eye = -view_dir;
    let mut c = base * m.ambient;
    for l in lights {
        let ldir = l.towards(p, to_eye);
        let mut direct = Vec3::ZERO;
        match n {
            Some(n) => {
                let ndl = n.dot(ldir);
                let ndl = if two_sided { ndl.abs() } else { ndl.max(0.0) };
                if ndl <= 0.0 {
                    continue;
                }
                direct += base * l.color * (m.diffuse * ndl);
                if m.specular > 0.0 {
                    let h = match l.dir {
                        // The half vector of a headlight is the view direction itself.
                        LightDir::Head => to_eye,
                        _ => (ldir + to_eye).normalize_or_zero(),
                    };
                    let ndh = n.dot(h);
                    let ndh = if two_sided { ndh.abs() } else { ndh.max(0.0) };
                    direct += l.color * (m.specular * m.highlight(ndh));
                }
            }
            None => direct += base * l.color * m.diffuse,
        }
        if l.casts_shadows() {
            direct *= visibility(l, ldir);
        }
        c += direct;
    }
    c
}

impl MaterialInfo {
    /// The specular highlight `x^shininess` for `x` in [0, 1]: by repeated
    /// multiplication when the exponent is a whole number (the usual case, and several
    /// times cheaper than `powf`).
    #[inline]
    pub fn highlight(&self, x: f32) -> f32 {
        match self.whole_shininess {
            Some(n) => x.powi(n),
            None => x.powf(self.shininess),
        }
    }
}

impl PreparedLight {
    /// The unit direction from `p` towards the light (`to_eye` for a headlight).
    #[inline]
    pub fn towards(&self, p: Vec3, to_eye: Vec3) -> Vec3 {
        match self.dir {
            LightDir::Fixed(d) => d,
            LightDir::Point(pos) => (pos - p).try_normalize().unwrap_or(to_eye),
            LightDir::Head => to_eye,
        }
    }
}

/// A unit normal from an index-space gradient (value change per voxel step) and the
/// volume's `normal_scale` (inverse spacing over its largest component), or `None`
/// where the field is flat. Flatness is judged per voxel, so the same data is lit the
/// same at every world scale; the scale is at most 1, so nothing overflows.
#[inline]
pub(crate) fn normal_from_gradient(g: Vec3, normal_scale: Vec3) -> Option<Vec3> {
    let g2 = g.length_squared();
    if !(g2 > MIN_GRADIENT * MIN_GRADIENT && g2.is_finite()) {
        return None;
    }
    let world = g * normal_scale;
    let inv = world.length_squared().sqrt().recip();
    (inv.is_finite() && inv > 0.0).then(|| world * -inv)
}
