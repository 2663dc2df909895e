//! The n-joint loop and controllers against the paper arm's 2-joint path: on the closed-form arm, with equal gains
//! on both joints, they must give its bits (the same operations in the same order), for both controllers, both
//! fractional methods, with and without noise and torque limits.

use super::*;
use crate::control::{ControllerConfig, FoftntsmParams, FtsmcParams};
use crate::plant::TwoLink;
use crate::run::{NoObserver, NoiseConfig, Scenario};

fn sines() -> (Vec<Vec<Sinusoid>>, Vec<Vec<Sinusoid>>) {
    let reference =
        vec![vec![Sinusoid { amplitude: 0.3, omega: 1.0, phase: 0.0, offset: 0.2 }], vec![Sinusoid::sin(0.3, 0.5)]];
    let disturbance = vec![
        vec![Sinusoid::sin(2.0, 1.0), Sinusoid::sin(0.5, 10.0)],
        vec![Sinusoid { amplitude: 1.0, omega: 2.0, phase: 0.3, offset: 0.1 }, Sinusoid::sin(0.5, 10.0)],
    ];
    (reference, disturbance)
}

/// The 2-joint scenario and its n-joint twin (the models are placeholders: `run_plant` takes the plants).
fn pair(controller: ControllerConfig, method: Method, noise: bool, limit: Option<[f64; 2]>) -> (Scenario, NScenario) {
    let (reference, disturbance) = sines();
    let noise_cfg = noise.then_some(NoiseConfig { seed: 11, position_std: [1e-3, 2e-3], velocity_std: [1e-2, 3e-2] });
    let paper = Scenario {
        controller: controller.clone(),
        steps: 2500,
        method,
        reference: SumOfSinusoids::new([reference[0].clone(), reference[1].clone()]),
        disturbance: SumOfSinusoids::new([disturbance[0].clone(), disturbance[1].clone()]),
        noise: noise_cfg.clone(),
        torque_limit: limit,
        output_every: if noise { 3 } else { 1 },
        ..Scenario::paper()
    };
    let placeholder = Model { bodies: Vec::new(), gravity: Model::DEFAULT_GRAVITY };
    let nc = match &controller {
        ControllerConfig::Foftntsm(p) => NControllerConfig::Foftntsm(NFoftntsmParams::uniform(p, 2)),
        ControllerConfig::Ftsmc(p) => NControllerConfig::Ftsmc(NFtsmcParams::uniform(p, 2)),
    };
    let n = NScenario {
        nominal: placeholder.clone(),
        actual: placeholder,
        controller: nc,
        q0: paper.q0.to_vec(),
        dq0: paper.dq0.to_vec(),
        reference,
        disturbance,
        noise: noise_cfg.map(|c| NNoise {
            seed: c.seed,
            position_std: c.position_std.to_vec(),
            velocity_std: c.velocity_std.to_vec(),
        }),
        torque_limit: limit.map(|l| l.to_vec()),
        position_limits: vec![(f64::NEG_INFINITY, f64::INFINITY); 2],
        dt: paper.dt,
        steps: paper.steps,
        method,
        output_every: paper.output_every,
        metrics: paper.metrics,
    };
    (paper, n)
}

fn bits(cols: &[Vec<f64>]) -> Vec<u64> {
    cols.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn on_the_paper_arm_the_n_joint_path_gives_the_2_joint_bits() {
    let controllers =
        [ControllerConfig::Foftntsm(FoftntsmParams::default()), ControllerConfig::Ftsmc(FtsmcParams::default())];
    for controller in controllers {
        for method in [Method::Fast, Method::Exact] {
            for (noise, limit) in [(false, None), (true, Some([40.0, 8.0]))] {
                let (paper, n) = pair(controller.clone(), method, noise, limit);
                let a = crate::run(&paper, &mut NoObserver).expect("2-joint run");
                let b = run_plant(&n, TwoLink::paper(), &TwoLink::paper(), &mut NoObserver).expect("n-joint run");
                let what = format!("{controller:?} {method:?} noise {noise} limit {limit:?}");
                let (ta, tb) = (&a.trajectory, &b.trajectory);
                assert_eq!(bits(std::slice::from_ref(&ta.t)), bits(std::slice::from_ref(&tb.t)), "{what}");
                assert_eq!(bits(&ta.q), bits(&tb.q), "q: {what}");
                assert_eq!(bits(&ta.dq), bits(&tb.dq), "dq: {what}");
                assert_eq!(bits(&ta.tau), bits(&tb.tau), "tau: {what}");
                assert_eq!(bits(&ta.s), bits(&tb.s), "s: {what}");
                assert_eq!(bits(&ta.d), bits(&tb.d), "d: {what}");
                assert_eq!(a.metrics, b.metrics, "metrics: {what}");
                assert_eq!(b.joint_limit_violation, None);
            }
        }
    }
}

#[test]
fn per_joint_gains_act_on_their_own_joint_only() {
    // Raising k̄₁ of joint 2 changes joint 2's surface at once and leaves joint 1's first torque sample as it was
    // (joint 1's τ depends on joint 2 only through M, C, G, which are the same at t = 0).
    let (_, base) = pair(ControllerConfig::Foftntsm(FoftntsmParams::default()), Method::Fast, false, None);
    let mut changed = base.clone();
    let NControllerConfig::Foftntsm(p) = &mut changed.controller else { unreachable!() };
    p.kbar1[1] *= 3.0;
    let run = |sc: &NScenario| run_plant(sc, TwoLink::paper(), &TwoLink::paper(), &mut NoObserver).expect("run");
    let (a, b) = (run(&base), run(&changed));
    assert_eq!(a.trajectory.s[0][0].to_bits(), b.trajectory.s[0][0].to_bits());
    assert_ne!(a.trajectory.s[1][0], b.trajectory.s[1][0]);
    // The bound of joint 2 (T₃ uses k̄₁) shrinks, joint 1's stays; the reported bound is the larger one.
    let (ba, bb) = (a.bounds_per_joint.expect("bounds"), b.bounds_per_joint.expect("bounds"));
    assert_eq!(ba[0], bb[0]);
    assert!(bb[1].t3 < ba[1].t3);
    assert_eq!(b.metrics.fixed_time_bounds.expect("max").t3, bb[0].t3.max(bb[1].t3));
}

#[test]
fn the_first_joint_limit_violation_is_reported_with_its_time_and_joint() {
    let (_, mut sc) = pair(ControllerConfig::Foftntsm(FoftntsmParams::default()), Method::Fast, false, None);
    // q₂ starts at 0.1 and tracks 0.3 sin 0.5t: it first exceeds 0.2 near 0.5t = asin(2/3).
    sc.position_limits = vec![(-10.0, 10.0), (-0.5, 0.2)];
    let out = run_plant(&sc, TwoLink::paper(), &TwoLink::paper(), &mut NoObserver).expect("run");
    let v = out.joint_limit_violation.expect("a violation");
    assert_eq!(v.joint, 1);
    assert!(v.position > 0.2 && v.upper == 0.2, "{v:?}");
    // The grid point before it was inside.
    let k = (v.time / sc.dt).round() as usize;
    assert!(out.trajectory.q[1][k - 1] <= 0.2 && out.trajectory.q[1][k] > 0.2);
    assert!(v.time > 0.0 && v.time < 2.0, "{v:?}");
}

#[test]
fn lengths_are_checked_before_the_run() {
    let (_, mut sc) = pair(ControllerConfig::Ftsmc(FtsmcParams::default()), Method::Fast, false, None);
    sc.q0.push(0.0);
    let e = run_plant(&sc, TwoLink::paper(), &TwoLink::paper(), &mut NoObserver).expect_err("3 entries for 2 joints");
    assert!(matches!(e, NdofError::Setup(_)));
    let (_, sc) = pair(ControllerConfig::Ftsmc(FtsmcParams::default()), Method::Fast, false, None);
    // Placeholder models have no joints: run_model refuses them.
    let e = run_model(&sc, &mut NoObserver).expect_err("no joints");
    assert!(e.to_string().contains("0 joints"), "{e}");
}
