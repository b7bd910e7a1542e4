//! `e^x` written out in IEEE single-precision operations (no fused multiply-add, no
//! library call), so every machine of a farm gets the same bits: the C library's `expf`
//! may differ between versions and processors (glibc picks an FMA variant at run time),
//! and it is a call per sample where [`exp_lanes`] does four samples' worth at once.

/// ln 2 split in two (Cody–Waite): `n · LN2_HI` is exact for the `n` that occur.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Rounds a float of magnitude below 2²² to the nearest integer (ties to even) when
/// added and subtracted again.
const ROUND: f32 = 12_582_912.0;
/// Where `e^x` leaves the normal range: below, 0; above, ∞.
const X_MIN: f32 = -87.336_55;
const X_MAX: f32 = 88.722_84;

/// `e^x` within 2 ulp (Cephes' polynomial after reducing by multiples of ln 2), 0 below
/// about −87.3, ∞ above about 88.7, NaN for NaN; the same bits on every IEEE machine.
#[inline]
pub fn exp(x: f32) -> f32 {
    exp_lanes([x])[0]
}

/// [`exp`] of each lane, the same operations lane by lane (written without branches so
/// that the lanes run side by side).
#[inline(always)]
pub fn exp_lanes<const L: usize>(x: [f32; L]) -> [f32; L] {
    let mut out = [0.0f32; L];
    for i in 0..L {
        let xi = x[i];
        // Clamped by comparisons that also send NaN to X_MIN (NaN is answered below),
        // so that `n` is always a whole number in range.
        let xc = if xi > X_MIN { xi } else { X_MIN };
        let xc = if xc < X_MAX { xc } else { X_MAX };
        let n = (xc * std::f32::consts::LOG2_E + ROUND) - ROUND;
        let r = (xc - n * LN2_HI) - n * LN2_LO;
        let z = r * r;
        let p = (((((1.987_569_2e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r
            + 4.166_579_6e-2)
            * r
            + 1.666_666_5e-1)
            * r
            + 0.5)
            * z
            + r
            + 1.0;
        // 2ⁿ from its exponent bits (n is a whole number in [−126, 128]; 128 gives ∞).
        // SAFETY: `n` is a whole number in [−126, 128] (xc is finite and clamped), so
        // the conversion is exact; unlike `as`, it needs no NaN or overflow checks, and
        // the four lanes convert in one instruction.
        let n = unsafe { n.to_int_unchecked::<i32>() };
        let scale = f32::from_bits(((n + 127) as u32) << 23);
        let e = p * scale;
        out[i] = if xi.is_nan() {
            xi
        } else if xi < X_MIN {
            0.0
        } else {
            e
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ulps(a: f32, b: f64) -> f64 {
        let b32 = b as f32;
        ((a - b32).abs() as f64) / (b32.abs() as f64 * f32::EPSILON as f64).max(f64::MIN_POSITIVE)
    }

    #[test]
    fn exact_where_it_must_be_and_bounded_outside() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
        assert!((exp(1.0) - std::f32::consts::E).abs() <= f32::EPSILON * 3.0);
    }

    proptest! {
        #[test]
        fn within_two_ulp_of_the_true_value(x in -87.0f32..88.0) {
            let got = exp(x);
            let want = (x as f64).exp();
            prop_assert!(ulps(got, want) <= 2.0, "exp({x}) = {got}, want {want}");
        }

        #[test]
        fn lanes_are_the_one_value_function(x in proptest::array::uniform4(-100.0f32..100.0)) {
            let l = exp_lanes(x);
            for i in 0..4 {
                prop_assert_eq!(l[i].to_bits(), exp(x[i]).to_bits());
            }
        }
    }
}
