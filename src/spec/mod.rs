//! The JSON experiment spec: wire shape, defaults, allowed ranges, validation, and conversion into [`crate::sim`]
//! types.
//!
//! Every field is optional and defaults to the paper (Ahmed et al. 2023), so `{}` is the paper's Scenario 1 with
//! FoFtNTSM. Unknown fields are rejected. Validation returns every problem at once, each with the JSON pointer of
//! the field and the allowed range. Serialising a parsed spec gives the *normalised* spec: the same document with
//! every default filled in.
//!
//! - [`controllers`], [`plant`], [`signals`], [`run`]: the wire types by concern, their rules between fields, and
//!   their conversion into the core's types.
//! - [`ranges`]: every allowed range, once, as data.
//! - [`schema`]: the spec's JSON Schema as the OpenAPI document publishes it, ranges and defaults written in.
//! - `check`: the linear walk of a JSON value against that schema (shape and ranges).
//! - `parse`: from bytes to a checked spec, parsing once; shared by the command line and the service.

mod check;
pub mod controllers;
mod parse;
pub mod plant;
pub mod ranges;
pub mod run;
pub mod schema;
pub mod signals;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub use check::MAX_REPORTED;
pub use controllers::{ControllerSpec, FoftntsmSpec, FractionalDefinition, FtsmcSpec, RobustTerm, SingularTerm};
pub use parse::{JsonError, SpecError, parse, parse_checked, parse_json};
pub use plant::{InertiaModel, PlantFactors, PlantOverrides, PlantParams, PlantSpec};
pub use run::{FractionalMethod, MetricsSpec, OutputSpec, SolverSpec};
pub use signals::{DisturbanceSpec, InitialState, NoiseSpec, ReferenceSpec, Sinusoid};

use crate::sim;

/// Number of joints of the paper's manipulator: the only plant so far.
pub const DOF: usize = 2;

/// A complete description of one simulation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(example = json!({}))]
pub struct ExperimentSpec {
    /// Free-form label shown in lists and charts.
    pub name: Option<String>,
    /// The controller and its gains. Default: FoFtNTSM with the paper's Table 2.
    pub controller: ControllerSpec,
    /// The plant: the nominal model the controller uses and, optionally, a different simulated plant.
    pub plant: PlantSpec,
    /// q(0) in rad and q̇(0) in rad/s. Default: the paper's Table 2.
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

impl ExperimentSpec {
    /// Checks every field; returns all problems at once.
    pub fn validate(&self, limits: &Limits) -> Result<(), Vec<FieldError>> {
        self.check(limits).map(|_| ())
    }

    /// The ranges (through the same schema walk as a submitted document, so a spec built in Rust is held to the
    /// same rules), then the rules between fields and the limits. Returns the number of steps.
    fn check(&self, limits: &Limits) -> Result<usize, Vec<FieldError>> {
        let mut c = check::Problems::default();
        match serde_json::to_value(self) {
            Ok(v) => check::check_value(&v, &mut c),
            Err(e) => c.fail("", format!("does not serialise: {e}")),
        }
        let steps = self.solver.steps(limits, &mut c);
        self.output.check(steps, limits, &mut c);
        self.controller.check(&mut c);
        self.plant.check(&mut c);
        match steps {
            Some(steps) if c.is_empty() => Ok(steps),
            _ if c.is_empty() => Err(vec![FieldError { pointer: "/solver".into(), message: "invalid".into() }]),
            _ => Err(c.into_errors()),
        }
    }

    /// Validates every field (all problems at once, each with its JSON pointer and allowed range) and converts the
    /// spec into the core's scenario.
    pub fn to_scenario(&self, limits: &Limits) -> Result<sim::Scenario, Vec<FieldError>> {
        let steps = self.check(limits)?;
        let (nominal, actual, torque_limit) = self.plant.to_core();
        let noise = match &self.noise {
            None => Some(None),
            Some(n) => n.to_core().map(Some),
        };
        let parts = (
            signals::joints(&self.initial_state.q),
            signals::joints(&self.initial_state.dq),
            self.reference.to_core(),
            self.disturbance.to_core(),
            noise,
        );
        let (Some(q0), Some(dq0), Some(reference), Some(disturbance), Some(noise)) = parts else {
            // The schema walk guarantees the lengths; this is a guard, not a path that is taken.
            return Err(vec![FieldError { pointer: String::new(), message: "invalid spec".into() }]);
        };
        Ok(sim::Scenario {
            nominal,
            actual,
            controller: self.controller.to_config(),
            q0,
            dq0,
            reference,
            disturbance,
            noise,
            torque_limit,
            dt: self.solver.dt,
            steps,
            method: self.solver.method(),
            output_every: self.output.every as usize,
            metrics: self.metrics.to_core(),
        })
    }
}
