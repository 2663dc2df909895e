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
pub mod robot;
pub mod run;
pub mod schema;
pub mod signals;

use serde::ser::SerializeStruct;
use serde::{Deserialize, Serialize, Serializer};
use utoipa::ToSchema;

use crate::models::{Builtins, ModelSource};

pub use check::MAX_REPORTED;
pub use controllers::{ControllerSpec, FoftntsmSpec, FractionalDefinition, FtsmcSpec, RobustTerm, SingularTerm};
pub use parse::{JsonError, SpecError, parse, parse_checked, parse_checked_with, parse_json};
pub use plant::{InertiaModel, PlantFactors, PlantOverrides, PlantParams, PlantSpec};
pub use robot::{
    FromUrdf, JointGains, LockedJoint, MismatchFactor, MismatchPayload, PerJoint, RobotDisturbance, RobotInitialState,
    RobotMismatch, RobotNoise, RobotReference, RobotSpec, TorqueLimit,
};
pub use run::{FractionalMethod, MetricsSpec, OutputSpec, SolverSpec};
pub use signals::{DisturbanceSpec, InitialState, NoiseSpec, ReferenceSpec, Sinusoid};

use crate::sim;

/// Number of joints of the paper's manipulator: the only plant so far.
pub const DOF: usize = 2;

/// A complete description of one simulation run.
#[derive(Debug, Clone, PartialEq, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(example = json!({}))]
pub struct ExperimentSpec {
    /// Free-form label shown in lists and charts.
    pub name: Option<String>,
    /// The arm to simulate. Absent (default): the paper's 2-DOF arm of `plant`. Otherwise a built-in URDF model
    /// (`ur5`, `panda`, `double_pendulum`, `paper_arm`) or a registered model's id; its per-joint settings are in
    /// `robot`, and `plant`, `initial_state`, `reference`, `disturbance` and `noise` must then be absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Per-joint settings of a run on a `model` (only with `model`; every field optional).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotSpec>,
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
            model: None,
            robot: None,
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

/// The normalised form: every default filled in. Without a `model` exactly the paper arm's sections (the bytes of
/// the spec before n-joint runs existed); with one, `model` and `robot` instead of `plant`, `initial_state`,
/// `reference`, `disturbance` and `noise`.
impl Serialize for ExperimentSpec {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut st = serializer.serialize_struct("ExperimentSpec", 10)?;
        st.serialize_field("name", &self.name)?;
        match &self.model {
            Some(model) => {
                st.serialize_field("model", model)?;
                st.serialize_field("robot", &self.robot.clone().unwrap_or_default())?;
                st.serialize_field("controller", &self.controller)?;
            }
            None => {
                if let Some(robot) = &self.robot {
                    // Invalid (a rule reports it), but kept so that the problem is visible in what is stored.
                    st.serialize_field("robot", robot)?;
                }
                st.serialize_field("controller", &self.controller)?;
                st.serialize_field("plant", &self.plant)?;
                st.serialize_field("initial_state", &self.initial_state)?;
                st.serialize_field("reference", &self.reference)?;
                st.serialize_field("disturbance", &self.disturbance)?;
                st.serialize_field("noise", &self.noise)?;
            }
        }
        st.serialize_field("solver", &self.solver)?;
        st.serialize_field("output", &self.output)?;
        st.serialize_field("metrics", &self.metrics)?;
        st.end()
    }
}

/// The sections of the paper's arm, which a spec with a `model` leaves out.
pub(crate) const PAPER_SECTIONS: [&str; 5] = ["plant", "initial_state", "reference", "disturbance", "noise"];

impl ExperimentSpec {
    /// Checks every field; returns all problems at once. A `model` is resolved among the built-in models.
    pub fn validate(&self, limits: &Limits) -> Result<(), Vec<FieldError>> {
        self.validate_with(limits, &Builtins)
    }

    /// [`ExperimentSpec::validate`] with the models of `models` (e.g. the registry, then the built-ins).
    pub fn validate_with(&self, limits: &Limits, models: &dyn ModelSource) -> Result<(), Vec<FieldError>> {
        self.check(limits, models).map(|_| ())
    }

    /// The ranges (through the same schema walk as a submitted document, so a spec built in Rust is held to the
    /// same rules), then the rules between fields and the limits. Returns the number of steps and, with a `model`,
    /// the resolved model.
    fn check(
        &self,
        limits: &Limits,
        models: &dyn ModelSource,
    ) -> Result<(usize, Option<robot::Resolved>), Vec<FieldError>> {
        let mut c = check::Problems::default();
        match serde_json::to_value(self) {
            Ok(v) => check::check_value(&v, &mut c),
            Err(e) => c.fail("", format!("does not serialise: {e}")),
        }
        let steps = self.solver.steps(limits, &mut c);
        self.output.check(steps, limits, &mut c);
        self.controller.check(&mut c);
        let resolved = match &self.model {
            None => {
                if self.robot.is_some() {
                    c.fail("/robot", "applies to a `model` run only; set `model` or remove `robot`");
                }
                self.plant.check(&mut c);
                None
            }
            Some(name) => {
                let paper = Self::default();
                let differs = [
                    self.plant != paper.plant,
                    self.initial_state != paper.initial_state,
                    self.reference != paper.reference,
                    self.disturbance != paper.disturbance,
                    self.noise != paper.noise,
                ];
                for (section, differs) in PAPER_SECTIONS.iter().zip(differs) {
                    if differs {
                        c.fail(format!("/{section}"), with_model(section));
                    }
                }
                let robot = self.robot.clone().unwrap_or_default();
                if c.has_prefix("/robot") || c.has_prefix("/model") {
                    None
                } else {
                    robot.check(name, &self.controller, models, &mut c)
                }
            }
        };
        match steps {
            Some(steps) if c.is_empty() => Ok((steps, resolved)),
            _ if c.is_empty() => Err(vec![FieldError { pointer: "/solver".into(), message: "invalid".into() }]),
            _ => Err(c.into_errors()),
        }
    }

    /// Validates a spec with a `model` and converts it into the core's n-joint scenario.
    pub fn to_ndof_scenario(
        &self,
        limits: &Limits,
        models: &dyn ModelSource,
    ) -> Result<sim::ndof::NScenario, Vec<FieldError>> {
        let (steps, resolved) = self.check(limits, models)?;
        let Some(r) = resolved else {
            return Err(vec![FieldError {
                pointer: "/model".into(),
                message: "is required for an n-joint run".into(),
            }]);
        };
        let robot = self.robot.clone().unwrap_or_default();
        let core = robot.to_core(&r, &self.controller);
        Ok(sim::ndof::NScenario {
            actual: r.actual,
            nominal: r.nominal,
            controller: core.controller,
            q0: core.q0,
            dq0: core.dq0,
            reference: core.reference,
            disturbance: core.disturbance,
            noise: core.noise,
            torque_limit: core.torque_limit,
            position_limits: core.position_limits,
            dt: self.solver.dt,
            steps,
            method: self.solver.method(),
            output_every: self.output.every as usize,
            metrics: self.metrics.to_core(),
        })
    }

    /// The joint names of a spec's model in q order (its locked joints removed), for the result.
    pub fn joint_names(&self, models: &dyn ModelSource) -> Option<Vec<String>> {
        let name = self.model.as_ref()?;
        let m = models.resolve(name).ok()?;
        let robot = self.robot.clone().unwrap_or_default();
        let locked: Vec<(String, f64)> = match &robot.locked {
            None => m.default_locked.clone(),
            Some(l) => l.iter().map(|j| (j.joint.clone(), j.value)).collect(),
        };
        Some(m.joints(&locked).ok()?.into_iter().map(|j| j.name).collect())
    }

    /// Validates every field (all problems at once, each with its JSON pointer and allowed range) and converts the
    /// spec into the core's scenario.
    pub fn to_scenario(&self, limits: &Limits) -> Result<sim::Scenario, Vec<FieldError>> {
        let (steps, _) = self.check(limits, &Builtins)?;
        if self.model.is_some() {
            return Err(vec![FieldError {
                pointer: "/model".into(),
                message: "a run on a model is an n-joint run (runner::run_spec)".into(),
            }]);
        }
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

/// The message for a paper-arm section in a spec with a `model`.
pub(crate) fn with_model(section: &str) -> String {
    let place = match section {
        "plant" => "the model's URDF is the plant; mismatch and torque limits go in /robot",
        "noise" => "set per-joint noise in /robot/noise",
        other => return format!("must be absent with a `model`: set it per joint in /robot/{other}"),
    };
    format!("must be absent with a `model`: {place}")
}
