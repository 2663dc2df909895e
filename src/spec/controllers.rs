//! The controllers of a spec: FoFtNTSM (the paper's) and the FTSMC comparator, their gains, the cross-field rules
//! between gains, and the conversion into the core's parameters. Single-field ranges are in [`super::ranges`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::check::Problems;
use super::ranges;
use crate::sim;

/// The controller, selected by `type`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// The paper's fractional-order fixed-time non-singular terminal sliding mode controller (Eqs. 10 and 13).
    Foftntsm(FoftntsmSpec),
    /// Non-singular fast terminal sliding mode comparator (our choice of form; the paper cites ref. 48 only).
    Ftsmc(FtsmcSpec),
}

impl Default for ControllerSpec {
    fn default() -> Self {
        Self::Foftntsm(FoftntsmSpec::default())
    }
}

impl ControllerSpec {
    /// The `type` tag as it appears in JSON.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Foftntsm(_) => "foftntsm",
            Self::Ftsmc(_) => "ftsmc",
        }
    }
}

/// How the paper's scalar ζ enters the vector control law (Eq. 13 adds a scalar to a vector).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum RobustTerm {
    /// ζ·[1, …, 1], literally as printed in Eq. 13.
    #[default]
    Constant,
    /// ζ·sign(s), the usual sliding-mode robust term.
    Sign,
}

/// How the singular term k̄₁ψ₁₁|q̄|^(ψ₁₁−1) q̄̇ of Eq. 13 is evaluated (ψ₁₁ < 1 makes it unbounded near q̄ = 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum SingularTerm {
    /// As the paper says: |q̄|^(ψ₁₁−1) is taken as 0 only where q̄ = 0 exactly.
    #[default]
    Paper,
    /// The step-averaged slope k̄₁(⌈q̄ₙ⌋^ψ₁₁ − ⌈q̄ₙ₋₁⌋^ψ₁₁)/h: bounded, and equal to the paper's term as h → 0.
    StepAveraged,
}

/// Which fractional derivative D^β e in Eq. 10 is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum FractionalDefinition {
    /// Riemann–Liouville, as the paper defines it: D^β e behaves like e(0)t^(−β)/Γ(1−β) near t = 0, so the first
    /// torques are large.
    #[default]
    RiemannLiouville,
    /// Caputo, D^β(e − e(0)): no start-up singularity. Our option, not the paper's.
    Caputo,
}

/// FoFtNTSM gains (paper Table 2). Symbols: s = D^β e + k₁ D^(β−1)⌈e⌋^ψ₁ + k₂ D^(β−1)⌈e⌋^ψ₂,
/// e = q̄̇ + k̄₁⌈q̄⌋^ψ₁₁ + k̄₂⌈q̄⌋^ψ₂₂, reaching law D^(−β)(K₁⌈s⌋^ω₁ + K₂⌈s⌋^ω₂).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct FoftntsmSpec {
    /// k₁, gain of the fractional integral of ⌈e⌋^ψ₁ in s.
    pub k1: f64,
    /// k₂, gain of the fractional integral of ⌈e⌋^ψ₂ in s.
    pub k2: f64,
    /// k̄₁, gain of ⌈q̄⌋^ψ₁₁ in e.
    pub kbar1: f64,
    /// k̄₂, gain of ⌈q̄⌋^ψ₂₂ in e.
    pub kbar2: f64,
    /// ψ₁, exponent of the surface s.
    pub psi1: f64,
    /// ψ₂, exponent of the surface s.
    pub psi2: f64,
    /// ψ₁₁, exponent of e.
    pub psi11: f64,
    /// ψ₂₂, exponent of e.
    pub psi22: f64,
    /// Fractional order β. Also ω₂·β < 1 is required (the RL start-up singularity).
    pub beta: f64,
    /// K₁, reaching-law gain.
    pub big_k1: f64,
    /// K₂, reaching-law gain.
    pub big_k2: f64,
    /// ω₁, reaching-law exponent.
    pub omega1: f64,
    /// ω₂, reaching-law exponent; also ω₂·β < 1 is required.
    pub omega2: f64,
    /// ζ in rad/s², the bound ‖M⁻¹d‖ ≤ ζ of Assumption 1. The paper gives none; the default is just above
    /// sup‖M⁻¹d‖ ≈ 1.28 for the paper's plant and disturbance.
    pub zeta: f64,
    /// How ζ enters Eq. 13. Default `constant` (as printed).
    pub robust_term: RobustTerm,
    /// How |q̄|^(ψ₁₁−1) q̄̇ is evaluated. Default `paper`.
    pub singular_term: SingularTerm,
    /// The derivative D^β e of Eq. 10: `riemann_liouville` (default, the paper's) or `caputo`.
    pub fractional_definition: FractionalDefinition,
}

impl Default for FoftntsmSpec {
    /// The core's defaults (Table 2, ζ = 1.3), so that they are written down once.
    fn default() -> Self {
        Self::from(&sim::control::FoftntsmParams::default())
    }
}

impl From<&sim::control::FoftntsmParams> for FoftntsmSpec {
    fn from(p: &sim::control::FoftntsmParams) -> Self {
        Self {
            k1: p.k1,
            k2: p.k2,
            kbar1: p.kbar1,
            kbar2: p.kbar2,
            psi1: p.psi1,
            psi2: p.psi2,
            psi11: p.psi11,
            psi22: p.psi22,
            beta: p.beta,
            big_k1: p.big_k1,
            big_k2: p.big_k2,
            omega1: p.omega1,
            omega2: p.omega2,
            zeta: p.zeta,
            robust_term: match p.robust_term {
                sim::control::RobustTerm::Constant => RobustTerm::Constant,
                sim::control::RobustTerm::Sign => RobustTerm::Sign,
            },
            singular_term: match p.singular_term {
                sim::control::SingularTerm::Paper => SingularTerm::Paper,
                sim::control::SingularTerm::StepAveraged => SingularTerm::StepAveraged,
            },
            fractional_definition: match p.definition {
                sim::control::Definition::RiemannLiouville => FractionalDefinition::RiemannLiouville,
                sim::control::Definition::Caputo => FractionalDefinition::Caputo,
            },
        }
    }
}

impl From<&FoftntsmSpec> for sim::control::FoftntsmParams {
    fn from(g: &FoftntsmSpec) -> Self {
        Self {
            k1: g.k1,
            k2: g.k2,
            kbar1: g.kbar1,
            kbar2: g.kbar2,
            psi1: g.psi1,
            psi2: g.psi2,
            psi11: g.psi11,
            psi22: g.psi22,
            beta: g.beta,
            big_k1: g.big_k1,
            big_k2: g.big_k2,
            omega1: g.omega1,
            omega2: g.omega2,
            zeta: g.zeta,
            robust_term: match g.robust_term {
                RobustTerm::Constant => sim::control::RobustTerm::Constant,
                RobustTerm::Sign => sim::control::RobustTerm::Sign,
            },
            singular_term: match g.singular_term {
                SingularTerm::Paper => sim::control::SingularTerm::Paper,
                SingularTerm::StepAveraged => sim::control::SingularTerm::StepAveraged,
            },
            definition: match g.fractional_definition {
                FractionalDefinition::RiemannLiouville => sim::control::Definition::RiemannLiouville,
                FractionalDefinition::Caputo => sim::control::Definition::Caputo,
            },
        }
    }
}

/// FTSMC comparator gains: s = q̄ + a⌈q̄⌋^γ₁ + b⌈q̄̇⌋^γ₂,
/// τ = −M[N + (bγ₂)⁻¹⌈q̄̇⌋^(2−γ₂)(1 + aγ₁|q̄|^(γ₁−1)) + (ζ + η) sign(s)].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct FtsmcSpec {
    /// a, gain of ⌈q̄⌋^γ₁ in s.
    pub a: f64,
    /// b, gain of ⌈q̄̇⌋^γ₂ in s.
    pub b: f64,
    /// γ₁, exponent of q̄ in s; also γ₁ > γ₂ is required.
    pub gamma1: f64,
    /// γ₂, exponent of q̄̇ in s.
    pub gamma2: f64,
    /// η in rad/s², margin above ζ.
    pub eta: f64,
    /// ζ in rad/s², disturbance bound.
    pub zeta: f64,
}

impl Default for FtsmcSpec {
    /// The core's defaults, written down once.
    fn default() -> Self {
        let p = sim::control::FtsmcParams::default();
        Self { a: p.a, b: p.b, gamma1: p.gamma1, gamma2: p.gamma2, eta: p.eta, zeta: p.zeta }
    }
}

impl From<&FtsmcSpec> for sim::control::FtsmcParams {
    fn from(g: &FtsmcSpec) -> Self {
        Self { a: g.a, b: g.b, gamma1: g.gamma1, gamma2: g.gamma2, eta: g.eta, zeta: g.zeta }
    }
}

impl ControllerSpec {
    /// The rules that relate two gains; each is skipped while one of its gains is out of its own range, so that a
    /// field is not reported twice.
    pub(super) fn check(&self, c: &mut Problems) {
        match self {
            Self::Foftntsm(g) => {
                let (beta, omega2) = ("/controller/beta", "/controller/omega2");
                if !c.has(beta) && !c.has(omega2) && g.omega2 * g.beta >= 1.0 {
                    c.fail(
                        omega2,
                        format!(
                            "omega2·beta must be < 1 (s grows like t^(−beta) at t = 0, so the order-beta integral of ⌈s⌋^omega2 diverges otherwise): with beta = {} omega2 must be < {}",
                            g.beta,
                            1.0 / g.beta
                        ),
                    );
                }
            }
            Self::Ftsmc(g) => {
                let (gamma1, gamma2) = ("/controller/gamma1", "/controller/gamma2");
                if !c.has(gamma1) && !c.has(gamma2) && g.gamma1 <= g.gamma2 {
                    c.fail(
                        gamma1,
                        format!(
                            "must be in (gamma2, {}] = ({}, {}], got {}",
                            ranges::GAMMA1.hi,
                            g.gamma2,
                            ranges::GAMMA1.hi,
                            g.gamma1
                        ),
                    );
                }
            }
        }
    }

    /// The core's controller configuration.
    pub(super) fn to_config(&self) -> sim::control::ControllerConfig {
        match self {
            Self::Foftntsm(g) => sim::control::ControllerConfig::Foftntsm(g.into()),
            Self::Ftsmc(g) => sim::control::ControllerConfig::Ftsmc(g.into()),
        }
    }
}
