//! Descriptive statistics of one sample and percentiles (NumPy's "linear", Hyndman–Fan 7; see the crate docs).

use crate::StatsError;
use crate::dist::student_t_quantile;

/// Descriptive statistics of one sample, over its valid (finite) values.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Values given, valid or missing.
    pub n: usize,
    /// Finite values, the only ones used below.
    pub n_valid: usize,
    /// Arithmetic mean; `None` when `n_valid == 0`.
    pub mean: Option<f64>,
    /// Sample standard deviation (denominator n − 1, `numpy.std(x, ddof=1)`); `None` when `n_valid < 2`.
    pub std: Option<f64>,
    /// Two-sided 95 % Student t interval of the mean, mean ± t₀.₉₇₅(n − 1)·std/√n; `None` when `n_valid < 2`.
    pub ci95_mean: Option<(f64, f64)>,
    /// Smallest valid value; `None` when `n_valid == 0` (as are all the percentiles).
    pub min: Option<f64>,
    /// 5th percentile (NumPy linear).
    pub p5: Option<f64>,
    /// 25th percentile.
    pub p25: Option<f64>,
    /// 50th percentile.
    pub median: Option<f64>,
    /// 75th percentile.
    pub p75: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// Largest valid value.
    pub max: Option<f64>,
}

impl Summary {
    /// Statistics of `values`, ignoring (but counting) NaN and ±∞. Copies the valid values once and sorts them.
    pub fn of(values: &[f64]) -> Summary {
        let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        sorted.sort_unstable_by(cmp);
        let n_valid = sorted.len();
        let (mean, std) = mean_std(&sorted);
        let ci95_mean = match (mean, std) {
            (Some(m), Some(s)) => Some(t_interval(m, s, n_valid)),
            _ => None,
        };
        let at = |p: f64| (n_valid > 0).then(|| percentile_of_sorted(&sorted, p));
        Summary {
            n: values.len(),
            n_valid,
            mean,
            std,
            ci95_mean,
            min: sorted.first().copied(),
            p5: at(5.0),
            p25: at(25.0),
            median: at(50.0),
            p75: at(75.0),
            p95: at(95.0),
            max: sorted.last().copied(),
        }
    }
}

/// Mean and sample standard deviation (two passes, as NumPy) of values that are all finite.
pub(crate) fn mean_std(values: &[f64]) -> (Option<f64>, Option<f64>) {
    let n = values.len();
    if n == 0 {
        return (None, None);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (Some(mean), None);
    }
    let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    (Some(mean), Some((ss / (n - 1) as f64).sqrt()))
}

/// mean ± t₀.₉₇₅(n − 1)·std/√n, for n ≥ 2.
pub(crate) fn t_interval(mean: f64, std: f64, n: usize) -> (f64, f64) {
    let half = student_t_quantile(0.975, (n - 1) as f64) * std / (n as f64).sqrt();
    (mean - half, mean + half)
}

/// NumPy's `_lerp(a, b, t)`: a + (b − a)t, or b − (b − a)(1 − t) when t ≥ 0.5 (exact at both ends).
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    let diff = b - a;
    if t >= 0.5 { b - diff * (1.0 - t) } else { a + diff * t }
}

/// Where percentile p (in [0, 100]) of n ≥ 1 sorted values falls: the lower index and the weight of the next.
fn virtual_index(n: usize, p: f64) -> (usize, f64) {
    // As NumPy: q = p/100, h = (n − 1)q.
    let h = (n - 1) as f64 * (p / 100.0);
    if h >= (n - 1) as f64 {
        return (n - 1, 0.0);
    }
    let lo = h.floor();
    (lo as usize, h - lo)
}

fn percentile_of_sorted(sorted: &[f64], p: f64) -> f64 {
    let (lo, g) = virtual_index(sorted.len(), p);
    // virtual_index gives g = 0 at the last index; at g = 0 NumPy's lerp returns x_lo.
    if g > 0.0 { lerp(sorted[lo], sorted[lo + 1], g) } else { sorted[lo] }
}

fn check_percents(ps: &[f64]) -> Result<(), StatsError> {
    match ps.iter().find(|p| !(0.0..=100.0).contains(*p)) {
        Some(&p) => Err(StatsError::PercentOutOfRange { p }),
        None => Ok(()),
    }
}

/// Percentiles `ps` (in percent, any order) of the valid values of `values`, in the order of `ps`.
///
/// `values` is the caller's scratch buffer: it is reordered in place (its missing values moved to the end). Errors:
/// a p outside [0, 100] ([`StatsError::PercentOutOfRange`]), no valid value ([`StatsError::NoValidValues`]).
/// Allocates only the returned vector; [`percentiles_into`] allocates nothing.
pub fn percentiles(values: &mut [f64], ps: &[f64]) -> Result<Vec<f64>, StatsError> {
    let mut out = vec![0.0; ps.len()];
    percentiles_into(values, ps, &mut out)?;
    Ok(out)
}

/// Order of finite values (all values compared here are finite, so `partial_cmp` never fails; it is cheaper than
/// `total_cmp`, and −0 = +0 as in NumPy's sort).
fn cmp(a: &f64, b: &f64) -> std::cmp::Ordering {
    a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal)
}

/// At most this many percentiles are found by selection; more by a sort.
const MAX_SELECTED: usize = 8;

/// Puts the order statistics `targets` (sorted, distinct, all within `values`) in place: each target index then
/// holds the value a full sort would put there. Selects the middle target, then recurses on either side, so k
/// targets cost O(n log k) instead of the O(n k) of k independent selections.
fn multi_select(values: &mut [f64], offset: usize, targets: &[usize]) {
    if targets.is_empty() {
        return;
    }
    let mid = targets.len() / 2;
    let t = targets[mid] - offset;
    let (left, _, right) = values.select_nth_unstable_by(t, cmp);
    multi_select(left, offset, &targets[..mid]);
    multi_select(right, offset + t + 1, &targets[mid + 1..]);
}

/// [`percentiles`] writing into `out`, which must have the length of `ps` ([`StatsError::LengthMismatch`]).
///
/// Up to 8 percentiles are found by selection (`select_nth_unstable` of the middle one needed, then of either
/// side's: O(n log k)); more by one in-place sort.
pub fn percentiles_into(values: &mut [f64], ps: &[f64], out: &mut [f64]) -> Result<(), StatsError> {
    if out.len() != ps.len() {
        return Err(StatsError::LengthMismatch { what: "out", got: out.len(), expected: ps.len() });
    }
    check_percents(ps)?;
    // Move the valid values to the front, keeping nothing else.
    let mut n = 0;
    for i in 0..values.len() {
        if values[i].is_finite() {
            values.swap(i, n);
            n += 1;
        }
    }
    let valid = &mut values[..n];
    if n == 0 {
        return Err(StatsError::NoValidValues);
    }
    if ps.len() > MAX_SELECTED {
        valid.sort_unstable_by(cmp);
        for (o, &p) in out.iter_mut().zip(ps) {
            *o = percentile_of_sorted(valid, p);
        }
        return Ok(());
    }
    // The order statistics needed: i, and i + 1 when its weight is not 0 (at weight 0 NumPy's a + (b − a)·0
    // is a exactly, so b is not needed).
    let mut targets = [0usize; 2 * MAX_SELECTED];
    let mut k = 0;
    for &p in ps {
        let (lo, g) = virtual_index(n, p);
        targets[k] = lo;
        k += 1;
        if g > 0.0 {
            targets[k] = lo + 1;
            k += 1;
        }
    }
    let targets = &mut targets[..k];
    targets.sort_unstable();
    let mut distinct = 0;
    for i in 0..targets.len() {
        if i == 0 || targets[i] != targets[distinct - 1] {
            targets[distinct] = targets[i];
            distinct += 1;
        }
    }
    multi_select(valid, 0, &targets[..distinct]);
    for (o, &p) in out.iter_mut().zip(ps) {
        let (lo, g) = virtual_index(n, p);
        *o = if g > 0.0 { lerp(valid[lo], valid[lo + 1], g) } else { valid[lo] };
    }
    Ok(())
}
