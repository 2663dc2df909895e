//! Metrics of a run on the true tracking error q̄ = q − q_d and the applied torque τ, on the step grid tₙ = n·h,
//! and the paper's fixed-time bounds.
//!
//! Integrals use the trapezoid rule on the grid. The fixed-time bounds come from Lemma 1 (Eq. 4) applied as in the
//! paper: for V̇ ≤ −2^((p+1)/2) k V^((p+1)/2) − 2^((r+1)/2) n^((1−r)/2) k' V^((r+1)/2) (0 < p < 1 < r),
//!
//! ```text
//!   T ≤ 1/(2^((p+1)/2) k (1 − (p+1)/2)) + 1/(2^((r+1)/2) n^((1−r)/2) k' ((r+1)/2 − 1)),
//! ```
//!
//! with (K₁, ω₁, K₂, ω₂) for T₁ (Eq. 25), (k₁, ψ₁, k₂, ψ₂) for T₂ (Eq. 35) and (k̄₁, ψ₁₁, k̄₂, ψ₂₂) for T₃ (the
//! q̄̇ = −k̄₁⌈q̄⌋^ψ₁₁ − k̄₂⌈q̄⌋^ψ₂₂ phase with V₃ = ½Σq̄²). n is the number of joints.

/// The paper's fixed-time bounds in s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedTimeBounds {
    pub t1: f64,
    pub t2: f64,
    pub t3: f64,
}

impl FixedTimeBounds {
    pub fn total(&self) -> f64 {
        self.t1 + self.t2 + self.t3
    }
}

/// Lemma-1 bound for gains (k, p < 1) and (k', r > 1) in n dimensions, as in Eqs. 25 and 35.
pub fn lemma1_bound(k: f64, p: f64, k_prime: f64, r: f64, n: usize) -> f64 {
    let a = (p + 1.0) / 2.0;
    let b = (r + 1.0) / 2.0;
    let n = n as f64;
    1.0 / (2f64.powf(a) * k * (1.0 - a)) + 1.0 / (2f64.powf(b) * n.powf((1.0 - r) / 2.0) * k_prime * (b - 1.0))
}

/// Settings of the metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsConfig {
    /// Start of the steady-state window in s.
    pub transient_time: f64,
    /// Settling tolerance in rad.
    pub settling_tolerance: f64,
    /// Width in s of the centred moving average for the high-frequency torque rms.
    pub hf_window: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self { transient_time: 5.0, settling_tolerance: 1e-3, hf_window: 0.02 }
    }
}

/// Metrics per joint (see `result::Metrics` for units).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metrics {
    pub iae: Vec<f64>,
    pub ise: Vec<f64>,
    pub itae: Vec<f64>,
    pub rms_error: Vec<f64>,
    /// `None` when no grid point lies at or after the transient time.
    pub rms_error_after_transient: Vec<Option<f64>>,
    /// `None` when no grid point lies at or after the transient time.
    pub max_abs_error_after_transient: Vec<Option<f64>>,
    pub settling_time: Vec<Option<f64>>,
    pub control_effort: Vec<f64>,
    pub control_tv_rate: Vec<f64>,
    /// `None` when no grid point lies at or after the transient time.
    pub control_hf_rms: Vec<Option<f64>>,
    pub max_abs_torque: Vec<f64>,
    pub fixed_time_bounds: Option<FixedTimeBounds>,
    pub steps: u64,
}

/// Weight of sample k of n in the trapezoid rule (before the factor h): ½ at both ends, 1 inside. Multiplying by 1
/// is exact, so `w·v` summed in order gives the bits of the textbook loop.
#[inline(always)]
fn trapezoid_weight(k: usize, first: usize, n: usize) -> f64 {
    if k == first || k + 1 == n { 0.5 } else { 1.0 }
}

/// The sums of one joint's error series, in one pass (each in grid order, as separate loops would give).
struct ErrorSums {
    /// Trapezoid sums (without the factor h) of |q̄|, q̄², t|q̄| and, from `steady` on, q̄².
    abs: f64,
    sq: f64,
    t_abs: f64,
    tail_sq: f64,
    /// max |q̄| from `steady` on (0 if empty).
    tail_max: f64,
    /// The last index with |q̄| ≥ the settling tolerance.
    last_above: Option<usize>,
}

fn error_sums(e: &[f64], h: f64, steady: usize, tolerance: f64) -> ErrorSums {
    let n = e.len();
    let (mut abs, mut sq, mut t_abs, mut tail_sq, mut tail_max) = (0.0, 0.0, 0.0, 0.0, 0.0f64);
    let mut last_above = None;
    let steady = steady.min(n);
    let mut whole = |k: usize, x: f64| {
        let w = trapezoid_weight(k, 0, n);
        let a = x.abs();
        abs += w * a;
        sq += w * (x * x);
        t_abs += w * (k as f64 * h * a);
        if a >= tolerance {
            last_above = Some(k);
        }
    };
    for (k, &x) in e[..steady].iter().enumerate() {
        whole(k, x);
    }
    for (k, &x) in e.iter().enumerate().skip(steady) {
        whole(k, x);
        tail_sq += trapezoid_weight(k, steady, n) * (x * x);
        tail_max = tail_max.max(x.abs());
    }
    ErrorSums { abs, sq, t_abs, tail_sq, tail_max, last_above }
}

/// The trapezoid integral from the sum of weighted samples: 0 for fewer than two samples.
fn trapezoid_of(sum: f64, n: usize, h: f64) -> f64 {
    if n < 2 { 0.0 } else { sum * h }
}

/// Computes the metrics from the full-resolution series: `err[i][n]` = q̄ᵢ(tₙ), `tau[i][n]` = τᵢ(tₙ), n = 0..=steps.
/// One pass over each series (plus the high-frequency residual's pass over the torque after the transient).
pub fn compute(err: &[Vec<f64>], tau: &[Vec<f64>], h: f64, cfg: &MetricsConfig) -> Metrics {
    compute_with(err, tau, h, cfg, &mut Vec::new())
}

/// [`compute`] with the moving average's prefix sums in `prefix`, a buffer the caller keeps between runs (a new one
/// of a long run is fresh pages, faulted in on first use).
pub fn compute_with(err: &[Vec<f64>], tau: &[Vec<f64>], h: f64, cfg: &MetricsConfig, prefix: &mut Vec<f64>) -> Metrics {
    let len = err.first().map_or(0, Vec::len);
    let steps = len.saturating_sub(1);
    let duration = steps as f64 * h;
    // First grid index with t ≥ transient_time (with a little slack for round-off in n·h).
    let first_steady = ((cfg.transient_time / h) - 1e-9).ceil().max(0.0) as usize;
    let has_steady = first_steady < len;
    let steady = first_steady.min(len);
    let half = ((cfg.hf_window / h) / 2.0).round() as usize;
    let mut m = Metrics { steps: steps as u64, ..Metrics::default() };
    // The moving average's prefix sums: one buffer for every joint (a fresh one per joint would be fresh pages).
    for (e, u) in err.iter().zip(tau) {
        let n = e.len();
        let sums = error_sums(e, h, steady, cfg.settling_tolerance);
        let ise = trapezoid_of(sums.sq, n, h);
        m.iae.push(trapezoid_of(sums.abs, n, h));
        m.ise.push(ise);
        m.itae.push(trapezoid_of(sums.t_abs, n, h));
        m.rms_error.push(if duration > 0.0 { (ise / duration).sqrt() } else { e.first().map_or(0.0, |x| x.abs()) });
        let tail_len = n.saturating_sub(steady);
        let span = (tail_len.saturating_sub(1)) as f64 * h;
        let rms_tail = if span > 0.0 {
            (trapezoid_of(sums.tail_sq, tail_len, h) / span).sqrt()
        } else {
            e.get(steady).map_or(0.0, |x| x.abs())
        };
        m.rms_error_after_transient.push(has_steady.then_some(rms_tail));
        m.max_abs_error_after_transient.push(has_steady.then_some(sums.tail_max));
        // Settling: the first grid time after which |q̄| stays below the tolerance.
        m.settling_time.push(match sums.last_above {
            None => Some(0.0),
            Some(k) if k + 1 < len => Some((k + 1) as f64 * h),
            Some(_) => None,
        });
        // Torque: effort, total variation, peak and the prefix sums of the moving average, in one pass.
        let nu = u.len();
        let (mut effort, mut tv, mut peak, mut acc) = (0.0, -0.0, 0.0f64, 0.0);
        prefix.clear();
        prefix.resize(nu + 1, 0.0);
        let mut prev = u.first().copied().unwrap_or(0.0);
        for ((k, &x), p) in u.iter().enumerate().zip(&mut prefix[1..]) {
            effort += trapezoid_weight(k, 0, nu) * (x * x);
            if k > 0 {
                tv += (x - prev).abs();
            }
            prev = x;
            peak = peak.max(x.abs());
            acc += x;
            *p = acc;
        }
        m.control_effort.push(trapezoid_of(effort, nu, h));
        m.control_tv_rate.push(if duration > 0.0 { tv / duration } else { 0.0 });
        m.control_hf_rms.push(has_steady.then(|| hf_rms(u, prefix, half, steady)));
        m.max_abs_torque.push(peak);
    }
    m
}

/// RMS over n ≥ from of u minus its centred moving average over 2·half + 1 samples (the window is cut at the ends),
/// with `prefix[k]` = u₀ + … + u_{k−1}.
fn hf_rms(u: &[f64], prefix: &[f64], half: usize, from: usize) -> f64 {
    let n = u.len();
    if n == 0 || from >= n {
        return 0.0;
    }
    let residual = |k: usize| {
        let lo = k.saturating_sub(half);
        let hi = (k + half).min(n - 1);
        let mean = (prefix[hi + 1] - prefix[lo]) / (hi + 1 - lo) as f64;
        (u[k] - mean).powi(2)
    };
    // Where the window is whole (half ≤ k < n − half) it has 2·half + 1 samples: the same division, without the
    // clamping; before and after, the general form. The sum runs in grid order either way.
    let s1 = half.max(from).min(n);
    let s2 = n.saturating_sub(half).max(s1);
    let mut sum2 = 0.0;
    for k in from..s1 {
        sum2 += residual(k);
    }
    if s1 < s2 {
        let width = (2 * half + 1) as f64;
        let whole = u[s1..s2].iter().zip(&prefix[s1 + half + 1..]).zip(&prefix[s1 - half..]);
        for ((x, hi), lo) in whole {
            sum2 += (x - (hi - lo) / width).powi(2);
        }
    }
    for k in s2..n {
        sum2 += residual(k);
    }
    (sum2 / (n - from) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrals_of_a_known_error() {
        // q̄ = e^(−t) on [0, 10]: IAE = ISE·2 = 1 − e^(−10) etc.
        let h = 1e-3;
        let n = 10_000;
        let e: Vec<f64> = (0..=n).map(|k| (-(k as f64) * h).exp()).collect();
        let u: Vec<f64> = (0..=n).map(|k| if k % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let cfg = MetricsConfig { transient_time: 5.0, settling_tolerance: 1e-3, hf_window: 0.02 };
        let m = compute(&[e], &[u], h, &cfg);
        let t_end = 10.0f64;
        assert!((m.iae[0] - (1.0 - (-t_end).exp())).abs() < 1e-6);
        assert!((m.ise[0] - 0.5 * (1.0 - (-2.0 * t_end).exp())).abs() < 1e-6);
        // ∫ t e^(−t) = 1 − (1 + T) e^(−T).
        assert!((m.itae[0] - (1.0 - (1.0 + t_end) * (-t_end).exp())).abs() < 1e-6);
        // |q̄| < 1e-3 once t > ln 1000 = 6.9078.
        let ts = m.settling_time[0].unwrap_or(f64::NAN);
        assert!((ts - 1000f64.ln()).abs() <= h, "{ts}");
        assert!((m.max_abs_error_after_transient[0].unwrap_or(f64::NAN) - (-5.0f64).exp()).abs() < 1e-12);
        // Alternating ±1: TV = 2 per step, rate = 2/h; HF rms = 20/21; effort = duration.
        assert!((m.control_tv_rate[0] - 2.0 / h).abs() < 1e-6);
        // A 21-sample window of ±1 has mean ±1/21, so every residual is 20/21 (except the last 10, cut windows).
        let hf = m.control_hf_rms[0].unwrap_or(f64::NAN);
        assert!((hf - 20.0 / 21.0).abs() < 2e-3, "{hf}");
        assert!((m.control_effort[0] - t_end).abs() < 1e-9);
        assert_eq!(m.max_abs_torque[0], 1.0);
    }

    #[test]
    fn settling_is_null_when_never_settled_and_zero_when_always() {
        let cfg = MetricsConfig::default();
        let m = compute(&[vec![1.0; 100], vec![0.0; 100]], &[vec![0.0; 100], vec![0.0; 100]], 0.1, &cfg);
        assert_eq!(m.settling_time, vec![None, Some(0.0)]);
        // 100 points at h = 0.1 end at 9.9 s, past the 5 s transient, so the window exists.
        assert!(m.rms_error_after_transient[0].is_some());
        let short = compute(&[vec![1.0; 10]], &[vec![0.0; 10]], 0.1, &cfg);
        assert_eq!(short.rms_error_after_transient, vec![None]);
        assert_eq!(short.control_hf_rms, vec![None]);
    }

    #[test]
    fn paper_bounds() {
        // T₂ (Eq. 35) with k₁ = 28, ψ₁ = 0.7, k₂ = 5, ψ₂ = 1.01, n = 2.
        let t2 = lemma1_bound(28.0, 0.7, 5.0, 1.01, 2);
        let by_hand =
            1.0 / (2f64.powf(0.85) * 28.0 * 0.15) + 1.0 / (2f64.powf(1.005) * 2f64.powf(-0.005) * 5.0 * 0.005);
        assert!((t2 - by_hand).abs() < 1e-9);
        assert!((t2 - 20.13).abs() < 0.01, "{t2}");
    }

    /// The one-pass metrics give the bits of the straightforward one-loop-per-metric code they replaced, for series
    /// shorter than, as long as and longer than the transient and the moving-average window.
    #[test]
    fn one_pass_matches_the_reference_bit_for_bit() {
        let cfg = MetricsConfig { transient_time: 0.05, settling_tolerance: 0.3, hf_window: 0.02 };
        for len in [0, 1, 2, 3, 7, 10, 11, 12, 20, 21, 22, 50, 51, 52, 53, 500] {
            let series = |a: f64| -> Vec<f64> {
                (0..len).map(|k| ((k as f64 + a) * 0.37).sin() * (-0.01 * k as f64).exp()).collect()
            };
            let err = [series(0.0), series(1.5)];
            let tau = [series(3.0), series(-2.0)];
            let (got, want) = (compute(&err, &tau, 1e-3, &cfg), compute_reference(&err, &tau, 1e-3, &cfg));
            assert_eq!(format!("{got:?}"), format!("{want:?}"), "len {len}");
            let bits = |m: &Metrics| -> Vec<u64> {
                let mut v: Vec<f64> = [&m.iae, &m.ise, &m.itae, &m.rms_error, &m.control_effort, &m.control_tv_rate]
                    .into_iter()
                    .flatten()
                    .copied()
                    .chain(m.max_abs_torque.iter().copied())
                    .collect();
                for o in [
                    &m.rms_error_after_transient,
                    &m.max_abs_error_after_transient,
                    &m.settling_time,
                    &m.control_hf_rms,
                ] {
                    v.extend(o.iter().map(|x| x.unwrap_or(f64::NAN)));
                }
                v.into_iter().map(f64::to_bits).collect()
            };
            assert_eq!(bits(&got), bits(&want), "len {len}");
        }
    }

    // The code the one-pass version replaced, kept as the reference.
    /// Trapezoid rule of the samples y on a uniform grid of step h.
    fn trapezoid(y: impl ExactSizeIterator<Item = f64>, h: f64) -> f64 {
        let n = y.len();
        let mut sum = 0.0;
        for (k, v) in y.enumerate() {
            sum += if k == 0 || k + 1 == n { 0.5 * v } else { v };
        }
        if n < 2 { 0.0 } else { sum * h }
    }

    /// Computes the metrics from the full-resolution series: `err[i][n]` = q̄ᵢ(tₙ), `tau[i][n]` = τᵢ(tₙ), n = 0..=steps.
    fn compute_reference(err: &[Vec<f64>], tau: &[Vec<f64>], h: f64, cfg: &MetricsConfig) -> Metrics {
        let len = err.first().map_or(0, Vec::len);
        let steps = len.saturating_sub(1);
        let duration = steps as f64 * h;
        // First grid index with t ≥ transient_time (with a little slack for round-off in n·h).
        let first_steady = ((cfg.transient_time / h) - 1e-9).ceil().max(0.0) as usize;
        let has_steady = first_steady < len;
        let steady = first_steady.min(len);
        let half = ((cfg.hf_window / h) / 2.0).round() as usize;
        let mut m = Metrics { steps: steps as u64, ..Metrics::default() };
        for (e, u) in err.iter().zip(tau) {
            let iae = trapezoid(e.iter().map(|x| x.abs()), h);
            let ise = trapezoid(e.iter().map(|x| x * x), h);
            let itae = trapezoid(e.iter().enumerate().map(|(k, x)| k as f64 * h * x.abs()), h);
            m.iae.push(iae);
            m.ise.push(ise);
            m.itae.push(itae);
            m.rms_error.push(if duration > 0.0 { (ise / duration).sqrt() } else { e.first().map_or(0.0, |x| x.abs()) });
            let tail = &e[steady..];
            let span = (tail.len().saturating_sub(1)) as f64 * h;
            let rms_tail = if span > 0.0 {
                (trapezoid(tail.iter().map(|x| x * x), h) / span).sqrt()
            } else {
                tail.first().map_or(0.0, |x| x.abs())
            };
            m.rms_error_after_transient.push(has_steady.then_some(rms_tail));
            m.max_abs_error_after_transient.push(has_steady.then(|| tail.iter().fold(0.0, |a: f64, x| a.max(x.abs()))));
            // Settling: the first grid time after which |q̄| stays below the tolerance.
            let last_above = e.iter().rposition(|x| x.abs() >= cfg.settling_tolerance);
            m.settling_time.push(match last_above {
                None => Some(0.0),
                Some(k) if k + 1 < len => Some((k + 1) as f64 * h),
                Some(_) => None,
            });
            m.control_effort.push(trapezoid(u.iter().map(|x| x * x), h));
            let tv: f64 = u.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
            m.control_tv_rate.push(if duration > 0.0 { tv / duration } else { 0.0 });
            m.control_hf_rms.push(has_steady.then(|| hf_rms_reference(u, half, steady)));
            m.max_abs_torque.push(u.iter().fold(0.0, |a: f64, x| a.max(x.abs())));
        }
        m
    }

    /// RMS over n ≥ from of u minus its centred moving average over 2·half + 1 samples (the window is cut at the ends).
    fn hf_rms_reference(u: &[f64], half: usize, from: usize) -> f64 {
        let n = u.len();
        if n == 0 || from >= n {
            return 0.0;
        }
        let mut prefix = Vec::with_capacity(n + 1);
        prefix.push(0.0);
        let mut acc = 0.0;
        for x in u {
            acc += x;
            prefix.push(acc);
        }
        let mut sum2 = 0.0;
        for k in from..n {
            let lo = k.saturating_sub(half);
            let hi = (k + half).min(n - 1);
            let mean = (prefix[hi + 1] - prefix[lo]) / (hi + 1 - lo) as f64;
            sum2 += (u[k] - mean).powi(2);
        }
        (sum2 / (n - from) as f64).sqrt()
    }
}
