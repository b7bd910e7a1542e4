//! The z-buffer entry (paper §3.1, §3.5): per pixel, the composited part of its ray —
//! colour, transmittance, depth — reduced to a colour when the pixel ends. The rest of the
//! resumable state (where the trace stands) is the `Cursor` of `trace/`.

use brewster_math::{Vec3, Vec3A};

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
        // A run of one segment, taken whatever the transmittance.
        self.absorb_lanes(
            1,
            f32::NEG_INFINITY,
            &[color.into()],
            &[(sigma, alpha)],
            t0,
            &[t1],
        );
    }

    /// Successive [`Self::absorb`]s of the first `n` of `L` segments — segment `i` of
    /// colour `color[i]`, extinction and opacity `opacity[i]`, from `t1[i − 1]` (`t0` for
    /// the first) to `t1[i]` — each taken only while the transmittance is at least
    /// `min_t`, as the lean loop stops; returns how many were taken. The same operations
    /// in the same order, so the same bits, but the transmittances' chain of products is
    /// worked out first and the colour's sums then follow it, rather than every
    /// segment's colour waiting on the product before it (the one serial chain of a ray).
    #[inline(always)]
    pub fn absorb_lanes<const L: usize>(
        &mut self,
        n: usize,
        min_t: f32,
        color: &[Vec3A; L],
        opacity: &[(f32, f32); L],
        t0: f32,
        t1: &[f32; L],
    ) -> usize {
        let mut before = [0.0f32; L];
        let mut tr = self.transmittance;
        let mut m = 0;
        // (NaN goes on, as the one-by-one loop's `tr < min_t` test lets it.)
        while m < n.min(L) && tr.partial_cmp(&min_t) != Some(std::cmp::Ordering::Less) {
            before[m] = tr;
            tr *= 1.0 - opacity[m].1;
            m += 1;
        }
        let mut c = Vec3A::from(self.color);
        for i in 0..m {
            c += color[i] * (opacity[i].1 * before[i]);
        }
        self.color = c.into();
        self.transmittance = tr;
        if self.depth == f32::INFINITY {
            for i in 0..m {
                let after = if i + 1 < m { before[i + 1] } else { tr };
                if after <= DEPTH_THRESHOLD {
                    let (t0, t1, sigma) =
                        (if i == 0 { t0 } else { t1[i - 1] }, t1[i], opacity[i].0);
                    let t = t0 + (before[i] / DEPTH_THRESHOLD).ln() / sigma.max(f32::MIN_POSITIVE);
                    self.depth = t.clamp(t0, t1);
                    break;
                }
            }
        }
        m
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
        /// A run of segments composited at once is the same, bit for bit, as one after
        /// another with the lean loop's stop (transmittance below `min_t`), including the
        /// depth where the transmittance first falls to the threshold.
        #[test]
        fn a_run_of_segments_is_the_segments_one_by_one(
            start in 0.0f32..1.0,
            segs in proptest::array::uniform8((0.0f32..3.0, 0.0f32..1.0, 0.0f32..1.0, 0.01f32..2.0)),
            n in 0usize..=8,
            min_t in prop_oneof![Just(0.0f32), 0.0f32..0.3],
        ) {
            let mut e = Entry { transmittance: start, color: Vec3::new(0.1, 0.2, 0.3), ..Entry::default() };
            let mut color = [Vec3A::ZERO; 8];
            let mut opacity = [(0.0f32, 0.0f32); 8];
            let mut t1 = [0.0f32; 8];
            let mut t = 0.25f32;
            for (i, &(sigma, alpha, c, len)) in segs.iter().enumerate() {
                color[i] = Vec3A::new(c, 1.0 - c, c * 0.5);
                opacity[i] = (sigma, alpha);
                t += len;
                t1[i] = t;
            }
            // The compositing of one segment after another, written out (what `absorb`
            // was before it became a run of one).
            let mut one = e;
            let mut taken = 0;
            for i in 0..n {
                if one.transmittance < min_t {
                    break;
                }
                let (t0, t1, (sigma, alpha)) = (if i == 0 { 0.25 } else { t1[i - 1] }, t1[i], opacity[i]);
                let before = one.transmittance;
                one.color += Vec3::from(color[i]) * (alpha * before);
                one.transmittance = before * (1.0 - alpha);
                if one.depth == f32::INFINITY && one.transmittance <= DEPTH_THRESHOLD {
                    let t = t0 + (before / DEPTH_THRESHOLD).ln() / sigma.max(f32::MIN_POSITIVE);
                    one.depth = t.clamp(t0, t1);
                }
                taken += 1;
            }
            // `absorb` one segment at a time is the same.
            let mut single = e;
            for i in 0..taken {
                let t0 = if i == 0 { 0.25 } else { t1[i - 1] };
                single.absorb(color[i].into(), opacity[i].0, opacity[i].1, t0, t1[i]);
            }
            let bits = |e: &Entry| (e.color.to_array().map(f32::to_bits), e.transmittance.to_bits(), e.depth.to_bits());
            prop_assert_eq!(bits(&single), bits(&one));
            let m = e.absorb_lanes(n, min_t, &color, &opacity, 0.25, &t1);
            prop_assert_eq!(m, taken);
            prop_assert_eq!(bits(&e), bits(&one));
        }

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
