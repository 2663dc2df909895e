//! From a spec to a result in one call: validate, convert, run the core, convert the output to wire types.

use crate::models::{Builtins, ModelSource};
use crate::result::Metrics;
use crate::sim::{self, Observer, SimError};
use crate::spec::{ExperimentSpec, FieldError, Limits};

/// A finished run: wire metrics and the trajectory as named columns (`t`, `q1`, `q2`, `dq1`, …, `d2`).
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub metrics: Metrics,
    /// Named columns in a fixed order: t, q1.., dq1.., q_d1.., q_err1.., tau1.., s1.., d1...
    pub columns: Vec<(String, Vec<f64>)>,
}

/// Why a run produced no result.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("invalid spec: {}", .0.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("; "))]
    Invalid(Vec<FieldError>),
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// Validates `spec` against `limits`, runs it, and reports progress and polls for cancellation through `observer`.
/// A `model` is resolved among the built-in models.
pub fn run_spec(spec: &ExperimentSpec, limits: &Limits, observer: &mut dyn Observer) -> Result<RunOutcome, RunError> {
    run_spec_with(spec, limits, &Builtins, observer)
}

/// [`run_spec`] with the models of `models`: a spec without a `model` runs the paper's arm (the 2-joint path,
/// unchanged), one with a `model` the n-joint path on its URDF.
pub fn run_spec_with(
    spec: &ExperimentSpec,
    limits: &Limits,
    models: &dyn ModelSource,
    observer: &mut dyn Observer,
) -> Result<RunOutcome, RunError> {
    if spec.model.is_some() {
        let scenario = spec.to_ndof_scenario(limits, models).map_err(RunError::Invalid)?;
        let joints = spec.joint_names(models).unwrap_or_default();
        let out = sim::ndof::run_model(&scenario, observer).map_err(|e| match e {
            sim::ndof::NdofError::Sim(e) => RunError::Sim(e),
            sim::ndof::NdofError::Setup(message) => {
                RunError::Invalid(vec![FieldError { pointer: "/model".into(), message }])
            }
        })?;
        let metrics = Metrics::from_ndof(&out, joints);
        return Ok(RunOutcome { metrics, columns: out.trajectory.into_columns() });
    }
    let scenario = spec.to_scenario(limits).map_err(RunError::Invalid)?;
    let out = sim::run(&scenario, observer)?;
    Ok(RunOutcome { metrics: Metrics::from(&out.metrics), columns: out.trajectory.into_columns() })
}
