//! foftsim-stats against NumPy 2.4.6 / SciPy 1.17.1. Every expected number is a literal printed by
//! `tests/scipy_reference.py` (the call that produced it is in the comment beside it); Python is not needed to run
//! these tests. Data sets are built by `lcg` below, the same generator as the script's, exact in both.
//!
//! Tolerances: 1e-12 relative where SciPy is exact to rounding (t and Beta quantiles, which SciPy takes from
//! Boost; percentiles, means, standard deviations), 1e-10 for the normal-approximation p-values, and equality
//! for the exact and permutation p-values (dyadic fractions, computed exactly on both sides).

#![allow(clippy::unwrap_used)]
// 3.14 below is a measurement (Hollander & Wolfe's depression scores, R's `wilcox.test` example), not π.
#![allow(clippy::approx_constant)]

mod scipy_grid;

use foftsim_stats::{
    Summary, WilcoxonMethod, beta_quantile, normal_sf, paired, percentiles, proportion, student_t_quantile, wilcoxon,
};

/// x with |x − want| ≤ tol·|want| (or ≤ tol when want = 0).
#[track_caller]
fn assert_rel(got: f64, want: f64, tol: f64, what: &str) {
    let scale = if want == 0.0 { 1.0 } else { want.abs() };
    assert!(
        (got - want).abs() <= tol * scale,
        "{what}: got {got:e}, SciPy {want:e}, relative error {:e} > {tol:e}",
        (got - want).abs() / scale
    );
}

/// The script's `lcg(seed, n)`: a 64-bit LCG, values (state >> 40)/2²⁴ in [0, 1), exactly representable.
fn lcg(seed: u64, n: usize) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f64 / 16_777_216.0
        })
        .collect()
}

#[test]
fn student_t_quantiles_match_scipy() {
    let cases = [
        // (p, df, stats.t.ppf(p, df))
        (0.975, 1.0, 12.706204736174694),
        (0.975, 2.0, 4.302652729749462),
        (0.975, 5.0, 2.5705818356363146),
        (0.975, 30.0, 2.0422724563012378),
        (0.975, 1000.0, 1.9623390808264083),
        (0.025, 5.0, -2.5705818356363155),
        (0.975, 3.0, 3.1824463052837078),
        (0.975, 1999.0, 1.9611514201705613),
        (0.995, 7.0, 3.4994832973504924),
    ];
    for (p, df, want) in cases {
        assert_rel(student_t_quantile(p, df), want, 1e-12, &format!("stats.t.ppf({p}, {df})"));
    }
}

#[test]
fn clopper_pearson_matches_scipy_beta_quantiles() {
    let cases = [
        // (k, n, lo, hi): lo = stats.beta.ppf(0.025, k, n - k + 1) (0 at k = 0),
        // hi = stats.beta.ppf(0.975, k + 1, n - k) (1 at k = n)
        (0, 10, 0.0, 0.3084971078187607),
        (10, 10, 0.6915028921812392, 1.0),
        (3, 17, 0.037985068070626, 0.43431787284428397),
        (973, 1000, 0.9609582531940298, 0.9821330940747504),
        (1, 2000, 1.2658823868557889e-05, 0.0027826398346589465),
        (1999, 2000, 0.997217360165341, 0.9999873411761314),
    ];
    for (k, n, lo, hi) in cases {
        let p = proportion(k, n).unwrap();
        let (got_lo, got_hi) = p.ci95.unwrap();
        assert_rel(got_lo, lo, 1e-12, &format!("lower bound ({k}, {n})"));
        assert_rel(got_hi, hi, 1e-12, &format!("upper bound ({k}, {n})"));
        assert_eq!(p.fraction, Some(k as f64 / n as f64));
    }
    // The edges are exact, not merely close.
    assert_eq!(proportion(0, 10).unwrap().ci95.unwrap().0, 0.0);
    assert_eq!(proportion(10, 10).unwrap().ci95.unwrap().1, 1.0);
    // binomtest's own interval finds the same bounds by root finding, to ~1e-11 only:
    // stats.binomtest(3, 17).proportion_ci(0.95, method='exact') = (0.03798506807045371, 0.4343178728442839)
    let (lo, hi) = proportion(3, 17).unwrap().ci95.unwrap();
    assert_rel(lo, 0.03798506807045371, 1e-10, "binomtest(3, 17) low");
    assert_rel(hi, 0.4343178728442839, 1e-10, "binomtest(3, 17) high");
    // Direct quantile: stats.beta.ppf(0.025, 973, 28) = 0.9609582531940298 (the (973, 1000) lower bound).
    assert_rel(beta_quantile(0.025, 973.0, 28.0), 0.9609582531940298, 1e-12, "beta.ppf(0.025, 973, 28)");
}

/// The grid of `scipy_grid/mod.rs` (n up to 20 000, df up to 1e5): where statrs' own I_x would lose ~3e−11 at
/// n = 20 000 and 1.4e−10 at df = 1e5, ours stays within 1e−12 (worst seen 2.2e−13).
#[test]
fn quantile_grid_matches_scipy() {
    for &(k, n, lo, hi) in scipy_grid::CP {
        let (got_lo, got_hi) = proportion(k, n).unwrap().ci95.unwrap();
        assert_rel(got_lo, lo, 1e-12, &format!("Clopper-Pearson lower ({k}, {n})"));
        assert_rel(got_hi, hi, 1e-12, &format!("Clopper-Pearson upper ({k}, {n})"));
    }
    for &(p, df, want) in scipy_grid::T {
        assert_rel(student_t_quantile(p, df), want, 1e-12, &format!("stats.t.ppf({p}, {df})"));
    }
}

#[test]
fn normal_tail_matches_scipy_ndtr() {
    let cases = [
        // (z, special.ndtr(-z))
        (0.5, 0.3085375387259869),
        (1.96, 0.024997895148220435),
        (5.0, 2.866515718791933e-07),
        (10.0, 7.61985302416047e-24),
        (30.0, 4.906713927147908e-198),
    ];
    for (z, want) in cases {
        assert_rel(normal_sf(z), want, 1e-13, &format!("ndtr(-{z})"));
    }
}

#[test]
fn summary_matches_numpy() {
    // x = lcg(1, 1000) * 10 - 3
    let x: Vec<f64> = lcg(1, 1000).iter().map(|v| v * 10.0 - 3.0).collect();
    let s = Summary::of(&x);
    assert_eq!((s.n, s.n_valid), (1000, 1000));
    assert_rel(s.mean.unwrap(), 2.079458933472633, 1e-13, "np.mean(x)");
    assert_rel(s.std.unwrap(), 2.8954789068410465, 1e-13, "np.std(x, ddof=1)");
    // stats.t.interval(0.95, 999, loc=np.mean(x), scale=stats.sem(x))
    let (lo, hi) = s.ci95_mean.unwrap();
    assert_rel(lo, 1.8997809001265986, 1e-12, "t.interval low");
    assert_rel(hi, 2.2591369668186676, 1e-12, "t.interval high");
    // np.percentile(x, [0, 5, 25, 50, 75, 95, 100])
    assert_eq!(s.min, Some(-2.99228298664093));
    assert_rel(s.p5.unwrap(), -2.5308761298656464, 1e-13, "p5");
    assert_rel(s.p25.unwrap(), -0.3521968722343445, 1e-13, "p25");
    assert_rel(s.median.unwrap(), 2.0500309467315674, 1e-13, "median");
    assert_rel(s.p75.unwrap(), 4.695813030004501, 1e-13, "p75");
    assert_rel(s.p95.unwrap(), 6.473796546459197, 1e-13, "p95");
    assert_eq!(s.max, Some(6.978719353675842));

    // small = [3.5, -1.25, 7.0, 0.5, 2.0, 2.0, 10.0]: np.std(small, ddof=1), np.mean(small),
    // stats.t.interval(0.95, 6, loc=np.mean(small), scale=stats.sem(small))
    let small = [3.5, -1.25, 7.0, 0.5, 2.0, 2.0, 10.0];
    let s = Summary::of(&small);
    assert_rel(s.mean.unwrap(), 3.392857142857143, 1e-15, "np.mean(small)");
    assert_rel(s.std.unwrap(), 3.8833435519996353, 1e-14, "np.std(small, ddof=1)");
    let (lo, hi) = s.ci95_mean.unwrap();
    assert_rel(lo, -0.1986366304680125, 1e-12, "t.interval(small) low");
    assert_rel(hi, 6.984350916182298, 1e-12, "t.interval(small) high");
}

#[test]
fn percentiles_match_numpy_both_paths() {
    let ps = [0.0, 5.0, 25.0, 50.0, 75.0, 95.0, 100.0, 33.3, 99.9];
    // np.percentile(lcg(1, 1000) * 10 - 3, ps)
    let want_x = [
        -2.99228298664093,
        -2.5308761298656464,
        -0.3521968722343445,
        2.0500309467315674,
        4.695813030004501,
        6.473796546459197,
        6.978719353675842,
        0.45178042054176315,
        6.976320879459381,
    ];
    // np.percentile([3.5, -1.25, 7.0, 0.5, 2.0, 2.0, 10.0], ps)
    let want_small =
        [-1.25, -0.7249999999999999, 1.25, 2.0, 5.25, 9.099999999999998, 10.0, 1.9969999999999997, 9.982000000000003];
    let x: Vec<f64> = lcg(1, 1000).iter().map(|v| v * 10.0 - 3.0).collect();
    let small = vec![3.5, -1.25, 7.0, 0.5, 2.0, 2.0, 10.0];
    for (data, want) in [(x, want_x), (small, want_small)] {
        // 9 percentiles at once: the sorting path.
        let got = percentiles(&mut data.clone(), &ps).unwrap();
        // One at a time, and in a shuffled group of 4, with missing values mixed in: the selection path.
        let mut with_nan = data.clone();
        with_nan.insert(3, f64::NAN);
        with_nan.push(f64::INFINITY);
        for (i, &p) in ps.iter().enumerate() {
            assert_rel(got[i], want[i], 1e-13, &format!("np.percentile(x, {p}) sorted"));
            let one = percentiles(&mut with_nan, &[p]).unwrap()[0];
            assert_rel(one, want[i], 1e-13, &format!("np.percentile(x, {p}) selected"));
        }
        let four = percentiles(&mut with_nan, &[ps[7], ps[2], ps[8], ps[0]]).unwrap();
        for (g, w) in four.iter().zip([want[7], want[2], want[8], want[0]]) {
            assert_rel(*g, w, 1e-13, "group of 4");
        }
    }
}

#[test]
fn paired_mean_difference_matches_ttest_rel() {
    // pa, pb = lcg(12, 200), lcg(13, 200) * 1.1
    let pa = lcg(12, 200);
    let pb: Vec<f64> = lcg(13, 200).iter().map(|v| v * 1.1).collect();
    let r = paired(&pa, &pb, true).unwrap();
    assert_eq!((r.n_pairs, r.n_dropped), (200, 0));
    assert_rel(r.mean_diff.unwrap(), -0.04062480133771901, 1e-12, "np.mean(pa - pb)");
    // stats.ttest_rel(pa, pb).confidence_interval(0.95)
    let (lo, hi) = r.ci95_diff.unwrap();
    assert_rel(lo, -0.10289903075115106, 1e-12, "ttest_rel CI low");
    assert_rel(hi, 0.021649428075713045, 1e-12, "ttest_rel CI high");
    // stats.wilcoxon(pa, pb) = (9063.0, 0.22847056714145986), normal path (m = 200 > 50)
    let w = r.wilcoxon.unwrap();
    assert_eq!(w.statistic, 9063.0);
    assert_eq!(w.method, WilcoxonMethod::Normal);
    assert_rel(w.p_value, 0.22847056714145986, 1e-10, "wilcoxon(pa, pb)");
    // lower is better: a better where a < b; the counts add up and flip with the direction.
    let below = pa.iter().zip(&pb).filter(|(a, b)| a < b).count();
    assert_eq!(r.a_better, below);
    assert_eq!(r.a_better + r.b_better + r.ties, 200);
    let higher = paired(&pa, &pb, false).unwrap();
    assert_eq!((higher.a_better, higher.b_better), (r.b_better, r.a_better));
}

struct WCase {
    name: &'static str,
    a: Vec<f64>,
    b: Vec<f64>,
    statistic: f64,
    p_value: f64,
    method: WilcoxonMethod,
    n_zero: usize,
}

fn floor8(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| (x * 8.0).floor() / 8.0).collect()
}

fn wilcoxon_cases() -> Vec<WCase> {
    use WilcoxonMethod::*;
    let ta = floor8(&lcg(8, 40));
    let tb: Vec<f64> = floor8(&lcg(9, 40)).iter().map(|x| x + 0.125).collect();
    let za = lcg(10, 30);
    let mut zb = lcg(11, 30);
    for i in [1, 4, 7] {
        zb[i] = za[i];
    }
    // np.where(np.arange(m) % 5 == 0, ta[:m], tb[:m])
    let mixed = |m: usize| (0..m).map(|i| if i % 5 == 0 { ta[i] } else { tb[i] }).collect::<Vec<_>>();
    let shifted = |v: Vec<f64>, c: f64| v.iter().map(|x| x + c).collect::<Vec<_>>();
    vec![
        // stats.wilcoxon(a8, b8) (Hollander & Wolfe's depression data): no ties, no zeros, m = 8 → exact
        WCase {
            name: "n8",
            a: vec![1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06],
            b: vec![0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14],
            statistic: 3.0,
            p_value: 0.0390625,
            method: Exact,
            n_zero: 0,
        },
        // stats.wilcoxon(lcg(2, 30), lcg(3, 30)) → exact
        WCase {
            name: "n30",
            a: lcg(2, 30),
            b: lcg(3, 30),
            statistic: 148.0,
            p_value: 0.08406547829508781,
            method: Exact,
            n_zero: 0,
        },
        // stats.wilcoxon(lcg(4, 50), lcg(5, 50)) → exact (the largest m "auto" takes exactly)
        WCase {
            name: "n50",
            a: lcg(4, 50),
            b: lcg(5, 50),
            statistic: 534.0,
            p_value: 0.3230277659528582,
            method: Exact,
            n_zero: 0,
        },
        // stats.wilcoxon(lcg(4, 51), lcg(5, 51)) → normal (m > 50)
        WCase {
            name: "n51",
            a: lcg(4, 51),
            b: lcg(5, 51),
            statistic: 544.0,
            p_value: 0.2646608212139634,
            method: Normal,
            n_zero: 0,
        },
        // stats.wilcoxon(lcg(6, 1000), lcg(7, 1000) + 0.02) → normal
        WCase {
            name: "n1000",
            a: lcg(6, 1000),
            b: shifted(lcg(7, 1000), 0.02),
            statistic: 248789.0,
            p_value: 0.8729404755548753,
            method: Normal,
            n_zero: 0,
        },
        // stats.wilcoxon(lcg(6, 1000), lcg(7, 1000) + 0.15) → normal, far tail
        WCase {
            name: "n1000 shifted",
            a: lcg(6, 1000),
            b: shifted(lcg(7, 1000), 0.15),
            statistic: 167810.0,
            p_value: 1.8120866714130463e-19,
            method: Normal,
            n_zero: 0,
        },
        // ta = floor(lcg(8, 40)*8)/8, tb = floor(lcg(9, 40)*8)/8 + 0.125: stats.wilcoxon(ta[:10], tb[:10]),
        // 1 zero and 4 distinct |d| among 9 → permutation (m ≤ 13)
        WCase {
            name: "ties m10",
            a: ta[..10].to_vec(),
            b: tb[..10].to_vec(),
            statistic: 18.5,
            p_value: 0.69140625,
            method: Permutation,
            n_zero: 1,
        },
        // stats.wilcoxon(ta, tb): 5 zeros, 6 distinct |d| among 35 → normal with tie correction
        WCase {
            name: "ties m40",
            a: ta.clone(),
            b: tb.clone(),
            statistic: 283.0,
            p_value: 0.5985443808762572,
            method: Normal,
            n_zero: 5,
        },
        // za = lcg(10, 30); zb = lcg(11, 30); zb[[1, 4, 7]] = za[[1, 4, 7]]: stats.wilcoxon(za[:12], zb[:12])
        // → permutation (3 zeros, no ties)
        WCase {
            name: "zeros m12",
            a: za[..12].to_vec(),
            b: zb[..12].to_vec(),
            statistic: 19.0,
            p_value: 0.734375,
            method: Permutation,
            n_zero: 3,
        },
        // stats.wilcoxon(za, zb) → normal (3 zeros, m = 30)
        WCase {
            name: "zeros m30",
            a: za.clone(),
            b: zb.clone(),
            statistic: 187.0,
            p_value: 0.9616763959455763,
            method: Normal,
            n_zero: 3,
        },
        // stats.wilcoxon(ta[:13], np.where(np.arange(13) % 5 == 0, ta[:13], tb[:13])) → permutation (m = 13)
        WCase {
            name: "ties+zeros m13",
            a: ta[..13].to_vec(),
            b: mixed(13),
            statistic: 16.0,
            p_value: 0.5078125,
            method: Permutation,
            n_zero: 4,
        },
        // the same at m = 14 → normal
        WCase {
            name: "ties+zeros m14",
            a: ta[..14].to_vec(),
            b: mixed(14),
            statistic: 24.5,
            p_value: 0.7583934099228522,
            method: Normal,
            n_zero: 4,
        },
    ]
}

#[test]
fn wilcoxon_matches_scipy_on_every_auto_path() {
    for c in wilcoxon_cases() {
        let r = paired(&c.a, &c.b, true).unwrap();
        let w = r.wilcoxon.unwrap();
        assert_eq!(w.method, c.method, "{}: method", c.name);
        assert_eq!(w.statistic, c.statistic, "{}: statistic", c.name);
        assert_eq!(w.n_zero, c.n_zero, "{}: zeros", c.name);
        assert_eq!(w.n, c.a.len(), "{}: m", c.name);
        assert_eq!(w.r_plus + w.r_minus, ((w.n - w.n_zero) * (w.n - w.n_zero + 1)) as f64 / 2.0, "{}", c.name);
        match c.method {
            // Dyadic fractions computed exactly on both sides.
            WilcoxonMethod::Exact | WilcoxonMethod::Permutation => {
                assert_eq!(w.p_value, c.p_value, "{}: p-value", c.name)
            }
            WilcoxonMethod::Normal => assert_rel(w.p_value, c.p_value, 1e-10, c.name),
        }
        // The same test straight from the differences, and symmetric in a and b.
        let d: Vec<f64> = c.a.iter().zip(&c.b).map(|(a, b)| a - b).collect();
        assert_eq!(wilcoxon(&d).unwrap(), w, "{}: wilcoxon(d)", c.name);
        let swapped = paired(&c.b, &c.a, true).unwrap().wilcoxon.unwrap();
        assert_eq!((swapped.statistic, swapped.p_value), (w.statistic, w.p_value), "{}: swapped", c.name);
    }
}

#[test]
fn missing_pairs_are_dropped_and_counted_before_the_test() {
    // The n8 case with three extra pairs in which a, b or both are missing: the same result as SciPy on the
    // 8 complete pairs, so the missing ones do not count towards m (which decides the method).
    let mut a = vec![1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06];
    let mut b = vec![0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14];
    a.extend([f64::NAN, 1.0, f64::NAN]);
    b.extend([1.0, f64::NAN, f64::INFINITY]);
    let r = paired(&a, &b, true).unwrap();
    assert_eq!((r.n_pairs, r.n_dropped), (8, 3));
    let w = r.wilcoxon.unwrap();
    assert_eq!((w.statistic, w.p_value, w.method), (3.0, 0.0390625, WilcoxonMethod::Exact));
}
