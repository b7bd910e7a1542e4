//! The pre-integration's slabs against fine integrals, and its four-lane functions
//! against the one-lane ones.

mod integrals {
    use super::super::*;
    use brewster_scene::Transfer;

    fn table(opacity: Vec<(f32, f32)>, color: Vec<(f32, [f32; 3])>) -> TfTable {
        TfTable::new(&Transfer::new(opacity, color, 1.0).expect("transfer"))
    }

    /// A fine midpoint-rule reference of the slab's opacity and colour (composited front
    /// to back) through the table's own lookups.
    fn reference(tf: &TfTable, va: f32, vb: f32, len: f64) -> (f64, [f64; 3]) {
        let n = 20_000;
        let (mut tr, mut col) = (1.0f64, [0.0f64; 3]);
        for m in 0..n {
            let u = (m as f64 + 0.5) / n as f64;
            let (s, c) = tf.lookup((va as f64 + (vb - va) as f64 * u) as f32);
            let a = 1.0 - (-(s as f64) * len / n as f64).exp();
            for (k, ck) in [c.x, c.y, c.z].into_iter().enumerate() {
                col[k] += tr * a * ck as f64;
            }
            tr *= 1.0 - a;
        }
        (1.0 - tr, col)
    }

    #[test]
    fn a_slab_matches_its_fine_integral_in_opacity_and_colour() {
        let tf = table(
            vec![(0.0, 0.0), (40.0, 0.2), (60.0, 0.9), (100.0, 0.4)],
            vec![
                (0.0, [1.0, 0.2, 0.1]),
                (50.0, [0.9, 0.9, 0.8]),
                (100.0, [0.1, 0.3, 1.0]),
            ],
        );
        let len = 2.0;
        let pre = PreIntegral::new(&tf, len);
        assert!(pre.shift.is_some(), "colour varies, so the table is kept");
        for (va, vb) in [
            (10.0, 90.0),
            (90.0, 10.0),
            (45.0, 55.0),
            (30.0, 31.0),
            (0.0, 100.0),
        ] {
            let Slab { tau, albedo: c, .. } = pre.slab_of(&tf, va, vb);
            let alpha = 1.0 - (-(tau as f64) * len as f64).exp();
            let (ra, rc) = reference(&tf, va, vb, len as f64);
            assert!(
                (alpha - ra).abs() < 1e-4,
                "{va}→{vb}: opacity {alpha} vs {ra}"
            );
            for (k, ck) in [c.x, c.y, c.z].into_iter().enumerate() {
                let got = ck as f64 * alpha;
                assert!(
                    (got - rc[k]).abs() < 2e-3,
                    "{va}→{vb}: colour {k} {got} vs {}",
                    rc[k]
                );
            }
        }
    }

    #[test]
    fn one_colour_needs_no_attenuation_table_and_equal_values_read_the_entry() {
        let tf = table(vec![(0.0, 0.0), (10.0, 1.0)], vec![(0.0, [0.5, 0.5, 0.5])]);
        let pre = PreIntegral::new(&tf, 1.0);
        assert!(pre.shift.is_none());
        let sl = pre.slab_of(&tf, 3.0, 3.0);
        assert_eq!((sl.tau, sl.albedo), tf.lookup(3.0));
        // Not a number: the plain mean of the two lookups, as plain sampling has it.
        let (sa, _) = tf.lookup(f32::NAN);
        let tau = pre.slab_of(&tf, f32::NAN, 3.0).tau;
        assert_eq!(tau.to_bits(), ((sa + tf.lookup(3.0).0) * 0.5).to_bits());
    }
}

mod lanes {
    use super::super::*;
    use proptest::prelude::*;

    /// The reference scene's transfer function (a ramp from 40 to 255).
    fn table() -> TfTable {
        let tf = brewster_scene::Transfer::new(
            vec![
                (40.0, 0.0),
                (45.0, 0.05),
                (80.0, 0.05),
                (90.0, 0.3),
                (255.0, 0.3),
            ],
            vec![(0.0, [0.9, 0.75, 0.6]), (90.0, [1.0, 0.88, 0.86])],
            1.0,
        )
        .expect("valid");
        TfTable::new(&tf)
    }

    /// Values of every kind a blend can give: inside the table, beyond both ends, ±0,
    /// ±∞ and NaN.
    fn value() -> impl Strategy<Value = f32> {
        prop_oneof![
            8 => -20.0f32..300.0,
            1 => Just(0.0f32),
            1 => Just(-0.0f32),
            1 => Just(f32::INFINITY),
            1 => Just(f32::NEG_INFINITY),
            1 => Just(f32::NAN),
        ]
    }

    proptest! {
        /// Four values looked up at once give, lane by lane, the bits of the one-value
        /// lookup: inside the table, beyond its ends, ±0, ±∞ and NaN.
        #[test]
        fn four_lookups_in_registers_are_the_one_value_lookups(
            v in proptest::array::uniform4(value()),
        ) {
            let t = table();
            let (sigma, color) = t.lookup_x4(Vec4::from_array(v));
            let colors = color.lanes();
            for i in 0..4 {
                let (s, c) = t.lookup(v[i]);
                prop_assert_eq!(sigma[i].to_bits(), s.to_bits(), "lane {} at {}", i, v[i]);
                let c4 = Vec3::from(colors[i]);
                prop_assert_eq!(c4.to_array().map(f32::to_bits), c.to_array().map(f32::to_bits));
            }
        }

        /// Four slabs at once give, lane by lane, the bits of the one-slab
        /// pre-integration (the lean loop's and the general path's), whatever the values.
        #[test]
        fn four_slabs_in_registers_are_the_one_slab_results(
            a in proptest::array::uniform4(value()),
            b in proptest::array::uniform4(value()),
            near in any::<[bool; 4]>(),
        ) {
            let t = table();
            let pre = PreIntegral::new(&t, 0.5);
            // (Some backs a hair from their fronts: thin slabs, one entry, one value.)
            let b: [f32; 4] = std::array::from_fn(|i| if near[i] { a[i] + (b[i] - a[i]) * 1e-3 } else { b[i] });
            let (va, vb) = (Vec4::from_array(a), Vec4::from_array(b));
            let (tau, albedo) = pre.slabs(&t, va, vb, &pre.locate4(va), &pre.locate4(vb));
            let albedo = albedo.lanes();
            for i in 0..4 {
                let one = pre.slab_of(&t, a[i], b[i]);
                prop_assert_eq!(tau[i].to_bits(), one.tau.to_bits(), "lane {} {} → {}", i, a[i], b[i]);
                prop_assert_eq!(
                    Vec3::from(albedo[i]).to_array().map(f32::to_bits),
                    one.albedo.to_array().map(f32::to_bits)
                );
            }
        }
    }
}
