//! Wire types of simulation results: metrics and the columnar trajectory, as JSON and CSV.
//!
//! The numerical core ([`crate::sim`]) knows nothing of JSON; these types own the shape that the CLI, the API and the
//! OpenAPI document show, and convert from the core's plain structs.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::sim;
use crate::spec::ExperimentSpec;

/// The paper's fixed-time bounds for FoFtNTSM in s (conservative facts about the gains, not predictions of a run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FixedTimeBounds {
    /// Reaching-phase bound T₁ of Eq. 25 (K₁, K₂, ω₁, ω₂, n); null when it exceeds the range of a double (gains
    /// near 0 make the bound unbounded).
    pub t1: Option<f64>,
    /// Sliding-phase bound T₂ of Eq. 35 (k₁, k₂, ψ₁, ψ₂, n); null when it exceeds the range of a double.
    pub t2: Option<f64>,
    /// Bound T₃ of the same Lemma-1 form for q̄̇ = −k̄₁⌈q̄⌋^ψ₁₁ − k̄₂⌈q̄⌋^ψ₂₂; null when it exceeds the range of a double.
    pub t3: Option<f64>,
    /// T₁ + T₂ + T₃; null when any of them is.
    pub total: Option<f64>,
}

/// Metrics of one run, on the true (not measured) tracking error. Arrays have one entry per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Metrics {
    /// ∫|q̄| dt in rad·s (trapezoid rule on the step grid).
    pub iae: Vec<f64>,
    /// ∫q̄² dt in rad²·s.
    pub ise: Vec<f64>,
    /// ∫t|q̄| dt in rad·s².
    pub itae: Vec<f64>,
    /// √(ISE / duration) in rad.
    pub rms_error: Vec<f64>,
    /// RMS of q̄ over t ≥ transient_time, in rad; null when the run ends before transient_time.
    pub rms_error_after_transient: Vec<Option<f64>>,
    /// max |q̄| over t ≥ transient_time, in rad; null when the run ends before transient_time.
    pub max_abs_error_after_transient: Vec<Option<f64>>,
    /// First grid time in s after which |q̄ᵢ| stays below the settling tolerance; 0 if always below, null if never.
    pub settling_time: Vec<Option<f64>>,
    /// ∫τ² dt in N²·m²·s.
    pub control_effort: Vec<f64>,
    /// Σ|τₙ₊₁ − τₙ| / duration in N·m/s: the chattering index.
    pub control_tv_rate: Vec<f64>,
    /// RMS over t ≥ transient_time of τ minus its centred moving average (hf_window wide), in N·m; null when the
    /// run ends before transient_time.
    pub control_hf_rms: Vec<Option<f64>>,
    /// max |τ| in N·m.
    pub max_abs_torque: Vec<f64>,
    /// The paper's fixed-time bounds (FoFtNTSM only; null for other controllers).
    pub fixed_time_bounds: Option<FixedTimeBounds>,
    /// Number of time steps simulated.
    pub steps: u64,
    /// The joint names in q order (runs on a `model` only; absent for the paper's arm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<String>>,
    /// The fixed-time bounds of each joint with its own gains (FoFtNTSM runs on a `model`); `fixed_time_bounds`
    /// is then the largest over the joints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_time_bounds_per_joint: Option<Vec<FixedTimeBounds>>,
    /// The first time a joint left its URDF position limits (runs on a `model`: `null` when none did; absent for
    /// the paper's arm). Continuous joints have no limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_limit_violation: Option<Option<JointLimitViolation>>,
}

/// Where and when a joint first left its position limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JointLimitViolation {
    /// Grid time in s of the first sample outside the limits.
    pub time: f64,
    /// The joint's number, 1-based in q order (as in the trajectory's columns).
    pub joint: u32,
    /// The joint's name.
    pub name: String,
    /// Its position there, rad or m.
    pub position: f64,
    pub lower: f64,
    pub upper: f64,
}

fn wire_bounds(b: sim::metrics::FixedTimeBounds) -> FixedTimeBounds {
    FixedTimeBounds { t1: finite(b.t1), t2: finite(b.t2), t3: finite(b.t3), total: finite(b.total()) }
}

impl Metrics {
    /// The metrics of an n-joint run, with its joint names.
    pub fn from_ndof(out: &sim::ndof::NRunOutput, joints: Vec<String>) -> Self {
        let mut m = Self::from(&out.metrics);
        m.fixed_time_bounds_per_joint =
            out.bounds_per_joint.as_ref().map(|b| b.iter().copied().map(wire_bounds).collect());
        m.joint_limit_violation = Some(out.joint_limit_violation.map(|v| JointLimitViolation {
            time: v.time,
            joint: v.joint as u32 + 1,
            name: joints.get(v.joint).cloned().unwrap_or_default(),
            position: v.position,
            lower: v.lower,
            upper: v.upper,
        }));
        m.joints = Some(joints);
        m
    }
}

impl From<&sim::metrics::Metrics> for Metrics {
    fn from(m: &sim::metrics::Metrics) -> Self {
        Self {
            iae: m.iae.clone(),
            ise: m.ise.clone(),
            itae: m.itae.clone(),
            rms_error: m.rms_error.clone(),
            rms_error_after_transient: m.rms_error_after_transient.clone(),
            max_abs_error_after_transient: m.max_abs_error_after_transient.clone(),
            settling_time: m.settling_time.clone(),
            control_effort: m.control_effort.clone(),
            control_tv_rate: m.control_tv_rate.clone(),
            control_hf_rms: m.control_hf_rms.clone(),
            max_abs_torque: m.max_abs_torque.clone(),
            // JSON has no infinity: a bound that overflows (K₁ = 1e-310 is an allowed gain) is null, as documented,
            // rather than a `null` where the schema promises a number.
            fixed_time_bounds: m.fixed_time_bounds.map(wire_bounds),
            steps: m.steps,
            joints: None,
            fixed_time_bounds_per_joint: None,
            joint_limit_violation: None,
        }
    }
}

/// `Some(x)` for a finite x.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// A trajectory in columns. Every per-joint field is an array of joints, each an array over the time grid `t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Trajectory {
    /// Time in s.
    pub t: Vec<f64>,
    /// Joint positions q in rad.
    pub q: Vec<Vec<f64>>,
    /// Joint velocities q̇ in rad/s.
    pub dq: Vec<Vec<f64>>,
    /// Reference q_d in rad.
    pub q_d: Vec<Vec<f64>>,
    /// Tracking error q̄ = q − q_d in rad (true, not measured).
    pub q_err: Vec<Vec<f64>>,
    /// Control torque τ in N·m (held over the step).
    pub tau: Vec<Vec<f64>>,
    /// The controller's sliding variable s (FoFtNTSM: Eq. 10; FTSMC: its own surface).
    pub s: Vec<Vec<f64>>,
    /// Disturbance d(tₙ) in N·m. Named `disturbance` on the wire (CSV columns `d1`, `d2`): a property called `d`
    /// broke the `from_dict` of clients generated by openapi-python-client 0.29, which uses `d` as a local variable.
    #[serde(rename = "disturbance")]
    pub d: Vec<Vec<f64>>,
}

impl Trajectory {
    /// Builds the wire trajectory from named columns as produced by [`sim::Trajectory::columns`].
    pub fn from_columns(columns: &[(String, Vec<f64>)]) -> Self {
        let get = |prefix: &str| -> Vec<Vec<f64>> {
            let mut joints: Vec<(usize, Vec<f64>)> = columns
                .iter()
                .filter_map(|(name, col)| {
                    let rest = name.strip_prefix(prefix)?;
                    let idx: usize = rest.parse().ok()?;
                    Some((idx, col.clone()))
                })
                .collect();
            joints.sort_by_key(|(i, _)| *i);
            joints.into_iter().map(|(_, c)| c).collect()
        };
        let t = columns.iter().find(|(n, _)| n == "t").map(|(_, c)| c.clone()).unwrap_or_default();
        Self {
            t,
            q: get("q"),
            dq: get("dq"),
            q_d: get("q_d"),
            q_err: get("q_err"),
            tau: get("tau"),
            s: get("s"),
            d: get("d"),
        }
    }
}

/// Writes named columns as CSV with a header row (full f64 precision, shortest round-trip form).
pub fn write_csv<W: std::io::Write>(columns: &[(String, Vec<f64>)], mut out: W) -> std::io::Result<()> {
    let header: Vec<&str> = columns.iter().map(|(n, _)| n.as_str()).collect();
    writeln!(out, "{}", header.join(","))?;
    let rows = columns.first().map_or(0, |(_, c)| c.len());
    let mut line = String::new();
    for r in 0..rows {
        line.clear();
        for (k, (_, col)) in columns.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            line.push_str(&format!("{}", col[r]));
        }
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// What `foftsim simulate` prints: the normalised spec, the metrics and the trajectory.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SimulationResult {
    pub spec: ExperimentSpec,
    pub metrics: Metrics,
    pub trajectory: Trajectory,
}
