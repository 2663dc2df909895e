//! Quantiles of Student's t and Beta distributions and the normal upper tail, from statrs' special functions.
//!
//! statrs (without default features) provides the regularised incomplete beta function I_x(a, b) and its inverse
//! (AS 109 with the AS R83 stopping rule); erfc is libm's (statrs' is ~1e−10 off in the tail). statrs' I_x takes
//! its prefactor from ln Γ(a + b) − ln Γ(a) − ln Γ(b), which loses ~1e−12 relative at a + b of a few thousand (the
//! run counts of a study), so `beta_quantile` polishes statrs' inverse with Newton steps on our own I_x: the same
//! continued fraction, with the prefactor written around the mode (Stirling's remainder, ln1p). The quantiles then
//! agree with SciPy (Boost) to ~1e−14 relative over n ≤ 20 000 (tests/scipy.rs).

use statrs::function::beta::inv_beta_reg;
use statrs::function::gamma::ln_gamma;

/// ½ ln 2π.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// Stirling's remainder δ(z) = ln Γ(z) − [(z − ½) ln z − z + ½ ln 2π], for z > 0: its asymptotic series for
/// z ≥ 10 (truncation below 1e−17 there), otherwise from statrs' ln Γ (where both terms are small).
fn stirling_delta(z: f64) -> f64 {
    if z >= 10.0 {
        let r = 1.0 / z;
        let r2 = r * r;
        r * (1.0 / 12.0
            - r2 * (1.0 / 360.0
                - r2 * (1.0 / 1260.0
                    - r2 * (1.0 / 1680.0 - r2 * (1.0 / 1188.0 - r2 * (691.0 / 360_360.0 - r2 / 156.0))))))
    } else {
        ln_gamma(z) - ((z - 0.5) * z.ln() - z + HALF_LN_2PI)
    }
}

/// ln[x^a (1 − x)^b / B(a, b)], without the cancellation of ln Γ(a + b) − ln Γ(a) − ln Γ(b) + a ln x + …, whose
/// terms are each of size (a + b) ln(a + b) (≈ 1.3e4 at a + b = 2000, so ~1e−12 lost): written as
/// a ln(x(a + b)/a) + b ln((1 − x)(a + b)/b) + ½ ln(ab/(a + b)) − ½ ln 2π − δ(a) − δ(b) + δ(a + b), where the
/// first two terms are small near the mode a/(a + b) and taken by ln1p there.
fn ln_prefactor(a: f64, b: f64, x: f64) -> f64 {
    let ab = a + b;
    // x(a + b)/a − 1 and (1 − x)(a + b)/b − 1 = (a − x(a + b))/b, the latter without forming 1 − x.
    let wa = (x * ab - a) / a;
    let wb = (a - x * ab) / b;
    let term_a = if wa.abs() < 0.5 { a * wa.ln_1p() } else { a * (x.ln() + (ab / a).ln()) };
    let ln_y = if x < 0.5 { (-x).ln_1p() } else { (1.0 - x).ln() };
    let term_b = if wb.abs() < 0.5 { b * wb.ln_1p() } else { b * (ln_y + (ab / b).ln()) };
    term_a + term_b + 0.5 * (a * b / ab).ln() - HALF_LN_2PI - stirling_delta(a) - stirling_delta(b) + stirling_delta(ab)
}

/// The continued fraction of I_x(a, b) (modified Lentz, Numerical Recipes' `betacf`), fast for
/// x < (a + 1)/(a + b + 2): I_x(a, b) = x^a (1 − x)^b / (a B(a, b)) · cf. `y` is 1 − x, passed separately
/// because the first denominator, 1 − (a + b)x/(a + 1) = ((a + 1)y − (b − 1)x)/(a + 1), cancels when x is near 1
/// and 1 − x has been rounded (the upper tail of a small-a distribution), while y itself is exact there.
fn beta_cf(a: f64, b: f64, x: f64, y: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let guard = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / guard(((a + 1.0) * y - (b - 1.0) * x) / qap);
    let mut h = d;
    for m in 1..100_000 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        let step = d * c;
        h *= step;
        if (step - 1.0).abs() <= f64::EPSILON {
            break;
        }
    }
    h
}

/// I_x(a, b) − p for 0 < x < 1, accurate in absolute terms (the upper tail is formed as (1 − p) − Q, never as
/// 1 − Q − p), and ln of the prefactor x^a (1 − x)^b / B(a, b) for the density.
fn ibeta_residual(a: f64, b: f64, x: f64, p: f64) -> (f64, f64) {
    let ln_pre = ln_prefactor(a, b, x);
    let pre = ln_pre.exp();
    let residual = if x < (a + 1.0) / (a + b + 2.0) {
        pre * beta_cf(a, b, x, 1.0 - x) / a - p
    } else {
        (1.0 - p) - pre * beta_cf(b, a, 1.0 - x, x) / b
    };
    (residual, ln_pre)
}

/// Quantile of the Beta(a, b) distribution: x with I_x(a, b) = p (`scipy.stats.beta.ppf(p, a, b)`).
///
/// NaN when p is not in [0, 1] or a, b are not positive and finite; 0 at p = 0 and 1 at p = 1. Starts from
/// statrs' `inv_beta_reg` (AS 109) and takes up to three Newton steps on our own I_x(a, b) (see `ln_prefactor`),
/// which keep ~1e−15 relative where statrs' I_x loses ~1e−12 to ln Γ at a + b of a few thousand.
pub fn beta_quantile(p: f64, a: f64, b: f64) -> f64 {
    let shape_ok = |v: f64| v > 0.0 && v.is_finite();
    if !((0.0..=1.0).contains(&p) && shape_ok(a) && shape_ok(b)) {
        return f64::NAN;
    }
    if p == 0.0 {
        return 0.0;
    }
    if p == 1.0 {
        return 1.0;
    }
    let mut x = inv_beta_reg(a, b, p);
    for _ in 0..3 {
        if !(x > 0.0 && x < 1.0) {
            break;
        }
        let (residual, ln_pre) = ibeta_residual(a, b, x, p);
        // Density x^(a−1) (1 − x)^(b−1) / B(a, b).
        let density = (ln_pre - x.ln() - (-x).ln_1p()).exp();
        if !(density.is_finite() && density > 0.0) {
            break;
        }
        let next = x - residual / density;
        if !(next > 0.0 && next < 1.0) || next == x {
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
    // `df > 0.0` is false for NaN too.
    if !((0.0..=1.0).contains(&p) && df > 0.0) {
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
