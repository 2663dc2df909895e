//! Empty input, missing values, n = 1, constant samples and refused arguments: the documented results, no panic.

#![allow(clippy::unwrap_used)]

use foftsim_stats::{
    StatsError, Summary, WilcoxonMethod, beta_quantile, normal_sf, paired, percentiles, percentiles_into, proportion,
    student_t_quantile, wilcoxon,
};

#[test]
fn summary_of_nothing_valid_is_all_none_with_counts() {
    for values in [&[][..], &[f64::NAN, f64::INFINITY, f64::NEG_INFINITY][..]] {
        let s = Summary::of(values);
        assert_eq!((s.n, s.n_valid), (values.len(), 0));
        assert_eq!([s.mean, s.std, s.min, s.p5, s.p25, s.median, s.p75, s.p95, s.max], [None; 9], "{values:?}");
        assert_eq!(s.ci95_mean, None);
    }
}

#[test]
fn summary_of_one_valid_value_has_no_spread() {
    let s = Summary::of(&[f64::NAN, 3.25, f64::INFINITY]);
    assert_eq!((s.n, s.n_valid), (3, 1));
    assert_eq!([s.mean, s.min, s.p5, s.p25, s.median, s.p75, s.p95, s.max], [Some(3.25); 8]);
    assert_eq!((s.std, s.ci95_mean), (None, None));
}

#[test]
fn summary_ignores_missing_values_and_a_constant_sample_has_a_point_interval() {
    let with_nan = Summary::of(&[1.0, f64::NAN, 2.0, 4.0, f64::NEG_INFINITY]);
    let clean = Summary::of(&[1.0, 2.0, 4.0]);
    assert_eq!((with_nan.n, with_nan.n_valid), (5, 3));
    assert_eq!(Summary { n: 5, n_valid: 3, ..clean.clone() }, with_nan);
    assert_eq!(clean.median, Some(2.0));
    let c = Summary::of(&[2.5; 4]);
    assert_eq!((c.std, c.ci95_mean), (Some(0.0), Some((2.5, 2.5))));
}

#[test]
fn percentiles_refuse_bad_percents_and_no_values() {
    let mut v = vec![1.0, 2.0, 3.0];
    for p in [-0.1, 100.5, f64::NAN, f64::INFINITY] {
        let err = percentiles(&mut v, &[50.0, p]).unwrap_err();
        assert!(matches!(err, StatsError::PercentOutOfRange { .. }), "{p}: {err:?}");
        assert!(err.to_string().contains("must be in [0, 100]"), "{err}");
    }
    assert_eq!(percentiles(&mut [], &[50.0]), Err(StatsError::NoValidValues));
    assert_eq!(percentiles(&mut [f64::NAN, f64::NAN], &[50.0]), Err(StatsError::NoValidValues));
    let mut out = [0.0; 3];
    let err = percentiles_into(&mut v, &[5.0, 95.0], &mut out).unwrap_err();
    assert_eq!(err, StatsError::LengthMismatch { what: "out", got: 3, expected: 2 });
    // No valid value is an error even when no percentile is asked; no percentile of valid values is nothing.
    assert_eq!(percentiles(&mut [], &[]), Err(StatsError::NoValidValues));
    assert_eq!(percentiles(&mut v, &[]), Ok(vec![]));
}

#[test]
fn percentiles_move_missing_values_to_the_end_and_keep_the_valid_ones() {
    let mut v = vec![f64::NAN, 5.0, 1.0, f64::INFINITY, 3.0];
    assert_eq!(percentiles(&mut v, &[0.0, 50.0, 100.0, 25.0]).unwrap(), vec![1.0, 3.0, 5.0, 2.0]);
    let mut head = v[..3].to_vec();
    head.sort_by(f64::total_cmp);
    assert_eq!(head, vec![1.0, 3.0, 5.0]);
    assert!(v[3..].iter().all(|x| !x.is_finite()));
}

#[test]
fn proportion_edges() {
    assert_eq!(proportion(11, 10), Err(StatsError::SuccessesExceedTrials { successes: 11, n: 10 }));
    assert!(proportion(11, 10).unwrap_err().to_string().contains("[0, n = 10]"));
    let empty = proportion(0, 0).unwrap();
    assert_eq!((empty.fraction, empty.ci95), (None, None));
    // Symmetry: the interval of n − k is the mirror of that of k.
    for (k, n) in [(0, 7), (3, 17), (500, 1000), (1, 2000)] {
        let (lo, hi) = proportion(k, n).unwrap().ci95.unwrap();
        let (mlo, mhi) = proportion(n - k, n).unwrap().ci95.unwrap();
        assert!((lo - (1.0 - mhi)).abs() < 1e-14 && (hi - (1.0 - mlo)).abs() < 1e-14, "({k}, {n})");
    }
    // k = n = 1: [0.025, 1].
    let (lo, hi) = proportion(1, 1).unwrap().ci95.unwrap();
    assert!((lo - 0.025).abs() < 1e-15 && hi == 1.0);
}

#[test]
fn paired_edges() {
    assert_eq!(paired(&[1.0, 2.0], &[1.0], true), Err(StatsError::LengthMismatch { what: "b", got: 1, expected: 2 }));

    // Nothing left after dropping: counts only.
    let r = paired(&[f64::NAN, 1.0], &[1.0, f64::NAN], true).unwrap();
    assert_eq!((r.n_pairs, r.n_dropped, r.mean_diff, r.ci95_diff), (0, 2, None, None));
    assert_eq!((r.frac_a_better, r.frac_b_better, r.frac_ties, r.wilcoxon), (None, None, None, None));

    // All ties: no test (SciPy: NaN or p = 1), every pair a tie.
    let r = paired(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0], false).unwrap();
    assert_eq!((r.ties, r.frac_ties, r.mean_diff, r.wilcoxon), (3, Some(1.0), Some(0.0), None));
    assert_eq!(r.ci95_diff, Some((0.0, 0.0)));

    // One pair: a mean, no interval; the exact test of n = 1 gives p = 1 (scipy.stats.wilcoxon([1.0], [0.0])).
    let r = paired(&[1.0], &[0.0], true).unwrap();
    assert_eq!((r.mean_diff, r.ci95_diff, r.b_better, r.frac_b_better), (Some(1.0), None, 1, Some(1.0)));
    let w = r.wilcoxon.unwrap();
    assert_eq!((w.method, w.statistic, w.p_value, w.r_plus, w.r_minus), (WilcoxonMethod::Exact, 0.0, 1.0, 1.0, 0.0));

    // A difference that overflows is missing too.
    let r = paired(&[f64::MAX, 1.0], &[-f64::MAX, 0.0], true).unwrap();
    assert_eq!((r.n_pairs, r.n_dropped), (1, 1));
    assert_eq!(wilcoxon(&[]), None);
    assert_eq!(wilcoxon(&[0.0, f64::NAN]), None);
}

#[test]
fn quantile_functions_outside_their_domain_give_nan_or_the_limits() {
    assert!(student_t_quantile(1.5, 3.0).is_nan());
    assert!(student_t_quantile(0.5, 0.0).is_nan());
    assert!(student_t_quantile(f64::NAN, 3.0).is_nan());
    assert_eq!(student_t_quantile(0.0, 3.0), f64::NEG_INFINITY);
    assert_eq!(student_t_quantile(1.0, 3.0), f64::INFINITY);
    assert_eq!(student_t_quantile(0.5, 3.0), 0.0);
    assert!(beta_quantile(-0.1, 2.0, 3.0).is_nan());
    assert!(beta_quantile(0.5, 0.0, 3.0).is_nan());
    assert!(beta_quantile(0.5, 2.0, f64::INFINITY).is_nan());
    assert_eq!((beta_quantile(0.0, 2.0, 3.0), beta_quantile(1.0, 2.0, 3.0)), (0.0, 1.0));
    // Beta(1, 1) is uniform; Beta(a, 1) has the quantile p^(1/a), Beta(1, b) 1 − (1 − p)^(1/b) (within ~1e−14
    // for such small a, b, where ln Γ's own rounding dominates).
    assert!((beta_quantile(0.3, 1.0, 1.0) - 0.3).abs() < 1e-15);
    assert!((beta_quantile(0.3, 4.0, 1.0) / 0.3f64.powf(0.25) - 1.0).abs() < 1e-13);
    assert!((beta_quantile(0.3, 1.0, 4.0) / (1.0 - 0.7f64.powf(0.25)) - 1.0).abs() < 1e-13);
    assert!(normal_sf(f64::NAN).is_nan());
    assert_eq!((normal_sf(f64::INFINITY), normal_sf(f64::NEG_INFINITY)), (0.0, 1.0));
    assert_eq!(normal_sf(0.0), 0.5);
}
