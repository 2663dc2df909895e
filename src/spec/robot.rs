//! The n-joint part of a spec: the `model` a run simulates (a built-in URDF or a registered one) and the `robot`
//! section of per-joint settings, their rules against the model (vector lengths name the joint count and the
//! joints), and the conversion into the core's [`sim::ndof::NScenario`]. Ranges are in [`super::ranges`].
//!
//! `robot.mismatch` makes the simulated plant differ from the nominal model the controller uses: per-link mass and
//! inertia scales and a payload at a named link, checked against the model's links (a link merged into its parent
//! by a fixed joint, such as the UR5's `tool0`, is a valid link; one fixed to the world is not, since nothing
//! there acts on the joints).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::check::Problems;
use super::controllers::ControllerSpec;
use super::signals::Sinusoid;
use crate::models::{JointSummary, ModelSource, ResolvedModel};
use crate::sim;
use crate::sim::ndof::{NControllerConfig, NFoftntsmParams, NFtsmcParams};
use crate::sim::rigid::model::LinkChange;
use crate::sim::rigid::{Inertia, JointKind, Model};

/// One number for every joint, or one per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum PerJoint {
    All(f64),
    Each(Vec<f64>),
}

impl PerJoint {
    /// The values for n joints (a checked spec: an array has n entries).
    pub fn values(&self, n: usize) -> Vec<f64> {
        match self {
            Self::All(v) => vec![*v; n],
            Self::Each(v) => v.clone(),
        }
    }

    fn len(&self) -> Option<usize> {
        match self {
            Self::All(_) => None,
            Self::Each(v) => Some(v.len()),
        }
    }
}

/// `"urdf"`: the URDF's effort limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FromUrdf {
    Urdf,
}

/// An actuator limit: the URDF's `<limit effort>` of each joint, one number for all joints, or one per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum TorqueLimit {
    Urdf(FromUrdf),
    All(f64),
    Each(Vec<f64>),
}

/// A joint held at a value: removed from q and merged into its parent body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LockedJoint {
    /// The joint's name in the URDF (revolute, continuous or prismatic).
    pub joint: String,
    /// Its position in rad or m.
    pub value: f64,
}

/// Per-joint values of the controller's linear gains; each overrides the controller's number for that gain.
/// FoFtNTSM: `k1`, `k2`, `kbar1`, `kbar2`, `big_k1`, `big_k2`, `zeta`; FTSMC: `a`, `b`, `eta`, `zeta`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct JointGains {
    /// k₁ per joint. Default: `null`, the controller's `k1` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k1: Option<PerJoint>,
    /// k₂ per joint. Default: `null`, the controller's `k2` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k2: Option<PerJoint>,
    /// k̄₁ per joint. Default: `null`, the controller's `kbar1` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kbar1: Option<PerJoint>,
    /// k̄₂ per joint. Default: `null`, the controller's `kbar2` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kbar2: Option<PerJoint>,
    /// K₁ per joint. Default: `null`, the controller's `big_k1` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub big_k1: Option<PerJoint>,
    /// K₂ per joint. Default: `null`, the controller's `big_k2` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub big_k2: Option<PerJoint>,
    /// ζ per joint. Default: `null`, the controller's `zeta` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta: Option<PerJoint>,
    /// a per joint. Default: `null`, the controller's `a` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub a: Option<PerJoint>,
    /// b per joint. Default: `null`, the controller's `b` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b: Option<PerJoint>,
    /// η per joint. Default: `null`, the controller's `eta` for every joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta: Option<PerJoint>,
}

impl JointGains {
    fn entries(&self) -> [(&'static str, &Option<PerJoint>); 10] {
        [
            ("k1", &self.k1),
            ("k2", &self.k2),
            ("kbar1", &self.kbar1),
            ("kbar2", &self.kbar2),
            ("big_k1", &self.big_k1),
            ("big_k2", &self.big_k2),
            ("zeta", &self.zeta),
            ("a", &self.a),
            ("b", &self.b),
            ("eta", &self.eta),
        ]
    }
}

/// q_d(t) per joint of the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobotReference {
    /// Per joint i (1-based): c + a sin(ωt) with c the middle of the joint's range, a = ¼ of the half range (at most
    /// 0.5 rad, or 0.05 m for a prismatic joint), ω = 0.5 + 0.1(i − 1) rad/s; a joint without limits: c = 0,
    /// a = 0.5 rad. Inside the limits by construction.
    #[default]
    Default,
    /// Per joint, a sum of sinusoids: `joints[i]` is the list of terms of joint i.
    Sinusoids { joints: Vec<Vec<Sinusoid>> },
}

/// d(t) per joint of the model, N·m (revolute) or N (prismatic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobotDisturbance {
    #[default]
    None,
    /// Per joint, a sum of sinusoids.
    Sinusoids { joints: Vec<Vec<Sinusoid>> },
}

/// q(0) and q̇(0) per joint of the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RobotInitialState {
    /// q(0) in rad or m. Default: `null`, the reference at t = 0 plus 0.1 rad (0.01 m for a prismatic joint),
    /// kept inside the joint's limits, as the paper starts 0.1 rad off.
    pub q: Option<Vec<f64>>,
    /// q̇(0) in rad/s or m/s. Default: `null`, zero for every joint.
    pub dq: Option<Vec<f64>>,
}

/// Additive Gaussian measurement noise on q and q̇, per joint (a seeded ChaCha20 stream, as the paper arm's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RobotNoise {
    /// Standard deviation on measured q in rad or m.
    pub position_std: PerJoint,
    /// Standard deviation on measured q̇ in rad/s or m/s.
    pub velocity_std: PerJoint,
    /// Seed of the noise stream.
    pub seed: u64,
}

impl Default for RobotNoise {
    fn default() -> Self {
        Self { position_std: PerJoint::All(1e-3), velocity_std: PerJoint::All(1e-2), seed: 1 }
    }
}

/// A factor applied to one link of the simulated plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MismatchFactor {
    /// A link of the model by its URDF name (a link fixed to its parent, such as the UR5's `tool0`, included;
    /// not one fixed to the world). Each link at most once per list.
    pub link: String,
    /// The factor on the nominal value.
    pub factor: f64,
}

fn zeros3() -> Vec<f64> {
    vec![0.0; 3]
}

fn zeros6() -> Vec<f64> {
    vec![0.0; 6]
}

/// A rigid payload fixed to a link of the simulated plant, unknown to the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MismatchPayload {
    /// The link it is fixed to, by its URDF name (a link fixed to its parent, such as the UR5's `tool0`, included;
    /// not one fixed to the world).
    pub link: String,
    /// Its mass in kg.
    pub mass: f64,
    /// Its centre of mass in the link's frame, m.
    #[serde(default = "zeros3")]
    #[schema(default = zeros3)]
    pub com: Vec<f64>,
    /// Its rotational inertia about its centre of mass in the link's axes, `[ixx, iyy, izz, ixy, ixz, iyz]` in
    /// kg·m² (URDF's order of the diagonal, then the products); zero: a point mass. It must be physically valid:
    /// principal moments ≥ 0, each at most the sum of the other two.
    #[serde(default = "zeros6")]
    #[schema(default = zeros6)]
    pub inertia: Vec<f64>,
}

/// How the simulated plant differs from the nominal model, which the controller always uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RobotMismatch {
    /// Links whose mass and rotational inertia are scaled together (a change of density: the link's whole spatial
    /// inertia × factor, its centre of mass kept).
    pub mass_scale: Vec<MismatchFactor>,
    /// Links whose rotational inertia about their centre of mass is scaled (mass and centre of mass kept). A link
    /// may have both scales; they apply to the link's own inertial, never to a payload.
    pub inertia_scale: Vec<MismatchFactor>,
    /// `null` (default): no payload.
    pub payload: Option<MismatchPayload>,
}

/// Per-joint settings of a run on a `model`. Every field optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RobotSpec {
    /// Gravity in the world frame in m/s² (URDF convention: z up).
    pub gravity: Vec<f64>,
    /// Joints held at a value. Default: `null`, the model's default locks (its summary's `locked` in
    /// `GET /models/{id}`: the Panda's fingers at 0.02 m; none otherwise).
    pub locked: Option<Vec<LockedJoint>>,
    /// Per-joint values of the controller's gains.
    pub gains: JointGains,
    pub reference: RobotReference,
    pub initial_state: RobotInitialState,
    pub disturbance: RobotDisturbance,
    /// `null` (default): no measurement noise.
    pub noise: Option<RobotNoise>,
    /// Actuator limits: τᵢ is clipped to [−limitᵢ, limitᵢ]. `urdf`: each joint's `<limit effort>`, where an effort
    /// of 0 or none means no limit (URDF tools read 0 as "not given": the double pendulum says `effort="0"`).
    /// Default: `null`, no limit.
    pub torque_limit: Option<TorqueLimit>,
    /// The simulated plant differs from the nominal model the controller uses (mass and inertia scales per link,
    /// a payload). Absent or `null` (default): the plant is the nominal model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mismatch: Option<RobotMismatch>,
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self {
            gravity: vec![0.0, 0.0, -9.81],
            locked: None,
            gains: JointGains::default(),
            reference: RobotReference::Default,
            initial_state: RobotInitialState::default(),
            disturbance: RobotDisturbance::None,
            noise: None,
            torque_limit: None,
            mismatch: None,
        }
    }
}

/// The model and its joints as a checked spec uses them.
pub(super) struct Resolved {
    pub joints: Vec<JointSummary>,
    /// What the controller uses.
    pub nominal: Model,
    /// What is simulated: the nominal model unless `mismatch` changes it.
    pub actual: Model,
}

/// The problem with a payload's rotational inertia `[ixx, iyy, izz, ixy, ixz, iyz]` about its centre of mass, if
/// it is not one a rigid body can have: a symmetric matrix whose principal moments are ≥ 0 and each at most the
/// sum of the other two (each moment is ∫ of the squared distances to two axes). Round-off of 1e-12 of the trace is
/// allowed, so a thin rod (λ₁ = 0, λ₂ = λ₃) passes.
fn inertia_problem(v: &[f64]) -> Option<String> {
    let [ixx, iyy, izz, ixy, ixz, iyz] = *v else { return None };
    let m = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    let mut l: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
    l.sort_by(f64::total_cmp);
    let tol = 1e-12 * (ixx.abs() + iyy.abs() + izz.abs());
    if l[0] >= -tol && l[2] <= l[0] + l[1] + tol {
        return None;
    }
    Some(format!(
        "must be a physically valid rotational inertia about the centre of mass, [ixx, iyy, izz, ixy, ixz, iyz] in \
         kg·m²: principal moments ≥ 0 and each at most the sum of the other two; got principal moments {:.4e}, \
         {:.4e}, {:.4e}",
        l[0], l[1], l[2]
    ))
}

impl RobotMismatch {
    /// Checks the links against the model (with its `locked` joints merged) and the payload's inertia; returns
    /// the changes to build the simulated plant with (scales first, in the spec's order, then the payload).
    fn check(
        &self,
        name: &str,
        model: &ResolvedModel,
        locked: &[(String, f64)],
        c: &mut Problems,
    ) -> Vec<(String, LinkChange)> {
        let Ok(link_body) = model.link_body(locked) else { return Vec::new() };
        let all: Vec<&str> = link_body.iter().map(|(l, _)| l.as_str()).collect();
        let moving: Vec<&str> = link_body.iter().filter(|(_, b)| b.is_some()).map(|(l, _)| l.as_str()).collect();
        // Something to scale: an inertial with a mass or a rotational inertia (the UR5's `tool0` has a zero one).
        let has_inertial = |link: &str| {
            model
                .urdf
                .tree
                .links
                .iter()
                .any(|l| l.name == link && l.inertia.is_some_and(|a| a.m != 0.0 || a.i.iter().any(|x| *x != 0.0)))
        };
        // A link's problem, if any: unknown, or fixed to the world.
        let place = |pointer: &str, link: &str, c: &mut Problems| -> bool {
            match link_body.iter().find(|(l, _)| l == link) {
                None => {
                    c.fail(pointer, format!("must name a link of model `{name}` ({}), got `{link}`", all.join(", ")));
                    false
                }
                Some((_, None)) => {
                    c.fail(
                        pointer,
                        format!(
                            "link `{link}` is fixed to the world, so a change there acts on no joint; links that move: \
                             {}",
                            moving.join(", ")
                        ),
                    );
                    false
                }
                Some(_) => true,
            }
        };
        let mut changes = Vec::new();
        for (list, items) in [("mass_scale", &self.mass_scale), ("inertia_scale", &self.inertia_scale)] {
            for (k, item) in items.iter().enumerate() {
                let pointer = format!("/robot/mismatch/{list}/{k}/link");
                if let Some(first) = items[..k].iter().position(|o| o.link == item.link) {
                    c.fail(
                        pointer,
                        format!(
                            "names link `{}` a second time (first at /robot/mismatch/{list}/{first}/link): give each \
                             link once",
                            item.link
                        ),
                    );
                    continue;
                }
                if !place(&pointer, &item.link, c) {
                    continue;
                }
                if !has_inertial(&item.link) {
                    c.fail(
                        pointer,
                        format!(
                            "link `{}` has no mass or inertia to scale (a payload may be fixed there: \
                             /robot/mismatch/payload)",
                            item.link
                        ),
                    );
                    continue;
                }
                let change = if list == "mass_scale" {
                    LinkChange::MassScale(item.factor)
                } else {
                    LinkChange::InertiaScale(item.factor)
                };
                changes.push((item.link.clone(), change));
            }
        }
        if let Some(p) = &self.payload {
            let placed = place("/robot/mismatch/payload/link", &p.link, c);
            let problem = inertia_problem(&p.inertia);
            if let Some(message) = &problem {
                c.fail("/robot/mismatch/payload/inertia", message.clone());
            }
            if let (true, None, [x, y, z], [ixx, iyy, izz, ixy, ixz, iyz]) =
                (placed, problem, p.com.as_slice(), p.inertia.as_slice())
            {
                let i_com = Matrix3::new(*ixx, *ixy, *ixz, *ixy, *iyy, *iyz, *ixz, *iyz, *izz);
                let inertia = Inertia::from_com(p.mass, Vector3::new(*x, *y, *z), i_com);
                changes.push((p.link.clone(), LinkChange::Payload(inertia)));
            }
        }
        changes
    }
}

/// "6 joints of model `ur5`: shoulder_pan_joint, …"
fn joint_list(name: &str, joints: &[JointSummary]) -> String {
    let names: Vec<&str> = joints.iter().map(|j| j.name.as_str()).collect();
    format!("{} joints of model `{name}`: {}", joints.len(), names.join(", "))
}

fn length(c: &mut Problems, pointer: &str, len: usize, name: &str, joints: &[JointSummary]) {
    if len != joints.len() {
        c.fail(
            pointer,
            format!(
                "must have exactly {} entries, one per joint ({}), got {len}",
                joints.len(),
                joint_list(name, joints)
            ),
        );
    }
}

/// Whether a joint is a slider (lengths in m) rather than a hinge.
fn prismatic(j: &JointSummary) -> bool {
    j.kind == JointKind::Prismatic
}

/// Finite (lower, upper) of a joint with both limits, for revolute and prismatic joints.
fn range_of(j: &JointSummary) -> Option<(f64, f64)> {
    match (j.kind, j.limits.lower, j.limits.upper) {
        (JointKind::Continuous, _, _) => None,
        (_, Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() => Some((lo, hi)),
        _ => None,
    }
}

/// The default reference of joint i (0-based).
fn default_reference(i: usize, j: &JointSummary) -> Vec<sim::signals::Sinusoid> {
    let cap = if prismatic(j) { 0.05 } else { 0.5 };
    let (offset, amplitude) = match range_of(j) {
        Some((lo, hi)) => (0.5 * (lo + hi), (0.25 * 0.5 * (hi - lo)).min(cap)),
        None => (0.0, cap),
    };
    vec![sim::signals::Sinusoid { amplitude, omega: 0.5 + 0.1 * i as f64, phase: 0.0, offset }]
}

fn sinusoids(joints: &[Vec<Sinusoid>]) -> Vec<Vec<sim::signals::Sinusoid>> {
    joints
        .iter()
        .map(|terms| {
            terms
                .iter()
                .map(|s| sim::signals::Sinusoid {
                    amplitude: s.amplitude,
                    omega: s.omega,
                    phase: s.phase,
                    offset: s.offset,
                })
                .collect()
        })
        .collect()
}

impl RobotSpec {
    /// Resolves the model and checks every per-joint setting against it; `None` when the model is unusable (the
    /// problem is reported at `/model` or `/robot/locked`).
    pub(super) fn check(
        &self,
        name: &str,
        controller: &ControllerSpec,
        models: &dyn ModelSource,
        c: &mut Problems,
    ) -> Option<Resolved> {
        let model = match models.resolve(name) {
            Ok(m) => m,
            Err(e) => {
                c.fail("/model", e.to_string());
                return None;
            }
        };
        let locked: Vec<(String, f64)> = match &self.locked {
            None => model.default_locked.clone(),
            Some(l) => l.iter().map(|j| (j.joint.clone(), j.value)).collect(),
        };
        if let Some(list) = &self.locked {
            let movable = model.movable_joints();
            for (k, j) in list.iter().enumerate() {
                if !movable.iter().any(|m| m.name == j.joint) {
                    let names: Vec<&str> = movable.iter().map(|m| m.name.as_str()).collect();
                    c.fail(
                        format!("/robot/locked/{k}/joint"),
                        format!(
                            "must name a movable joint of model `{name}` ({}), got `{}`",
                            names.join(", "),
                            j.joint
                        ),
                    );
                }
            }
            if c.has_prefix("/robot/locked") {
                return None;
            }
        }
        let gravity = Vector3::new(
            self.gravity.first().copied().unwrap_or(0.0),
            self.gravity.get(1).copied().unwrap_or(0.0),
            self.gravity.get(2).copied().unwrap_or(0.0),
        );
        let nominal = match model.model(&locked, gravity) {
            Ok(m) => m,
            Err(e) => {
                c.fail("/robot/locked", e.to_string());
                return None;
            }
        };
        let joints: Vec<JointSummary> = nominal
            .bodies
            .iter()
            .map(|b| JointSummary { name: b.name.clone(), kind: b.kind, limits: b.limits })
            .collect();
        if joints.len() > sim::ndof::MAX_JOINTS {
            c.fail(
                "/model",
                format!(
                    "model `{name}` has {} joints; at most {} are supported (lock some in /robot/locked)",
                    joints.len(),
                    sim::ndof::MAX_JOINTS
                ),
            );
            return None;
        }
        let j = &joints;
        let foftntsm = matches!(controller, ControllerSpec::Foftntsm(_));
        for (gain, value) in self.gains.entries() {
            let Some(value) = value else { continue };
            let pointer = format!("/robot/gains/{gain}");
            let own = if foftntsm {
                ["k1", "k2", "kbar1", "kbar2", "big_k1", "big_k2", "zeta"].contains(&gain)
            } else {
                ["a", "b", "eta", "zeta"].contains(&gain)
            };
            if !own {
                let (ctl, list) = if foftntsm {
                    ("foftntsm", "k1, k2, kbar1, kbar2, big_k1, big_k2, zeta")
                } else {
                    ("ftsmc", "a, b, eta, zeta")
                };
                c.fail(pointer, format!("is not a gain of the `{ctl}` controller (its per-joint gains: {list})"));
                continue;
            }
            if let Some(len) = value.len() {
                length(c, &pointer, len, name, j);
            }
        }
        if let RobotReference::Sinusoids { joints: lists } = &self.reference {
            length(c, "/robot/reference/joints", lists.len(), name, j);
        }
        if let RobotDisturbance::Sinusoids { joints: lists } = &self.disturbance {
            length(c, "/robot/disturbance/joints", lists.len(), name, j);
        }
        if let Some(q) = &self.initial_state.q {
            length(c, "/robot/initial_state/q", q.len(), name, j);
        }
        if let Some(dq) = &self.initial_state.dq {
            length(c, "/robot/initial_state/dq", dq.len(), name, j);
        }
        if let Some(noise) = &self.noise {
            for (field, v) in [("position_std", &noise.position_std), ("velocity_std", &noise.velocity_std)] {
                if let Some(len) = v.len() {
                    length(c, &format!("/robot/noise/{field}"), len, name, j);
                }
            }
        }
        match &self.torque_limit {
            Some(TorqueLimit::Each(v)) => length(c, "/robot/torque_limit", v.len(), name, j),
            Some(TorqueLimit::All(_) | TorqueLimit::Urdf(_)) | None => {}
        }
        let changes = match &self.mismatch {
            Some(m) if !c.has_prefix("/robot/mismatch") => m.check(name, &model, &locked, c),
            _ => Vec::new(),
        };
        let actual = if changes.is_empty() {
            nominal.clone()
        } else {
            match model.model_with(&locked, gravity, &changes) {
                Ok(m) => m,
                Err(e) => {
                    c.fail("/robot/mismatch", e.to_string());
                    return None;
                }
            }
        };
        Some(Resolved { joints, nominal, actual })
    }

    /// The core's scenario parts for a checked spec: (controller, q0, dq0, reference, disturbance, noise, torque
    /// limit, position limits).
    pub(super) fn to_core(&self, r: &Resolved, controller: &ControllerSpec) -> RobotCore {
        let n = r.joints.len();
        let gain = |g: &Option<PerJoint>, scalar: f64| g.as_ref().map_or_else(|| vec![scalar; n], |v| v.values(n));
        let g = &self.gains;
        let controller = match controller.to_config() {
            sim::control::ControllerConfig::Foftntsm(p) => {
                let mut np = NFoftntsmParams::uniform(&p, n);
                np.k1 = gain(&g.k1, p.k1);
                np.k2 = gain(&g.k2, p.k2);
                np.kbar1 = gain(&g.kbar1, p.kbar1);
                np.kbar2 = gain(&g.kbar2, p.kbar2);
                np.big_k1 = gain(&g.big_k1, p.big_k1);
                np.big_k2 = gain(&g.big_k2, p.big_k2);
                np.zeta = gain(&g.zeta, p.zeta);
                NControllerConfig::Foftntsm(np)
            }
            sim::control::ControllerConfig::Ftsmc(p) => {
                let mut np = NFtsmcParams::uniform(&p, n);
                np.a = gain(&g.a, p.a);
                np.b = gain(&g.b, p.b);
                np.eta = gain(&g.eta, p.eta);
                np.zeta = gain(&g.zeta, p.zeta);
                NControllerConfig::Ftsmc(np)
            }
        };
        let reference = match &self.reference {
            RobotReference::Default => r.joints.iter().enumerate().map(|(i, j)| default_reference(i, j)).collect(),
            RobotReference::Sinusoids { joints } => sinusoids(joints),
        };
        let q0 = match &self.initial_state.q {
            Some(q) => q.clone(),
            None => r
                .joints
                .iter()
                .zip(&reference)
                .map(|(j, terms)| {
                    let q_d0: f64 = terms.iter().map(|s| s.offset + s.amplitude * s.phase.sin()).sum();
                    let q = q_d0 + if prismatic(j) { 0.01 } else { 0.1 };
                    match range_of(j) {
                        Some((lo, hi)) => q.clamp(lo, hi),
                        None => q,
                    }
                })
                .collect(),
        };
        let dq0 = self.initial_state.dq.clone().unwrap_or_else(|| vec![0.0; n]);
        let disturbance = match &self.disturbance {
            RobotDisturbance::None => vec![Vec::new(); n],
            RobotDisturbance::Sinusoids { joints } => sinusoids(joints),
        };
        let noise = self.noise.as_ref().map(|s| sim::ndof::NNoise {
            seed: s.seed,
            position_std: s.position_std.values(n),
            velocity_std: s.velocity_std.values(n),
        });
        let torque_limit = self.torque_limit.as_ref().map(|t| match t {
            TorqueLimit::Urdf(_) => {
                r.joints.iter().map(|j| j.limits.effort.filter(|e| *e > 0.0).unwrap_or(f64::INFINITY)).collect()
            }
            TorqueLimit::All(v) => vec![*v; n],
            TorqueLimit::Each(v) => v.clone(),
        });
        let position_limits =
            r.joints.iter().map(|j| range_of(j).unwrap_or((f64::NEG_INFINITY, f64::INFINITY))).collect();
        RobotCore { controller, q0, dq0, reference, disturbance, noise, torque_limit, position_limits }
    }
}

/// The per-joint parts of an n-joint scenario.
pub(super) struct RobotCore {
    pub controller: NControllerConfig,
    pub q0: Vec<f64>,
    pub dq0: Vec<f64>,
    pub reference: Vec<Vec<sim::signals::Sinusoid>>,
    pub disturbance: Vec<Vec<sim::signals::Sinusoid>>,
    pub noise: Option<sim::ndof::NNoise>,
    pub torque_limit: Option<Vec<f64>>,
    pub position_limits: Vec<(f64, f64)>,
}
