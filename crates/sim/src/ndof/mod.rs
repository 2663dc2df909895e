//! Closed-loop runs of an n-joint rigid-body model (a URDF arm): the loop of [`crate::run`] (zero-order-hold
//! control, then one classical RK4 step of the actual plant with d at t, t + h/2, t + h; a non-finite torque or
//! state ends the run) for N joints, beside the paper arm's tuned 2-joint path, which is not touched.
//!
//! Sizes are const generics, dispatched once per run over N = 1 ..= [`MAX_JOINTS`] ([`run_model`]): every vector
//! and matrix of the loop lives on the stack, the plant's workspace is built once, and the shared building blocks
//! (signals' [`Sampler`], [`Noise`], [`RigidPlant`], the controllers' [`Controller`] trait, the fractional operators,
//! the signed-power tables) are the same code the paper's arm runs. [`run_plant`] runs any [`Plant<N>`] (the
//! analytic check runs the closed-form paper arm through it).
//!
//! Beyond [`crate::run`]: per-joint torque limits, and the first time a joint leaves its position limits.

pub mod control;

use std::time::{Duration, Instant};

use nalgebra::SVector;

pub use control::{NControllerConfig, NFoftntsm, NFoftntsmParams, NFtsmc, NFtsmcParams};

use crate::fractional::Method;
use crate::metrics::{self, FixedTimeBounds, Metrics, MetricsConfig};
use crate::plant::Plant;
use crate::rigid::{Model, RigidPlant};
use crate::run::{Flow, Observer, SimError};
use crate::signals::{Noise, Sampler, Sinusoid, SumOfSinusoids};

/// The most joints a run may have (the Panda with its fingers has 9).
pub const MAX_JOINTS: usize = 9;

/// Measurement noise per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct NNoise {
    pub seed: u64,
    pub position_std: Vec<f64>,
    pub velocity_std: Vec<f64>,
}

/// An n-joint run, validated by the caller (the spec); [`run_model`] checks the lengths again.
#[derive(Debug, Clone, PartialEq)]
pub struct NScenario {
    /// The model the controller uses.
    pub nominal: Model,
    /// The simulated plant (mass/inertia mismatch, payload).
    pub actual: Model,
    pub controller: NControllerConfig,
    pub q0: Vec<f64>,
    pub dq0: Vec<f64>,
    /// q_d per joint: a sum of sinusoids.
    pub reference: Vec<Vec<Sinusoid>>,
    /// d per joint, N·m or N.
    pub disturbance: Vec<Vec<Sinusoid>>,
    pub noise: Option<NNoise>,
    /// |τᵢ| ≤ limitᵢ; `f64::INFINITY` for a joint without a limit.
    pub torque_limit: Option<Vec<f64>>,
    /// (lower, upper) per joint for the violation report; ±∞ where there is none.
    pub position_limits: Vec<(f64, f64)>,
    pub dt: f64,
    pub steps: usize,
    pub method: Method,
    pub output_every: usize,
    pub metrics: MetricsConfig,
}

/// The first grid time at which a joint's position left its limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    pub time: f64,
    /// 0-based joint index in q order.
    pub joint: usize,
    pub position: f64,
    pub lower: f64,
    pub upper: f64,
}

/// A trajectory in columns: time and, per joint, q, q̇, q_d, q̄, τ, s, d (each `Vec` of n joints).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NTrajectory {
    pub t: Vec<f64>,
    pub q: Vec<Vec<f64>>,
    pub dq: Vec<Vec<f64>>,
    pub q_d: Vec<Vec<f64>>,
    pub q_err: Vec<Vec<f64>>,
    pub tau: Vec<Vec<f64>>,
    pub s: Vec<Vec<f64>>,
    pub d: Vec<Vec<f64>>,
}

impl NTrajectory {
    /// Named columns `t, q1..qn, dq1..dqn, q_d1.., q_err1.., tau1.., s1.., d1..` (n = 2: the paper's order).
    pub fn into_columns(self) -> Vec<(String, Vec<f64>)> {
        let mut out = vec![("t".to_string(), self.t)];
        for (base, cols) in [
            ("q", self.q),
            ("dq", self.dq),
            ("q_d", self.q_d),
            ("q_err", self.q_err),
            ("tau", self.tau),
            ("s", self.s),
            ("d", self.d),
        ] {
            for (j, c) in cols.into_iter().enumerate() {
                out.push((format!("{base}{}", j + 1), c));
            }
        }
        out
    }
}

/// The result of an n-joint run.
#[derive(Debug, Clone, PartialEq)]
pub struct NRunOutput {
    pub trajectory: NTrajectory,
    /// Per-joint metrics; `fixed_time_bounds` is the largest bound over the joints (FoFtNTSM).
    pub metrics: Metrics,
    /// The bounds of each joint with its own gains (FoFtNTSM).
    pub bounds_per_joint: Option<Vec<FixedTimeBounds>>,
    pub joint_limit_violation: Option<LimitViolation>,
}

/// Why an n-joint run did not start or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NdofError {
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Sim(#[from] SimError),
}

const CLOCK_EVERY: usize = 16;
const REPORT_PERIOD: Duration = Duration::from_millis(5);

impl NScenario {
    /// The joint count, after checking that every per-joint setting has it.
    pub fn check(&self) -> Result<usize, NdofError> {
        let n = self.nominal.dof();
        let bad = |what: &str, len: usize| NdofError::Setup(format!("{what} has {len} entries, the model {n} joints"));
        if self.actual.dof() != n {
            return Err(bad("the simulated plant", self.actual.dof()));
        }
        if n == 0 || n > MAX_JOINTS {
            return Err(NdofError::Setup(format!("the model has {n} joints; 1 to {MAX_JOINTS} are supported")));
        }
        for (what, len) in [
            ("q0", self.q0.len()),
            ("dq0", self.dq0.len()),
            ("the reference", self.reference.len()),
            ("the disturbance", self.disturbance.len()),
            ("the position limits", self.position_limits.len()),
        ] {
            if len != n {
                return Err(bad(what, len));
            }
        }
        if let Some(l) = &self.torque_limit
            && l.len() != n
        {
            return Err(bad("the torque limit", l.len()));
        }
        if let Some(noise) = &self.noise {
            for (what, len) in
                [("position noise", noise.position_std.len()), ("velocity noise", noise.velocity_std.len())]
            {
                if len != n {
                    return Err(bad(what, len));
                }
            }
        }
        self.controller.check(n).map_err(NdofError::Setup)?;
        Ok(n)
    }
}

/// Runs an n-joint scenario on its rigid-body models.
pub fn run_model(sc: &NScenario, observer: &mut dyn Observer) -> Result<NRunOutput, NdofError> {
    fn rigid<const N: usize>(sc: &NScenario, observer: &mut dyn Observer) -> Result<NRunOutput, NdofError> {
        let mk = |m: &Model| RigidPlant::<N>::new(m.clone()).map_err(|e| NdofError::Setup(e.to_string()));
        let (nominal, actual) = (mk(&sc.nominal)?, mk(&sc.actual)?);
        run_plant(sc, nominal, &actual, observer)
    }
    match sc.check()? {
        1 => rigid::<1>(sc, observer),
        2 => rigid::<2>(sc, observer),
        3 => rigid::<3>(sc, observer),
        4 => rigid::<4>(sc, observer),
        5 => rigid::<5>(sc, observer),
        6 => rigid::<6>(sc, observer),
        7 => rigid::<7>(sc, observer),
        8 => rigid::<8>(sc, observer),
        9 => rigid::<9>(sc, observer),
        n => Err(NdofError::Setup(format!("the model has {n} joints; 1 to {MAX_JOINTS} are supported"))),
    }
}

fn signal<const N: usize>(joints: &[Vec<Sinusoid>]) -> SumOfSinusoids<N> {
    SumOfSinusoids::new(std::array::from_fn(|i| joints[i].clone()))
}

fn vec_n<const N: usize>(v: &[f64]) -> SVector<f64, N> {
    SVector::<f64, N>::from_fn(|i, _| v[i])
}

/// The loop for any plant of N joints: `nominal` is what the controller uses, `plant` what is integrated (the
/// scenario's `nominal`/`actual` models are not read here, only its signals and settings).
pub fn run_plant<P: Plant<N> + PartialEq + Send + 'static, const N: usize>(
    sc: &NScenario,
    nominal: P,
    plant: &P,
    observer: &mut dyn Observer,
) -> Result<NRunOutput, NdofError> {
    if sc.q0.len() != N || sc.reference.len() != N || sc.disturbance.len() != N || sc.controller.joints() != N {
        return Err(NdofError::Setup(format!("the scenario is not for {N} joints")));
    }
    let h = sc.dt;
    let n_steps = sc.steps;
    let share_terms = sc.noise.is_none() && nominal == *plant;
    let mut ctrl = sc.controller.build::<P, N>(nominal, h, n_steps, sc.method);
    let mut noise = sc.noise.as_ref().map(|n| {
        Noise::<N>::new(n.seed, std::array::from_fn(|i| n.position_std[i]), std::array::from_fn(|i| n.velocity_std[i]))
    });
    let limit: Option<[f64; N]> = sc.torque_limit.as_ref().map(|l| std::array::from_fn(|i| l[i]));
    let lower: [f64; N] = std::array::from_fn(|i| sc.position_limits.get(i).map_or(f64::NEG_INFINITY, |l| l.0));
    let upper: [f64; N] = std::array::from_fn(|i| sc.position_limits.get(i).map_or(f64::INFINITY, |l| l.1));
    let mut violation: Option<LimitViolation> = None;
    let mut q = vec_n::<N>(&sc.q0);
    let mut dq = vec_n::<N>(&sc.dq0);

    let every = sc.output_every.max(1);
    let rows = n_steps / every + 1;
    let cols = |len: usize| -> Vec<Vec<f64>> { (0..N).map(|_| Vec::with_capacity(len)).collect() };
    let mut tr = NTrajectory {
        t: Vec::with_capacity(rows),
        q: cols(rows),
        dq: cols(rows),
        q_d: cols(rows),
        q_err: cols(rows),
        tau: cols(rows),
        s: cols(rows),
        d: cols(rows),
    };
    let separate = every > 1;
    let kept_len = if separate { n_steps + 1 } else { 0 };
    let (mut kept_e, mut kept_tau) = (cols(kept_len), cols(kept_len));
    let mut until_row = 0usize;

    let mut last_report = Instant::now();
    let mut reference = Sampler::new(&signal::<N>(&sc.reference), h);
    let mut dist = Sampler::new(&signal::<N>(&sc.disturbance), 0.5 * h);
    let mut d_now = dist.value();
    for n in 0..=n_steps {
        let t = n as f64 * h;
        if n % CLOCK_EVERY == 0 && last_report.elapsed() >= REPORT_PERIOD {
            last_report = Instant::now();
            if observer.progress(n as f64 / n_steps.max(1) as f64, t) == Flow::Stop {
                return Err(SimError::Cancelled { time: t }.into());
            }
        }
        if violation.is_none() {
            for i in 0..N {
                if !(q[i] >= lower[i] && q[i] <= upper[i]) {
                    violation =
                        Some(LimitViolation { time: t, joint: i, position: q[i], lower: lower[i], upper: upper[i] });
                    break;
                }
            }
        }
        let (qd, dqd, ddqd) = reference.eval();
        reference.advance();
        let (qm, dqm) = match noise.as_mut() {
            Some(g) => {
                let (nq, ndq) = g.sample();
                (q + nq, dq + ndq)
            }
            None => (q, dq),
        };
        let out = ctrl.step(&qm, &dqm, &crate::control::RefSample { q: qd, dq: dqd, ddq: ddqd });
        let mut tau = out.tau;
        if let Some(limit) = &limit {
            for i in 0..N {
                tau[i] = tau[i].clamp(-limit[i], limit[i]);
            }
        }
        if !tau.iter().all(|x| x.is_finite()) {
            return Err(SimError::NonFinite { time: t, quantity: "control torque" }.into());
        }
        let e = q - qd;
        if separate {
            for i in 0..N {
                kept_e[i].push(e[i]);
                kept_tau[i].push(tau[i]);
            }
        }
        if until_row == 0 {
            until_row = every;
            tr.t.push(t);
            for i in 0..N {
                tr.q[i].push(q[i]);
                tr.dq[i].push(dq[i]);
                tr.q_d[i].push(qd[i]);
                tr.q_err[i].push(e[i]);
                tr.tau[i].push(tau[i]);
                tr.s[i].push(out.s[i]);
                tr.d[i].push(d_now[i]);
            }
        }
        until_row -= 1;
        if n == n_steps {
            break;
        }
        dist.advance();
        let d_mid = dist.value();
        dist.advance();
        let d_end = dist.value();
        let k1v = if share_terms {
            plant.acceleration_from(&out.terms, &(tau + d_now))
        } else {
            plant.acceleration(&q, &dq, &(tau + d_now))
        };
        (q, dq) = crate::run::rk4_stages(plant, h, q, dq, k1v, &tau, &d_mid, &d_end);
        d_now = d_end;
        if !(q.iter().all(|x| x.is_finite()) && dq.iter().all(|x| x.is_finite())) {
            return Err(SimError::NonFinite { time: t + h, quantity: "plant state" }.into());
        }
    }
    observer.progress(1.0, n_steps as f64 * h);
    let mut m = if separate {
        metrics::compute(&kept_e, &kept_tau, h, &sc.metrics)
    } else {
        metrics::compute(&tr.q_err, &tr.tau, h, &sc.metrics)
    };
    let bounds_per_joint = match &sc.controller {
        NControllerConfig::Foftntsm(p) => Some(p.bounds_per_joint()),
        NControllerConfig::Ftsmc(_) => None,
    };
    m.fixed_time_bounds = bounds_per_joint.as_ref().map(|b| FixedTimeBounds {
        t1: b.iter().map(|x| x.t1).fold(f64::NEG_INFINITY, f64::max),
        t2: b.iter().map(|x| x.t2).fold(f64::NEG_INFINITY, f64::max),
        t3: b.iter().map(|x| x.t3).fold(f64::NEG_INFINITY, f64::max),
    });
    Ok(NRunOutput { trajectory: tr, metrics: m, bounds_per_joint, joint_limit_violation: violation })
}

#[cfg(test)]
mod tests;
