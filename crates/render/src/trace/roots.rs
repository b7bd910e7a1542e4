//! Root search along a ray: the last sample or parameter where a test still holds
//! (cut boundaries, the end of empty runs, a cell's boundary between two samples).

/// The last sample index from `first` (which is inside) up to `end` for which `inside`
/// holds, where `inside` is monotone (true, then false): by galloping, then bisection.
#[inline(always)]
fn last_inside(first: f32, end: f32, inside: impl Fn(f32) -> bool) -> f32 {
    let (mut lo, mut d) = (first, 1.0f32);
    // Gallop: lo is inside; find hi outside (or past the end).
    let hi = loop {
        let probe = lo + d;
        if probe > end || !inside(probe) {
            break probe.min(end + 1.0);
        }
        lo = probe;
        d *= 2.0;
    };
    bisect(lo, hi, inside)
}

/// The last index inside between `lo` (inside) and `hi` (outside, or past the end), by
/// bisection: the end of both searches for a monotone run.
#[inline(always)]
fn bisect(mut lo: f32, mut hi: f32, inside: impl Fn(f32) -> bool) -> f32 {
    while hi - lo > 1.0 {
        // (`lo` and `hi` are whole numbers, so half their distance is whole or a half:
        // truncating it is `floor` without a library call.)
        let mid = (lo + ((hi - lo) * 0.5) as i64 as f32).max(lo + 1.0);
        if inside(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// [`last_inside`] starting from `guess` (where geometry says the run ends; any value,
/// even NaN or infinite): a couple of probes when the guess is good, and the same
/// answer as [`last_inside`] whatever the guess, since only `inside` decides.
#[inline(always)]
pub(super) fn last_inside_near(
    first: f32,
    end: f32,
    guess: f32,
    inside: impl Fn(f32) -> bool,
) -> f32 {
    let g = if guess.is_nan() {
        first
    } else {
        // (`first` is a sample index, at least 0: truncation is `floor` here, without
        // a library call; beyond 2²⁴ every float is whole.)
        let g = guess.clamp(first, end);
        if g < 16_777_216.0 {
            g as i64 as f32
        } else {
            g
        }
    };
    if g == first || inside(g) {
        return last_inside(g, end, inside);
    }
    // `first` is inside, `g` is not: gallop down from `g`, then bisect.
    let (mut lo, mut hi, mut d) = (first, g, 1.0f32);
    loop {
        let probe = hi - d;
        if probe <= first {
            break;
        }
        if inside(probe) {
            lo = probe;
            break;
        }
        hi = probe;
        d *= 2.0;
    }
    bisect(lo, hi, inside)
}
