//! The z-buffer entry (paper §3.1, §3.5): per pixel, the composited part of its ray —
//! colour, transmittance, depth — reduced to a colour when the pixel ends. The rest of the
//! resumable state (where the trace stands) is the `Cursor` of `trace.rs`.

use brewster_math::Vec3;

/// Transmittance at which the depth of "first significant hit" is recorded.
pub const DEPTH_THRESHOLD: f32 = 0.5;

/// One pixel's ray state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Entry {
    /// Accumulated (premultiplied) linear colour.
    pub color: Vec3,
    /// Remaining transmittance, 1 for an untouched ray.
    pub transmittance: f32,
    /// Ray distance where transmittance first fell to [`DEPTH_THRESHOLD`]; ∞ if never.
    pub depth: f32,
    /// The pixel needs no further work (terminated or irrelevant).
    pub done: bool,
}

impl Default for Entry {
    fn default() -> Self {
        Entry {
            color: Vec3::ZERO,
            transmittance: 1.0,
            depth: f32::INFINITY,
            done: false,
        }
    }
}

impl Entry {
    /// Composite a homogeneous volume segment `[t0, t1]` of extinction `sigma` whose
    /// emitted colour is `color`, given its precomputed opacity `alpha`.
    #[inline]
    pub fn absorb(&mut self, color: Vec3, sigma: f32, alpha: f32, t0: f32, t1: f32) {
        let before = self.transmittance;
        self.color += color * (alpha * before);
        self.transmittance = before * (1.0 - alpha);
        if self.depth == f32::INFINITY && self.transmittance <= DEPTH_THRESHOLD {
            let t = t0 + (before / DEPTH_THRESHOLD).ln() / sigma.max(f32::MIN_POSITIVE);
            self.depth = t.clamp(t0, t1);
        }
    }

    /// Composite a surface crossing at `t` with opacity `alpha`.
    #[inline]
    pub fn surface(&mut self, color: Vec3, alpha: f32, t: f32) {
        let before = self.transmittance;
        self.color += color * (alpha * before);
        self.transmittance = before * (1.0 - alpha);
        if self.depth == f32::INFINITY && self.transmittance <= DEPTH_THRESHOLD {
            self.depth = t;
        }
    }

    /// The final colour over `background`.
    pub fn resolve(&self, background: Vec3) -> Vec3 {
        self.color + background * self.transmittance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn many_thin_segments_compose_to_beer_lambert_and_stay_bounded() {
        let mut e = Entry::default();
        let (sigma, dt) = (0.02f32, 0.01f32);
        let a = 1.0 - (-sigma * dt).exp();
        let mut last = 1.0;
        for i in 0..100_000 {
            e.absorb(Vec3::ONE, sigma, a, i as f32 * dt, (i + 1) as f32 * dt);
            assert!(e.transmittance <= last && e.transmittance >= 0.0);
            assert!(e.color.max_element() <= 1.0 + 1e-5);
            last = e.transmittance;
        }
        let expect = (-sigma * 1000.0).exp();
        assert!(
            (e.transmittance - expect).abs() < 1e-4,
            "{} vs {}",
            e.transmittance,
            expect
        );
        assert!((e.color.x + e.transmittance - 1.0).abs() < 1e-3);
    }
}

#[cfg(test)]
mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Compositing any sequence of segments and surfaces keeps transmittance in
        /// [0, 1], monotone, and colour finite and bounded by the brightest emission.
        #[test]
        fn compositing_is_monotone_bounded_and_finite(
            steps in proptest::collection::vec((0.0f32..50.0, 0.0f32..2.0, 0.0f32..1.0, any::<bool>()), 1..3000),
        ) {
            let mut e = Entry::default();
            let mut last = 1.0f32;
            let mut t = 0.0f32;
            for (sigma, len, c, surface) in steps {
                if surface {
                    e.surface(Vec3::splat(c), c, t);
                } else {
                    let alpha = 1.0 - (-sigma * len).exp();
                    e.absorb(Vec3::splat(c), sigma, alpha, t, t + len);
                }
                t += len;
                prop_assert!(e.transmittance.is_finite() && e.transmittance >= 0.0 && e.transmittance <= last);
                prop_assert!(e.color.is_finite() && e.color.max_element() <= 1.0 + 1e-4);
                last = e.transmittance;
            }
        }
    }
}
