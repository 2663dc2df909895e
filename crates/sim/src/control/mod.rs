//! Controllers: a [`Controller`] turns the measured state and the reference into a torque, once per control step.
//! Adding a controller is one new file here plus its variant in [`ControllerConfig`].

use nalgebra::SVector;

pub mod foftntsm;
pub mod ftsmc;

pub use foftntsm::{Definition, Foftntsm, FoftntsmParams, RobustTerm, SingularTerm};
pub use ftsmc::{Ftsmc, FtsmcParams};

use super::fractional::Method;
use super::plant::{Plant, Terms};

/// The reference at one control instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefSample<const N: usize> {
    pub q: SVector<f64, N>,
    pub dq: SVector<f64, N>,
    pub ddq: SVector<f64, N>,
}

/// What a controller returns at one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput<const N: usize> {
    /// Torque τ in N·m (before any actuator limit).
    pub tau: SVector<f64, N>,
    /// The controller's sliding variable, for the trajectory output.
    pub s: SVector<f64, N>,
    /// The model's M, C q̇ and G at the measured state. With an exact model and a noise-free measurement they are
    /// the plant's at its true state, and the integrator's first RK4 stage takes them instead of evaluating them
    /// again.
    pub terms: Terms<N>,
}

/// A discrete-time controller called at tₙ = n·h with the measured state.
pub trait Controller<const N: usize> {
    fn step(&mut self, q: &SVector<f64, N>, dq: &SVector<f64, N>, reference: &RefSample<N>) -> ControlOutput<N>;
}

/// ⌈x⌋^a = |x|^a sign(x), with ⌈0⌋^a = 0.
#[inline]
pub fn sig(x: f64, a: f64) -> f64 {
    if x == 0.0 { 0.0 } else { x.abs().powf(a).copysign(x) }
}

/// sign(x) with sign(0) = 0.
#[inline]
pub fn sign(x: f64) -> f64 {
    if x == 0.0 { 0.0 } else { x.signum() }
}

/// Which controller to run, with its parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerConfig {
    Foftntsm(FoftntsmParams),
    Ftsmc(FtsmcParams),
}

impl ControllerConfig {
    /// Builds the controller for a run of `steps` steps of size h on the nominal plant.
    /// One virtual call per control step; inside it the plant's closed forms are statically dispatched.
    pub fn build<P: Plant<2> + Send + 'static>(
        &self,
        nominal: P,
        h: f64,
        steps: usize,
        method: Method,
    ) -> Box<dyn Controller<2> + Send> {
        match self {
            Self::Foftntsm(p) => Box::new(Foftntsm::new(p.clone(), nominal, h, steps + 1, method)),
            Self::Ftsmc(p) => Box::new(Ftsmc::new(p.clone(), nominal)),
        }
    }
}
