//! Statistics of foftsim studies: pure functions on `f64` slices, no I/O, nothing that can panic on data.
//!
//! * [`Summary::of`]: n, mean, sample standard deviation (n − 1 in the denominator, `numpy.std(x, ddof=1)`), the
//!   Student t 95 % interval of the mean, min, p5, p25, median, p75, p95, max.
//! * [`percentiles`] / [`percentiles_into`]: percentiles of a caller-owned scratch buffer (bands over runs), by
//!   selection, without allocating.
//! * [`proportion`]: a fraction with its Clopper–Pearson exact 95 % interval.
//! * [`paired`]: paired comparison of two samples — mean difference with its t interval, how often each side is
//!   better, and [`wilcoxon`], the Wilcoxon signed-rank test.
//! * [`student_t_quantile`], [`beta_quantile`], [`normal_sf`]: the distribution functions used above.
//!
//! ```
//! use foftsim_stats::{Summary, paired, proportion};
//!
//! // Settling times of two controllers over the same five seeds; NaN = did not settle.
//! let a = [0.41, 0.39, f64::NAN, 0.44, 0.40];
//! let b = [0.52, 0.55, 0.61, 0.49, 0.58];
//! let s = Summary::of(&a);
//! assert_eq!((s.n, s.n_valid, s.median), (5, 4, Some(0.405)));
//! let settled = proportion(s.n_valid as u64, s.n as u64).unwrap();
//! assert_eq!(settled.fraction, Some(0.8));
//! let cmp = paired(&a, &b, true).unwrap(); // lower is better
//! assert_eq!((cmp.n_pairs, cmp.n_dropped, cmp.a_better), (4, 1, 4));
//! let w = cmp.wilcoxon.unwrap(); // exact: 2 · P(R₊ ≤ 0) = 2/2⁴
//! assert_eq!(w.p_value, 0.125);
//! ```
//!
//! # Definitions
//!
//! **Percentiles** (everywhere in this crate, including [`Summary`]) are NumPy's default,
//! `numpy.percentile(x, p)` with `method="linear"`: Hyndman & Fan's definition 7, R's default `quantile(type = 7)`,
//! also `scipy.stats.scoreatpercentile` (its default `interpolation_method="fraction"`) and
//! `scipy.stats.mstats.mquantiles(x, alphap=1, betap=1)` — *not* `mquantiles`' own default (alphap = betap = 0.4,
//! definition 8-like). With the n valid values sorted, x₀ ≤ … ≤ x_{n−1}, and h = (n − 1)·p/100, i = ⌊h⌋,
//! g = h − i, the p-th percentile is x_i + g·(x_{i+1} − x_i), evaluated as NumPy's `_lerp` does
//! (x_{i+1} − (x_{i+1} − x_i)(1 − g) when g ≥ 0.5) and x_{n−1} when h ≥ n − 1. p is in percent, in [0, 100].
//!
//! **Confidence intervals of a mean** are two-sided 95 % Student t intervals: x̄ ± t₀.₉₇₅(n − 1)·s/√n.
//!
//! **Proportions**: Clopper–Pearson, lower bound the 0.025 quantile of Beta(k, n − k + 1) (0 when k = 0), upper
//! bound the 0.975 quantile of Beta(k + 1, n − k) (1 when k = n); `scipy.stats.binomtest(k, n)
//! .proportion_ci(method="exact")`.
//!
//! **Wilcoxon signed-rank test**: two-sided, exactly `scipy.stats.wilcoxon(a, b)` with its defaults as of
//! **SciPy 1.17.1** (`zero_method="wilcox"`, `correction=False`, `method="auto"`, `alternative="two-sided"`):
//! zero differences are dropped, the others ranked by |d| with average ranks for ties; the statistic is
//! min(R₊, R₋). With m the number of pairs *before* zeros are dropped (SciPy's `d.shape[-1]`), "auto" chooses:
//! * m > 50: the normal approximation;
//! * m ≤ 50, no ties and no zeros: the exact null distribution of R₊, p = min(1, 2·min(P(R₊ ≤ r), P(R₊ ≥ r)));
//! * m ≤ 13 with ties or zeros: SciPy runs `permutation_test` over all 2^m sign flips (exact, as 2^13 < its 9 999
//!   resamples); we compute the same distribution of R₊ under sign flips of the tied ranks exactly (by counting,
//!   not enumerating), p = min(1, 2·min(P(R₊ ≤ r), P(R₊ ≥ r)));
//! * 13 < m ≤ 50 with ties or zeros: the normal approximation.
//!
//! The normal approximation is z = (R₊ − n(n + 1)/4) / σ with σ² = (n(n + 1)(2n + 1) − Σ(t³ − t)/2)/24 over the
//! n nonzero differences and the sizes t of the groups of tied |d| (no continuity correction), p = 2·(1 − Φ(|z|)).
//!
//! # Missing values, empty input, n = 1
//!
//! A value is *valid* when it is finite; NaN (for example a settling time that is null) and ±∞ are *missing*.
//! [`Summary`] counts them (`n − n_valid`) and uses only the valid ones: with none, every statistic is `None`; with
//! one, mean, min, percentiles and max are that value and `std` and `ci95_mean` are `None`. [`percentiles`] returns
//! [`StatsError::NoValidValues`] when there is no valid value. [`paired`] drops a pair when either value (or their
//! difference) is missing and reports how many it dropped; [`wilcoxon`] returns `None` when no difference is
//! nonzero (SciPy gives NaN or, for m ≤ 13, p = 1). Invalid arguments (a percentile outside [0, 100], more
//! successes than trials, samples of different lengths) are a [`StatsError`], never a panic.
//!
//! # Cost
//!
//! [`Summary::of`] copies and sorts the valid values once (O(n log n)); [`percentiles`] is O(n) per percentile
//! (`select_nth_unstable`) for up to 8 percentiles and one in-place sort beyond; [`paired`] sorts the differences
//! once; the exact Wilcoxon distribution is O(n³) with n ≤ 50 (about 64 000 additions at most), the permutation
//! one O(n³) with n ≤ 13. Nothing is quadratic in the sample size.

mod descriptive;
mod dist;
mod error;
mod paired;
mod proportion;

pub use descriptive::{Summary, percentiles, percentiles_into};
pub use dist::{beta_quantile, normal_sf, student_t_quantile};
pub use error::StatsError;
pub use paired::{Paired, Wilcoxon, WilcoxonMethod, paired, wilcoxon};
pub use proportion::{Proportion, proportion};
