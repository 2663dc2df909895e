//! Invariants over random inputs: percentiles monotone in p and the same by selection and by sorting, intervals
//! that contain their estimate, and the exact / permutation Wilcoxon p-values equal to a brute-force enumeration
//! of all 2^m sign flips.

#![allow(clippy::unwrap_used)]

use foftsim_stats::{Summary, WilcoxonMethod, paired, percentiles, proportion, wilcoxon};
use proptest::prelude::*;

/// Finite values, some repeated, with an occasional NaN.
fn sample(max_len: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(prop_oneof![8 => -1e6..1e6f64, 1 => Just(0.5), 1 => Just(f64::NAN)], 1..max_len)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn percentiles_are_monotone_bounded_and_path_independent(
        values in sample(300),
        mut ps in prop::collection::vec(0.0..=100.0f64, 1..20),
    ) {
        prop_assume!(values.iter().any(|v| v.is_finite()));
        ps.sort_by(f64::total_cmp);
        let got = percentiles(&mut values.clone(), &ps).unwrap();
        let s = Summary::of(&values);
        let (min, max) = (s.min.unwrap(), s.max.unwrap());
        for w in got.windows(2) {
            prop_assert!(w[0] <= w[1], "not monotone: {got:?} at {ps:?}");
        }
        for (i, &p) in ps.iter().enumerate() {
            prop_assert!(min <= got[i] && got[i] <= max);
            // One at a time (selection) gives the same number as many at once (a sort when > 8).
            let one = percentiles(&mut values.clone(), &[p]).unwrap()[0];
            prop_assert_eq!(one, got[i], "p = {}", p);
        }
        let ends = percentiles(&mut values.clone(), &[0.0, 100.0, 50.0]).unwrap();
        prop_assert_eq!(ends, vec![min, max, s.median.unwrap()]);
    }

    #[test]
    fn the_t_interval_contains_the_mean(values in sample(300)) {
        let s = Summary::of(&values);
        if let (Some(m), Some((lo, hi))) = (s.mean, s.ci95_mean) {
            prop_assert!(lo <= m && m <= hi, "{lo} {m} {hi}");
            prop_assert!(s.min.unwrap() <= m && m <= s.max.unwrap());
        } else {
            prop_assert!(s.n_valid < 2);
        }
    }

    #[test]
    fn clopper_pearson_contains_the_fraction_and_grows_with_k(n in 1u64..5000, k_frac in 0.0..=1.0f64) {
        let k = ((n as f64) * k_frac).floor() as u64;
        let p = proportion(k, n).unwrap();
        let (lo, hi) = p.ci95.unwrap();
        let f = p.fraction.unwrap();
        prop_assert!(0.0 <= lo && lo <= f && f <= hi && hi <= 1.0, "({k}, {n}): {lo} {f} {hi}");
        prop_assert!(lo < hi);
        if k < n {
            let (lo2, hi2) = proportion(k + 1, n).unwrap().ci95.unwrap();
            prop_assert!(lo < lo2 && hi < hi2, "({k}, {n}) → ({lo2}, {hi2})");
        }
    }

    #[test]
    fn small_sample_wilcoxon_equals_brute_force_over_sign_flips(
        // Values on a coarse grid so that ties and zeros are common; m ≤ 13 so the exact or permutation path runs.
        d in prop::collection::vec((-4i32..=4).prop_map(|v| f64::from(v) / 2.0), 1..=13),
    ) {
        let Some(w) = wilcoxon(&d) else {
            prop_assert!(d.iter().all(|&v| v == 0.0));
            return Ok(());
        };
        let nonzero: Vec<f64> = d.iter().copied().filter(|&v| v != 0.0).collect();
        let expect_exact = nonzero.len() == d.len() && {
            let mut a: Vec<f64> = nonzero.iter().map(|v| v.abs()).collect();
            a.sort_by(f64::total_cmp);
            a.windows(2).all(|x| x[0] != x[1])
        };
        prop_assert_eq!(w.method, if expect_exact { WilcoxonMethod::Exact } else { WilcoxonMethod::Permutation });
        // Average ranks of |d| by counting (O(m²) is fine here), R₊ of every sign assignment.
        let ranks: Vec<f64> = nonzero
            .iter()
            .map(|v| {
                let below = nonzero.iter().filter(|u| u.abs() < v.abs()).count() as f64;
                let equal = nonzero.iter().filter(|u| u.abs() == v.abs()).count() as f64;
                below + (equal + 1.0) / 2.0
            })
            .collect();
        let observed: f64 = ranks.iter().zip(&nonzero).filter(|(_, v)| **v > 0.0).map(|(r, _)| r).sum();
        prop_assert_eq!(observed, w.r_plus);
        let (mut le, mut ge) = (0u64, 0u64);
        let n = ranks.len();
        for mask in 0u32..(1 << n) {
            let s: f64 = (0..n).filter(|i| mask & (1 << i) != 0).map(|i| ranks[i]).sum();
            le += u64::from(s <= observed);
            ge += u64::from(s >= observed);
        }
        let brute = (2.0 * le.min(ge) as f64 / f64::from(1u32 << n)).min(1.0);
        prop_assert_eq!(w.p_value, brute);
    }

    #[test]
    fn paired_is_antisymmetric(a in sample(120), shift in -1.0..1.0f64, lower in any::<bool>()) {
        let b: Vec<f64> = a.iter().enumerate().map(|(i, x)| x + shift * (i % 3) as f64).collect();
        let ab = paired(&a, &b, lower).unwrap();
        let ba = paired(&b, &a, lower).unwrap();
        prop_assert_eq!((ab.n_pairs, ab.n_dropped, ab.ties), (ba.n_pairs, ba.n_dropped, ba.ties));
        prop_assert_eq!((ab.a_better, ab.b_better), (ba.b_better, ba.a_better));
        prop_assert_eq!(ab.a_better + ab.b_better + ab.ties, ab.n_pairs);
        if let (Some(x), Some(y)) = (ab.mean_diff, ba.mean_diff) {
            prop_assert!((x + y).abs() <= 1e-9 * (1.0 + x.abs()));
        }
        match (&ab.wilcoxon, &ba.wilcoxon) {
            (Some(x), Some(y)) => {
                prop_assert_eq!((x.statistic, x.method), (y.statistic, y.method));
                prop_assert!((x.p_value - y.p_value).abs() <= 1e-15 && (0.0..=1.0).contains(&x.p_value));
            }
            (None, None) => {}
            _ => prop_assert!(false, "one-sided None"),
        }
    }
}
