//! What the scheduler simulations share.

/// Deterministic uniform in [0, 1) from an index and a salt (a SplitMix64-style mix: the
/// simulations' speeds and latencies, the same on every run).
pub fn u(i: u64, salt: u64) -> f64 {
    let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ salt.wrapping_mul(0xD1B5_4A32_D192_ED03);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64
}
