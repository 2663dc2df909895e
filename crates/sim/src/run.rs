//! Fixed-step closed-loop simulation.
//!
//! At tₙ = n·h the controller reads the (noisy) measurement and returns τₙ, which is held over [tₙ, tₙ₊₁)
//! (zero-order hold) after the optional actuator limit; the plant M q̈ + C q̇ + G = τ + d (Eq. 6) advances by one
//! classical RK4 step with d(t) evaluated at the stage times. A non-finite state or torque ends the run with
//! [`SimError::NonFinite`] naming the time. The [`Observer`] is called at least every 10 ms of wall time (and at the
//! end) to report progress and may stop the run.

use std::cell::RefCell;
use std::time::{Duration, Instant};

use nalgebra::SVector;

use super::control::{ControllerConfig, FoftntsmParams, Parts, RefSample};
use super::fractional::Method;
use super::metrics::{self, FixedTimeBounds, Metrics, MetricsConfig};
use super::plant::{Plant, TwoLink};
use super::signals::{Noise, Sampler, SumOfSinusoids};

/// What an observer tells the loop after a progress report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Receives progress at least every 10 ms of wall time and may stop the run.
pub trait Observer {
    /// `fraction` in [0, 1] of the steps done, `sim_time` the simulated time in s.
    fn progress(&mut self, fraction: f64, sim_time: f64) -> Flow;
}

/// An observer that never stops the run.
pub struct NoObserver;

impl Observer for NoObserver {
    fn progress(&mut self, _fraction: f64, _sim_time: f64) -> Flow {
        Flow::Continue
    }
}

/// Why a run ended without a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("{quantity} became non-finite at t = {time} s")]
    NonFinite { time: f64, quantity: &'static str },
    #[error("cancelled at t = {time} s")]
    Cancelled { time: f64 },
}

impl SimError {
    /// The simulated time at which the run ended.
    pub fn time(&self) -> f64 {
        match self {
            Self::NonFinite { time, .. } | Self::Cancelled { time } => *time,
        }
    }
}

/// Measurement noise settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseConfig {
    pub seed: u64,
    pub position_std: [f64; 2],
    pub velocity_std: [f64; 2],
}

/// Everything a run needs, already validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The model the controller uses.
    pub nominal: TwoLink,
    /// The simulated plant.
    pub actual: TwoLink,
    pub controller: ControllerConfig,
    pub q0: [f64; 2],
    pub dq0: [f64; 2],
    pub reference: SumOfSinusoids<2>,
    pub disturbance: SumOfSinusoids<2>,
    pub noise: Option<NoiseConfig>,
    /// Actuator limit per joint in N·m.
    pub torque_limit: Option<[f64; 2]>,
    /// Step h in s.
    pub dt: f64,
    /// Number of steps; the grid is t₀ … t_steps.
    pub steps: usize,
    pub method: Method,
    /// Keep every `output_every`-th grid point in the trajectory.
    pub output_every: usize,
    pub metrics: MetricsConfig,
}

impl Scenario {
    /// The paper's Scenario 1 with FoFtNTSM, h = 1e-3 s over 20 s.
    pub fn paper() -> Self {
        Self {
            nominal: TwoLink::paper(),
            actual: TwoLink::paper(),
            controller: ControllerConfig::Foftntsm(FoftntsmParams::default()),
            q0: [0.3, 0.1],
            dq0: [0.0, 0.0],
            reference: super::signals::paper_reference(),
            disturbance: super::signals::paper_disturbance(),
            noise: None,
            torque_limit: None,
            dt: 1e-3,
            steps: 20_000,
            method: Method::Fast,
            output_every: 1,
            metrics: MetricsConfig::default(),
        }
    }
}

/// A trajectory in columns: time and, per joint, q, q̇, q_d, q̄, τ, s, d.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub q: [Vec<f64>; 2],
    pub dq: [Vec<f64>; 2],
    pub q_d: [Vec<f64>; 2],
    pub q_err: [Vec<f64>; 2],
    pub tau: [Vec<f64>; 2],
    pub s: [Vec<f64>; 2],
    pub d: [Vec<f64>; 2],
}

impl Trajectory {
    /// Column names in their fixed order.
    pub fn column_names() -> Vec<String> {
        let mut names = vec!["t".to_string()];
        for base in ["q", "dq", "q_d", "q_err", "tau", "s", "d"] {
            for j in 1..=2 {
                names.push(format!("{base}{j}"));
            }
        }
        names
    }

    /// Named columns in the fixed order `t, q1, q2, dq1, dq2, q_d1, q_d2, q_err1, q_err2, tau1, tau2, s1, s2, d1, d2`.
    pub fn into_columns(self) -> Vec<(String, Vec<f64>)> {
        let names = Self::column_names();
        let [q1, q2] = self.q;
        let [dq1, dq2] = self.dq;
        let [qd1, qd2] = self.q_d;
        let [e1, e2] = self.q_err;
        let [u1, u2] = self.tau;
        let [s1, s2] = self.s;
        let [d1, d2] = self.d;
        let cols = vec![self.t, q1, q2, dq1, dq2, qd1, qd2, e1, e2, u1, u2, s1, s2, d1, d2];
        names.into_iter().zip(cols).collect()
    }

    /// The trajectory of the 15 columns in the order of [`Trajectory::into_columns`].
    fn from_columns(cols: [Vec<f64>; 15]) -> Self {
        let [t, q1, q2, dq1, dq2, qd1, qd2, e1, e2, u1, u2, s1, s2, d1, d2] = cols;
        Self {
            t,
            q: [q1, q2],
            dq: [dq1, dq2],
            q_d: [qd1, qd2],
            q_err: [e1, e2],
            tau: [u1, u2],
            s: [s1, s2],
            d: [d1, d2],
        }
    }
}

/// Rows per block of [`Rows`].
const BLOCK: usize = 64;

/// Columns filled row by row through a column-major block of [`BLOCK`] rows, each appended to its column with one
/// copy when full: in the loop one store per value, without a capacity check per value or a zero-fill first.
struct Rows<const C: usize> {
    block: [[f64; BLOCK]; C],
    len: usize,
    cols: [Vec<f64>; C],
}

impl<const C: usize> Rows<C> {
    /// Columns for exactly `rows` rows, taken from `spare` where it has them: no growth while they fill.
    fn with_capacity(rows: usize, spare: &mut Vec<Vec<f64>>) -> Self {
        Self { block: [[0.0; BLOCK]; C], len: 0, cols: std::array::from_fn(|_| take_column(spare, rows)) }
    }

    #[inline(always)]
    fn push(&mut self, row: [f64; C]) {
        let r = self.len % BLOCK;
        for c in 0..C {
            self.block[c][r] = row[c];
        }
        self.len += 1;
        if r == BLOCK - 1 {
            self.flush(BLOCK);
        }
    }

    #[inline(never)]
    fn flush(&mut self, n: usize) {
        for (col, block) in self.cols.iter_mut().zip(&self.block) {
            col.extend_from_slice(&block[..n]);
        }
    }

    fn finish(mut self) -> [Vec<f64>; C] {
        self.flush(self.len % BLOCK);
        self.cols
    }
}

/// An empty column with room for `rows` values: the smallest of `spare` that has it, or a new one of exactly that
/// capacity.
fn take_column(spare: &mut Vec<Vec<f64>>, rows: usize) -> Vec<f64> {
    if rows == 0 {
        return Vec::new();
    }
    let fits = spare.iter().enumerate().filter(|(_, c)| c.capacity() >= rows).min_by_key(|(_, c)| c.capacity());
    match fits.map(|(i, _)| i) {
        Some(i) => {
            let mut col = spare.swap_remove(i);
            col.clear();
            col
        }
        None => Vec::with_capacity(rows),
    }
}

/// At most this many spare columns are kept by [`RunBuffers`] (a trajectory's 15 and the metrics' 4)…
const SPARE_COLUMNS: usize = 19;
/// … holding at most this many bytes (a 200 000-step trajectory is 24 MB).
const SPARE_BYTES: usize = 32 << 20;

/// What a run allocates, kept between runs by a caller that runs many (a worker, a benchmark): the columns of the
/// trajectory and of the metrics' series, the metrics' scratch buffer, and the controller's kernels and power
/// tables ([`Parts`]). [`run_with`] takes them from here and puts back what it does not return; [`RunBuffers::recycle`]
/// takes back a returned trajectory's columns once the caller is done with them. Then the next run of a similar
/// length allocates nothing large, and its columns are pages already in memory: a new 2.4 MB trajectory per run is
/// about 600 page faults, as the allocator returns the freed one to the system. The results are the same bits
/// either way (tested). At most [`SPARE_COLUMNS`] columns of at most [`SPARE_BYTES`] in all are kept.
#[derive(Debug, Default)]
pub struct RunBuffers {
    spare: Vec<Vec<f64>>,
    /// The metrics' prefix sums.
    scratch: Vec<f64>,
    parts: Parts,
}

impl RunBuffers {
    pub const fn new() -> Self {
        Self { spare: Vec::new(), scratch: Vec::new(), parts: Parts::new() }
    }

    /// Takes back the columns of a trajectory that [`run_with`] returned, for the next run.
    pub fn recycle(&mut self, trajectory: Trajectory) {
        let Trajectory { t, q, dq, q_d, q_err, tau, s, d } = trajectory;
        self.recycle_columns(std::iter::once(t).chain([q, dq, q_d, q_err, tau, s, d].into_iter().flatten()));
    }

    /// Takes back columns (e.g. those of [`Trajectory::into_columns`]) for the next run: the largest are kept, within
    /// the limits above.
    pub fn recycle_columns(&mut self, columns: impl IntoIterator<Item = Vec<f64>>) {
        self.spare.extend(columns.into_iter().filter(|c| c.capacity() > 0));
        self.spare.sort_by_key(|c| std::cmp::Reverse(c.capacity()));
        let mut bytes = 0;
        let mut kept = 0;
        self.spare.retain(|c| {
            let size = c.capacity() * size_of::<f64>();
            let keep = kept < SPARE_COLUMNS && bytes + size <= SPARE_BYTES;
            if keep {
                kept += 1;
                bytes += size;
            }
            keep
        });
    }

    /// The number of spare columns held: for tests.
    pub fn spare_columns(&self) -> usize {
        self.spare.len()
    }
}

thread_local! {
    /// The buffers [`run`] uses on this thread.
    static BUFFERS: RefCell<RunBuffers> = const { RefCell::new(RunBuffers::new()) };
}

/// Gives the columns of a trajectory that [`run`] returned on this thread back to the thread's buffers, for its
/// next run (see [`RunBuffers`]).
pub fn recycle(trajectory: Trajectory) {
    let _ = BUFFERS.try_with(|b| b.try_borrow_mut().map(|mut b| b.recycle(trajectory)));
}

/// [`recycle`] for columns, e.g. those of [`Trajectory::into_columns`].
pub fn recycle_columns(columns: impl IntoIterator<Item = Vec<f64>>) {
    let _ = BUFFERS.try_with(|b| b.try_borrow_mut().map(|mut b| b.recycle_columns(columns)));
}

/// The result of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    pub trajectory: Trajectory,
    pub metrics: Metrics,
}

/// Fixed-time bounds of the paper for FoFtNTSM gains (n = 2 joints).
pub fn fixed_time_bounds(p: &FoftntsmParams) -> FixedTimeBounds {
    FixedTimeBounds {
        t1: metrics::lemma1_bound(p.big_k1, p.omega1, p.big_k2, p.omega2, 2),
        t2: metrics::lemma1_bound(p.k1, p.psi1, p.k2, p.psi2, 2),
        t3: metrics::lemma1_bound(p.kbar1, p.psi11, p.kbar2, p.psi22, 2),
    }
}

/// How often the loop looks at the clock, in steps; the observer is called when 5 ms have passed.
const CLOCK_EVERY: usize = 16;
const REPORT_PERIOD: Duration = Duration::from_millis(5);

/// Runs the scenario to the end, or until the observer stops it, with this thread's [`RunBuffers`] (see
/// [`recycle`]).
pub fn run(sc: &Scenario, observer: &mut dyn Observer) -> Result<RunOutput, SimError> {
    BUFFERS.with(|b| match b.try_borrow_mut() {
        Ok(mut buffers) => run_with(sc, observer, &mut buffers),
        // In use by a run further up this thread's stack (one started by an observer): fresh ones.
        Err(_) => run_with(sc, observer, &mut RunBuffers::new()),
    })
}

/// [`run`] with the caller's buffers.
pub fn run_with(sc: &Scenario, observer: &mut dyn Observer, buffers: &mut RunBuffers) -> Result<RunOutput, SimError> {
    simulate(sc, sc.nominal, &sc.actual, observer, buffers)
}

/// The time-stepping loop of [`run`] for any plant: `nominal` is the model the controller uses, `plant` the one
/// that is integrated. Generic, so the plant's closed forms inline into the RK4 stages.
fn simulate<P: Plant<2> + PartialEq + Send + 'static>(
    sc: &Scenario,
    nominal: P,
    plant: &P,
    observer: &mut dyn Observer,
    buffers: &mut RunBuffers,
) -> Result<RunOutput, SimError> {
    let h = sc.dt;
    let n_steps = sc.steps;
    // With an exact model and no measurement noise the controller's M, C q̇, G are the plant's at the start of the
    // step (same model, same state, same operations): RK4's first stage takes them (the same bits, tested).
    let share_terms = sc.noise.is_none() && nominal == *plant;
    let mut ctrl = sc.controller.build_with(nominal, h, n_steps, sc.method, &mut buffers.parts);
    let mut noise = sc.noise.as_ref().map(|n| Noise::<2>::new(n.seed, n.position_std, n.velocity_std));
    let mut q = SVector::<f64, 2>::from(sc.q0);
    let mut dq = SVector::<f64, 2>::from(sc.dq0);

    let every = sc.output_every.max(1);
    // A countdown instead of a division by `every` per step.
    let mut rows = Rows::<15>::with_capacity(n_steps / every + 1, &mut buffers.spare);
    let mut until_row = 0usize;
    // The metrics need q̄ and τ at every grid point: the trajectory has them when it keeps every point, otherwise
    // they are kept here (q̄₁, q̄₂, τ₁, τ₂).
    let separate = every > 1;
    let mut kept = Rows::<4>::with_capacity(if separate { n_steps + 1 } else { 0 }, &mut buffers.spare);

    let mut last_report = Instant::now();
    // q_d on the step grid and d on the half-step grid (RK4 stage times), without a sine call per sample.
    let mut reference = Sampler::new(&sc.reference, h);
    let mut dist = Sampler::new(&sc.disturbance, 0.5 * h);
    // d(tₙ), carried over from the previous step's end point.
    let mut d_now = dist.value();
    for n in 0..=n_steps {
        let t = n as f64 * h;
        if n % CLOCK_EVERY == 0 && last_report.elapsed() >= REPORT_PERIOD {
            last_report = Instant::now();
            if observer.progress(n as f64 / n_steps.max(1) as f64, t) == Flow::Stop {
                buffers.recycle_columns(rows.finish().into_iter().chain(kept.finish()));
                return Err(SimError::Cancelled { time: t });
            }
        }
        let (qd, dqd, ddqd) = reference.eval();
        reference.advance();
        let (qm, dqm) = match noise.as_mut() {
            Some(noise_gen) => {
                let (nq, ndq) = noise_gen.sample();
                (q + nq, dq + ndq)
            }
            None => (q, dq),
        };
        let out = ctrl.step(&qm, &dqm, &RefSample { q: qd, dq: dqd, ddq: ddqd });
        let mut tau = out.tau;
        if let Some(limit) = sc.torque_limit {
            for i in 0..2 {
                tau[i] = tau[i].clamp(-limit[i], limit[i]);
            }
        }
        if !(tau[0].is_finite() && tau[1].is_finite()) {
            buffers.recycle_columns(rows.finish().into_iter().chain(kept.finish()));
            return Err(SimError::NonFinite { time: t, quantity: "control torque" });
        }
        let e = q - qd;
        if separate {
            kept.push([e[0], e[1], tau[0], tau[1]]);
        }
        if until_row == 0 {
            until_row = every;
            let (d, s) = (d_now, out.s);
            rows.push([t, q[0], q[1], dq[0], dq[1], qd[0], qd[1], e[0], e[1], tau[0], tau[1], s[0], s[1], d[0], d[1]]);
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
        (q, dq) = rk4_stages(plant, h, q, dq, k1v, &tau, &d_mid, &d_end);
        d_now = d_end;
        // Four tests without short-circuit branches: this runs every step.
        if !(q[0].is_finite() & q[1].is_finite() & dq[0].is_finite() & dq[1].is_finite()) {
            buffers.recycle_columns(rows.finish().into_iter().chain(kept.finish()));
            return Err(SimError::NonFinite { time: t + h, quantity: "plant state" });
        }
    }
    observer.progress(1.0, n_steps as f64 * h);
    let traj = Trajectory::from_columns(rows.finish());
    let mut metrics = if separate {
        let [e1, e2, u1, u2] = kept.finish();
        let (e, u) = ([e1, e2], [u1, u2]);
        let m = metrics::compute_with(&e, &u, h, &sc.metrics, &mut buffers.scratch);
        buffers.recycle_columns(e.into_iter().chain(u));
        m
    } else {
        metrics::compute_with(&traj.q_err, &traj.tau, h, &sc.metrics, &mut buffers.scratch)
    };
    if let ControllerConfig::Foftntsm(p) = &sc.controller {
        metrics.fixed_time_bounds = Some(fixed_time_bounds(p));
    }
    Ok(RunOutput { trajectory: traj, metrics })
}

/// One classical RK4 step of the plant with τ held; `d0`, `d_mid`, `d1` are d at t, t + h/2 and t + h.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn rk4_step<P: Plant<N>, const N: usize>(
    plant: &P,
    h: f64,
    q: SVector<f64, N>,
    dq: SVector<f64, N>,
    tau: &SVector<f64, N>,
    d0: &SVector<f64, N>,
    d_mid: &SVector<f64, N>,
    d1: &SVector<f64, N>,
) -> (SVector<f64, N>, SVector<f64, N>) {
    let k1v = plant.acceleration(&q, &dq, &(tau + d0));
    rk4_stages(plant, h, q, dq, k1v, tau, d_mid, d1)
}

/// [`rk4_step`] from its first stage's acceleration k1v = q̈(t, q, q̇).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn rk4_stages<P: Plant<N>, const N: usize>(
    plant: &P,
    h: f64,
    q: SVector<f64, N>,
    dq: SVector<f64, N>,
    k1v: SVector<f64, N>,
    tau: &SVector<f64, N>,
    d_mid: &SVector<f64, N>,
    d1: &SVector<f64, N>,
) -> (SVector<f64, N>, SVector<f64, N>) {
    let half = 0.5 * h;
    let f_mid = tau + d_mid;
    let k1x = dq;
    let v2 = dq + k1v * half;
    let k2v = plant.acceleration(&(q + k1x * half), &v2, &f_mid);
    let k2x = v2;
    let v3 = dq + k2v * half;
    let k3v = plant.acceleration(&(q + k2x * half), &v3, &f_mid);
    let k3x = v3;
    let v4 = dq + k3v * h;
    let k4v = plant.acceleration(&(q + k3x * h), &v4, &(tau + d1));
    let k4x = v4;
    (q + (k1x + (k2x + k3x) * 2.0 + k4x) * (h / 6.0), dq + (k1v + (k2v + k3v) * 2.0 + k4v) * (h / 6.0))
}

/// Total mechanical energy ½q̇ᵀMq̇ + P(q) of a plant: for the energy-balance test.
pub fn energy<P: Plant<N>, const N: usize>(plant: &P, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> f64 {
    0.5 * dq.dot(&(plant.terms(q, dq).0 * dq)) + plant.potential_energy(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trajectory_bits(t: &Trajectory) -> Vec<u64> {
        t.clone().into_columns().into_iter().flat_map(|(_, c)| c.into_iter().map(f64::to_bits)).collect()
    }

    fn column_addresses(t: &Trajectory) -> Vec<*const f64> {
        std::iter::once(&t.t)
            .chain([&t.q, &t.dq, &t.q_d, &t.q_err, &t.tau, &t.s, &t.d].into_iter().flatten())
            .map(|c| c.as_ptr())
            .collect()
    }

    /// Runs with kept buffers give the bits of runs with new ones, whatever ran before with them (longer, shorter,
    /// thinned, the other controller, a failed run); a new run's columns have exactly the capacity of its rows, and
    /// a run after a recycled one of the same length writes into the recycled columns (no new allocation).
    #[test]
    fn kept_buffers_give_the_same_bits_and_reuse_the_columns() {
        let paper = Scenario { steps: 3000, ..Scenario::paper() };
        let scenarios = [
            paper.clone(),
            paper.clone(),
            Scenario { steps: 5000, output_every: 7, ..paper.clone() },
            Scenario { controller: ControllerConfig::Ftsmc(crate::control::FtsmcParams::default()), ..paper.clone() },
            Scenario { steps: 1000, dt: 1e-4, ..paper.clone() },
            Scenario { steps: 2000, q0: [f64::NAN, 0.0], ..paper.clone() },
            Scenario { method: Method::Exact, steps: 500, ..paper.clone() },
            paper.clone(),
        ];
        let mut buffers = RunBuffers::new();
        let mut previous: Option<(Scenario, Vec<*const f64>)> = None;
        for sc in &scenarios {
            let fresh = run_with(sc, &mut NoObserver, &mut RunBuffers::new());
            let kept = run_with(sc, &mut NoObserver, &mut buffers);
            let (fresh, kept) = match (fresh, kept) {
                (Ok(f), Ok(k)) => (f, k),
                (Err(f), Err(k)) => {
                    assert_eq!(f, k);
                    continue;
                }
                (f, k) => panic!("one run failed, the other did not: {f:?} / {k:?}"),
            };
            assert_eq!(trajectory_bits(&fresh.trajectory), trajectory_bits(&kept.trajectory));
            assert_eq!(fresh.metrics, kept.metrics);
            let rows = sc.steps / sc.output_every + 1;
            assert!(fresh.trajectory.t.capacity() == rows && fresh.trajectory.d[1].capacity() == rows);
            let addresses = column_addresses(&kept.trajectory);
            if let Some((prev, recycled)) = &previous
                && prev == sc
            {
                let mut a = addresses.clone();
                let mut r = recycled.clone();
                a.sort();
                r.sort();
                assert_eq!(a, r, "the run after a recycled one of the same length takes its columns");
            }
            previous = Some((sc.clone(), addresses));
            buffers.recycle(kept.trajectory);
            assert!(buffers.spare_columns() <= SPARE_COLUMNS);
        }
    }

    /// [`run`] keeps its buffers per thread: a trajectory given back with [`recycle`] is the next run's storage.
    #[test]
    fn run_reuses_a_recycled_trajectory_on_its_thread() {
        let sc = Scenario { steps: 2000, ..Scenario::paper() };
        let first = run(&sc, &mut NoObserver).expect("run");
        let bits = trajectory_bits(&first.trajectory);
        let mut recycled = column_addresses(&first.trajectory);
        recycle(first.trajectory);
        let second = run(&sc, &mut NoObserver).expect("run");
        assert_eq!(trajectory_bits(&second.trajectory), bits);
        let mut addresses = column_addresses(&second.trajectory);
        addresses.sort();
        recycled.sort();
        assert_eq!(addresses, recycled);
    }

    /// The kept columns are bounded in number and bytes, the largest kept first.
    #[test]
    fn recycled_columns_are_bounded() {
        let mut buffers = RunBuffers::new();
        buffers.recycle_columns((0..40).map(|k| Vec::with_capacity(1000 + k)));
        assert_eq!(buffers.spare_columns(), SPARE_COLUMNS);
        assert!(buffers.spare.iter().all(|c| c.capacity() >= 1000 + 40 - SPARE_COLUMNS));
        buffers.recycle_columns([Vec::with_capacity(SPARE_BYTES / 8 + 1), Vec::with_capacity(SPARE_BYTES / 8 - 5000)]);
        let bytes: usize = buffers.spare.iter().map(|c| c.capacity() * 8).sum();
        assert!(bytes <= SPARE_BYTES, "{bytes}");
        assert_eq!(buffers.spare[0].capacity(), SPARE_BYTES / 8 - 5000);
    }

    /// Sharing the controller's M, C q̇, G with RK4's first stage (exact model, no noise) gives the bits of the run
    /// that evaluates them again: a zero-variance noise turns the sharing off without changing the measurement.
    #[test]
    fn shared_model_terms_give_the_same_bits() {
        for controller in [
            ControllerConfig::Foftntsm(FoftntsmParams::default()),
            ControllerConfig::Ftsmc(crate::control::FtsmcParams::default()),
        ] {
            let shared = Scenario { steps: 3000, controller, ..Scenario::paper() };
            let recomputed = Scenario {
                noise: Some(NoiseConfig { seed: 7, position_std: [0.0; 2], velocity_std: [0.0; 2] }),
                ..shared.clone()
            };
            let (a, b) = (run(&shared, &mut NoObserver).expect("run"), run(&recomputed, &mut NoObserver).expect("run"));
            let bits = |t: &Trajectory| {
                [&t.q, &t.dq, &t.tau, &t.s]
                    .iter()
                    .flat_map(|c| c.iter().flatten().map(|x| x.to_bits()))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&a.trajectory), bits(&b.trajectory));
            assert_eq!(a.metrics, b.metrics);
        }
    }
}
