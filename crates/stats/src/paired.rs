//! Paired comparison of two samples and the Wilcoxon signed-rank test (SciPy 1.17.1's `wilcoxon` defaults; the
//! crate docs state the rules of its `method="auto"`).

use crate::StatsError;
use crate::descriptive::{mean_std, t_interval};
use crate::dist::normal_sf;

/// How the p-value of a [`Wilcoxon`] test was obtained (what SciPy's `method="auto"` would choose).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WilcoxonMethod {
    /// The exact null distribution of R₊ (m ≤ 50, no ties, no zeros).
    Exact,
    /// The exact distribution of R₊ over all sign flips of the (tied) ranks: SciPy's exhaustive
    /// `permutation_test` (m ≤ 13 with ties or zeros).
    Permutation,
    /// The normal approximation with the tie correction of the variance, no continuity correction.
    Normal,
}

/// A two-sided Wilcoxon signed-rank test of differences d = a − b.
#[derive(Debug, Clone, PartialEq)]
pub struct Wilcoxon {
    /// Differences given to the test (m, zeros included), after missing ones were dropped.
    pub n: usize,
    /// Zero differences, dropped before ranking (`zero_method="wilcox"`).
    pub n_zero: usize,
    /// Sum of the ranks of the positive differences (a > b).
    pub r_plus: f64,
    /// Sum of the ranks of the negative differences (a < b).
    pub r_minus: f64,
    /// min(R₊, R₋), SciPy's two-sided `statistic`.
    pub statistic: f64,
    /// Two-sided p-value, in [0, 1].
    pub p_value: f64,
    /// (R₊ − n(n + 1)/4)/σ for [`WilcoxonMethod::Normal`], else `None`.
    pub z: Option<f64>,
    /// Which null distribution gave the p-value.
    pub method: WilcoxonMethod,
}

/// Paired comparison of a and b: pair i is (a\[i\], b\[i\]) and the differences are a − b.
#[derive(Debug, Clone, PartialEq)]
pub struct Paired {
    /// Pairs used (both values and their difference finite).
    pub n_pairs: usize,
    /// Pairs dropped because a value or the difference was missing (NaN or ±∞).
    pub n_dropped: usize,
    /// Mean of a − b; `None` when `n_pairs == 0`.
    pub mean_diff: Option<f64>,
    /// Two-sided 95 % Student t interval of that mean; `None` when `n_pairs < 2`.
    pub ci95_diff: Option<(f64, f64)>,
    /// Pairs where a is better: a < b when lower is better, a > b otherwise.
    pub a_better: usize,
    /// Pairs where b is better.
    pub b_better: usize,
    /// Pairs where a == b.
    pub ties: usize,
    /// a_better / n_pairs; `None` when `n_pairs == 0` (as are the next two).
    pub frac_a_better: Option<f64>,
    /// b_better / n_pairs.
    pub frac_b_better: Option<f64>,
    /// ties / n_pairs.
    pub frac_ties: Option<f64>,
    /// Wilcoxon signed-rank test of the differences; `None` when no difference is nonzero.
    pub wilcoxon: Option<Wilcoxon>,
}

/// Paired comparison of `a` and `b` (same length, else [`StatsError::LengthMismatch`]). `lower_is_better` says
/// which way "better" points (true for errors, settling times, chattering).
pub fn paired(a: &[f64], b: &[f64], lower_is_better: bool) -> Result<Paired, StatsError> {
    if a.len() != b.len() {
        return Err(StatsError::LengthMismatch { what: "b", got: b.len(), expected: a.len() });
    }
    let diffs: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).filter(|d| d.is_finite()).collect();
    let n_pairs = diffs.len();
    let (mean_diff, std) = mean_std(&diffs);
    let ci95_diff = match (mean_diff, std) {
        (Some(m), Some(s)) => Some(t_interval(m, s, n_pairs)),
        _ => None,
    };
    let below = diffs.iter().filter(|&&d| d < 0.0).count();
    let above = diffs.iter().filter(|&&d| d > 0.0).count();
    let ties = n_pairs - below - above;
    let (a_better, b_better) = if lower_is_better { (below, above) } else { (above, below) };
    let frac = |k: usize| (n_pairs > 0).then(|| k as f64 / n_pairs as f64);
    Ok(Paired {
        n_pairs,
        n_dropped: a.len() - n_pairs,
        mean_diff,
        ci95_diff,
        a_better,
        b_better,
        ties,
        frac_a_better: frac(a_better),
        frac_b_better: frac(b_better),
        frac_ties: frac(ties),
        wilcoxon: wilcoxon(&diffs),
    })
}

/// Wilcoxon signed-rank test of the differences `diffs` (missing ones dropped first), as
/// `scipy.stats.wilcoxon(diffs)` with SciPy 1.17.1's defaults. `None` when no difference is nonzero.
pub fn wilcoxon(diffs: &[f64]) -> Option<Wilcoxon> {
    // (|d|, d > 0) of the nonzero differences, sorted by |d|.
    let mut abs: Vec<(f64, bool)> = Vec::with_capacity(diffs.len());
    let mut m = 0;
    for &d in diffs.iter().filter(|d| d.is_finite()) {
        m += 1;
        if d != 0.0 {
            abs.push((d.abs(), d > 0.0));
        }
    }
    let n = abs.len();
    if n == 0 {
        return None;
    }
    // Finite values: partial_cmp never fails (and is cheaper than total_cmp).
    abs.sort_unstable_by(|x, y| x.0.partial_cmp(&y.0).unwrap_or(std::cmp::Ordering::Equal));

    // Average ranks, doubled so that they are integers: a group of tied |d| at ranks i+1..=j gets (i+1+j)/2.
    let mut ranks2: Vec<u64> = Vec::with_capacity(n);
    let mut r_plus2: u64 = 0;
    let mut tie_correct = 0.0;
    let mut has_ties = false;
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && abs[j].0 == abs[i].0 {
            j += 1;
        }
        let rank2 = (i + 1 + j) as u64;
        for &(_, positive) in &abs[i..j] {
            ranks2.push(rank2);
            if positive {
                r_plus2 += rank2;
            }
        }
        let t = (j - i) as f64;
        if j - i > 1 {
            has_ties = true;
            tie_correct += t * t * t - t;
        }
        i = j;
    }
    let total2 = (n * (n + 1)) as u64;
    let r_plus = r_plus2 as f64 / 2.0;
    let r_minus = (total2 - r_plus2) as f64 / 2.0;
    let n_zero = m - n;

    // Both null distributions are symmetric (flipping every sign maps R₊ to its total minus R₊), so
    // P(R₊ ≥ r) = P(R₊ ≤ total − r) and p = min(1, 2 P(R₊ ≤ min(r, total − r))): only the lower half of the
    // distribution is counted, and only up to that point.
    let lower2 = r_plus2.min(total2 - r_plus2);
    let (method, p_value, z) = if m <= 50 && !has_ties && n_zero == 0 {
        // No ties: the ranks are 1..=n and R₊ is a whole number.
        (WilcoxonMethod::Exact, lower_tail_p(1..=n as u64, lower2 / 2, n), None)
    } else if m <= 13 {
        (WilcoxonMethod::Permutation, lower_tail_p(ranks2.iter().copied(), lower2, n), None)
    } else {
        let nf = n as f64;
        let mean = nf * (nf + 1.0) * 0.25;
        let se = ((nf * (nf + 1.0) * (2.0 * nf + 1.0) - tie_correct / 2.0) / 24.0).sqrt();
        let z = (r_plus - mean) / se;
        (WilcoxonMethod::Normal, (2.0 * normal_sf(z.abs())).min(1.0), Some(z))
    };
    Some(Wilcoxon { n: m, n_zero, r_plus, r_minus, statistic: r_plus.min(r_minus), p_value, z, method })
}

/// min(1, 2 P(S ≤ obs)) where S is the sum of a random subset of the n ranks (each in or out with probability ½;
/// doubled ranks and a doubled obs when ranks are tied): subset sums counted up to obs only, exactly in u64 (at most 2⁵⁰ subsets), then divided
/// by 2ⁿ (exact, as SciPy's float sums of the same dyadic fractions are).
fn lower_tail_p(ranks: impl Iterator<Item = u64>, obs: u64, n: usize) -> f64 {
    let obs = obs as usize;
    // counts of the subset sums 0..=reach so far; adding rank r: next[s] = cur[s] + cur[s − r]. Two buffers
    // (rather than one updated from the top down) make that a plain vectorisable sum of two slices.
    let mut cur = vec![0u64; obs + 1];
    let mut next = vec![0u64; obs + 1];
    cur[0] = 1;
    let mut reach = 0usize;
    for r in ranks {
        let r = r as usize;
        if r > obs {
            continue;
        }
        let top = (reach + r).min(obs);
        next[..r].copy_from_slice(&cur[..r]);
        for (out, (a, b)) in next[r..=top].iter_mut().zip(cur[r..=top].iter().zip(&cur[..=top - r])) {
            *out = a + b;
        }
        std::mem::swap(&mut cur, &mut next);
        reach = top;
    }
    let le: u64 = cur[..=reach].iter().sum();
    (2.0 * le as f64 / (n as f64).exp2()).min(1.0)
}
