//! Signed powers ⌈x⌋^a = sign(x)|x|^a = sign(x) e^(a ln|x|) (the paper's notation, Section 2), for several lanes at
//! once: the FoFtNTSM evaluates six of them per joint and control step (Eqs. 10 and 13), two exponents per |x|.
//!
//! ln and exp follow the fdlibm algorithms (argument reduction by powers of two with a split ln 2, then the same
//! rational approximations), written without branches on the lane values so that the compiler vectorises them with
//! the baseline SIMD of the target. Every lane performs the same IEEE operations as the scalar code would, and Rust
//! never contracts a·b + c into an FMA, so the results are the same bits on every machine and with or without
//! vectorisation. Lanes outside the reduced range (zero, subnormal, infinite or NaN input of ln; |x| > 708 for
//! exp) fall back to the `libm` crate, which is also pure Rust. Both agree with `libm` to 1 ulp (tested).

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

/// [`exp`] of two lanes in one SSE2 register (part of the x86_64 baseline, so no run-time detection): the same
/// IEEE operations in the same order on each lane, so the same bits.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn exp_x2(x: [f64; 2]) -> [f64; 2] {
    use std::arch::x86_64::*;
    let mut out = [0.0; 2];
    // SAFETY: SSE2 is part of every x86_64 target; the loads and stores touch exactly the two f64 of `x` and `out`.
    unsafe {
        let set = _mm_set1_pd;
        let xv = _mm_loadu_pd(x.as_ptr());
        let z = _mm_add_pd(_mm_mul_pd(xv, set(INV_LN2)), set(SHIFT));
        let k = _mm_sub_epi64(_mm_castpd_si128(z), _mm_castpd_si128(set(SHIFT)));
        let kf = _mm_sub_pd(z, set(SHIFT));
        let hi = _mm_sub_pd(xv, _mm_mul_pd(kf, set(LN2_HI)));
        let lo = _mm_mul_pd(kf, set(LN2_LO));
        let r = _mm_sub_pd(hi, lo);
        let t = _mm_mul_pd(r, r);
        let mut poly = _mm_add_pd(set(P4), _mm_mul_pd(t, set(P5)));
        poly = _mm_add_pd(set(P3), _mm_mul_pd(t, poly));
        poly = _mm_add_pd(set(P2), _mm_mul_pd(t, poly));
        poly = _mm_add_pd(set(P1), _mm_mul_pd(t, poly));
        let c = _mm_sub_pd(r, _mm_mul_pd(t, poly));
        let q = _mm_div_pd(_mm_mul_pd(r, c), _mm_sub_pd(set(2.0), c));
        let y = _mm_sub_pd(set(1.0), _mm_sub_pd(_mm_sub_pd(lo, q), hi));
        let scale = _mm_castsi128_pd(_mm_slli_epi64(_mm_add_epi64(k, _mm_set1_epi64x(1023)), 52));
        _mm_storeu_pd(out.as_mut_ptr(), _mm_mul_pd(y, scale));
        // One predictable branch for both lanes: |x| ≤ 708 (false for NaN) is the fast path's range.
        let in_range = _mm_cmple_pd(_mm_andnot_pd(set(-0.0), xv), set(708.0));
        if _mm_movemask_pd(in_range) == 0b11 {
            return out;
        }
    }
    for i in 0..2 {
        if !exp_fast_range(x[i]) {
            out[i] = libm::exp(x[i]);
        }
    }
    out
}

/// [`ln`] of two lanes in one SSE2 register: the same IEEE and integer operations in the same order, so the same
/// bits.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn ln_x2(x: [f64; 2]) -> [f64; 2] {
    use std::arch::x86_64::*;
    let mut out = [0.0; 2];
    // SAFETY: SSE2 is part of every x86_64 target; the loads and stores touch exactly the two f64 of `x` and `out`.
    unsafe {
        let set = _mm_set1_pd;
        let int = _mm_set1_epi64x;
        let bits = _mm_castpd_si128(_mm_loadu_pd(x.as_ptr()));
        let hx = _mm_srli_epi64(bits, 32);
        let m = _mm_and_si128(hx, int(0x000f_ffff));
        let half = _mm_and_si128(_mm_add_epi64(m, int(0x9_5f64)), int(0x10_0000));
        let biased = _mm_add_epi64(_mm_srli_epi64(hx, 20), _mm_srli_epi64(half, 20));
        let high = _mm_slli_epi64(_mm_or_si128(m, _mm_xor_si128(half, int(0x3ff0_0000))), 32);
        let reduced = _mm_castsi128_pd(_mm_or_si128(high, _mm_and_si128(bits, int(0xffff_ffff))));
        let dk = _mm_sub_pd(
            _mm_castsi128_pd(_mm_or_si128(int(0x4330_0000_0000_0000), biased)),
            set(4_503_599_627_370_496.0 + 1023.0),
        );
        let f = _mm_sub_pd(reduced, set(1.0));
        let s = _mm_div_pd(f, _mm_add_pd(set(2.0), f));
        let z = _mm_mul_pd(s, s);
        let w = _mm_mul_pd(z, z);
        let t1 = _mm_mul_pd(w, _mm_add_pd(set(LG2), _mm_mul_pd(w, _mm_add_pd(set(LG4), _mm_mul_pd(w, set(LG6))))));
        let inner = _mm_add_pd(set(LG5), _mm_mul_pd(w, set(LG7)));
        let t2 = _mm_mul_pd(z, _mm_add_pd(set(LG1), _mm_mul_pd(w, _mm_add_pd(set(LG3), _mm_mul_pd(w, inner)))));
        let r = _mm_add_pd(t2, t1);
        let hfsq = _mm_mul_pd(_mm_mul_pd(set(0.5), f), f);
        let tail = _mm_add_pd(_mm_mul_pd(s, _mm_add_pd(hfsq, r)), _mm_mul_pd(dk, set(LN2_LO)));
        let v = _mm_sub_pd(_mm_mul_pd(dk, set(LN2_HI)), _mm_sub_pd(_mm_sub_pd(hfsq, tail), f));
        _mm_storeu_pd(out.as_mut_ptr(), v);
        // One predictable branch for both lanes: positive normal finite inputs (false for NaN) are the fast path's.
        let xv = _mm_castsi128_pd(bits);
        let in_range = _mm_and_pd(_mm_cmpge_pd(xv, set(f64::MIN_POSITIVE)), _mm_cmple_pd(xv, set(f64::MAX)));
        if _mm_movemask_pd(in_range) == 0b11 {
            return out;
        }
    }
    for i in 0..2 {
        if !ln_fast_range(x[i]) {
            out[i] = libm::log(x[i]);
        }
    }
    out
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn exp_x2(x: [f64; 2]) -> [f64; 2] {
    exp(x)
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn ln_x2(x: [f64; 2]) -> [f64; 2] {
    ln(x)
}

/// Signed and absolute powers of two lanes for two exponents, sharing one ln per lane: (⌈x⌋^a, ⌈x⌋^b, |x|^a, |x|^b),
/// each with ⌈0⌋^a = |0|^a = 0.
#[inline(always)]
pub fn powers2(x: [f64; 2], a: f64, b: f64) -> [[f64; 2]; 4] {
    let l = ln_x2([x[0].abs(), x[1].abs()]);
    let pa = exp_x2([a * l[0], a * l[1]]);
    let pb = exp_x2([b * l[0], b * l[1]]);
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

    /// The SSE2 versions give the bits of the portable code, over the ranges of both fast paths and fallbacks.
    #[test]
    fn sse2_and_portable_paths_agree_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100_000 {
            let x = [rng.random_range(-800.0..800.0), 10f64.powf(rng.random_range(-320.0..308.0))];
            let (a, b) = (exp_x2(x), exp(x));
            assert_eq!([a[0].to_bits(), a[1].to_bits()], [b[0].to_bits(), b[1].to_bits()], "exp {x:?}");
            let y = [x[1], x[0].abs()];
            let (a, b) = (ln_x2(y), ln(y));
            assert_eq!([a[0].to_bits(), a[1].to_bits()], [b[0].to_bits(), b[1].to_bits()], "ln {y:?}");
        }
    }

    #[test]
    fn signed_powers_follow_the_definition() {
        let [sa, sb, aa, ab] = powers2([-0.25, 0.0], 0.5, 1.01);
        assert!((sa[0] + 0.5).abs() < 1e-15 && (aa[0] - 0.5).abs() < 1e-15);
        assert!((sb[0] + 0.25f64.powf(1.01)).abs() < 1e-15 && (ab[0] - 0.25f64.powf(1.01)).abs() < 1e-15);
        assert_eq!([sa[1], sb[1], aa[1], ab[1]], [0.0; 4]);
    }
}
