//! Signed powers ⌈x⌋^a = sign(x)|x|^a (the paper's notation, Section 2), two exponents at a time: the FoFtNTSM
//! evaluates six of them per joint and control step (Eqs. 10 and 13), in a chain (q̄ → e → s → τ), so their latency
//! is most of the controller's cost.
//!
//! [`PowerPair`] writes |x| = 2^k · m with m in [1, 2) and d = m − cᵢ, where cᵢ is the midpoint of the i-th of 128
//! equal subintervals of [1, 2) (so |d| ≤ 2⁻⁸, and d is exact), and takes |x|^a = 2^(ka) · Σⱼ pⱼ dʲ with 2^(ka) and
//! the Taylor coefficients pⱼ = binom(a, j)·cᵢ^(a−j) of m^a at cᵢ from tables built once per exponent (cᵢ^a and
//! 2^(ka) by `libm::pow`, pure Rust), to degree 6 (truncation below 2⁻⁵⁶). That is a few bit operations and table
//! loads, one subtraction, a degree-6 polynomial in Estrin's order and one product, for both exponents at once in
//! one SSE2 register on x86-64: no logarithm, no exponential and no division on the controller's critical path, and
//! d needs no table load, so the polynomial starts while the coefficients load. The result is within 3 ulp of
//! `libm::pow` over the table's range (tested), closer than e^(a ln|x|) in double precision, whose error grows with
//! |a ln|x|| (120 ulp at worst over the same inputs, measured in the same test). Lanes outside the table's range of
//! k (|x| < 2⁻⁸⁰ or ≥ 2⁴⁸, zero, subnormal, infinite or NaN) take e^(a ln|x|) through the [`ln`] and [`exp`] below.
//!
//! [`ln`] and [`exp`] follow the fdlibm algorithms (argument reduction by powers of two with a split ln 2, then the
//! same rational approximations), written without branches on the lane values. Rust never contracts a·b + c into an
//! FMA, and every step here is an IEEE operation or a table load, so the results are the same bits on every machine.
//! Lanes outside their reduced range (zero, subnormal, infinite or NaN input of ln; |x| > 708 for exp) fall back to
//! the `libm` crate, which is also pure Rust. Both agree with `libm` to 1 ulp (tested).

// The constants as fdlibm publishes them, to more digits than a double holds; each rounds to the intended double.
#![allow(clippy::excessive_precision)]

const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
const INV_LN2: f64 = std::f64::consts::LOG2_E;
/// 1.5·2⁵²: adding and subtracting it rounds a double of magnitude below 2⁵¹ to the nearest integer, and the low
/// bits of the sum hold that integer.
const SHIFT: f64 = 6_755_399_441_055_744.0;

const P1: f64 = 1.666_666_666_666_660_190_37e-1;
const P2: f64 = -2.777_777_777_701_559_338_42e-3;
const P3: f64 = 6.613_756_321_437_934_361_17e-5;
const P4: f64 = -1.653_390_220_546_525_153_90e-6;
const P5: f64 = 4.138_136_797_057_238_460_39e-8;

const LG1: f64 = 6.666_666_666_666_735_130e-1;
const LG2: f64 = 3.999_999_999_940_941_908e-1;
const LG3: f64 = 2.857_142_874_366_239_149e-1;
const LG4: f64 = 2.222_219_843_214_978_396e-1;
const LG5: f64 = 1.818_357_216_161_805_012e-1;
const LG6: f64 = 1.531_383_769_920_937_332e-1;
const LG7: f64 = 1.479_819_860_511_658_591e-1;

/// The inputs of exp's fast path: |x| ≤ 708, where 2^k and the result are normal (false for NaN).
#[inline(always)]
fn exp_fast_range(x: f64) -> bool {
    x.abs() <= 708.0
}

/// The inputs of ln's fast path: positive normal finite numbers (false for NaN).
#[inline(always)]
fn ln_fast_range(x: f64) -> bool {
    (f64::MIN_POSITIVE..=f64::MAX).contains(&x)
}

/// e^x per lane: the portable code, and the reference that the SSE2 version reproduces bit for bit (tested).
#[inline(always)]
pub fn exp<const L: usize>(x: [f64; L]) -> [f64; L] {
    let mut out = [0.0; L];
    for i in 0..L {
        // x = k ln 2 + r with |r| ≤ ln 2 / 2; k·LN2_HI is exact because LN2_HI has 32 significant bits.
        let z = x[i] * INV_LN2 + SHIFT;
        let k = z.to_bits().wrapping_sub(SHIFT.to_bits());
        let kf = z - SHIFT;
        let hi = x[i] - kf * LN2_HI;
        let lo = kf * LN2_LO;
        let r = hi - lo;
        let t = r * r;
        let c = r - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
        let y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
        // 2^k from its exponent bits; valid for the |x| ≤ 708 of the fast path (k within ±1022).
        let scale = f64::from_bits(k.wrapping_add(1023) << 52);
        out[i] = y * scale;
    }
    for i in 0..L {
        if !exp_fast_range(x[i]) {
            out[i] = libm::exp(x[i]);
        }
    }
    out
}

/// ln x per lane: the portable code, and the reference that the SSE2 version reproduces bit for bit (tested).
#[inline(always)]
pub fn ln<const L: usize>(x: [f64; L]) -> [f64; L] {
    let mut out = [0.0; L];
    for i in 0..L {
        let bits = x[i].to_bits();
        let hx = bits >> 32;
        // x = 2^k (1 + f) with 1 + f in [√2/2, √2): the mantissa's high bits decide whether to halve it.
        let m = hx & 0x000f_ffff;
        let half = (m + 0x9_5f64) & 0x10_0000;
        let biased = (hx >> 20) + (half >> 20);
        let reduced = f64::from_bits(((m | (half ^ 0x3ff0_0000)) << 32) | (bits & 0xffff_ffff));
        // k as a double without an integer conversion: the biased exponent in the low bits of 2⁵², minus the bias.
        let dk = f64::from_bits(0x4330_0000_0000_0000 | biased) - (4_503_599_627_370_496.0 + 1023.0);
        let f = reduced - 1.0;
        let s = f / (2.0 + f);
        let z = s * s;
        let w = z * z;
        let t1 = w * (LG2 + w * (LG4 + w * LG6));
        let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
        let r = t2 + t1;
        let hfsq = 0.5 * f * f;
        out[i] = dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f);
    }
    for i in 0..L {
        if !ln_fast_range(x[i]) {
            out[i] = libm::log(x[i]);
        }
    }
    out
}

/// Signed and absolute powers of two lanes for two exponents, through e^(a ln|x|) with one ln per lane:
/// (⌈x⌋^a, ⌈x⌋^b, |x|^a, |x|^b), each with ⌈0⌋^a = |0|^a = 0. The fallback of [`PowerPair`] outside its table.
#[inline]
pub fn powers2(x: [f64; 2], a: f64, b: f64) -> [[f64; 2]; 4] {
    let l = ln([x[0].abs(), x[1].abs()]);
    let pa = exp([a * l[0], a * l[1]]);
    let pb = exp([b * l[0], b * l[1]]);
    let mut out = [[0.0; 2]; 4];
    for i in 0..2 {
        if x[i] != 0.0 {
            out[0][i] = pa[i].copysign(x[i]);
            out[1][i] = pb[i].copysign(x[i]);
            out[2][i] = pa[i];
            out[3][i] = pb[i];
        }
    }
    out
}

/// log₂ of the number of subintervals of [1, 2) in [`PowerPair`]'s mantissa table.
const IDX_BITS: u32 = 7;
const SUBINTERVALS: usize = 1 << IDX_BITS;
/// The binary exponents k of |x| = 2^k m that the table covers: K_MIN ≤ k < K_MIN + K_LEN.
const K_MIN: i64 = -80;
const K_LEN: usize = 128;
/// Degree of the Taylor polynomial of m^a at cᵢ, |d/cᵢ| ≤ 2⁻⁸: the first omitted term, binom(a, 7)(d/cᵢ)⁷, is
/// below 0.15 · 2⁻⁵⁶ relative for 0 < a ≤ MAX_EXPONENT.
const DEGREE: usize = 6;
/// Exponents the table serves: 0 < a ≤ 2 (the paper's are 0.7 … 1.01). Larger exponents would need more terms of
/// the series (binom(10, 7) = 120), so their lanes take [`powers2`].
const MAX_EXPONENT: f64 = 2.0;

const EXP_MASK: u64 = 0x7ff0_0000_0000_0000;
const MANTISSA: u64 = 0x000f_ffff_ffff_ffff;
const ONE: u64 = 0x3ff0_0000_0000_0000;
/// The mantissa bits below the table index, and the highest of them (the subinterval's midpoint).
const BELOW_INDEX: u64 = (1 << (52 - IDX_BITS)) - 1;
const MIDPOINT: u64 = 1 << (51 - IDX_BITS);

/// 2^(ke)·m^e for both exponents e at once from a subinterval's coefficients and d, d², d⁴ (d = m − cᵢ):
/// m^e = p₀ + d·[(p₁ + p₂d) + d²(p₃ + p₄d) + d⁴(p₅ + p₆d)], Estrin's order for the correction, whose roundings are
/// scaled by |d| ≤ 2⁻⁸, and one rounding of the leading sum. The portable code; on x86-64 the same operations run
/// on both exponents in one SSE2 register (baseline of the target, bit-identical: tested).
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline(always)]
fn poly2_plain(p: &[[f64; 2]; DEGREE + 1], tp: &[f64; 2], [d, d2, d4]: [f64; 3]) -> [f64; 2] {
    std::array::from_fn(|l| {
        let q = ((p[1][l] + p[2][l] * d) + d2 * (p[3][l] + p[4][l] * d)) + d4 * (p[5][l] + p[6][l] * d);
        tp[l] * (p[0][l] + d * q)
    })
}

#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn poly2(p: &[[f64; 2]; DEGREE + 1], tp: &[f64; 2], [d, d2, d4]: [f64; 3]) -> [f64; 2] {
    use std::arch::x86_64::*;
    // SAFETY: every pointer is to an [f64; 2], the two lanes of an unaligned 128-bit load or store.
    unsafe {
        let ld = |v: &[f64; 2]| _mm_loadu_pd(v.as_ptr());
        let (dv, d2v, d4v) = (_mm_set1_pd(d), _mm_set1_pd(d2), _mm_set1_pd(d4));
        let lin = |a: usize| _mm_add_pd(ld(&p[a]), _mm_mul_pd(ld(&p[a + 1]), dv));
        let q = _mm_add_pd(_mm_add_pd(lin(1), _mm_mul_pd(d2v, lin(3))), _mm_mul_pd(d4v, lin(5)));
        let v = _mm_mul_pd(ld(tp), _mm_add_pd(ld(&p[0]), _mm_mul_pd(dv, q)));
        let mut out = [0.0; 2];
        _mm_storeu_pd(out.as_mut_ptr(), v);
        out
    }
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn poly2(p: &[[f64; 2]; DEGREE + 1], tp: &[f64; 2], d: [f64; 3]) -> [f64; 2] {
    poly2_plain(p, tp, d)
}

/// Tables for ⌈x⌋^a and ⌈x⌋^b of a fixed pair of exponents (see the module doc): 16 KB, built with 512 `libm::pow`.
#[derive(Debug, Clone)]
pub struct PowerPair {
    a: f64,
    b: f64,
    /// [pⱼ(a), pⱼ(b)] for j = 0 ..= DEGREE per subinterval i: the Taylor coefficients of m^e at cᵢ,
    /// pⱼ(e) = binom(e, j)·cᵢ^(e − j), so that m^e = Σ pⱼ(e)(m − cᵢ)ʲ to 2⁻⁵⁶ relative.
    poly: [[[f64; 2]; DEGREE + 1]; SUBINTERVALS],
    /// [2^(ka), 2^(kb)] for k = K_MIN + index.
    two_pow: [[f64; 2]; K_LEN],
    /// False when an exponent is outside (0, MAX_EXPONENT]: every lane then takes [`powers2`].
    table: bool,
}

impl PowerPair {
    pub fn new(a: f64, b: f64) -> Self {
        let table = [a, b].iter().all(|&e| e > 0.0 && e <= MAX_EXPONENT);
        let mut poly = [[[0.0; 2]; DEGREE + 1]; SUBINTERVALS];
        let mut two_pow = [[0.0; 2]; K_LEN];
        if table {
            for (i, row) in poly.iter_mut().enumerate() {
                let c = f64::from_bits(ONE | ((i as u64) << (52 - IDX_BITS)) | MIDPOINT);
                for (l, e) in [a, b].into_iter().enumerate() {
                    // pⱼ = pⱼ₋₁·(e − j + 1)/(j·c): c^e from `libm::pow`, then the binomial recursion. The rounding
                    // of pⱼ (j ≥ 1, a few ulp) is scaled by |m − c|ʲ ≤ 2⁻⁸ʲ in the sum.
                    let mut p = libm::pow(c, e);
                    row[0][l] = p;
                    for (j, slot) in row.iter_mut().enumerate().skip(1) {
                        p *= (e - (j - 1) as f64) / (j as f64 * c);
                        slot[l] = p;
                    }
                }
            }
            for (j, t) in two_pow.iter_mut().enumerate() {
                // 2^k exactly, then its power: no rounding of k·a.
                let two_k = f64::from_bits(((K_MIN + j as i64 + 1023) as u64) << 52);
                *t = [libm::pow(two_k, a), libm::pow(two_k, b)];
            }
        }
        Self { a, b, poly, two_pow, table }
    }

    /// (|x|^a, |x|^b) from the tables, or None outside their range.
    #[inline(always)]
    fn abs_powers(&self, x: f64) -> Option<[f64; 2]> {
        let bits = x.to_bits() & !(1 << 63);
        let k = ((bits & EXP_MASK) >> 52) as i64 - 1023;
        let row = (k - K_MIN) as u64;
        if !self.table || row >= K_LEN as u64 {
            return None;
        }
        let i = ((bits >> (52 - IDX_BITS)) as usize) & (SUBINTERVALS - 1);
        let m = f64::from_bits(ONE | (bits & MANTISSA));
        let c = f64::from_bits(ONE | (bits & MANTISSA & !BELOW_INDEX) | MIDPOINT);
        // d = m − c is exact (Sterbenz) and needs no table load, so the polynomial starts while the coefficients
        // are being loaded; no product by 1/c on the chain.
        let d = m - c;
        let d2 = d * d;
        let d4 = d2 * d2;
        Some(poly2(&self.poly[i], &self.two_pow[row as usize], [d, d2, d4]))
    }

    /// (⌈x⌋^a, ⌈x⌋^b, |x|^a, |x|^b) for two lanes, each with ⌈0⌋^a = |0|^a = 0.
    #[inline]
    pub fn powers2(&self, x: [f64; 2]) -> [[f64; 2]; 4] {
        match (self.abs_powers(x[0]), self.abs_powers(x[1])) {
            (Some(p0), Some(p1)) => [
                [p0[0].copysign(x[0]), p1[0].copysign(x[1])],
                [p0[1].copysign(x[0]), p1[1].copysign(x[1])],
                [p0[0], p1[0]],
                [p0[1], p1[1]],
            ],
            _ => self.powers2_mixed(x),
        }
    }

    /// Lane by lane, the table where it covers the lane and [`powers2`] elsewhere.
    #[cold]
    fn powers2_mixed(&self, x: [f64; 2]) -> [[f64; 2]; 4] {
        let slow = powers2(x, self.a, self.b);
        let mut out = slow;
        for i in 0..2 {
            if let Some(p) = self.abs_powers(x[i]) {
                out[0][i] = p[0].copysign(x[i]);
                out[1][i] = p[1].copysign(x[i]);
                out[2][i] = p[0];
                out[3][i] = p[1];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Distance in units in the last place between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn ln_matches_libm_to_one_ulp() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut worst = 0;
        for _ in 0..200_000 {
            // Uniform in the exponent from 1e-300 to 1e300, plus values near 1 where ln is small.
            let x = if rng.random::<bool>() {
                10f64.powf(rng.random_range(-300.0..300.0))
            } else {
                1.0 + rng.random_range(-0.3..0.3)
            };
            let got = ln([x])[0];
            let want = libm::log(x);
            worst = worst.max(if want == 0.0 { u64::from(got != 0.0) } else { ulps(got, want) });
        }
        assert!(worst <= 1, "worst {worst} ulp");
        for x in [1.0, 2.0, 0.5, f64::MIN_POSITIVE, f64::MAX, 5e-324, 0.0, f64::INFINITY] {
            assert_eq!(ln([x])[0].to_bits(), libm::log(x).to_bits(), "ln({x:e})");
        }
        assert!(ln([f64::NAN])[0].is_nan() && ln([-1.0])[0].is_nan());
    }

    #[test]
    fn exp_matches_libm_to_one_ulp() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut worst = 0;
        for _ in 0..200_000 {
            let x = if rng.random::<bool>() { rng.random_range(-745.0..709.0) } else { rng.random_range(-1.0..1.0) };
            let (got, want) = (exp([x])[0], libm::exp(x));
            worst = worst.max(ulps(got, want));
        }
        assert!(worst <= 1, "worst {worst} ulp");
        for x in [0.0, -0.0, 1.0, 708.0, -708.0, 709.5, -740.0, -800.0, 800.0, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(exp([x])[0].to_bits(), libm::exp(x).to_bits(), "exp({x:e})");
        }
        assert!(exp([f64::NAN])[0].is_nan());
    }

    /// The lanes do not interact: any lane gives the bits of the one-lane call, whatever its neighbours hold.
    #[test]
    fn lanes_are_independent() {
        let xs = [3.7e-5, -2.0, 0.0, 1e300];
        let four = exp(xs);
        let logs = ln([1e-310, 2.5, 0.0, 7.0]);
        for i in 0..4 {
            assert_eq!(four[i].to_bits(), exp([xs[i]])[0].to_bits());
            assert_eq!(logs[i].to_bits(), ln([[1e-310, 2.5, 0.0, 7.0][i]])[0].to_bits());
        }
    }

    /// The table's powers against `libm::pow` (≤ 1 ulp from the correctly rounded value), over the whole range of
    /// the table, for the paper's exponents and random ones up to the largest the table serves.
    #[test]
    fn table_powers_are_within_3_ulp_of_libm_pow() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut pairs = vec![(0.8, 1.01), (0.7, 1.01), (0.9, 1.01), (1e-3, 2.0)];
        pairs.extend((0..20).map(|_| (rng.random_range(1e-6..1.0), rng.random_range(1.0..=MAX_EXPONENT))));
        let (mut worst, mut worst_ln_exp) = (0, 0);
        for (a, b) in pairs {
            let pp = PowerPair::new(a, b);
            assert!(pp.table);
            for _ in 0..20_000 {
                let x = 2f64.powf(rng.random_range(-80.0..48.0)) * if rng.random::<bool>() { 1.0 } else { -1.0 };
                let y = x * 1.000_000_1;
                let [sa, sb, aa, ab] = pp.powers2([x, y]);
                let [_, _, la, lb] = powers2([x, y], a, b);
                for (lane, v) in [(0, x), (1, y)] {
                    let (want_a, want_b) = (libm::pow(v.abs(), a), libm::pow(v.abs(), b));
                    worst = worst.max(ulps(aa[lane], want_a)).max(ulps(ab[lane], want_b));
                    worst_ln_exp = worst_ln_exp.max(ulps(la[lane], want_a)).max(ulps(lb[lane], want_b));
                    assert_eq!(sa[lane], aa[lane].copysign(v));
                    assert_eq!(sb[lane], ab[lane].copysign(v));
                }
            }
        }
        println!("worst ulp from libm::pow: table {worst}, e^(a ln|x|) {worst_ln_exp}");
        assert!(worst <= 3 && worst < worst_ln_exp, "worst {worst} ulp (e^(a ln|x|): {worst_ln_exp})");
    }

    /// Lanes outside the table (zero, tiny, huge, subnormal, infinite, NaN) take e^(a ln|x|) bit for bit, whatever
    /// the other lane holds, and exponents above the table's range take it for every lane.
    #[test]
    fn lanes_outside_the_table_take_the_ln_exp_path() {
        let pp = PowerPair::new(0.8, 1.01);
        let odd = [0.0, -0.0, 1e-30, -3e-25, 2.9e14, -1e300, 5e-324, f64::INFINITY, f64::NAN];
        for &x in &odd {
            for other in [0.37, x] {
                let got = pp.powers2([x, other]);
                let want = powers2([x, other], 0.8, 1.01);
                for k in 0..4 {
                    assert_eq!(got[k][0].to_bits(), want[k][0].to_bits(), "lane 0 of {x:e}, slot {k}");
                }
                let table = pp.powers2([0.37, 0.37]);
                if other == 0.37 {
                    assert_eq!(got[0][1].to_bits(), table[0][1].to_bits(), "the table lane beside {x:e}");
                }
            }
        }
        let big = PowerPair::new(0.5, 3.0);
        assert!(!big.table);
        for x in [0.37, -12.5, 1e-9] {
            let (got, want) = (big.powers2([x, -x]), powers2([x, -x], 0.5, 3.0));
            assert_eq!(got.map(|l| l.map(f64::to_bits)), want.map(|l| l.map(f64::to_bits)));
        }
    }

    /// The SSE2 polynomial gives the bits of the portable one.
    #[test]
    fn simd_and_plain_polynomials_agree_bit_for_bit() {
        let pp = PowerPair::new(0.8, 1.01);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..10_000 {
            let (i, row) = (rng.random_range(0..SUBINTERVALS), rng.random_range(0..K_LEN));
            let d: f64 = rng.random_range(-1.0 / 256.0..1.0 / 256.0);
            let ds = [d, d * d, d * d * (d * d)];
            let (p, tp) = (&pp.poly[i], &pp.two_pow[row]);
            assert_eq!(poly2(p, tp, ds).map(f64::to_bits), poly2_plain(p, tp, ds).map(f64::to_bits));
        }
    }

    #[test]
    fn signed_powers_follow_the_definition() {
        let [sa, sb, aa, ab] = PowerPair::new(0.5, 1.01).powers2([-0.25, 0.0]);
        assert!((sa[0] + 0.5).abs() < 1e-15 && (aa[0] - 0.5).abs() < 1e-15);
        assert!((sb[0] + 0.25f64.powf(1.01)).abs() < 1e-15 && (ab[0] - 0.25f64.powf(1.01)).abs() < 1e-15);
        assert_eq!([sa[1], sb[1], aa[1], ab[1]], [0.0; 4]);
    }
}
