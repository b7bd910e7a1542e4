//! The procedural head phantom of the embedded demo: skin, skull and brain as scalar
//! layers whose values increase inwards (air 0 < skin 80 < bone 160 < brain 230), so the
//! trilinear transition between neighbouring tissues never passes through a third one.
//! Between skull and brain lies a thin dark CSF gap (value 0), as in a T1 image.

use crate::{Grid, ScalarData};
use brewster_math::Vec3;

/// Value of soft tissue (scalp, face, neck).
pub const SKIN: f32 = 80.0;
/// Value of bone.
pub const BONE: f32 = 160.0;
/// Value of brain (gyri shape its surface).
pub const BRAIN: f32 = 230.0;
/// Suggested class edges: skin `[40, 120)`, bone `[120, 195)`, brain `[195, 256)`.
pub const EDGES: [f32; 4] = [40.0, 120.0, 195.0, 256.0];

/// Approximate signed distance to an ellipsoid (negative inside), after Quilez.
/// (Multiplied by the radii's reciprocals, which fold into constants where the radii are:
/// the phantom's generation was mostly its divisions.)
#[inline(always)]
fn ellipsoid(p: Vec3, c: Vec3, r: Vec3) -> f32 {
    let q = p - c;
    let k0 = (q * r.recip()).length();
    let k1 = (q * (r * r).recip()).length();
    if k1 == 0.0 {
        -r.min_element()
    } else {
        k0 * (k0 - 1.0) / k1
    }
}

/// Smooth minimum (union) with blend radius `k`.
#[inline(always)]
fn smin(a: f32, b: f32, k: f32) -> f32 {
    let h = (0.5 + (b - a) * (0.5 / k)).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// 0 outside, 1 inside, smooth over `w` either side of `d = 0` (d > 0 inside).
#[inline(always)]
fn inside(d: f32, w: f32) -> f32 {
    let t = ((d + w) * (0.5 / w)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// One of the skin's ellipsoids: centre, radii, and whether it is mirrored in x (a pair:
/// ears, brows).
struct Shape {
    c: Vec3,
    r: Vec3,
    mirrored: bool,
}

const fn shape(c: [f32; 3], r: [f32; 3], mirrored: bool) -> Shape {
    Shape {
        c: Vec3::from_array(c),
        r: Vec3::from_array(r),
        mirrored,
    }
}

const CRANIUM: Shape = shape([0.0, 5.0, 20.0], [72.0, 92.0, 80.0], false);
const FACE: Shape = shape([0.0, -22.0, -32.0], [56.0, 62.0, 58.0], false);
const CHIN: Shape = shape([0.0, -52.0, -72.0], [26.0, 20.0, 16.0], false);
const NOSE: Shape = shape([0.0, -82.0, -12.0], [9.0, 16.0, 22.0], false);
const TIP: Shape = shape([0.0, -95.0, -28.0], [10.0, 9.0, 8.0], false);
const EARS: Shape = shape([72.0, 8.0, -2.0], [8.0, 14.0, 24.0], true);
const BROW: Shape = shape([30.0, -74.0, 22.0], [24.0, 12.0, 8.0], true);
const LIPS: Shape = shape([0.0, -80.0, -52.0], [20.0, 8.0, 9.0], false);
/// The skin's ellipsoids.
const SHAPES: [&Shape; 8] = [&CRANIUM, &FACE, &CHIN, &NOSE, &TIP, &EARS, &BROW, &LIPS];
/// The neck: a vertical cylinder about `(0, NECK_Y)` of radius `NECK_R`, from
/// `z = −120` up to `z = 0`.
const NECK_Y: f32 = 18.0;
const NECK_R: f32 = 44.0;
/// The closed eyes' balls: spheres mirrored in x.
const EYE: Vec3 = Vec3::new(30.0, -70.0, 6.0);
const EYE_R: f32 = 12.0;
/// The blend radii of the skin's smooth unions, in order. Each union lies at most a
/// quarter of its radius below the smaller of its two sides.
const BLENDS: [f32; 9] = [14.0, 10.0, 16.0, 5.0, 4.0, 4.0, 6.0, 4.0, 3.0];

impl Shape {
    /// The shape's approximate signed distance at `p`.
    #[inline(always)]
    fn at(&self, p: Vec3) -> f32 {
        let p = if self.mirrored {
            Vec3::new(p.x.abs(), p.y, p.z)
        } else {
            p
        };
        ellipsoid(p, self.c, self.r)
    }
}

/// Signed distance to the skin (the outer head surface), mm, negative inside.
fn skin(p: Vec3) -> f32 {
    let neck_r = Vec3::new(p.x, p.y - NECK_Y, 0.0).length() - NECK_R;
    let neck = neck_r.max(p.z + 60.0 - 60.0).max(-(p.z + 120.0));
    let [k0, k1, k2, k3, k4, k5, k6, k7, k8] = BLENDS;
    let mut d = smin(CRANIUM.at(p), FACE.at(p), k0);
    d = smin(d, CHIN.at(p), k1);
    d = smin(d, neck, k2);
    d = smin(d, NOSE.at(p), k3);
    d = smin(d, TIP.at(p), k4);
    d = smin(d, EARS.at(p), k5);
    d = smin(d, BROW.at(p), k6);
    d = smin(d, LIPS.at(p), k7);
    // Closed eyes: the eyeballs bulge under the lids.
    let q = Vec3::new(p.x.abs(), p.y, p.z);
    let ball = (q - EYE).length() - EYE_R;
    smin(d, ball, k8)
}

/// The world x range of the row at height `y`, depth `z` outside which the phantom is
/// air ([`value`] is 0): a conservative hull of where any of the skin's parts comes
/// within reach. (The generation evaluated every part at every voxel, most of them in
/// the air around the head.) `None` when the whole row is air.
///
/// Why it holds: the skin is a chain of smooth unions, each at most a quarter of its
/// blend radius below the smaller side, so it is at least the smallest part less
/// `Σ k / 4` (16.5 mm). An ellipsoid's estimate `k0 (k0 − 1) / k1` (with `k0 = |q / r|`,
/// `k1 = |q / r²| ≤ k0 / r_min`) is at least `(k0 − 1) r_min`, so at least `reach` where
/// `k0 ≥ 1 + reach / r_min`; a sphere's distance and the neck's cylinder are exact bounds.
/// With every part at least `reach` = 16.5 + 2 + 1.5 mm away, the skin is at least 3.5
/// mm, beyond the 2 mm at which [`value`] returns air; the 1.5 mm and a widening of
/// the ranges by 0.5 mm are far more than rounding can take.
fn row_hull(y: f32, z: f32) -> Option<(f32, f32)> {
    let reach = BLENDS.iter().sum::<f32>() / 4.0 + 2.0 + 1.5;
    let mut hull: Option<(f32, f32)> = None;
    let mut add = |cx: f32, half: f32| {
        let (lo, hi) = (cx - half - 0.5, cx + half + 0.5);
        hull = Some(hull.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
    };
    for s in SHAPES {
        let k = 1.0 + reach / s.r.min_element();
        let (dy, dz) = ((y - s.c.y) / s.r.y, (z - s.c.z) / s.r.z);
        let rhs = k * k - dy * dy - dz * dz;
        if rhs > 0.0 {
            let half = s.r.x * rhs.sqrt();
            add(s.c.x, half);
            if s.mirrored {
                add(-s.c.x, half);
            }
        }
    }
    // The neck is at least its cylinder's distance and at least its caps'.
    if z + 60.0 - 60.0 < reach && -(z + 120.0) < reach {
        let rhs = (NECK_R + reach).powi(2) - (y - NECK_Y).powi(2);
        if rhs > 0.0 {
            add(0.0, rhs.sqrt());
        }
    }
    let rhs = (EYE_R + reach).powi(2) - (y - EYE.y).powi(2) - (z - EYE.z).powi(2);
    if rhs > 0.0 {
        add(EYE.x, rhs.sqrt());
        add(-EYE.x, rhs.sqrt());
    }
    hull
}

/// Depth below the inner cranium ellipsoid (mm, positive inside).
fn cranium_depth(p: Vec3) -> f32 {
    -ellipsoid(p, Vec3::new(0.0, 8.0, 22.0), Vec3::new(66.0, 86.0, 74.0))
}

/// Gyri: a smooth pattern in [-1, 1].
fn gyri(p: Vec3) -> f32 {
    let a = (p.x * 0.21 + (p.z * 0.13).sin() * 2.0).sin();
    let b = (p.y * 0.17 + (p.x * 0.11).sin() * 2.5).sin();
    let c = (p.z * 0.19 + (p.y * 0.09).sin() * 2.0).sin();
    (a + b + c) / 3.0
}

/// The phantom's value at world point `p` (mm, head centred at the origin, face −y,
/// top +z).
pub fn value(p: Vec3) -> f32 {
    let w = 1.2;
    let sd = skin(p);
    if sd >= 2.0 {
        // Outside the skin's smoothing band: air (exactly what the layers below give).
        return 0.0;
    }
    let mut v = SKIN * inside(-sd, 2.0);
    let depth = cranium_depth(p);
    if depth <= -w {
        // Outside the cranium: no bone, CSF or brain can reach here.
        return v;
    }
    // Skull: a shell of the cranium, above the cheekbones.
    let above = inside(p.z + 18.0 + 0.1 * p.y, 2.0);
    let bone = inside(depth, w) * inside(8.0 - depth, w) * above;
    v += (BONE - v) * bone;
    // CSF gap, then the brain with folded surface, split into hemispheres.
    let csf = inside(depth - 8.0, w) * above;
    v += (0.0 - v) * csf;
    let g = gyri(p);
    let fissure = (p.x.abs() - 1.2).min(10.0);
    let brain_d = (depth - 10.5 - 1.6 * (1.0 + g)).min(fissure + 0.5 * (depth - 20.0).max(0.0));
    let brain = inside(brain_d, w) * above;
    v += (BRAIN - v) * brain;
    v
}

/// Sample the phantom into a float grid of `dims` voxels `spacing` apart, centred on
/// the head (float storage: a u8 phantom shows quantisation rings on smooth surfaces).
pub fn head(dims: [usize; 3], spacing: f32) -> Grid {
    use rayon::prelude::*;
    let sp = Vec3::splat(spacing);
    let extent = Vec3::new(
        (dims[0] - 1) as f32,
        (dims[1] - 1) as f32,
        (dims[2] - 1) as f32,
    ) * sp;
    let origin = -extent * 0.5 + Vec3::new(0.0, -4.0, -10.0);
    let slice = dims[0] * dims[1];
    let mut data = vec![0.0f32; slice * dims[2]];
    data.par_chunks_mut(slice).enumerate().for_each(|(k, out)| {
        for j in 0..dims[1] {
            let row = origin + Vec3::new(0.0, j as f32, k as f32) * sp;
            // Outside the row's hull the phantom is air, which the buffer already holds.
            let Some((lo, hi)) = row_hull(row.y, row.z) else {
                continue;
            };
            for i in 0..dims[0] {
                let p = origin + Vec3::new(i as f32, j as f32, k as f32) * sp;
                if p.x >= lo && p.x <= hi {
                    out[i + dims[0] * j] = value(p).clamp(0.0, 255.0);
                }
            }
        }
    });
    Grid {
        dims,
        spacing: sp,
        origin,
        direction: brewster_math::Mat3::IDENTITY,
        data: ScalarData::F32(data),
    }
}

/// The demo's default phantom: 144 × 176 × 184 voxels of 1.25 mm (180 × 219 × 229 mm).
pub fn default_head() -> Grid {
    head([144, 176, 184], 1.25)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The phantom evaluated at every voxel, as before the rows' hulls.
    fn everywhere(dims: [usize; 3], spacing: f32) -> Vec<f32> {
        let g = head(dims, spacing);
        let sp = Vec3::splat(spacing);
        let mut out = vec![0.0f32; dims.iter().product()];
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let p = g.origin + Vec3::new(i as f32, j as f32, k as f32) * sp;
                    out[i + dims[0] * (j + dims[1] * k)] = value(p).clamp(0.0, 255.0);
                }
            }
        }
        out
    }

    #[test]
    fn the_rows_hulls_leave_out_only_air() {
        // The demo's grid, and coarser and finer ones whose voxels fall elsewhere.
        for (dims, spacing) in [
            ([144, 176, 184], 1.25),
            ([61, 75, 77], 2.95),
            ([230, 40, 30], 0.8),
        ] {
            let g = head(dims, spacing);
            let ScalarData::F32(data) = &g.data else {
                panic!("the phantom is float")
            };
            let reference = everywhere(dims, spacing);
            assert!(
                reference.iter().any(|&v| v > 0.0),
                "{dims:?}: a head is there"
            );
            let same = data
                .iter()
                .zip(&reference)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "{dims:?} at {spacing} mm: the hulls cut into the head"
            );
        }
    }

    #[test]
    fn a_hull_covers_every_voxel_of_the_head() {
        // Points of the head (value above 0) lie inside their row's hull.
        let mut inside = 0;
        for k in 0..80 {
            for j in 0..80 {
                let (y, z) = (-115.0 + j as f32 * 2.9, -125.0 + k as f32 * 2.9);
                let hull = row_hull(y, z);
                for i in 0..80 {
                    let x = -95.0 + i as f32 * 2.4;
                    if value(Vec3::new(x, y, z)) > 0.0 {
                        inside += 1;
                        let (lo, hi) = hull.expect("a row through the head has a hull");
                        assert!(x >= lo && x <= hi, "({x}, {y}, {z}) outside [{lo}, {hi}]");
                    }
                }
            }
        }
        assert!(inside > 1000);
    }
}
