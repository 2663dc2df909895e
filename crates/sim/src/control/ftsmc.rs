//! FTSMC comparator. The paper cites ref. 48 without formulas; this is our documented choice, a non-singular fast
//! terminal sliding mode controller with a sign() reaching term:
//!
//! ```text
//!   s = q̄ + a⌈q̄⌋^γ₁ + b⌈q̄̇⌋^γ₂,          1 < γ₂ < 2, γ₁ > γ₂,
//!   τ = −M(q)[N + (bγ₂)⁻¹⌈q̄̇⌋^(2−γ₂)(1 + aγ₁|q̄|^(γ₁−1)) + (ζ + η) sign(s)],
//!   N = −q̈_d − M⁻¹(C q̇ + G),
//! ```
//!
//! which gives ṡ = bγ₂|q̄̇|^(γ₂−1)(L − (ζ + η) sign s) with L = M⁻¹d, so s reaches 0 in finite time when ‖L‖ ≤ ζ.

use nalgebra::SVector;

use super::{ControlOutput, Controller, RefSample, sig, sign};
use crate::plant::Plant;

/// FTSMC gains. Defaults a = 1, b = 0.3, γ₁ = 2, γ₂ = 1.5, η = 0.5, ζ = 1.3.
#[derive(Debug, Clone, PartialEq)]
pub struct FtsmcParams {
    pub a: f64,
    pub b: f64,
    pub gamma1: f64,
    pub gamma2: f64,
    pub eta: f64,
    pub zeta: f64,
}

impl Default for FtsmcParams {
    fn default() -> Self {
        Self { a: 1.0, b: 0.3, gamma1: 2.0, gamma2: 1.5, eta: 0.5, zeta: 1.3 }
    }
}

pub struct Ftsmc<P> {
    p: FtsmcParams,
    plant: P,
}

impl<P: Plant<2>> Ftsmc<P> {
    pub fn new(p: FtsmcParams, plant: P) -> Self {
        Self { p, plant }
    }
}

impl<P: Plant<2>> Controller<2> for Ftsmc<P> {
    fn step(&mut self, q: &SVector<f64, 2>, dq: &SVector<f64, 2>, r: &RefSample<2>) -> ControlOutput<2> {
        let p = &self.p;
        let (m, cq, g) = self.plant.terms(q, dq);
        let mut s = SVector::<f64, 2>::zeros();
        let mut v = SVector::<f64, 2>::zeros();
        for i in 0..2 {
            let e = q[i] - r.q[i];
            let de = dq[i] - r.dq[i];
            s[i] = e + p.a * sig(e, p.gamma1) + p.b * sig(de, p.gamma2);
            let slope = if e == 0.0 { 0.0 } else { p.a * p.gamma1 * e.abs().powf(p.gamma1 - 1.0) };
            v[i] =
                -r.ddq[i] + sig(de, 2.0 - p.gamma2) * (1.0 + slope) / (p.b * p.gamma2) + (p.zeta + p.eta) * sign(s[i]);
        }
        // τ = −M[N + v'] with N = −q̈_d − M⁻¹(Cq̇ + G): τ = Cq̇ + G − M v, where v already holds −q̈_d.
        ControlOutput { tau: cq + g - m * v, s, terms: (m, cq, g) }
    }
}
