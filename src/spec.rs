//! The JSON experiment spec: wire shape, defaults, validation, and conversion into [`crate::sim`] types.
//!
//! Every field is optional and defaults to the paper (Ahmed et al. 2023), so `{}` is the paper's Scenario 1 with
//! FoFtNTSM. Unknown fields are rejected. [`ExperimentSpec::validate`] returns every problem at once, each with the
//! JSON pointer of the field and the allowed range. Serialising a parsed spec gives the *normalised* spec: the same
//! document with every default filled in.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::sim;

/// Number of joints of the paper's manipulator: the only plant so far.
pub const DOF: usize = 2;

/// A complete description of one simulation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(example = json!({}))]
pub struct ExperimentSpec {
    /// Free-form label shown in lists and charts. At most 200 characters.
    pub name: Option<String>,
    /// The controller and its gains. Default: FoFtNTSM with the paper's Table 2.
    pub controller: ControllerSpec,
    /// The plant: the nominal model the controller uses and, optionally, a different simulated plant.
    pub plant: PlantSpec,
    /// q(0) in rad and q̇(0) in rad/s. Default: q(0) = [0.3, 0.1], q̇(0) = [0, 0] (Table 2).
    pub initial_state: InitialState,
    /// The reference trajectory q_d(t). Default: the paper's [0.3 sin t + 0.2, 0.3 sin 0.5t].
    pub reference: ReferenceSpec,
    /// The external disturbance d(t) in N·m. Default: the paper's.
    pub disturbance: DisturbanceSpec,
    /// Additive Gaussian measurement noise on q and q̇. `null` (default): none.
    pub noise: Option<NoiseSpec>,
    /// Time stepping and the fractional-operator method.
    pub solver: SolverSpec,
    /// What the trajectory output keeps.
    pub output: OutputSpec,
    /// Settings of the metrics.
    pub metrics: MetricsSpec,
}

impl Default for ExperimentSpec {
    fn default() -> Self {
        Self {
            name: None,
            controller: ControllerSpec::default(),
            plant: PlantSpec::default(),
            initial_state: InitialState::default(),
            reference: ReferenceSpec::Paper,
            disturbance: DisturbanceSpec::Paper,
            noise: None,
            solver: SolverSpec::default(),
            output: OutputSpec::default(),
            metrics: MetricsSpec::default(),
        }
    }
}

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

/// FoFtNTSM gains (paper Table 2). Symbols: s = D^β e + k₁ D^(β−1)⌈e⌋^ψ₁ + k₂ D^(β−1)⌈e⌋^ψ₂,
/// e = q̄̇ + k̄₁⌈q̄⌋^ψ₁₁ + k̄₂⌈q̄⌋^ψ₂₂, reaching law D^(−β)(K₁⌈s⌋^ω₁ + K₂⌈s⌋^ω₂).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct FoftntsmSpec {
    /// k₁ > 0. Default 28.
    pub k1: f64,
    /// k₂ > 0. Default 5.
    pub k2: f64,
    /// k̄₁ > 0. Default 5.
    pub kbar1: f64,
    /// k̄₂ > 0. Default 6.
    pub kbar2: f64,
    /// ψ₁ in (0, 1). Default 0.7.
    pub psi1: f64,
    /// ψ₂ > 1. Default 1.01.
    pub psi2: f64,
    /// ψ₁₁ in (0, 1). Default 0.8.
    pub psi11: f64,
    /// ψ₂₂ > 1. Default 1.01.
    pub psi22: f64,
    /// Fractional order β in (0, 1). Default 0.9. Also ω₂·β < 1 is required (the RL start-up singularity).
    pub beta: f64,
    /// K₁ > 0 (reaching-law gain). Default 0.1.
    pub big_k1: f64,
    /// K₂ > 0 (reaching-law gain). Default 0.1.
    pub big_k2: f64,
    /// ω₁ in (0, 1). Default 0.9.
    pub omega1: f64,
    /// ω₂ > 1 with ω₂·β < 1. Default 1.01.
    pub omega2: f64,
    /// ζ ≥ 0 in rad/s², the bound ‖M⁻¹d‖ ≤ ζ of Assumption 1. The paper gives none; default 1.3, just above
    /// sup‖M⁻¹d‖ ≈ 1.28 for the paper's plant and disturbance.
    pub zeta: f64,
    /// How ζ enters Eq. 13. Default `constant` (as printed).
    pub robust_term: RobustTerm,
    /// How |q̄|^(ψ₁₁−1) q̄̇ is evaluated. Default `paper`.
    pub singular_term: SingularTerm,
}

impl Default for FoftntsmSpec {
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
        }
    }
}

/// FTSMC comparator gains: s = q̄ + a⌈q̄⌋^γ₁ + b⌈q̄̇⌋^γ₂,
/// τ = −M[N + (bγ₂)⁻¹⌈q̄̇⌋^(2−γ₂)(1 + aγ₁|q̄|^(γ₁−1)) + (ζ + η) sign(s)].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct FtsmcSpec {
    /// a > 0. Default 1.
    pub a: f64,
    /// b > 0. Default 0.3.
    pub b: f64,
    /// γ₁ > γ₂. Default 2.
    pub gamma1: f64,
    /// γ₂ in (1, 2). Default 1.5.
    pub gamma2: f64,
    /// η ≥ 0 in rad/s², margin above ζ. Default 0.5.
    pub eta: f64,
    /// ζ ≥ 0 in rad/s², disturbance bound. Default 1.3.
    pub zeta: f64,
}

impl Default for FtsmcSpec {
    fn default() -> Self {
        Self { a: 1.0, b: 0.3, gamma1: 2.0, gamma2: 1.5, eta: 0.5, zeta: 1.3 }
    }
}

/// Which inertia matrix M₁₁ to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum InertiaModel {
    /// M₁₁ = m₁r₁² + m₁(r₁² + l₁²) + 2cos(q₂)m₂l₁r₂ + J₁ + J₂, exactly as printed in Section 5.
    #[default]
    AsPrinted,
    /// The textbook two-link form: m₂(l₁² + r₂²) in place of m₁(r₁² + l₁²).
    Textbook,
}

/// Physical parameters of the paper's 2-DOF manipulator (Table 1). SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PlantParams {
    /// Mass of link 1 in kg (> 0). Default 0.4 (Table 1 calls it "mass of link 2": a typo).
    pub m1: f64,
    /// Mass of link 2 in kg (> 0). Default 1.2.
    pub m2: f64,
    /// Centroid distance of link 1 in m (> 0). Default 0.5.
    pub r1: f64,
    /// Centroid distance of link 2 in m (> 0). Default 0.85.
    pub r2: f64,
    /// Length of link 1 in m (> 0). Default 1.
    pub l1: f64,
    /// Length of link 2 in m (> 0). Default 1. It does not enter the printed model.
    pub l2: f64,
    /// Moment of inertia 1 in kg·m² (> 0). Default 5.
    pub j1: f64,
    /// Moment of inertia 2 in kg·m² (> 0). Default 5.
    pub j2: f64,
    /// Gravitational acceleration in m/s² (≥ 0). Default 9.8.
    pub g: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self { m1: 0.4, m2: 1.2, r1: 0.5, r2: 0.85, l1: 1.0, l2: 1.0, j1: 5.0, j2: 5.0, g: 9.8 }
    }
}

/// Per-parameter overrides or factors for the simulated ("true") plant. Every field optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantOverrides {
    pub m1: Option<f64>,
    pub m2: Option<f64>,
    pub r1: Option<f64>,
    pub r2: Option<f64>,
    pub l1: Option<f64>,
    pub l2: Option<f64>,
    pub j1: Option<f64>,
    pub j2: Option<f64>,
    pub g: Option<f64>,
}

/// The plant. `params` is the nominal model the controller uses; the simulated plant equals it unless
/// `actual` (values) or `actual_scale` (factors applied to the nominal values) say otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSpec {
    /// Nominal parameters (Table 1).
    pub params: PlantParams,
    /// M₁₁ as printed (default) or the textbook form. Used by both the nominal and the simulated plant.
    pub inertia_model: InertiaModel,
    /// Values of the simulated plant's parameters that differ from the nominal ones.
    pub actual: Option<PlantOverrides>,
    /// Factors (> 0) applied to nominal parameters for the simulated plant. A parameter may not appear in both
    /// `actual` and `actual_scale`.
    pub actual_scale: Option<PlantOverrides>,
    /// Actuator torque limit in N·m per joint (> 0): τᵢ is clipped to [−limitᵢ, limitᵢ]. `null`: no limit.
    pub torque_limit: Option<Vec<f64>>,
}

/// Initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct InitialState {
    /// q(0) in rad, one per joint. Default [0.3, 0.1].
    pub q: Vec<f64>,
    /// q̇(0) in rad/s, one per joint. Default [0, 0].
    pub dq: Vec<f64>,
}

impl Default for InitialState {
    fn default() -> Self {
        Self { q: vec![0.3, 0.1], dq: vec![0.0, 0.0] }
    }
}

/// One term offset + amplitude·sin(omega·t + phase).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Sinusoid {
    /// Amplitude (rad for references, N·m for disturbances). Default 0.
    pub amplitude: f64,
    /// Angular frequency in rad/s (≥ 0, ≤ 1000). Default 0.
    pub omega: f64,
    /// Phase in rad. Default 0.
    pub phase: f64,
    /// Constant offset. Default 0.
    pub offset: f64,
}

/// The reference trajectory q_d(t), with analytic q̇_d and q̈_d.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// q_d = [0.3 sin t + 0.2, 0.3 sin 0.5t] rad (Section 5).
    Paper,
    /// Per joint, a sum of sinusoids: `joints[i]` is the list of terms of joint i.
    Sinusoids { joints: Vec<Vec<Sinusoid>> },
}

/// The external disturbance d(t) in N·m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceSpec {
    /// d = [2 sin t + 0.5 sin 10t, cos 2t + 0.5 sin 10t] N·m (Section 5).
    Paper,
    /// No disturbance.
    None,
    /// Per joint, a sum of sinusoids in N·m.
    Sinusoids { joints: Vec<Vec<Sinusoid>> },
}

/// Additive Gaussian measurement noise, drawn fresh at every control step from a ChaCha20 stream seeded with
/// `seed`, so a seed reproduces a run bit for bit on every platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation on measured q in rad, per joint (≥ 0). Default [1e-3, 1e-3] (Scenario 2).
    pub position_std: Vec<f64>,
    /// Standard deviation on measured q̇ in rad/s, per joint (≥ 0). Default [1e-2, 1e-2] (Scenario 2).
    pub velocity_std: Vec<f64>,
    /// Seed of the noise stream (0 ≤ seed < 2⁵³ so that it survives JSON). Default 1.
    pub seed: u64,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        Self { position_std: vec![1e-3, 1e-3], velocity_std: vec![1e-2, 1e-2], seed: 1 }
    }
}

/// Discretisation of the fractional operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum FractionalMethod {
    /// O(1) per step: exact Grünwald–Letnikov weights for recent lags plus a sum of exponentials for the rest.
    #[default]
    Fast,
    /// Full-memory Grünwald–Letnikov, O(n) per step: the reference.
    Exact,
}

/// Time stepping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSpec {
    /// Control period and RK4 step h in s, in [1e-5, 1e-2]. Default 1e-3.
    pub dt: f64,
    /// Simulated time in s, in (0, 600]. Default 20.
    pub duration: f64,
    /// `fast` (default) or `exact`.
    pub fractional_method: FractionalMethod,
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self { dt: 1e-3, duration: 20.0, fractional_method: FractionalMethod::Fast }
    }
}

/// Trajectory output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSpec {
    /// Keep every `every`-th step (≥ 1). Default 1: full resolution.
    pub every: u64,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self { every: 1 }
    }
}

/// Settings of the metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct MetricsSpec {
    /// Start of the steady-state window in s (≥ 0, < duration) for the "after transient" metrics and HF rms. Default 5.
    pub transient_time: f64,
    /// Tolerance in rad of the settling time (> 0). Default 1e-3.
    pub settling_tolerance: f64,
    /// Width in s of the centred moving average subtracted from τ for `control_hf_rms` (> 0). Default 0.02.
    pub hf_window: f64,
}

impl Default for MetricsSpec {
    fn default() -> Self {
        Self { transient_time: 5.0, settling_tolerance: 1e-3, hf_window: 0.02 }
    }
}

/// Limits that protect the service from runs that are too long or too large.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most time steps in one run (duration / dt).
    pub max_steps: u64,
    /// Most time steps with `fractional_method: exact` (its cost grows with the square of the steps).
    pub max_exact_steps: u64,
    /// Most trajectory rows kept (steps / every + 1).
    pub max_output_points: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { max_steps: 2_000_000, max_exact_steps: 200_000, max_output_points: 1_000_000 }
    }
}

/// One validation problem: where (RFC 6901 JSON pointer) and what is allowed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FieldError {
    /// JSON pointer of the offending field, e.g. `/controller/beta`.
    pub pointer: String,
    /// What is wrong and the allowed range.
    pub message: String,
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", if self.pointer.is_empty() { "/" } else { &self.pointer }, self.message)
    }
}

/// Parses a spec from JSON text, rejecting unknown fields; the error names the JSON pointer where parsing failed.
pub fn parse_json(text: &str) -> Result<ExperimentSpec, FieldError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|err| {
        let pointer = path_to_pointer(err.path());
        FieldError { pointer, message: err.into_inner().to_string() }
    })
}

fn path_to_pointer(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => out.push_str(&format!("/{index}")),
            Segment::Map { key } => out.push_str(&format!("/{}", key.replace('~', "~0").replace('/', "~1"))),
            Segment::Enum { variant } => out.push_str(&format!("/{variant}")),
            Segment::Unknown => {}
        }
    }
    out
}

impl ExperimentSpec {
    /// Checks every field; returns all problems at once.
    pub fn validate(&self, limits: &Limits) -> Result<(), Vec<FieldError>> {
        self.to_scenario(limits).map(|_| ())
    }

    /// Validates and converts into the core's scenario.
    pub fn to_scenario(&self, _limits: &Limits) -> Result<sim::Scenario, Vec<FieldError>> {
        todo!()
    }
}
