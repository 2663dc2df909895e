//! A binomial proportion with its Clopper–Pearson exact 95 % interval.

use crate::StatsError;
use crate::dist::beta_quantile;

/// successes out of n, with its Clopper–Pearson ("exact") two-sided 95 % interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Proportion {
    /// k.
    pub successes: u64,
    /// Trials.
    pub n: u64,
    /// k/n; `None` when n = 0.
    pub fraction: Option<f64>,
    /// (Beta(k, n − k + 1) quantile at 0.025, Beta(k + 1, n − k) quantile at 0.975); the lower bound is 0 at k = 0
    /// and the upper 1 at k = n; `None` when n = 0.
    pub ci95: Option<(f64, f64)>,
}

/// k = `successes` out of `n` with its Clopper–Pearson 95 % interval
/// (`scipy.stats.binomtest(k, n).proportion_ci(0.95, method="exact")`). Err when successes > n.
pub fn proportion(successes: u64, n: u64) -> Result<Proportion, StatsError> {
    if successes > n {
        return Err(StatsError::SuccessesExceedTrials { successes, n });
    }
    if n == 0 {
        return Ok(Proportion { successes, n, fraction: None, ci95: None });
    }
    let (k, nf) = (successes as f64, n as f64);
    let lo = if successes == 0 { 0.0 } else { beta_quantile(0.025, k, nf - k + 1.0) };
    let hi = if successes == n { 1.0 } else { beta_quantile(0.975, k + 1.0, nf - k) };
    Ok(Proportion { successes, n, fraction: Some(k / nf), ci95: Some((lo, hi)) })
}
