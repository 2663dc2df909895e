//! FoFtNTSM, the paper's controller (Eqs. 10 and 13), with Riemann–Liouville operators from [`crate::fractional`]:
//!
//! ```text
//!   e = q̄̇ + k̄₁⌈q̄⌋^ψ₁₁ + k̄₂⌈q̄⌋^ψ₂₂,                        q̄ = q − q_d,
//!   s = D^β e + k₁ D^(β−1)⌈e⌋^ψ₁ + k₂ D^(β−1)⌈e⌋^ψ₂,         D^(β−1) = I^(1−β),                     (10)
//!   τ = −M(q)[ζ + N + k̄₁ψ₁₁|q̄|^(ψ₁₁−1)q̄̇ + k̄₂ψ₂₂|q̄|^(ψ₂₂−1)q̄̇ + k₁⌈e⌋^ψ₁ + k₂⌈e⌋^ψ₂
//!             + D^(−β)(K₁⌈s⌋^ω₁ + K₂⌈s⌋^ω₂)],            D^(−β) = I^β,                          (13)
//!   N = −q̈_d − M⁻¹(q)(C(q, q̇)q̇ + G(q))   with the nominal M, C, G at the measured state.
//! ```
//!
//! By linearity the two I^(1−β) terms of s share one operator, and D^β e joins them: the GL weights of order β are
//! those of order β − 1 convolved with (1, −1) (the generating functions (1 − z)^β = (1 − z)^(β−1)(1 − z)), so
//! h^(−β) Σ w_j^(β) e_{n−j} = h^(1−β) Σ w_j^(β−1) (e_{n−j} − e_{n−j−1})/h with e₋₁ = 0, the same zero pre-history.
//! Hence s = I^(1−β)[∇e/h + k₁⌈e⌋^ψ₁ + k₂⌈e⌋^ψ₂] exactly in exact arithmetic, for both methods, with one operator
//! where three were pushed before. Each control step pushes one sample into each of the two operators per joint
//! (I^(1−β), I^β), so s and the reaching integral include the current sample; both operators' sums over the earlier
//! samples are taken first (`FracPair::advance`), so the chain q̄ → e → s → τ adds one product and one sum per
//! operator. Both joints advance in lockstep so that the six signed powers of a step are three two-lane table
//! evaluations ([`PowerPair`]).
//!
//! Choices where the paper is silent or inconsistent (all selectable):
//! * ζ is a scalar added to a vector in Eq. 13: [`RobustTerm::Constant`] adds ζ·[1, …, 1] (as printed, default);
//!   [`RobustTerm::Sign`] adds ζ·sign(s).
//! * |q̄|^(ψ₁₁−1) is 0 where q̄ = 0 exactly ([`SingularTerm::Paper`], default); [`SingularTerm::StepAveraged`] uses
//!   the bounded slope k̄₁(⌈q̄ₙ⌋^ψ₁₁ − ⌈q̄ₙ₋₁⌋^ψ₁₁)/h (the paper's term at the first step).
//! * [`Definition::Caputo`] (our option, labelled as such) uses D^β(e − e(0)) instead of the RL D^β e.
//! * RL operators start at t = 0 with zero pre-history, so D^β e behaves like e(0)t^(−β)/Γ(1−β) near 0 and the first
//!   torques are large. It is not smoothed away; validation requires ω₂·β < 1 so that I^β⌈s⌋^ω₂ stays finite.

use std::sync::Arc;

use nalgebra::SVector;

use super::{ControlOutput, Controller, Parts, RefSample};
use crate::fractional::{FastGlPair, FracPair, Method};
use crate::plant::Plant;
use crate::sigpow::PowerPair;

/// How ζ enters Eq. 13.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RobustTerm {
    /// ζ·[1, …, 1], as printed.
    #[default]
    Constant,
    /// ζ·sign(s).
    Sign,
}

/// How k̄₁ψ₁₁|q̄|^(ψ₁₁−1)q̄̇ is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SingularTerm {
    /// |q̄|^(ψ₁₁−1) = 0 only where q̄ = 0 (the paper's rule).
    #[default]
    Paper,
    /// (⌈q̄ₙ⌋^ψ₁₁ − ⌈q̄ₙ₋₁⌋^ψ₁₁)/h, bounded.
    StepAveraged,
}

/// Which fractional derivative D^β e in Eq. 10 is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Definition {
    /// Riemann–Liouville, as the paper defines (Definition 1): D^β e ~ e(0)t^(−β)/Γ(1−β) near t = 0.
    #[default]
    RiemannLiouville,
    /// Caputo: D^β(e − e(0)), which removes the start-up singularity. Labelled as our option, not the paper's.
    Caputo,
}

/// Table 2 gains plus ζ and the interpretation switches.
#[derive(Debug, Clone, PartialEq)]
pub struct FoftntsmParams {
    pub k1: f64,
    pub k2: f64,
    pub kbar1: f64,
    pub kbar2: f64,
    pub psi1: f64,
    pub psi2: f64,
    pub psi11: f64,
    pub psi22: f64,
    pub beta: f64,
    pub big_k1: f64,
    pub big_k2: f64,
    pub omega1: f64,
    pub omega2: f64,
    /// Bound ‖M⁻¹d‖ ≤ ζ (Assumption 1); not given by the paper, default 1.3 (sup‖M⁻¹d‖ ≈ 1.28 for its plant and d).
    pub zeta: f64,
    pub robust_term: RobustTerm,
    pub singular_term: SingularTerm,
    pub definition: Definition,
}

impl Default for FoftntsmParams {
    fn default() -> Self {
        Self {
            k1: 28.0,
            k2: 5.0,
            kbar1: 5.0,
            kbar2: 6.0,
            psi1: 0.7,
            psi2: 1.01,
            psi11: 0.8,
            psi22: 1.01,
            beta: 0.9,
            big_k1: 0.1,
            big_k2: 0.1,
            omega1: 0.9,
            omega2: 1.01,
            zeta: 1.3,
            robust_term: RobustTerm::Constant,
            singular_term: SingularTerm::Paper,
            definition: Definition::RiemannLiouville,
        }
    }
}

pub struct Foftntsm<P> {
    p: FoftntsmParams,
    plant: P,
    h: f64,
    /// I^(1−β)(∇e/h + k₁⌈e⌋^ψ₁ + k₂⌈e⌋^ψ₂) = D^β e + I^(1−β)(k₁⌈e⌋^ψ₁ + k₂⌈e⌋^ψ₂) = s, per joint.
    i_surface: FracPair,
    /// The previous sample of the signal under D^β (e, or e − e(0) for Caputo); 0 before the first step.
    prev_e: [f64; 2],
    /// I^β(K₁⌈s⌋^ω₁ + K₂⌈s⌋^ω₂), per joint.
    i_reach: FracPair,
    /// ⌈q̄ₙ₋₁⌋^ψ₁₁ for the step-averaged singular term.
    prev_sig: Option<[f64; 2]>,
    /// e(0), subtracted before D^β for the Caputo definition.
    e0: Option<[f64; 2]>,
    /// The power tables of (ψ₁₁, ψ₂₂), (ψ₁, ψ₂) and (ω₁, ω₂).
    powers: [Arc<PowerPair>; 3],
}

impl<P: Plant<2>> Foftntsm<P> {
    pub fn new(p: FoftntsmParams, plant: P, h: f64, max_len: usize, method: Method) -> Self {
        Self::with_parts(p, plant, h, max_len, method, &mut Parts::new())
    }

    /// [`Foftntsm::new`] with the fast kernels and the power tables from `parts` (see [`Parts`]).
    pub fn with_parts(p: FoftntsmParams, plant: P, h: f64, max_len: usize, method: Method, parts: &mut Parts) -> Self {
        let mut op = |alpha: f64| match method {
            Method::Fast => FracPair::Fast(FastGlPair::new(parts.kernel(alpha, h, max_len))),
            Method::Exact => FracPair::new(method, alpha, h, max_len),
        };
        let (i_surface, i_reach) = (op(p.beta - 1.0), op(-p.beta));
        let powers = [parts.powers(p.psi11, p.psi22), parts.powers(p.psi1, p.psi2), parts.powers(p.omega1, p.omega2)];
        Self { i_surface, prev_e: [0.0; 2], i_reach, p, plant, h, prev_sig: None, e0: None, powers }
    }
}

impl<P: Plant<2>> Controller<2> for Foftntsm<P> {
    fn step(&mut self, q: &SVector<f64, 2>, dq: &SVector<f64, 2>, r: &RefSample<2>) -> ControlOutput<2> {
        // Both operators' sums over the earlier samples first: they do not depend on this step's samples, so this
        // work runs while the chain q̄ → e → s → τ below waits on its powers.
        self.i_surface.advance();
        self.i_reach.advance();
        let p = &self.p;
        let (m, cq, g) = self.plant.terms(q, dq);
        let qb = [q[0] - r.q[0], q[1] - r.q[1]];
        let dqb = [dq[0] - r.dq[0], dq[1] - r.dq[1]];
        let [s11, s22, a11, a22] = self.powers[0].powers2(qb);
        let e: [f64; 2] = std::array::from_fn(|i| dqb[i] + p.kbar1 * s11[i] + p.kbar2 * s22[i]);
        let [se1, se2, _, _] = self.powers[1].powers2(e);
        // Caputo takes e(0) from this first measurement, so e − e(0) is exactly 0 at t = 0.
        let e0 = match p.definition {
            Definition::RiemannLiouville => [0.0; 2],
            Definition::Caputo => *self.e0.get_or_insert(e),
        };
        let surface: [f64; 2] = std::array::from_fn(|i| p.k1 * se1[i] + p.k2 * se2[i]);
        let x: [f64; 2] = std::array::from_fn(|i| e[i] - e0[i]);
        let s = self.i_surface.finish(std::array::from_fn(|i| (x[i] - self.prev_e[i]) / self.h + surface[i]));
        self.prev_e = x;
        let [ss1, ss2, _, _] = self.powers[2].powers2(s);
        let reach = self.i_reach.finish(std::array::from_fn(|i| p.big_k1 * ss1[i] + p.big_k2 * ss2[i]));
        let mut v = SVector::<f64, 2>::zeros();
        for i in 0..2 {
            // |q̄|^(ψ−1) q̄̇ = (|q̄|^ψ / |q̄|) q̄̇, 0 where q̄ = 0.
            let paper_11 = if qb[i] == 0.0 { 0.0 } else { p.kbar1 * p.psi11 * a11[i] / qb[i].abs() * dqb[i] };
            let singular_11 = match (p.singular_term, self.prev_sig) {
                (SingularTerm::StepAveraged, Some(prev)) => p.kbar1 * (s11[i] - prev[i]) / self.h,
                _ => paper_11,
            };
            let singular_22 = if qb[i] == 0.0 { 0.0 } else { p.kbar2 * p.psi22 * a22[i] / qb[i].abs() * dqb[i] };
            let robust = match p.robust_term {
                RobustTerm::Constant => p.zeta,
                RobustTerm::Sign => p.zeta * super::sign(s[i]),
            };
            v[i] = robust - r.ddq[i] + singular_11 + singular_22 + surface[i] + reach[i];
        }
        self.prev_sig = Some(s11);
        // τ = −M[ζ + N + …] with N = −q̈_d − M⁻¹(Cq̇ + G): τ = Cq̇ + G − M v, where v holds ζ − q̈_d + ….
        ControlOutput { tau: cq + g - m * v, s: SVector::<f64, 2>::from(s), terms: (m, cq, g) }
    }
}
