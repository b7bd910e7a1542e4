//! Single-image autostereograms (paper §5, figure 24, eq. 19) by the symmetric algorithm of
//! Thimbleby, Inglis & Witten (1994), with hidden-surface removal: points that one eye
//! cannot see are not linked, so they cannot create false ("echo") fusions.
//!
//! Depth comes from the z-buffer. A depth map is normalised to `z ∈ [0, 1]` (0 the far
//! plane — background and the farthest point — and 1 the nearest point). The separation of
//! the two pixels showing one point is eq. 19, `d = o / (o + v) · e`, with the object
//! distance `o` running from `v` (far plane: `d = e/2`) to `(1 − μ)·v` in front of it (near
//! plane), `μ = 1/3` — the same as Thimbleby's `s = (1 − μz)·E / (2 − μz)`.

use crate::display::Picture;
use brewster_math::{hash, Vec3};

/// Depth of field as a fraction of the viewing distance (Thimbleby's μ).
pub const MU: f32 = 1.0 / 3.0;

/// Separation in pixels for normalised depth `z` and eye distance `e` pixels (eq. 19).
#[inline]
pub fn separation(z: f32, e: f32) -> f32 {
    (1.0 - MU * z) * e / (2.0 - MU * z)
}

/// Normalise a z-buffer depth map (ray distance, ∞ where nothing was hit) to `[0, 1]`,
/// 1 nearest.
pub fn normalise_depth(depth: &[f32]) -> Vec<f32> {
    let (near, far) = depth
        .iter()
        .filter(|d| d.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &d| {
            (a.min(d), b.max(d))
        });
    depth
        .iter()
        .map(|&d| {
            if d.is_finite() && far > near {
                ((far - d) / (far - near)).clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
        .collect()
}

/// What fills the unconstrained pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// Random dots (deterministic: a hash of row, column and seed).
    RandomDot,
    /// A colour texture of soft tiles.
    Texture,
}

/// The links of one row: `same[x]` is the pixel `x` must equal (itself if free).
pub fn link_row(z: &[f32], e: f32) -> Vec<usize> {
    let w = z.len();
    let mut same: Vec<usize> = (0..w).collect();
    for x in 0..w {
        let s = separation(z[x], e).round() as i64;
        let left = x as i64 - s / 2;
        let right = left + s;
        if left < 0 || right >= w as i64 {
            continue;
        }
        // Hidden-surface removal: is the point visible to both eyes?
        let mut visible = true;
        let mut t = 1i64;
        let zx = z[x];
        loop {
            let zt = zx + 2.0 * (2.0 - MU * zx) * t as f32 / (MU * e);
            if zt >= 1.0 {
                break;
            }
            let (a, b) = (x as i64 - t, x as i64 + t);
            if (a >= 0 && z[a as usize] >= zt) || (b < w as i64 && z[b as usize] >= zt) {
                visible = false;
                break;
            }
            t += 1;
        }
        if !visible {
            continue;
        }
        // Link left and right, keeping the chains ordered (the paper's loop).
        let (mut left, mut right) = (left as usize, right as usize);
        let mut l = same[left];
        while l != left && l != right {
            if l < right {
                left = l;
                l = same[left];
            } else {
                same[left] = right;
                left = right;
                l = same[left];
                right = l;
            }
        }
        same[left] = right;
    }
    same
}

/// The autostereogram of a normalised depth map `z` (`width × height`, row by row) for an
/// eye distance of `e` pixels.
pub fn autostereogram(
    z: &[f32],
    width: u32,
    height: u32,
    e: f32,
    pattern: Pattern,
    seed: u64,
) -> Picture {
    let w = width as usize;
    let mut color = vec![Vec3::ZERO; z.len()];
    for y in 0..height as usize {
        let row = &z[y * w..(y + 1) * w];
        let same = link_row(row, e);
        let out = &mut color[y * w..(y + 1) * w];
        for x in (0..w).rev() {
            out[x] = if same[x] == x {
                free(x, y, pattern, seed, e)
            } else {
                out[same[x]]
            };
        }
    }
    Picture {
        width,
        height,
        color,
    }
}

/// The colour of an unconstrained pixel.
fn free(x: usize, y: usize, pattern: Pattern, seed: u64, e: f32) -> Vec3 {
    match pattern {
        Pattern::RandomDot => {
            let h = hash::hash([seed, y as u64, x as u64, 0, 0]);
            let c = |s: u32| ((h >> s) & 0xff) as f32 / 255.0;
            Vec3::new(c(0), c(8), c(16))
        }
        Pattern::Texture => {
            // Soft coloured tiles a quarter of the far-plane separation wide, jittered per
            // pixel so that no two free pixels of a row are likely equal.
            let t = (e / 8.0).max(2.0);
            let (u, v) = ((x as f32 / t).floor() as u64, (y as f32 / t).floor() as u64);
            let h = hash::hash([seed, v, u, 1, 0]);
            let j = hash::uniform(seed, y as u64, x as u64, 2, 0) * 0.15;
            let c = |s: u32| 0.25 + 0.6 * ((h >> s) & 0xff) as f32 / 255.0 + j;
            Vec3::new(c(0), c(8), c(16)).min(Vec3::ONE)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Find, for pixel x, the separation s (within the possible range) whose ±3-pixel
    /// window matches exactly: the viewer's eyes fusing the stereogram.
    fn decode(row: &[Vec3], x: usize, e: f32) -> Option<usize> {
        let (lo, hi) = (
            separation(1.0, e).floor() as usize,
            separation(0.0, e).ceil() as usize,
        );
        (lo..=hi).find(|&s| {
            x >= 3 && x + s + 3 < row.len() && (0..7).all(|k| row[x - 3 + k] == row[x - 3 + k + s])
        })
    }

    #[test]
    fn separations_follow_eq19() {
        let e = 120.0;
        assert_eq!(separation(0.0, e), 60.0, "far plane: o = v, d = e/2");
        let o = (1.0 - MU) * 1.0;
        assert!((separation(1.0, e) - e * o / (o + 1.0)).abs() < 1e-4);
    }

    #[test]
    fn decoding_recovers_depth_order_and_separation() {
        // A raised square (z = 0.8) on a tilted ground plane (z from 0 to 0.4).
        let (w, h) = (400usize, 40usize);
        let e = 100.0;
        let mut z = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                z[y * w + x] = if (150..250).contains(&x) {
                    0.8
                } else {
                    0.4 * x as f32 / w as f32
                };
            }
        }
        let pic = autostereogram(&z, w as u32, h as u32, e, Pattern::RandomDot, 7);
        let mut checked = 0;
        for y in [5usize, 20, 35] {
            let row = &pic.color[y * w..(y + 1) * w];
            for x in (10..w - 80).step_by(7) {
                let Some(s) = decode(row, x, e) else { continue };
                // The pair's centre carries the depth that made it.
                let c = x + s / 2;
                let expect = separation(z[y * w + c], e);
                // Skip pairs straddling a depth edge.
                let near_edge = [150usize, 250]
                    .iter()
                    .any(|&edge| (c as i64 - edge as i64).abs() < 60);
                if !near_edge {
                    assert!(
                        (s as f32 - expect).abs() <= 1.0,
                        "row {y} x {x}: decoded {s}, expected {expect}"
                    );
                    checked += 1;
                }
            }
            // Ordering: the raised square decodes to a smaller separation than the ground.
            let square = decode(row, 190, e).unwrap();
            let ground = decode(row, 20, e).unwrap();
            assert!(square < ground, "nearer points have smaller separations");
        }
        assert!(checked > 30, "only {checked} pairs decoded");
    }

    #[test]
    fn normalised_depth_puts_background_on_the_far_plane() {
        let z = normalise_depth(&[10.0, 20.0, f32::INFINITY, 15.0]);
        assert_eq!(z, vec![1.0, 0.0, 0.0, 0.5]);
    }
}
