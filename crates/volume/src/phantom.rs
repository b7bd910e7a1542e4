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
fn ellipsoid(p: Vec3, c: Vec3, r: Vec3) -> f32 {
    let q = p - c;
    let k0 = (q / r).length();
    let k1 = (q / (r * r)).length();
    if k1 == 0.0 {
        -r.min_element()
    } else {
        k0 * (k0 - 1.0) / k1
    }
}

/// Smooth minimum (union) with blend radius `k`.
fn smin(a: f32, b: f32, k: f32) -> f32 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// 0 outside, 1 inside, smooth over `w` either side of `d = 0` (d > 0 inside).
fn inside(d: f32, w: f32) -> f32 {
    let t = ((d + w) / (2.0 * w)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Signed distance to the skin (the outer head surface), mm, negative inside.
fn skin(p: Vec3) -> f32 {
    let cranium = ellipsoid(p, Vec3::new(0.0, 5.0, 20.0), Vec3::new(72.0, 92.0, 80.0));
    let face = ellipsoid(p, Vec3::new(0.0, -22.0, -32.0), Vec3::new(56.0, 62.0, 58.0));
    let chin = ellipsoid(p, Vec3::new(0.0, -52.0, -72.0), Vec3::new(26.0, 20.0, 16.0));
    let neck_r = Vec3::new(p.x, p.y - 18.0, 0.0).length() - 44.0;
    let neck = neck_r.max(p.z + 60.0 - 60.0).max(-(p.z + 120.0));
    let nose = ellipsoid(p, Vec3::new(0.0, -82.0, -12.0), Vec3::new(9.0, 16.0, 22.0));
    let tip = ellipsoid(p, Vec3::new(0.0, -95.0, -28.0), Vec3::new(10.0, 9.0, 8.0));
    let ears = ellipsoid(
        Vec3::new(p.x.abs(), p.y, p.z),
        Vec3::new(72.0, 8.0, -2.0),
        Vec3::new(8.0, 14.0, 24.0),
    );
    let brow = ellipsoid(
        Vec3::new(p.x.abs(), p.y, p.z),
        Vec3::new(30.0, -74.0, 22.0),
        Vec3::new(24.0, 12.0, 8.0),
    );
    let lips = ellipsoid(p, Vec3::new(0.0, -80.0, -52.0), Vec3::new(20.0, 8.0, 9.0));
    let mut d = smin(cranium, face, 14.0);
    d = smin(d, chin, 10.0);
    d = smin(d, neck, 16.0);
    d = smin(d, nose, 5.0);
    d = smin(d, tip, 4.0);
    d = smin(d, ears, 4.0);
    d = smin(d, brow, 6.0);
    d = smin(d, lips, 4.0);
    // Closed eyes: the eyeballs bulge under the lids.
    let q = Vec3::new(p.x.abs(), p.y, p.z);
    let ball = (q - Vec3::new(30.0, -70.0, 6.0)).length() - 12.0;
    smin(d, ball, 3.0)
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
            for i in 0..dims[0] {
                let p = origin + Vec3::new(i as f32, j as f32, k as f32) * sp;
                out[i + dims[0] * j] = value(p).clamp(0.0, 255.0);
            }
        }
    });
    Grid {
        dims,
        spacing: sp,
        origin,
        data: ScalarData::F32(data),
    }
}

/// The demo's default phantom: 144 × 176 × 184 voxels of 1.25 mm (180 × 219 × 229 mm).
pub fn default_head() -> Grid {
    head([144, 176, 184], 1.25)
}
