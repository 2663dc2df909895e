//! Controllers: a [`Controller`] turns the measured state and the reference into a torque, once per control step.
//! Adding a controller is one new file here plus its variant in [`ControllerConfig`].

use std::sync::Arc;

use nalgebra::SVector;

pub mod foftntsm;
pub mod ftsmc;

pub use foftntsm::{Definition, Foftntsm, FoftntsmParams, RobustTerm, SingularTerm};
pub use ftsmc::{Ftsmc, FtsmcParams};

use super::fractional::{FastKernel, Method};
use super::plant::{Plant, Terms};
use super::sigpow::PowerPair;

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
        self.build_with(nominal, h, steps, method, &mut Parts::new())
    }

    /// [`ControllerConfig::build`] with the fast kernels and power tables taken from `parts` when it has them (built
    /// and kept there when not): the same controller, without rebuilding what an earlier run with the same orders,
    /// step, length and exponents built.
    pub fn build_with<P: Plant<2> + Send + 'static>(
        &self,
        nominal: P,
        h: f64,
        steps: usize,
        method: Method,
        parts: &mut Parts,
    ) -> Box<dyn Controller<2> + Send> {
        match self {
            Self::Foftntsm(p) => Box::new(Foftntsm::with_parts(p.clone(), nominal, h, steps + 1, method, parts)),
            Self::Ftsmc(p) => Box::new(Ftsmc::new(p.clone(), nominal)),
        }
    }
}

/// How many kernels and power tables [`Parts`] keeps (the most recently used).
const PARTS_KEPT: usize = 8;

/// What building a controller computes from its parameters alone, kept between runs: the fast operators' kernels
/// (keyed by α, h and the run length, the bits of each) and the signed powers' tables (keyed by their exponents).
/// Both are pure functions of their keys, so a kept one is the same bits as a new one. At most [`PARTS_KEPT`] of
/// each, about 20 KB apiece.
#[derive(Debug, Clone, Default)]
pub struct Parts {
    kernels: Vec<((u64, u64, usize), Arc<FastKernel>)>,
    powers: Vec<((u64, u64), Arc<PowerPair>)>,
}

impl Parts {
    pub const fn new() -> Self {
        Self { kernels: Vec::new(), powers: Vec::new() }
    }

    /// The fast kernel of order α at step h for runs of up to `max_len` samples ([`FastKernel::new`]).
    pub fn kernel(&mut self, alpha: f64, h: f64, max_len: usize) -> Arc<FastKernel> {
        let key = (alpha.to_bits(), h.to_bits(), max_len);
        kept(&mut self.kernels, key, || FastKernel::new(alpha, h, max_len))
    }

    /// The tables of ⌈x⌋^a and ⌈x⌋^b ([`PowerPair::new`]).
    pub fn powers(&mut self, a: f64, b: f64) -> Arc<PowerPair> {
        kept(&mut self.powers, (a.to_bits(), b.to_bits()), || PowerPair::new(a, b))
    }
}

/// The entry of `key`, moved to the back (most recently used), or a new one built there, the oldest dropped when
/// more than [`PARTS_KEPT`] are kept.
fn kept<K: PartialEq, T>(entries: &mut Vec<(K, Arc<T>)>, key: K, build: impl FnOnce() -> T) -> Arc<T> {
    let entry = match entries.iter().position(|(k, _)| *k == key) {
        Some(i) => entries.remove(i),
        None => {
            if entries.len() == PARTS_KEPT {
                entries.remove(0);
            }
            (key, Arc::new(build()))
        }
    };
    let value = entry.1.clone();
    entries.push(entry);
    value
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A kept kernel or table is the one built before for the same key (not rebuilt), another key builds another,
    /// and only the most recently used are kept.
    #[test]
    fn parts_are_kept_per_key_and_bounded() {
        let mut parts = Parts::new();
        let k = parts.kernel(-0.9, 1e-3, 20_001);
        assert!(Arc::ptr_eq(&k, &parts.kernel(-0.9, 1e-3, 20_001)));
        assert!(!Arc::ptr_eq(&k, &parts.kernel(-0.9, 1e-3, 20_002)));
        assert!(!Arc::ptr_eq(&k, &parts.kernel(-0.9, 1e-4, 20_001)));
        assert_eq!(parts.kernel(-0.9, 1e-3, 20_002).modes(), FastKernel::new(-0.9, 1e-3, 20_002).modes());
        let p = parts.powers(0.8, 1.01);
        assert!(Arc::ptr_eq(&p, &parts.powers(0.8, 1.01)));
        assert!(!Arc::ptr_eq(&p, &parts.powers(1.01, 0.8)));
        for k in 0..PARTS_KEPT {
            parts.powers(0.5, 1.0 + k as f64 / 100.0);
        }
        assert_eq!(parts.powers.len(), PARTS_KEPT);
        assert!(!Arc::ptr_eq(&p, &parts.powers(0.8, 1.01)), "the least recently used entry was dropped");
        // Used again, an entry is kept past newer ones.
        let q = parts.powers(0.5, 1.0);
        for k in 0..PARTS_KEPT - 1 {
            parts.powers(0.6, 1.0 + k as f64 / 100.0);
            assert!(Arc::ptr_eq(&q, &parts.powers(0.5, 1.0)));
        }
    }
}
