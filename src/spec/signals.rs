//! The signals of a spec: the initial state, the reference q_d(t), the disturbance d(t) and the measurement noise,
//! and their conversion into the core's types. Ranges and lengths are in [`super::ranges`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::DOF;
use crate::sim;

/// Initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct InitialState {
    /// q(0) in rad, one per joint.
    pub q: Vec<f64>,
    /// q̇(0) in rad/s, one per joint.
    pub dq: Vec<f64>,
}

impl Default for InitialState {
    /// Paper Table 2.
    fn default() -> Self {
        Self { q: vec![0.3, 0.1], dq: vec![0.0, 0.0] }
    }
}

/// One term offset + amplitude·sin(omega·t + phase).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Sinusoid {
    /// Amplitude (rad for references, N·m for disturbances).
    pub amplitude: f64,
    /// Angular frequency in rad/s.
    pub omega: f64,
    /// Phase in rad.
    pub phase: f64,
    /// Constant offset (rad for references, N·m for disturbances).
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
    /// Standard deviation on measured q in rad, per joint. The default is the paper's Scenario 2.
    pub position_std: Vec<f64>,
    /// Standard deviation on measured q̇ in rad/s, per joint. The default is the paper's Scenario 2.
    pub velocity_std: Vec<f64>,
    /// Seed of the noise stream, bounded so that it survives a trip through a JSON double.
    pub seed: u64,
}

impl Default for NoiseSpec {
    /// The paper's Scenario 2.
    fn default() -> Self {
        Self { position_std: vec![1e-3, 1e-3], velocity_std: vec![1e-2, 1e-2], seed: 1 }
    }
}

/// A per-joint array of a checked spec.
pub(super) fn joints(v: &[f64]) -> Option<[f64; DOF]> {
    <[f64; DOF]>::try_from(v).ok()
}

fn sum_of_sinusoids(joints: &[Vec<Sinusoid>]) -> Option<sim::signals::SumOfSinusoids<DOF>> {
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
    let [a, b] = <&[Vec<Sinusoid>; DOF]>::try_from(joints).ok()?;
    Some(sim::signals::SumOfSinusoids::new([conv(a), conv(b)]))
}

impl ReferenceSpec {
    pub(super) fn to_core(&self) -> Option<sim::signals::SumOfSinusoids<DOF>> {
        match self {
            Self::Paper => Some(sim::signals::paper_reference()),
            Self::Sinusoids { joints } => sum_of_sinusoids(joints),
        }
    }
}

impl DisturbanceSpec {
    pub(super) fn to_core(&self) -> Option<sim::signals::SumOfSinusoids<DOF>> {
        match self {
            Self::Paper => Some(sim::signals::paper_disturbance()),
            Self::None => Some(sim::signals::SumOfSinusoids::zero()),
            Self::Sinusoids { joints } => sum_of_sinusoids(joints),
        }
    }
}

impl NoiseSpec {
    pub(super) fn to_core(&self) -> Option<sim::run::NoiseConfig> {
        Some(sim::run::NoiseConfig {
            seed: self.seed,
            position_std: joints(&self.position_std)?,
            velocity_std: joints(&self.velocity_std)?,
        })
    }
}
