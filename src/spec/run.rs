//! How a spec is run: time stepping and the fractional-operator method, what the trajectory keeps, the metrics'
//! settings, and the service's limits on the size of a run. Ranges are in [`super::ranges`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::Limits;
use super::check::Problems;
use crate::sim;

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
    /// Control period and RK4 step h in s.
    pub dt: f64,
    /// Simulated time in s; a whole number of steps of `dt`, within the service's step limit.
    pub duration: f64,
    /// `fast` (default) or `exact` (its cost grows as steps², so the service allows fewer steps with it).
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
    /// Keep every `every`-th step; 1 is full resolution. At most the service's limit of points may be kept.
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
    /// Start in s of the steady-state window of the "after transient" metrics and the HF rms; those metrics are
    /// null when the run ends before it.
    pub transient_time: f64,
    /// Tolerance in rad of the settling time.
    pub settling_tolerance: f64,
    /// Width in s of the centred moving average subtracted from τ for `control_hf_rms`.
    pub hf_window: f64,
}

impl Default for MetricsSpec {
    fn default() -> Self {
        Self { transient_time: 5.0, settling_tolerance: 1e-3, hf_window: 0.02 }
    }
}

impl SolverSpec {
    /// The number of steps, checked against `limits`; `None` while dt or duration is itself invalid.
    pub(super) fn steps(&self, limits: &Limits, c: &mut Problems) -> Option<usize> {
        if c.has("/solver/dt") || c.has("/solver/duration") {
            return None;
        }
        let raw = self.duration / self.dt;
        let steps = raw.round().max(1.0) as usize;
        if (raw - raw.round()).abs() > 1e-6 * raw.max(1.0) {
            c.fail(
                "/solver/duration",
                format!("must be a whole number of steps of dt = {} s (duration/dt = {raw})", self.dt),
            );
        }
        if steps as u64 > limits.max_steps {
            c.fail(
                "/solver/duration",
                format!("duration/dt = {steps} steps exceeds the limit of {} steps", limits.max_steps),
            );
        }
        if self.fractional_method == FractionalMethod::Exact && steps as u64 > limits.max_exact_steps {
            c.fail(
                "/solver/fractional_method",
                format!(
                    "`exact` allows at most {} steps (its cost grows as steps²), got {steps}; use `fast`",
                    limits.max_exact_steps
                ),
            );
        }
        Some(steps)
    }

    pub(super) fn method(&self) -> sim::fractional::Method {
        match self.fractional_method {
            FractionalMethod::Fast => sim::fractional::Method::Fast,
            FractionalMethod::Exact => sim::fractional::Method::Exact,
        }
    }
}

impl OutputSpec {
    /// The number of kept points against the limit.
    pub(super) fn check(&self, steps: Option<usize>, limits: &Limits, c: &mut Problems) {
        let Some(steps) = steps.map(|s| s as u64) else { return };
        if c.has("/output/every") || self.every == 0 {
            return;
        }
        let points = steps / self.every + 1;
        if points > limits.max_output_points {
            c.fail(
                "/output/every",
                format!(
                    "keeps {points} trajectory points, more than the limit of {}; use every ≥ {}",
                    limits.max_output_points,
                    steps.div_ceil(limits.max_output_points.saturating_sub(1).max(1))
                ),
            );
        }
    }
}

impl MetricsSpec {
    pub(super) fn to_core(&self) -> sim::metrics::MetricsConfig {
        sim::metrics::MetricsConfig {
            transient_time: self.transient_time,
            settling_tolerance: self.settling_tolerance,
            hf_window: self.hf_window,
        }
    }
}
