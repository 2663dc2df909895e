//! FoFtNTSM on URDF arms (the n-joint path, `sim::ndof`): µs per step of a 20 s run at h = 1 ms on the UR5 (6
//! joints) and the Panda (7 joints, fingers locked), and in the same run the paper's 2-joint arm through its own
//! path (`sim::run`) and through the n-joint path on its URDF (`models/paper_arm.urdf`), with the ratio of each
//! model's cost per joint to the paper arm's, and the target line (≤ 2× the paper arm per joint: met or not). What
//! bounds it is printed beside: the rigid-body dynamics per step measured alone (the integrator's plant,
//! `RigidPlant<N>` on the fixed layout `FixedModel<N>`: the controller's M, C q̇ + G and G from one pass, RK4's first
//! stage solved from them by Cholesky, its 3 other stages M and C q̇ + G and a Cholesky solve each), and the same run
//! on the plant as it was before the fixed layout (`SlicePlant` below: the slice algorithms with a `Workspace`, the
//! controller's terms from `Model::mass_bias_gravity`, RK4's stages by ABA), with the largest difference of the two
//! runs' trajectories (the fixed layout rounds differently: the last bits move).
//!
//! `cargo bench -p foftsim-urdf --bench ndof`. Best of 3 runs each (a loaded machine disturbs some); panics if a
//! run fails. FOFTSIM_BENCH_SECONDS shortens the runs (default 20). Instructions per step, independent of the load:
//! `FOFTSIM_BENCH_FIXED=1 FOFTSIM_BENCH_ONLY=ur5 FOFTSIM_BENCH_SECONDS=S valgrind --tool=callgrind …/ndof-…` at two
//! durations S, the difference of the totals divided by the difference of the step counts (ONLY=ur5_slice or
//! panda_slice: the run on `SlicePlant`).

use std::cell::RefCell;
use std::time::Instant;

use foftsim_sim::control::FoftntsmParams;
use foftsim_sim::fractional::Method;
use foftsim_sim::metrics::MetricsConfig;
use foftsim_sim::ndof::{NControllerConfig, NFoftntsmParams, NRunOutput, NScenario, run_model, run_plant};
use foftsim_sim::plant::{Plant, Terms};
use foftsim_sim::rigid::{Model, RigidPlant, Workspace};
use foftsim_sim::run::{NoObserver, Scenario};
use foftsim_sim::signals::Sinusoid;
use foftsim_urdf::{builtin, parse};
use nalgebra::{SMatrix, SVector, Vector3};

/// The integrator's plant before the fixed layout: the slice algorithms in a `Workspace`, M, C q̇ + G and G from
/// `Model::mass_bias_gravity`, forward dynamics by ABA.
struct SlicePlant<const N: usize> {
    model: Model,
    ws: RefCell<Workspace>,
}

impl<const N: usize> SlicePlant<N> {
    fn new(model: &Model) -> Self {
        assert_eq!(model.dof(), N);
        Self { model: model.clone(), ws: RefCell::new(Workspace::new(model)) }
    }
}

impl<const N: usize> PartialEq for SlicePlant<N> {
    fn eq(&self, other: &Self) -> bool {
        self.model == other.model
    }
}

impl<const N: usize> Plant<N> for SlicePlant<N> {
    fn terms(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> Terms<N> {
        let (mut m, mut bias, mut g) =
            (SMatrix::<f64, N, N>::zeros(), SVector::<f64, N>::zeros(), SVector::<f64, N>::zeros());
        self.model.mass_bias_gravity(
            &mut self.ws.borrow_mut(),
            q.as_slice(),
            dq.as_slice(),
            m.as_mut_slice(),
            bias.as_mut_slice(),
            g.as_mut_slice(),
        );
        (m, bias - g, g)
    }

    fn acceleration_from(&self, (m, cq, g): &Terms<N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        m.cholesky().map_or(SVector::repeat(f64::NAN), |c| c.solve(&(f - cq - g)))
    }

    fn acceleration(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        let mut ddq = SVector::<f64, N>::zeros();
        self.model.aba(&mut self.ws.borrow_mut(), q.as_slice(), dq.as_slice(), f.as_slice(), ddq.as_mut_slice());
        ddq
    }

    fn potential_energy(&self, q: &SVector<f64, N>) -> f64 {
        self.model.potential_energy(&mut self.ws.borrow_mut(), q.as_slice())
    }
}

fn slice_run(sc: &NScenario) -> NRunOutput {
    fn run<const N: usize>(sc: &NScenario) -> NRunOutput {
        run_plant(sc, SlicePlant::<N>::new(&sc.nominal), &SlicePlant::<N>::new(&sc.actual), &mut NoObserver)
            .expect("n-joint run on the slice plant")
    }
    match sc.nominal.dof() {
        2 => run::<2>(sc),
        6 => run::<6>(sc),
        7 => run::<7>(sc),
        n => panic!("no slice-plant instance for {n} joints"),
    }
}

/// The largest |a − b| / max(|b|, 1e-12) over the trajectories' q columns and over the metrics' IAE per joint.
fn largest_difference(a: &NRunOutput, b: &NRunOutput) -> (f64, f64) {
    let mut q = 0.0f64;
    for (ca, cb) in a.trajectory.q.iter().zip(&b.trajectory.q) {
        for (x, y) in ca.iter().zip(cb) {
            q = q.max((x - y).abs() / y.abs().max(1e-12));
        }
    }
    let mut iae = 0.0f64;
    for (x, y) in a.metrics.iae.iter().zip(&b.metrics.iae) {
        iae = iae.max((x - y).abs() / y.abs().max(1e-12));
    }
    (q, iae)
}

fn scenario(model: Model, seconds: f64) -> NScenario {
    let n = model.dof();
    let reference = (0..n)
        .map(|i| vec![Sinusoid { amplitude: 0.3, omega: 0.5 + 0.1 * i as f64, phase: 0.0, offset: 0.1 }])
        .collect();
    let disturbance = (0..n).map(|_| vec![Sinusoid::sin(0.5, 10.0)]).collect();
    NScenario {
        nominal: model.clone(),
        actual: model,
        controller: NControllerConfig::Foftntsm(NFoftntsmParams::uniform(&FoftntsmParams::default(), n)),
        q0: vec![0.2; n],
        dq0: vec![0.0; n],
        reference,
        disturbance,
        noise: None,
        torque_limit: None,
        position_limits: vec![(f64::NEG_INFINITY, f64::INFINITY); n],
        dt: 1e-3,
        steps: (seconds / 1e-3).round() as usize,
        method: Method::Fast,
        output_every: 1,
        metrics: MetricsConfig::default(),
    }
}

/// µs per step, best of 3 (one run with FOFTSIM_BENCH_FIXED set, for instruction counts under callgrind).
fn best(steps: usize, mut f: impl FnMut()) -> f64 {
    let runs = if std::env::var_os("FOFTSIM_BENCH_FIXED").is_some() { 1 } else { 3 };
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6 / steps as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// µs of the dynamics one step evaluates: the controller's terms (M, C q̇ + G, G: one kinematics pass), one Cholesky
/// solve (RK4 stage 1 from those terms) and 3 ABA.
fn dynamics_per_step<const N: usize>(model: &Model) -> f64 {
    let plant = RigidPlant::<N>::new(model.clone()).expect("joints");
    let q = SVector::<f64, N>::repeat(0.3);
    let dq = SVector::<f64, N>::repeat(0.1);
    let f = SVector::<f64, N>::repeat(1.0);
    let calls = 20_000;
    best(calls, || {
        let mut acc = 0.0;
        for k in 0..calls {
            let qk = q.add_scalar(k as f64 * 1e-6);
            let terms = plant.terms(&qk, &dq);
            acc += plant.acceleration_from(&terms, &f)[0];
            for _ in 0..3 {
                acc += plant.acceleration(&qk, &dq, &f)[0];
            }
        }
        assert!(acc.is_finite());
    })
}

fn main() {
    let seconds: f64 = std::env::var("FOFTSIM_BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20.0);
    let steps = (seconds / 1e-3).round() as usize;
    // FOFTSIM_BENCH_ONLY=paper|paper_arm|ur5|panda|ur5_slice|panda_slice: that run alone, without the dynamics-alone figure (for callgrind:
    // the instructions of two durations, differenced, per step).
    let only = std::env::var("FOFTSIM_BENCH_ONLY").ok();
    let wanted = |label: &str| only.as_deref().is_none_or(|o| o == label);
    let paper = Scenario { steps, ..Scenario::paper() };
    let paper_us = if wanted("paper") {
        best(steps, || {
            foftsim_sim::run(&paper, &mut NoObserver).expect("paper arm");
        })
    } else {
        f64::NAN
    };
    let load = |name: &str, locked: &[(&str, f64)]| {
        let urdf = parse(builtin(name).expect("built in")).expect("valid");
        urdf.model_locked(locked).expect("locked")
    };
    let paper_urdf = load("paper_arm", &[]).with_gravity(Vector3::new(0.0, 0.0, -9.8));
    let ur5 = load("ur5", &[]);
    let panda = load("panda", &[("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.02)]);
    println!("FoFtNTSM, {seconds} s at h = 1 ms ({steps} steps), fast operators; µs per step (best of 3)");
    println!("paper arm, 2-joint path (sim::run):     {paper_us:8.3} µs/step  {:7.3} µs/joint", paper_us / 2.0);
    let dynamics_alone = only.is_none();
    let mut worst_ratio: f64 = 0.0;
    // The paper arm's cost per joint on the n-joint path (its URDF through the same rigid-body algorithms), for the
    // like-for-like ratio printed beside the closed form's.
    let mut paper_nd_per_joint = f64::NAN;
    let mut worst_nd_ratio: f64 = 0.0;
    for (label, name, model) in [
        ("paper_arm", "paper_arm.urdf, n-joint path", paper_urdf),
        ("ur5", "ur5 (6 joints)", ur5),
        ("panda", "panda (7 joints, fingers locked)", panda),
    ] {
        let slice_label = format!("{label}_slice");
        if !wanted(label) && only.as_deref() != Some(slice_label.as_str()) {
            continue;
        }
        let n = model.dof();
        let dyn_us = match (dynamics_alone, n) {
            (false, _) => f64::NAN,
            (true, 2) => dynamics_per_step::<2>(&model),
            (true, 6) => dynamics_per_step::<6>(&model),
            (true, 7) => dynamics_per_step::<7>(&model),
            (true, n) => panic!("no bench instance for {n} joints"),
        };
        let sc = scenario(model, seconds);
        if only.as_deref() == Some(slice_label.as_str()) {
            let us = best(steps, || {
                slice_run(&sc);
            });
            println!("{name:<38} {us:8.3} µs/step on the slice plant (before the fixed layout)");
            continue;
        }
        let mut out = None;
        let us = best(steps, || {
            out = Some(run_model(&sc, &mut NoObserver).expect("n-joint run"));
        });
        let ratio = (us / n as f64) / (paper_us / 2.0);
        if label == "paper_arm" {
            paper_nd_per_joint = us / n as f64;
        } else {
            worst_ratio = worst_ratio.max(ratio);
            worst_nd_ratio = worst_nd_ratio.max((us / n as f64) / paper_nd_per_joint);
        }
        println!(
            "{name:<38} {us:8.3} µs/step  {:7.3} µs/joint  ratio per joint to the paper arm {ratio:5.2}×  (its rigid-body dynamics alone: {dyn_us:.3} µs/step, {:.0} %)",
            us / n as f64,
            100.0 * dyn_us / us
        );
        if only.is_none() {
            let mut before = None;
            let us_before = best(steps, || {
                before = Some(slice_run(&sc));
            });
            let (dq, diae) = largest_difference(out.as_ref().expect("ran"), before.as_ref().expect("ran"));
            println!(
                "{:<38} {us_before:8.3} µs/step on the slice plant before the fixed layout ({:.2}× now); largest relative difference of the runs: q {dq:.1e}, IAE {diae:.1e}",
                "",
                us_before / us
            );
        }
    }
    if only.is_none() {
        let verdict = if worst_ratio <= 2.0 { "met" } else { "not met" };
        println!(
            "target: UR5 and Panda ≤ 2× the paper arm's cost per joint: {verdict} (worst {worst_ratio:.2}×, same run)"
        );
        let verdict = if worst_nd_ratio <= 2.0 { "met" } else { "not met" };
        println!(
            "like for like, against the paper arm's URDF on the same n-joint path: {verdict} (worst {worst_nd_ratio:.2}× per joint, same run)"
        );
    }
}
