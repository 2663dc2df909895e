//! FoFtNTSM on URDF arms (the n-joint path, `sim::ndof`): µs per step of a 20 s run at h = 1 ms on the UR5 (6
//! joints) and the Panda (7 joints, fingers locked), and in the same run the paper's 2-joint arm through its own
//! path (`sim::run`) and through the n-joint path on its URDF (`models/paper_arm.urdf`), with the ratio of each
//! model's cost per joint to the paper arm's, and the target line (≤ 2× the paper arm per joint: met or not). What
//! bounds it is printed beside: the rigid-body dynamics per step (controller: M, C q̇ + G and G from one kinematics
//! pass; RK4: one Cholesky solve from those terms + 3 ABA) measured alone.
//!
//! `cargo bench -p foftsim-urdf --bench ndof`. Best of 3 runs each (a loaded machine disturbs some); panics if a
//! run fails. FOFTSIM_BENCH_SECONDS shortens the runs (default 20). Instructions per step, independent of the load:
//! `FOFTSIM_BENCH_FIXED=1 FOFTSIM_BENCH_ONLY=ur5 FOFTSIM_BENCH_SECONDS=S valgrind --tool=callgrind …/ndof-…` at two
//! durations S, the difference of the totals divided by the difference of the step counts.

use std::time::Instant;

use foftsim_sim::control::FoftntsmParams;
use foftsim_sim::fractional::Method;
use foftsim_sim::metrics::MetricsConfig;
use foftsim_sim::ndof::{NControllerConfig, NFoftntsmParams, NScenario, run_model};
use foftsim_sim::plant::Plant;
use foftsim_sim::rigid::{Model, RigidPlant};
use foftsim_sim::run::{NoObserver, Scenario};
use foftsim_sim::signals::Sinusoid;
use foftsim_urdf::{builtin, parse};
use nalgebra::{SVector, Vector3};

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
    // FOFTSIM_BENCH_ONLY=paper|paper_arm|ur5|panda: that run alone, without the dynamics-alone figure (for callgrind:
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
    for (label, name, model) in [
        ("paper_arm", "paper_arm.urdf, n-joint path", paper_urdf),
        ("ur5", "ur5 (6 joints)", ur5),
        ("panda", "panda (7 joints, fingers locked)", panda),
    ] {
        if !wanted(label) {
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
        let us = best(steps, || {
            run_model(&sc, &mut NoObserver).expect("n-joint run");
        });
        let ratio = (us / n as f64) / (paper_us / 2.0);
        if label != "paper_arm" {
            worst_ratio = worst_ratio.max(ratio);
        }
        println!(
            "{name:<38} {us:8.3} µs/step  {:7.3} µs/joint  ratio per joint to the paper arm {ratio:5.2}×  (its rigid-body dynamics alone: {dyn_us:.3} µs/step, {:.0} %)",
            us / n as f64,
            100.0 * dyn_us / us
        );
    }
    if only.is_none() {
        let verdict = if worst_ratio <= 2.0 { "met" } else { "not met" };
        println!(
            "target: UR5 and Panda ≤ 2× the paper arm's cost per joint: {verdict} (worst {worst_ratio:.2}×, same run)"
        );
    }
}
