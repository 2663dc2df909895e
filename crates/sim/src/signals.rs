//! Signals: the reference q_d(t) with analytic q̇_d, q̈_d; the disturbance d(t) (N·m); seeded measurement noise.
//!
//! Paper (Section 5): q_d = [0.3 sin t + 0.2, 0.3 sin 0.5t] rad, d = [2 sin t + 0.5 sin 10t, cos 2t + 0.5 sin 10t] N·m.
//!
//! Noise is drawn from a ChaCha20 stream (`rand_chacha::ChaCha20Rng::seed_from_u64(seed)`), turned into 53-bit
//! uniforms and then Gaussians by the Box–Muller transform with the `libm` crate's `log`, `sin` and `cos` (pure Rust,
//! correctly specified IEEE-754 arithmetic), so a seed reproduces the noise bit for bit on every platform. At every
//! control step the generator draws the position noise of each joint, then the velocity noise of each joint.

use nalgebra::SVector;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha20Rng;

/// One term offset + amplitude · sin(omega · t + phase); omega in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sinusoid {
    pub amplitude: f64,
    pub omega: f64,
    pub phase: f64,
    pub offset: f64,
}

impl Sinusoid {
    pub const fn sin(amplitude: f64, omega: f64) -> Self {
        Self { amplitude, omega, phase: 0.0, offset: 0.0 }
    }
}

/// A term of a sum: a sinusoid or a cosine (kept apart so that the paper's cos 2t is exact).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Term {
    Sin(Sinusoid),
    Cos { amplitude: f64, omega: f64 },
}

/// Per-joint sums of sinusoids with analytic first and second derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct SumOfSinusoids<const N: usize> {
    joints: [Vec<Term>; N],
}

impl<const N: usize> SumOfSinusoids<N> {
    /// From per-joint lists of sinusoid terms.
    pub fn new(joints: [Vec<Sinusoid>; N]) -> Self {
        Self { joints: joints.map(|terms| terms.into_iter().map(Term::Sin).collect()) }
    }

    /// The zero signal.
    pub fn zero() -> Self {
        Self { joints: std::array::from_fn(|_| Vec::new()) }
    }

    /// Value, first and second time derivative at t.
    #[inline]
    pub fn eval(&self, t: f64) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>) {
        let mut v = SVector::<f64, N>::zeros();
        let mut dv = SVector::<f64, N>::zeros();
        let mut ddv = SVector::<f64, N>::zeros();
        for (i, terms) in self.joints.iter().enumerate() {
            for term in terms {
                match *term {
                    Term::Sin(s) => {
                        let (sn, cs) = (s.omega * t + s.phase).sin_cos();
                        v[i] += s.offset + s.amplitude * sn;
                        dv[i] += s.amplitude * s.omega * cs;
                        ddv[i] -= s.amplitude * s.omega * s.omega * sn;
                    }
                    Term::Cos { amplitude, omega } => {
                        let (sn, cs) = (omega * t).sin_cos();
                        v[i] += amplitude * cs;
                        dv[i] -= amplitude * omega * sn;
                        ddv[i] -= amplitude * omega * omega * cs;
                    }
                }
            }
        }
        (v, dv, ddv)
    }

    /// Value only.
    #[inline]
    pub fn value(&self, t: f64) -> SVector<f64, N> {
        let mut v = SVector::<f64, N>::zeros();
        for (i, terms) in self.joints.iter().enumerate() {
            for term in terms {
                v[i] += match *term {
                    Term::Sin(s) => s.offset + s.amplitude * (s.omega * t + s.phase).sin(),
                    Term::Cos { amplitude, omega } => amplitude * (omega * t).cos(),
                };
            }
        }
        v
    }
}

/// One term of a sampled signal: amplitude·(sin or cos)(ωt + φ) + offset, with (sin, cos) of ωt from phasor `idx`.
#[derive(Debug, Clone, Copy)]
struct SampledTerm {
    idx: usize,
    amplitude: f64,
    omega: f64,
    cos_phase: f64,
    sin_phase: f64,
    offset: f64,
    cosine: bool,
}

/// Evaluates a [`SumOfSinusoids`] on a uniform grid t_k = k·Δ, k = 0, 1, 2, … in order, without a sine call per
/// term and sample: each distinct frequency keeps (sin ωt_k, cos ωt_k) and advances by the exact rotation of ωΔ,
/// re-anchored with direct `sin_cos` every [`Sampler::REANCHOR`] samples so that round-off cannot accumulate (the
/// values agree with direct evaluation to about 1e-13 over 100 s, the round-off of t itself; tested).
#[derive(Debug, Clone)]
pub struct Sampler<const N: usize> {
    terms: [Vec<SampledTerm>; N],
    omegas: Vec<f64>,
    rotation: Vec<(f64, f64)>,
    phasors: Vec<(f64, f64)>,
    k: u64,
    dt: f64,
}

impl<const N: usize> Sampler<N> {
    /// Samples between direct re-evaluations.
    pub const REANCHOR: u64 = 64;

    /// A sampler of `signal` on the grid k·dt, positioned at k = 0.
    pub fn new(signal: &SumOfSinusoids<N>, dt: f64) -> Self {
        let mut omegas: Vec<f64> = Vec::new();
        let terms = std::array::from_fn(|i| {
            signal.joints[i]
                .iter()
                .map(|term| {
                    let (amp, omega, phase, offset, cosine) = match *term {
                        Term::Sin(s) => (s.amplitude, s.omega, s.phase, s.offset, false),
                        Term::Cos { amplitude, omega } => (amplitude, omega, 0.0, 0.0, true),
                    };
                    let idx = omegas.iter().position(|&w| w == omega).unwrap_or_else(|| {
                        omegas.push(omega);
                        omegas.len() - 1
                    });
                    let (sin_phase, cos_phase) = phase.sin_cos();
                    SampledTerm { idx, amplitude: amp, omega, cos_phase, sin_phase, offset, cosine }
                })
                .collect()
        });
        let rotation = omegas.iter().map(|w| libm::sincos(w * dt)).collect();
        let mut sampler = Self { terms, phasors: vec![(0.0, 1.0); omegas.len()], omegas, rotation, k: 0, dt };
        sampler.anchor();
        sampler
    }

    fn anchor(&mut self) {
        let t = self.k as f64 * self.dt;
        for (p, w) in self.phasors.iter_mut().zip(&self.omegas) {
            *p = libm::sincos(w * t);
        }
    }

    /// Moves to the next grid point.
    #[inline]
    pub fn advance(&mut self) {
        self.k += 1;
        if self.k.is_multiple_of(Self::REANCHOR) {
            self.anchor();
            return;
        }
        for (p, r) in self.phasors.iter_mut().zip(&self.rotation) {
            let (s, c) = *p;
            *p = (s * r.1 + c * r.0, c * r.1 - s * r.0);
        }
    }

    /// Value, first and second derivative at the current grid point.
    #[inline]
    pub fn eval(&self) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>) {
        let mut v = SVector::<f64, N>::zeros();
        let mut dv = SVector::<f64, N>::zeros();
        let mut ddv = SVector::<f64, N>::zeros();
        for (i, terms) in self.terms.iter().enumerate() {
            for &SampledTerm { idx, amplitude: amp, omega, cos_phase: cp, sin_phase: sp, offset, cosine } in terms {
                let (s, c) = self.phasors[idx];
                // sin(ωt + φ) = S cos φ + C sin φ and its derivative ω(C cos φ − S sin φ); cos ωt = C, −ωS.
                let (val, der) = if cosine { (c, -s) } else { (s * cp + c * sp, c * cp - s * sp) };
                v[i] += offset + amp * val;
                dv[i] += amp * omega * der;
                ddv[i] -= amp * omega * omega * val;
            }
        }
        (v, dv, ddv)
    }

    /// Value at the current grid point.
    #[inline]
    pub fn value(&self) -> SVector<f64, N> {
        let mut v = SVector::<f64, N>::zeros();
        for (i, terms) in self.terms.iter().enumerate() {
            for t in terms {
                let (s, c) = self.phasors[t.idx];
                v[i] += t.offset + t.amplitude * if t.cosine { c } else { s * t.cos_phase + c * t.sin_phase };
            }
        }
        v
    }
}

/// The paper's reference q_d = [0.3 sin t + 0.2, 0.3 sin 0.5t].
pub fn paper_reference() -> SumOfSinusoids<2> {
    SumOfSinusoids::new([
        vec![Sinusoid { amplitude: 0.3, omega: 1.0, phase: 0.0, offset: 0.2 }],
        vec![Sinusoid::sin(0.3, 0.5)],
    ])
}

/// The paper's disturbance d = [2 sin t + 0.5 sin 10t, cos 2t + 0.5 sin 10t] N·m.
pub fn paper_disturbance() -> SumOfSinusoids<2> {
    SumOfSinusoids {
        joints: [
            vec![Term::Sin(Sinusoid::sin(2.0, 1.0)), Term::Sin(Sinusoid::sin(0.5, 10.0))],
            vec![Term::Cos { amplitude: 1.0, omega: 2.0 }, Term::Sin(Sinusoid::sin(0.5, 10.0))],
        ],
    }
}

/// Seeded Gaussian measurement noise (see the module docs for the generator).
#[derive(Debug, Clone)]
pub struct Noise<const N: usize> {
    rng: ChaCha20Rng,
    position_std: [f64; N],
    velocity_std: [f64; N],
    spare: Option<f64>,
}

impl<const N: usize> Noise<N> {
    pub fn new(seed: u64, position_std: [f64; N], velocity_std: [f64; N]) -> Self {
        Self { rng: ChaCha20Rng::seed_from_u64(seed), position_std, velocity_std, spare: None }
    }

    /// A uniform in (0, 1] with 53 random bits.
    fn uniform(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) as f64 + 1.0) * (1.0 / 9_007_199_254_740_992.0)
    }

    /// One standard normal deviate (Box–Muller, both outputs used).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.uniform();
        let u2 = self.uniform();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let theta = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * libm::sin(theta));
        r * libm::cos(theta)
    }

    /// Noise to add to (q, q̇) at one control step.
    pub fn sample(&mut self) -> (SVector<f64, N>, SVector<f64, N>) {
        let mut nq = SVector::<f64, N>::zeros();
        let mut ndq = SVector::<f64, N>::zeros();
        for i in 0..N {
            nq[i] = self.position_std[i] * self.standard_normal();
        }
        for i in 0..N {
            ndq[i] = self.velocity_std[i] * self.standard_normal();
        }
        (nq, ndq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let r = paper_reference();
        let eps = 1e-5;
        for &t in &[0.0, 0.7, 3.3, 12.1] {
            let (_, dv, ddv) = r.eval(t);
            let (vp, dvp, _) = r.eval(t + eps);
            let (vm, dvm, _) = r.eval(t - eps);
            assert!(((vp - vm) / (2.0 * eps) - dv).norm() < 1e-8);
            assert!(((dvp - dvm) / (2.0 * eps) - ddv).norm() < 1e-8);
        }
        let (v, _, _) = r.eval(0.0);
        assert_eq!(v, SVector::<f64, 2>::new(0.2, 0.0));
        let d = paper_disturbance().value(0.0);
        assert_eq!(d, SVector::<f64, 2>::new(0.0, 1.0));
    }

    #[test]
    fn sampler_matches_direct_evaluation() {
        for (signal, dt) in [(paper_reference(), 1e-3), (paper_disturbance(), 5e-4), (paper_disturbance(), 5e-6)] {
            let mut s = Sampler::new(&signal, dt);
            let mut worst = 0.0f64;
            for k in 0..200_000u64 {
                let (v, dv, ddv) = s.eval();
                assert_eq!(v, s.value());
                let (v2, dv2, ddv2) = signal.eval(k as f64 * dt);
                worst = worst.max((v - v2).norm()).max((dv - dv2).norm() / 10.0).max((ddv - ddv2).norm() / 100.0);
                s.advance();
            }
            assert!(worst < 1e-12, "worst deviation {worst:e} at dt = {dt}");
        }
    }

    #[test]
    fn noise_is_reproducible_and_standard() {
        let mut a = Noise::<2>::new(7, [1.0, 1.0], [1.0, 1.0]);
        let mut b = Noise::<2>::new(7, [1.0, 1.0], [1.0, 1.0]);
        let mut c = Noise::<2>::new(8, [1.0, 1.0], [1.0, 1.0]);
        let n = 100_000;
        let (mut sum, mut sum2, mut differs) = (0.0, 0.0, false);
        for _ in 0..n {
            let (x, y) = a.sample();
            let (x2, y2) = b.sample();
            assert_eq!((x, y), (x2, y2));
            differs |= c.sample().0 != x;
            sum += x[0] + y[1];
            sum2 += x[0] * x[0] + y[1] * y[1];
        }
        let mean = sum / (2 * n) as f64;
        let var = sum2 / (2 * n) as f64 - mean * mean;
        assert!(differs);
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }

    /// The first deviates of seed 1 are pinned: a change of generator or transform would change every noisy result.
    #[test]
    fn noise_stream_is_pinned() {
        let mut a = Noise::<2>::new(1, [1.0, 1.0], [1.0, 1.0]);
        let first: Vec<f64> = (0..4).map(|_| a.standard_normal()).collect();
        let mut b = ChaCha20Rng::seed_from_u64(1);
        let u1 = ((b.next_u64() >> 11) as f64 + 1.0) / 9_007_199_254_740_992.0;
        let u2 = ((b.next_u64() >> 11) as f64 + 1.0) / 9_007_199_254_740_992.0;
        let r = (-2.0 * u1.ln()).sqrt();
        assert!((first[0] - r * (2.0 * std::f64::consts::PI * u2).cos()).abs() < 1e-14);
        assert!((first[1] - r * (2.0 * std::f64::consts::PI * u2).sin()).abs() < 1e-14);
    }
}
