//! Quantiles of Student's t and Beta distributions and the normal upper tail, from statrs' special functions.
//!
//! statrs (without default features) provides the regularised incomplete beta function I_x(a, b) and its inverse
//! (AS 109 with the AS R83 stopping rule); erfc is libm's (statrs' is ~1e−10 off in the tail). Its inverse stops once a Newton step is below about
//! 10^(−7.5), which leaves up to ~1e−14 relative; two Newton steps of our own on I_x(a, b) − p (with the
//! density from ln B(a, b)) bring it to the rounding of I_x itself.

use statrs::function::beta::{beta_reg, inv_beta_reg, ln_beta};

/// Quantile of the Beta(a, b) distribution: x with I_x(a, b) = p (`scipy.stats.beta.ppf(p, a, b)`).
///
/// NaN when p is not in [0, 1] or a, b are not positive and finite; 0 at p = 0 and 1 at p = 1.
pub fn beta_quantile(p: f64, a: f64, b: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) || !(a > 0.0 && a.is_finite() && b > 0.0 && b.is_finite()) {
        return f64::NAN;
    }
    if p == 0.0 {
        return 0.0;
    }
    if p == 1.0 {
        return 1.0;
    }
    let mut x = inv_beta_reg(a, b, p);
    let ln_b = ln_beta(a, b);
    for _ in 0..2 {
        if x <= 0.0 || x >= 1.0 {
            break;
        }
        let density = ((a - 1.0) * x.ln() + (b - 1.0) * (-x).ln_1p() - ln_b).exp();
        if !(density.is_finite() && density > 0.0) {
            break;
        }
        let next = x - (beta_reg(a, b, x) - p) / density;
        if !(next > 0.0 && next < 1.0) {
            break;
        }
        x = next;
    }
    x
}

/// Quantile of Student's t distribution with `df` degrees of freedom (`scipy.stats.t.ppf(p, df)`).
///
/// NaN when p is not in [0, 1] or df is not positive; ∓∞ at p = 0 and 1. df = 1 (Cauchy) and df = 2 use their
/// closed forms; otherwise t² = df·(1 − y)/y with y = I⁻¹_{2 min(p, 1 − p)}(df/2, 1/2), where 1 − y is taken from
/// the symmetric inverse I⁻¹_{1 − 2 min(p, 1 − p)}(1/2, df/2) when y > 1/2, so that large df lose no digits to
/// the cancellation.
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) || !(df > 0.0) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    if p == 0.5 {
        return 0.0;
    }
    // The tail probability, so that the quantile of the lower tail is computed and its sign put back.
    let tail = if p < 0.5 { p } else { 1.0 - p };
    let magnitude = if df == 1.0 {
        // Cauchy: F⁻¹(q) = tan(π(q − 1/2)), i.e. |t| = 1/tan(π q) for the tail q.
        1.0 / (std::f64::consts::PI * tail).tan()
    } else if df == 2.0 {
        // F⁻¹(q) = (2q − 1)/√(2q(1 − q)).
        (1.0 - 2.0 * tail) / (2.0 * tail * (1.0 - tail)).sqrt()
    } else {
        // P(|T| > t) = I_{df/(df + t²)}(df/2, 1/2) = 2 tail.
        let y = beta_quantile(2.0 * tail, 0.5 * df, 0.5);
        let one_minus_y = if y > 0.5 { beta_quantile(1.0 - 2.0 * tail, 0.5, 0.5 * df) } else { 1.0 - y };
        (df * one_minus_y / y).sqrt()
    };
    if p < 0.5 { -magnitude } else { magnitude }
}

/// Upper tail of the standard normal distribution, 1 − Φ(z) = erfc(z/√2)/2 (`scipy.special.ndtr(-z)`), accurate
/// to a few ulp far into the tail (no cancellation). NaN for NaN.
pub fn normal_sf(z: f64) -> f64 {
    if z.is_nan() {
        return f64::NAN;
    }
    0.5 * libm::erfc(z * std::f64::consts::FRAC_1_SQRT_2)
}
