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
    /// Table 1, from the core's defaults.
    fn default() -> Self {
        let p = sim::plant::TwoLinkParams::default();
        Self { m1: p.m1, m2: p.m2, r1: p.r1, r2: p.r2, l1: p.l1, l2: p.l2, j1: p.j1, j2: p.j2, g: p.g }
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
    /// Start in s (in [0, 3600]) of the steady-state window of the "after transient" metrics and the HF rms; those
    /// metrics are null when the run ends before it. Default 5.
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
        let error = FieldError { pointer, message: err.into_inner().to_string() };
        refine_tagged_error(text, error)
    })
}

/// serde buffers an internally tagged enum (`controller`, `reference`, `disturbance`) before it picks the variant,
/// so an error inside one is reported at the enum itself. Parse that object again as its variant's own type to
/// name the field: `/controller` becomes `/controller/beta`.
fn refine_tagged_error(text: &str, error: FieldError) -> FieldError {
    fn variant<T: serde::de::DeserializeOwned>(mut obj: serde_json::Value, base: &str) -> Option<FieldError> {
        if let Some(map) = obj.as_object_mut() {
            map.remove("type");
        }
        serde_path_to_error::deserialize::<_, T>(obj).err().map(|err| FieldError {
            pointer: format!("{base}{}", path_to_pointer(err.path())),
            message: err.into_inner().to_string(),
        })
    }
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Joints {
        #[allow(dead_code)]
        joints: Vec<Vec<Sinusoid>>,
    }
    let base = error.pointer.clone();
    if !matches!(base.as_str(), "/controller" | "/reference" | "/disturbance") {
        return error;
    }
    let Ok(root) = serde_json::from_str::<serde_json::Value>(text) else { return error };
    let Some(obj) = root.get(&base[1..]).cloned() else { return error };
    let kind = obj.get("type").and_then(|t| t.as_str()).unwrap_or_default().to_string();
    let refined = match (base.as_str(), kind.as_str()) {
        ("/controller", "foftntsm") => variant::<FoftntsmSpec>(obj, &base),
        ("/controller", "ftsmc") => variant::<FtsmcSpec>(obj, &base),
        ("/reference" | "/disturbance", "sinusoids") => variant::<Joints>(obj, &base),
        _ => None,
    };
    refined.unwrap_or(error)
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

/// Collects validation problems with their JSON pointers.
struct Checker {
    errors: Vec<FieldError>,
}

impl Checker {
    fn fail(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        self.errors.push(FieldError { pointer: pointer.into(), message: message.into() });
    }

    fn finite(&mut self, ptr: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(ptr, format!("must be a finite number, got {v}"));
            false
        }
    }

    /// v in the interval; `lo_open`/`hi_open` say whether the ends are excluded.
    fn range(&mut self, ptr: &str, v: f64, lo: f64, lo_open: bool, hi: f64, hi_open: bool) {
        if !self.finite(ptr, v) {
            return;
        }
        let ok_lo = if lo_open { v > lo } else { v >= lo };
        let ok_hi = if hi_open { v < hi } else { v <= hi };
        if !(ok_lo && ok_hi) {
            let l = if lo == f64::NEG_INFINITY {
                "(-inf".to_string()
            } else {
                format!("{}{lo}", if lo_open { "(" } else { "[" })
            };
            let h = if hi == f64::INFINITY {
                "inf)".to_string()
            } else {
                format!("{hi}{}", if hi_open { ")" } else { "]" })
            };
            self.fail(ptr, format!("must be in {l}, {h}, got {v}"));
        }
    }

    fn positive(&mut self, ptr: &str, v: f64) {
        self.range(ptr, v, 0.0, true, f64::INFINITY, true);
    }

    /// A per-joint array of length DOF; returns it as an array if its length is right.
    fn joints(&mut self, ptr: &str, v: &[f64], each: impl Fn(&mut Self, &str, f64)) -> Option<[f64; DOF]> {
        if v.len() != DOF {
            self.fail(ptr, format!("must have exactly {DOF} entries (one per joint), got {}", v.len()));
            return None;
        }
        for (i, x) in v.iter().enumerate() {
            each(self, &format!("{ptr}/{i}"), *x);
        }
        Some([v[0], v[1]])
    }

    fn sinusoids(&mut self, ptr: &str, joints: &[Vec<Sinusoid>]) -> Option<sim::signals::SumOfSinusoids<DOF>> {
        if joints.len() != DOF {
            self.fail(
                format!("{ptr}/joints"),
                format!("must have exactly {DOF} entries (one list of terms per joint), got {}", joints.len()),
            );
            return None;
        }
        for (i, terms) in joints.iter().enumerate() {
            if terms.len() > 64 {
                self.fail(format!("{ptr}/joints/{i}"), format!("at most 64 terms per joint, got {}", terms.len()));
            }
            for (k, s) in terms.iter().enumerate() {
                let base = format!("{ptr}/joints/{i}/{k}");
                self.range(&format!("{base}/amplitude"), s.amplitude, -1e6, false, 1e6, false);
                self.range(&format!("{base}/omega"), s.omega, 0.0, false, 1000.0, false);
                self.range(&format!("{base}/phase"), s.phase, -1e3, false, 1e3, false);
                self.range(&format!("{base}/offset"), s.offset, -1e6, false, 1e6, false);
            }
        }
        let conv = |terms: &Vec<Sinusoid>| -> Vec<sim::signals::Sinusoid> {
            terms
                .iter()
                .map(|s| sim::signals::Sinusoid {
                    amplitude: s.amplitude,
                    omega: s.omega,
                    phase: s.phase,
                    offset: s.offset,
                })
                .collect()
        };
        Some(sim::signals::SumOfSinusoids::new([conv(&joints[0]), conv(&joints[1])]))
    }

    fn plant_params(&mut self, ptr: &str, p: &PlantParams) {
        for (name, v) in [
            ("m1", p.m1),
            ("m2", p.m2),
            ("r1", p.r1),
            ("r2", p.r2),
            ("l1", p.l1),
            ("l2", p.l2),
            ("j1", p.j1),
            ("j2", p.j2),
        ] {
            self.range(&format!("{ptr}/{name}"), v, 0.0, true, 1e6, false);
        }
        self.range(&format!("{ptr}/g"), p.g, 0.0, false, 1e3, false);
    }
}

fn overrides_list(o: &PlantOverrides) -> [(&'static str, Option<f64>); 9] {
    [
        ("m1", o.m1),
        ("m2", o.m2),
        ("r1", o.r1),
        ("r2", o.r2),
        ("l1", o.l1),
        ("l2", o.l2),
        ("j1", o.j1),
        ("j2", o.j2),
        ("g", o.g),
    ]
}

fn params_from(p: &PlantParams) -> sim::plant::TwoLinkParams {
    sim::plant::TwoLinkParams { m1: p.m1, m2: p.m2, r1: p.r1, r2: p.r2, l1: p.l1, l2: p.l2, j1: p.j1, j2: p.j2, g: p.g }
}

impl PlantSpec {
    /// The simulated plant's parameters: nominal, then `actual_scale` factors, then `actual` values.
    fn actual_params(&self) -> PlantParams {
        let mut p = self.params.clone();
        let fields: [&mut f64; 9] =
            [&mut p.m1, &mut p.m2, &mut p.r1, &mut p.r2, &mut p.l1, &mut p.l2, &mut p.j1, &mut p.j2, &mut p.g];
        let scale = self.actual_scale.clone().unwrap_or_default();
        let actual = self.actual.clone().unwrap_or_default();
        for ((field, (_, f)), (_, v)) in fields.into_iter().zip(overrides_list(&scale)).zip(overrides_list(&actual)) {
            if let Some(f) = f {
                *field *= f;
            }
            if let Some(v) = v {
                *field = v;
            }
        }
        p
    }
}

impl ExperimentSpec {
    /// Checks every field; returns all problems at once.
    pub fn validate(&self, limits: &Limits) -> Result<(), Vec<FieldError>> {
        self.to_scenario(limits).map(|_| ())
    }

    /// Validates every field (all problems at once, each with its JSON pointer and allowed range) and converts the
    /// spec into the core's scenario.
    pub fn to_scenario(&self, limits: &Limits) -> Result<sim::Scenario, Vec<FieldError>> {
        let mut c = Checker { errors: Vec::new() };
        if let Some(name) = self.name.as_ref().filter(|n| n.chars().count() > 200) {
            c.fail("/name", format!("must be at most 200 characters, got {}", name.chars().count()));
        }

        // Solver and limits.
        let s = &self.solver;
        c.range("/solver/dt", s.dt, 1e-5, false, 1e-2, false);
        c.range("/solver/duration", s.duration, 0.0, true, 600.0, false);
        let mut steps = 0usize;
        if s.dt.is_finite() && s.duration.is_finite() && s.dt > 0.0 && s.duration > 0.0 {
            let raw = s.duration / s.dt;
            steps = raw.round().max(1.0) as usize;
            if (raw - raw.round()).abs() > 1e-6 * raw.max(1.0) {
                c.fail(
                    "/solver/duration",
                    format!("must be a whole number of steps of dt = {} s (duration/dt = {raw})", s.dt),
                );
            }
            if steps as u64 > limits.max_steps {
                c.fail(
                    "/solver/duration",
                    format!("duration/dt = {steps} steps exceeds the limit of {} steps", limits.max_steps),
                );
            }
            if s.fractional_method == FractionalMethod::Exact && steps as u64 > limits.max_exact_steps {
                c.fail(
                    "/solver/fractional_method",
                    format!(
                        "`exact` allows at most {} steps (its cost grows as steps²), got {steps}; use `fast`",
                        limits.max_exact_steps
                    ),
                );
            }
        }
        if self.output.every == 0 {
            c.fail("/output/every", "must be an integer ≥ 1, got 0");
        } else if steps > 0 && (steps as u64 / self.output.every + 1) > limits.max_output_points {
            c.fail(
                "/output/every",
                format!(
                    "keeps {} trajectory points, more than the limit of {}; use every ≥ {}",
                    steps as u64 / self.output.every + 1,
                    limits.max_output_points,
                    (steps as u64).div_ceil(limits.max_output_points.saturating_sub(1).max(1))
                ),
            );
        }

        // Metrics.
        let m = &self.metrics;
        c.range("/metrics/transient_time", m.transient_time, 0.0, false, 3600.0, false);
        c.range("/metrics/settling_tolerance", m.settling_tolerance, 0.0, true, f64::INFINITY, true);
        c.range("/metrics/hf_window", m.hf_window, 0.0, true, 10.0, false);

        // Controller.
        let controller = match &self.controller {
            ControllerSpec::Foftntsm(g) => {
                let p = "/controller";
                for (name, v) in [
                    ("k1", g.k1),
                    ("k2", g.k2),
                    ("kbar1", g.kbar1),
                    ("kbar2", g.kbar2),
                    ("big_k1", g.big_k1),
                    ("big_k2", g.big_k2),
                ] {
                    c.range(&format!("{p}/{name}"), v, 0.0, true, 1e6, false);
                }
                for (name, v) in [("psi1", g.psi1), ("psi11", g.psi11), ("omega1", g.omega1), ("beta", g.beta)] {
                    c.range(&format!("{p}/{name}"), v, 0.0, true, 1.0, true);
                }
                for (name, v) in [("psi2", g.psi2), ("psi22", g.psi22), ("omega2", g.omega2)] {
                    c.range(&format!("{p}/{name}"), v, 1.0, true, 10.0, false);
                }
                c.range(&format!("{p}/zeta"), g.zeta, 0.0, false, 1e6, false);
                if g.omega2.is_finite()
                    && g.beta.is_finite()
                    && g.omega2 > 1.0
                    && g.beta > 0.0
                    && g.beta < 1.0
                    && g.omega2 * g.beta >= 1.0
                {
                    c.fail(
                        format!("{p}/omega2"),
                        format!(
                            "omega2·beta must be < 1 (s grows like t^(−beta) at t = 0, so the order-beta integral of ⌈s⌋^omega2 diverges otherwise): with beta = {} omega2 must be < {}",
                            g.beta,
                            1.0 / g.beta
                        ),
                    );
                }
                sim::control::ControllerConfig::Foftntsm(g.into())
            }
            ControllerSpec::Ftsmc(g) => {
                let p = "/controller";
                c.range(&format!("{p}/a"), g.a, 0.0, true, 1e6, false);
                c.range(&format!("{p}/b"), g.b, 0.0, true, 1e6, false);
                c.range(&format!("{p}/gamma2"), g.gamma2, 1.0, true, 2.0, true);
                if g.gamma1.is_finite() && g.gamma2.is_finite() && !(g.gamma1 > g.gamma2 && g.gamma1 <= 10.0) {
                    c.fail(
                        format!("{p}/gamma1"),
                        format!("must be in (gamma2, 10] = ({}, 10], got {}", g.gamma2, g.gamma1),
                    );
                } else {
                    c.finite(&format!("{p}/gamma1"), g.gamma1);
                }
                c.range(&format!("{p}/eta"), g.eta, 0.0, false, 1e6, false);
                c.range(&format!("{p}/zeta"), g.zeta, 0.0, false, 1e6, false);
                sim::control::ControllerConfig::Ftsmc(g.into())
            }
        };

        // Plant.
        let pl = &self.plant;
        c.plant_params("/plant/params", &pl.params);
        if let Some(scale) = &pl.actual_scale {
            for (name, v) in overrides_list(scale) {
                if let Some(v) = v {
                    c.range(&format!("/plant/actual_scale/{name}"), v, 0.0, true, 1e3, false);
                }
            }
        }
        if let (Some(scale), Some(actual)) = (&pl.actual_scale, &pl.actual) {
            for ((name, a), (_, b)) in overrides_list(scale).into_iter().zip(overrides_list(actual)) {
                if a.is_some() && b.is_some() {
                    c.fail(
                        format!("/plant/actual/{name}"),
                        format!("`{name}` may appear in `actual` or in `actual_scale`, not both"),
                    );
                }
            }
        }
        let actual_params = pl.actual_params();
        if pl.actual.is_some() || pl.actual_scale.is_some() {
            // Report problems of the resulting values at the field that set them.
            let before = c.errors.len();
            c.plant_params("/plant/actual", &actual_params);
            for e in &mut c.errors[before..] {
                let name = e.pointer.rsplit('/').next().unwrap_or_default().to_string();
                let in_actual = pl
                    .actual
                    .as_ref()
                    .is_some_and(|a| overrides_list(a).iter().any(|(n, v)| *n == name && v.is_some()));
                e.pointer = format!("/plant/{}/{name}", if in_actual { "actual" } else { "actual_scale" });
            }
        }
        let torque_limit =
            pl.torque_limit.as_ref().and_then(|v| c.joints("/plant/torque_limit", v, |c, p, x| c.positive(p, x)));
        let model = match pl.inertia_model {
            InertiaModel::AsPrinted => sim::plant::InertiaModel::AsPrinted,
            InertiaModel::Textbook => sim::plant::InertiaModel::Textbook,
        };

        // State and signals.
        let q0 =
            c.joints("/initial_state/q", &self.initial_state.q, |c, p, x| c.range(p, x, -100.0, false, 100.0, false));
        let dq0 = c.joints("/initial_state/dq", &self.initial_state.dq, |c, p, x| {
            c.range(p, x, -1000.0, false, 1000.0, false)
        });
        let reference = match &self.reference {
            ReferenceSpec::Paper => Some(sim::signals::paper_reference()),
            ReferenceSpec::Sinusoids { joints } => c.sinusoids("/reference", joints),
        };
        let disturbance = match &self.disturbance {
            DisturbanceSpec::Paper => Some(sim::signals::paper_disturbance()),
            DisturbanceSpec::None => Some(sim::signals::SumOfSinusoids::zero()),
            DisturbanceSpec::Sinusoids { joints } => c.sinusoids("/disturbance", joints),
        };
        let noise = match &self.noise {
            None => None,
            Some(n) => {
                let ps =
                    c.joints("/noise/position_std", &n.position_std, |c, p, x| c.range(p, x, 0.0, false, 10.0, false));
                let vs =
                    c.joints("/noise/velocity_std", &n.velocity_std, |c, p, x| c.range(p, x, 0.0, false, 100.0, false));
                if n.seed >= (1u64 << 53) {
                    c.fail("/noise/seed", format!("must be an integer in [0, 2^53), got {}", n.seed));
                }
                match (ps, vs) {
                    (Some(position_std), Some(velocity_std)) => {
                        Some(sim::run::NoiseConfig { seed: n.seed, position_std, velocity_std })
                    }
                    _ => None,
                }
            }
        };

        if !c.errors.is_empty() {
            return Err(c.errors);
        }
        let (Some(q0), Some(dq0), Some(reference), Some(disturbance)) = (q0, dq0, reference, disturbance) else {
            return Err(vec![FieldError { pointer: String::new(), message: "invalid spec".into() }]);
        };
        Ok(sim::Scenario {
            nominal: sim::plant::TwoLink::new(params_from(&pl.params), model),
            actual: sim::plant::TwoLink::new(params_from(&actual_params), model),
            controller,
            q0,
            dq0,
            reference,
            disturbance,
            noise,
            torque_limit,
            dt: s.dt,
            steps,
            method: match s.fractional_method {
                FractionalMethod::Fast => sim::fractional::Method::Fast,
                FractionalMethod::Exact => sim::fractional::Method::Exact,
            },
            output_every: self.output.every as usize,
            metrics: sim::metrics::MetricsConfig {
                transient_time: m.transient_time,
                settling_tolerance: m.settling_tolerance,
                hf_window: m.hf_window,
            },
        })
    }
}
