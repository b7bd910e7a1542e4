//! Property tests of the geometric kernels over adversarial inputs (issue 8's start):
//! stable sphere roots, CSG interval algebra.

use brewster_geometry::{combine, CsgOp, Object, Sphere};
use brewster_math::{Ray, Vec3};
use proptest::prelude::*;

/// Cases per property: 512 in CI, `PROPTEST_CASES` for long runs
/// (`scripts/proptest-long.sh`).
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(512)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Every reported crossing lies on the sphere, for tiny to huge radii, far origins and
    /// origins on the surface.
    #[test]
    fn sphere_crossings_lie_on_the_surface(
        cx in -1e3f32..1e3, cy in -1e3f32..1e3, cz in -1e3f32..1e3,
        log_r in -3.0f32..5.0,
        dx in -1.0f32..1.0, dy in -1.0f32..1.0, dz in -1.0f32..1.0,
        u in -1.0f32..1.0, v in -1.0f32..1.0, on_surface in any::<bool>(),
    ) {
        let r = 10f32.powf(log_r);
        let c = Vec3::new(cx, cy, cz);
        let s = Sphere { center: c, radius: r };
        let dir = Vec3::new(dx, dy, dz);
        prop_assume!(dir.length() > 1e-3);
        let o = if on_surface {
            c + Vec3::new(u, v, 1.0).normalize() * r
        } else {
            c + Vec3::new(u, v, -3.0) * r
        };
        let ray = Ray::new(o, dir);
        let mut hits = Vec::new();
        s.intersect(&ray, -1e30, f32::INFINITY, &mut hits);
        for h in &hits {
            prop_assert!(h.t.is_finite() && h.normal.is_finite());
            let d = (ray.at(h.t) - c).length();
            prop_assert!((d - r).abs() <= 1e-3 * r + 1e-3 * o.length().max(c.length()) * 1e-3, "off by {}", (d - r).abs());
        }
        let mut iv = Vec::new();
        s.intervals(&ray, &mut iv);
        for (a, b) in iv {
            prop_assert!(a >= 0.0 && a <= b);
        }
    }

    /// Union, intersection and difference of random interval lists agree point by point
    /// with the set operations, and stay sorted and disjoint.
    #[test]
    fn csg_interval_algebra_is_pointwise(
        a in proptest::collection::vec((0u8..40, 1u8..6), 0..5),
        b in proptest::collection::vec((0u8..40, 1u8..6), 0..5),
    ) {
        let norm = |v: &[(u8, u8)]| {
            // Build sorted disjoint intervals from (start, length) pairs.
            let mut iv: Vec<(f32, f32)> = v.iter().map(|&(s, l)| (s as f32, (s + l) as f32)).collect();
            iv.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut out: Vec<(f32, f32)> = Vec::new();
            for (s, e) in iv {
                match out.last_mut() {
                    Some(l) if s <= l.1 => l.1 = l.1.max(e),
                    _ => out.push((s, e)),
                }
            }
            out
        };
        let (a, b) = (norm(&a), norm(&b));
        let inside = |iv: &[(f32, f32)], t: f32| iv.iter().any(|&(s, e)| t > s && t < e);
        for op in [CsgOp::Union, CsgOp::Intersection, CsgOp::Difference] {
            let mut out = Vec::new();
            combine(op, &a, &b, &mut out);
            for w in out.windows(2) {
                prop_assert!(w[0].1 <= w[1].0, "{op:?}: {out:?} not sorted and disjoint");
            }
            for k in 0..200 {
                let t = k as f32 * 0.25 + 0.125;
                let want = match op {
                    CsgOp::Union => inside(&a, t) || inside(&b, t),
                    CsgOp::Intersection => inside(&a, t) && inside(&b, t),
                    CsgOp::Difference => inside(&a, t) && !inside(&b, t),
                };
                prop_assert_eq!(inside(&out, t), want, "{:?} at t = {}", op, t);
            }
        }
    }
}
