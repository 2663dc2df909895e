//! The analytic check of the n-joint path: FoFtNTSM and FTSMC on the URDF of the paper's arm (`models/paper_arm`,
//! rigid-body dynamics by CRBA/RNEA/ABA) reproduce the closed-form arm's run through the paper's 2-joint loop
//! (`sim::run`, textbook M₁₁, g = 9.8), sample by sample. Also: a UR5 run tracks its reference.

use foftsim_sim::control::{ControllerConfig, FoftntsmParams, FtsmcParams};
use foftsim_sim::fractional::Method;
use foftsim_sim::metrics::MetricsConfig;
use foftsim_sim::ndof::{NControllerConfig, NFoftntsmParams, NFtsmcParams, NScenario, run_model};
use foftsim_sim::plant::{InertiaModel, TwoLink, TwoLinkParams};
use foftsim_sim::run::{NoObserver, Scenario};
use foftsim_sim::signals::{Sinusoid, SumOfSinusoids};
use foftsim_urdf::{builtin, parse};
use nalgebra::Vector3;

fn paper_arm_pair(controller: ControllerConfig, steps: usize) -> (Scenario, NScenario) {
    let reference =
        vec![vec![Sinusoid { amplitude: 0.3, omega: 1.0, phase: 0.0, offset: 0.2 }], vec![Sinusoid::sin(0.3, 0.5)]];
    let disturbance = vec![vec![Sinusoid::sin(2.0, 1.0), Sinusoid::sin(0.5, 10.0)], vec![Sinusoid::sin(0.5, 10.0)]];
    let arm = TwoLink::new(TwoLinkParams::default(), InertiaModel::Textbook);
    let closed = Scenario {
        nominal: arm,
        actual: arm,
        controller: controller.clone(),
        reference: SumOfSinusoids::new([reference[0].clone(), reference[1].clone()]),
        disturbance: SumOfSinusoids::new([disturbance[0].clone(), disturbance[1].clone()]),
        steps,
        ..Scenario::paper()
    };
    let model =
        parse(builtin("paper_arm").expect("built in")).expect("valid").model.with_gravity(Vector3::new(0.0, 0.0, -9.8));
    let nc = match &controller {
        ControllerConfig::Foftntsm(p) => NControllerConfig::Foftntsm(NFoftntsmParams::uniform(p, 2)),
        ControllerConfig::Ftsmc(p) => NControllerConfig::Ftsmc(NFtsmcParams::uniform(p, 2)),
    };
    let n = NScenario {
        nominal: model.clone(),
        actual: model,
        controller: nc,
        q0: closed.q0.to_vec(),
        dq0: closed.dq0.to_vec(),
        reference,
        disturbance,
        noise: None,
        torque_limit: None,
        position_limits: vec![(f64::NEG_INFINITY, f64::INFINITY); 2],
        dt: closed.dt,
        steps,
        method: Method::Fast,
        output_every: 1,
        metrics: MetricsConfig::default(),
    };
    (closed, n)
}

/// max over samples and joints of |a − b| / (1 + max |a|) — relative to the column's scale.
fn worst(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let scale = 1.0 + x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            x.iter().zip(y).fold(0.0f64, |m, (u, v)| m.max((u - v).abs() / scale))
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_paper_arm_urdf_reproduces_the_closed_form_run() {
    for (controller, tol_q, tol_tau) in [
        // Measured: q 1e-17, q̇ 1e-16, τ 3e-16 (FoFtNTSM) / 2e-14 (FTSMC): the dynamics agree to round-off.
        (ControllerConfig::Foftntsm(FoftntsmParams::default()), 1e-13, 1e-12),
        (ControllerConfig::Ftsmc(FtsmcParams::default()), 1e-13, 1e-12),
    ] {
        let (closed, n) = paper_arm_pair(controller.clone(), 5000);
        let a = foftsim_sim::run(&closed, &mut NoObserver).expect("closed form");
        let b = run_model(&n, &mut NoObserver).expect("URDF");
        let (ta, tb) = (&a.trajectory, &b.trajectory);
        let (wq, wdq, wtau) = (worst(&ta.q, &tb.q), worst(&ta.dq, &tb.dq), worst(&ta.tau, &tb.tau));
        let name = if matches!(controller, ControllerConfig::Foftntsm(_)) { "FoFtNTSM" } else { "FTSMC" };
        println!("{name}: worst relative difference over 5 s: q {wq:.1e}, dq {wdq:.1e}, tau {wtau:.1e}");
        assert!(wq < tol_q && wdq < tol_q, "q {wq:e}, dq {wdq:e}");
        assert!(wtau < tol_tau, "tau {wtau:e}");
        for (x, y) in a.metrics.iae.iter().zip(&b.metrics.iae) {
            assert!((x - y).abs() <= 1e-12 * x.abs(), "IAE {x} vs {y}");
        }
    }
}

#[test]
fn foftntsm_tracks_on_the_ur5() {
    let model = parse(builtin("ur5").expect("built in")).expect("valid").model;
    let n = model.dof();
    let limits: Vec<(f64, f64)> =
        model.bodies.iter().map(|b| (b.limits.lower.unwrap_or(-10.0), b.limits.upper.unwrap_or(10.0))).collect();
    let reference: Vec<Vec<Sinusoid>> = (0..n)
        .map(|i| vec![Sinusoid { amplitude: 0.3, omega: 0.5 + 0.1 * i as f64, phase: 0.0, offset: 0.1 }])
        .collect();
    let sc = NScenario {
        nominal: model.clone(),
        actual: model,
        controller: NControllerConfig::Foftntsm(NFoftntsmParams::uniform(&FoftntsmParams::default(), n)),
        q0: (0..n).map(|_| 0.2).collect(),
        dq0: vec![0.0; n],
        reference,
        disturbance: vec![Vec::new(); n],
        noise: None,
        torque_limit: None,
        position_limits: limits,
        dt: 1e-3,
        steps: 5000,
        method: Method::Fast,
        output_every: 10,
        metrics: MetricsConfig { transient_time: 3.0, ..MetricsConfig::default() },
    };
    let out = run_model(&sc, &mut NoObserver).expect("run");
    assert_eq!(out.trajectory.q.len(), 6);
    assert_eq!(out.trajectory.t.len(), 501);
    // Starting 0.1 rad off, every joint converges: the steady-state error is small.
    for (i, e) in out.metrics.max_abs_error_after_transient.iter().enumerate() {
        let e = e.expect("steady window");
        assert!(e < 1e-3, "joint {i}: max |error| after 3 s = {e}");
    }
    assert_eq!(out.joint_limit_violation, None);
    assert_eq!(out.bounds_per_joint.expect("FoFtNTSM bounds").len(), 6);
}
