//! The deterministic random source: numbers addressed by (frame, field, pixel, sample,
//! dimension), never by call order, so any pixel can be recomputed alone, on any thread
//! or slave (DESIGN §3).

/// A 64-bit finaliser (SplitMix64's) — a good avalanche for small structured keys.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of an address of up to five parts.
#[inline]
pub fn hash(parts: [u64; 5]) -> u64 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    for p in parts {
        h = mix64(h ^ p.wrapping_mul(0xd6e8_feb8_6659_fd93));
    }
    h
}

/// A uniform number in `[0, 1)` for `(frame, field, pixel, sample, dimension)`.
#[inline]
pub fn uniform(frame: u64, field: u64, pixel: u64, sample: u64, dim: u64) -> f32 {
    (hash([frame, field, pixel, sample, dim]) >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_is_a_pure_function_in_unit_interval() {
        let mut sum = 0.0;
        for i in 0..10_000u64 {
            let u = uniform(1, 0, i, 3, 0);
            assert!((0.0..1.0).contains(&u));
            assert_eq!(u, uniform(1, 0, i, 3, 0));
            sum += u as f64;
        }
        assert!((sum / 10_000.0 - 0.5).abs() < 0.01);
    }
}
