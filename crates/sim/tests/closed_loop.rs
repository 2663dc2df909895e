//! Closed-loop checks of the numerical core: energy, fast against exact operators, convergence in h, the paper's
//! Scenario 1 claims, noise, divergence, cancellation, actuator limits, model mismatch, and the closed-loop ODE of s.

use foftsim_sim::control::{ControllerConfig, FtsmcParams};
use foftsim_sim::fractional::Method;
use foftsim_sim::plant::{InertiaModel, TwoLink, TwoLinkParams};
use foftsim_sim::run::{NoObserver, NoiseConfig, Scenario, energy, rk4_step};
use foftsim_sim::signals::SumOfSinusoids;
use foftsim_sim::{Flow, Observer, SimError, run};
use nalgebra::SVector;
use proptest::prelude::*;

fn paper(steps: usize, dt: f64) -> Scenario {
    let mut sc = Scenario::paper();
    sc.dt = dt;
    sc.steps = steps;
    sc
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Energy balance of the plant alone: E(T) − E(0) = ∫ q̇ᵀ(τ + d) dt, to the integrator's accuracy.
    #[test]
    fn energy_balance_under_rk4(q1 in -2.0..2.0f64, q2 in -2.0..2.0f64, dq1 in -2.0..2.0f64, dq2 in -2.0..2.0f64,
                                u1 in -20.0..20.0f64, u2 in -20.0..20.0f64, textbook in any::<bool>()) {
        let model = if textbook { InertiaModel::Textbook } else { InertiaModel::AsPrinted };
        let arm = TwoLink::new(TwoLinkParams::default(), model);
        let dist = foftsim_sim::signals::paper_disturbance();
        let tau = SVector::<f64, 2>::new(u1, u2);
        let h = 1e-3;
        let (mut q, mut dq) = (SVector::<f64, 2>::new(q1, q2), SVector::<f64, 2>::new(dq1, dq2));
        let e0 = energy(&arm, &q, &dq);
        // Power q̇ᵀ(τ + d) integrated with Simpson's rule on the same stages.
        let mut work = 0.0;
        for n in 0..2000 {
            let t = n as f64 * h;
            let (d0, dm, d1) = (dist.value(t), dist.value(t + 0.5 * h), dist.value(t + h));
            let (qn, dqn) = rk4_step(&arm, h, q, dq, &tau, &d0, &dm, &d1);
            let mid_dq = 0.5 * (dq + dqn);
            work += h / 6.0 * (dq.dot(&(tau + d0)) + 4.0 * mid_dq.dot(&(tau + dm)) + dqn.dot(&(tau + d1)));
            q = qn;
            dq = dqn;
        }
        let e1 = energy(&arm, &q, &dq);
        let scale = 1.0 + e0.abs() + work.abs();
        prop_assert!((e1 - e0 - work).abs() < 1e-5 * scale, "ΔE = {}, work = {}", e1 - e0, work);
    }
}

/// With no torque and no disturbance the energy is conserved to RK4 accuracy, and the error shrinks like h⁴.
#[test]
fn unforced_plant_conserves_energy_with_fourth_order_drift() {
    let arm = TwoLink::paper();
    let zero = SVector::<f64, 2>::zeros();
    let drift = |h: f64| {
        let (mut q, mut dq) = (SVector::<f64, 2>::new(0.3, 0.1), SVector::<f64, 2>::new(1.0, -0.5));
        let e0 = energy(&arm, &q, &dq);
        for _ in 0..(2.0 / h).round() as usize {
            (q, dq) = rk4_step(&arm, h, q, dq, &zero, &zero, &zero, &zero);
        }
        (energy(&arm, &q, &dq) - e0).abs()
    };
    let (a, b) = (drift(0.04), drift(0.02));
    let order = (a / b).log2();
    assert!(b < 1e-5, "drift {b}");
    assert!(order > 3.5, "observed order {order} (drifts {a:e}, {b:e})");
}

/// The fast operators give the same closed loop as full-memory GL over the paper's 20 s run, sample by sample: the
/// error of every sample relative to |exact|, with a floor per column below which it counts as absolute (q: 1e-3
/// rad; τ: 1e-3 N·m; s: 1e-4, its level late in the run; s starts near 560, so a scale of the column's maximum would
/// hold late samples only to a few 1e-4 relative). Two tiers, because the paper's singular term
/// k̄₁ψ₁₁|q̄|^(ψ₁₁−1)q̄̇ has the sensitivity (1 − ψ₁₁)/|q̄| to q̄: where q̄ passes within 1e-8 rad of zero (q̄₂ = 7.7e-11
/// at step 12 894) a 1e-17 rad difference in q becomes a few 1e-10 in τ, and s follows one step later. Elsewhere τ
/// agrees to a few 1e-12; s, a small late value that still carries the start-up's large memory, to an absolute
/// few 1e-14 (2e-9 of the floor). Measured: q 2.0e-14; τ 3.6e-10 (2.9e-12 away from q̄ = 0); s 1.2e-8 (1.7e-9).
#[test]
fn fast_and_exact_closed_loops_agree() {
    // (column, every sample, samples more than 20 steps after a near-zero crossing of q̄).
    const TOLERANCES: [(&str, f64, f64); 3] = [("q", 1e-13, 1e-13), ("tau", 1e-9, 1e-11), ("s", 3e-8, 3e-9)];
    check_fast_against_exact(Scenario::paper(), &TOLERANCES);
}

/// The same over 200 000 steps (h = 0.1 ms, 20 s), with the same floors. q and τ hold 1e-9 (issue 7's bound) with
/// room to spare; s does not at the floor 1e-4: it starts 8× larger than at h = 1 ms (e(0)/h^β ≈ 4 300) and carries
/// that start-up in its memory. Measured: q 2.5e-14; τ 1.7e-11 (1.0e-12 away from q̄ = 0); s 2.5e-8 of
/// max(|s|, 1e-4). Ignored by default: the exact run is O(n²),
/// 2–7 minutes on the loaded 2-core machine (`cargo test --release -p foftsim-sim --test closed_loop -- --ignored`).
#[test]
#[ignore = "slow: a 200 000-step exact run"]
fn fast_and_exact_closed_loops_agree_over_200_000_steps() {
    const TOLERANCES: [(&str, f64, f64); 3] = [("q", 1e-13, 1e-13), ("tau", 1e-10, 1e-11), ("s", 1e-7, 1e-7)];
    check_fast_against_exact(Scenario { dt: 1e-4, steps: 200_000, ..Scenario::paper() }, &TOLERANCES);
}

fn check_fast_against_exact(fast_scenario: Scenario, tolerances: &[(&str, f64, f64)]) {
    let mut sc = fast_scenario.clone();
    let fast = run(&fast_scenario, &mut NoObserver).expect("fast run");
    sc.method = Method::Exact;
    let exact = run(&sc, &mut NoObserver).expect("exact run");
    let (tf, te) = (&fast.trajectory, &exact.trajectory);
    let n = te.t.len();
    let mut quiet = vec![true; n];
    for k in 0..n {
        if te.q_err[0][k].abs() < 1e-8 || te.q_err[1][k].abs() < 1e-8 {
            quiet[k..(k + 21).min(n)].iter_mut().for_each(|x| *x = false);
        }
    }
    assert!(quiet.iter().filter(|&&x| x).count() > 9 * n / 10, "the near-zero windows are a small part of the run");
    for &(name, all_tol, quiet_tol) in tolerances {
        let (cf, ce, floor) = match name {
            "q" => (&tf.q, &te.q, 1e-3),
            "tau" => (&tf.tau, &te.tau, 1e-3),
            _ => (&tf.s, &te.s, 1e-4),
        };
        for i in 0..2 {
            assert_eq!(cf[i].len(), n);
            let rel = |k: usize| (cf[i][k] - ce[i][k]).abs() / ce[i][k].abs().max(floor);
            let worst_all = (0..n).map(rel).fold(0.0, f64::max);
            let worst_quiet = (0..n).filter(|&k| quiet[k]).map(rel).fold(0.0, f64::max);
            eprintln!("{name}{}: worst relative difference {worst_all:.2e} (all), {worst_quiet:.2e} (quiet)", i + 1);
            assert!(worst_all <= all_tol, "{name}{}: {worst_all:e} > {all_tol:e}", i + 1);
            assert!(worst_quiet <= quiet_tol, "{name}{}: {worst_quiet:e} > {quiet_tol:e} away from q̄ = 0", i + 1);
        }
    }
}

/// q(t) and q̇(t) at t = 1, 2, 4 s for h, h/2, h/4, h/8 (h = 1 ms): the observed order of convergence from successive
/// differences, log2(|x(h) − x(h/2)| / |x(h/2) − x(h/4)|) in the max norm over those samples (no reference run
/// needed: the leading error term cancels in the differences).
fn observed_orders(controller: ControllerConfig) -> Vec<f64> {
    let at = |dt: f64| -> Vec<f64> {
        let mut sc = paper((4.0 / dt).round() as usize, dt);
        sc.controller = controller.clone();
        let tr = run(&sc, &mut NoObserver).expect("run").trajectory;
        [1.0, 2.0, 4.0]
            .iter()
            .flat_map(|t| {
                let k = (t / dt).round() as usize;
                [tr.q[0][k], tr.q[1][k], tr.dq[0][k], tr.dq[1][k]]
            })
            .collect()
    };
    let runs: Vec<Vec<f64>> = [1e-3, 5e-4, 2.5e-4, 1.25e-4].into_iter().map(at).collect();
    let diff = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let d: Vec<f64> = runs.windows(2).map(|w| diff(&w[0], &w[1])).collect();
    assert!(d[0] < 2e-6, "q, q̇ at h = 1 ms and 0.5 ms differ by {:e}", d[0]);
    d.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

/// Expected order 1: the torque is held over each step (zero-order hold, an O(h) error against the continuous
/// loop) and Grünwald–Letnikov is first order for smooth signals; RK4's O(h⁴) is negligible beside both. That holds
/// when the fractional signals are smooth from t = 0, i.e. with `fractional_definition: "caputo"` (measured 0.86,
/// 0.94). With the paper's Riemann–Liouville s the order is lower and falls as h shrinks (0.35, 0.33 at these
/// step sizes, measured 0.92 from 2 ms to 1 ms and 0.17 from 0.25 ms down): s(t) ~ e(0)t^(−β) near 0, so the reaching
/// integral I^β(K₁⌈s⌋^ω₁ + K₂⌈s⌋^ω₂) integrates t^(−βω₁) and t^(−βω₂), whose GL quadrature errors near t = 0 are
/// O(h^(1−βω₁)) = O(h^0.19) and O(h^(1−βω₂)) = O(h^0.09): the asymptotic order is 1 − βω₂ ≈ 0.09.
#[test]
fn closed_loop_converges_in_the_step_size_with_the_expected_order() {
    use foftsim_sim::control::{Definition, FoftntsmParams};
    let caputo = observed_orders(ControllerConfig::Foftntsm(FoftntsmParams {
        definition: Definition::Caputo,
        ..FoftntsmParams::default()
    }));
    eprintln!("observed order, Caputo: {caputo:.3?}");
    for o in &caputo {
        assert!((0.8..1.2).contains(o), "Caputo closed loop: observed order {o}, expected 1 (ZOH, first-order GL)");
    }
    let rl = observed_orders(ControllerConfig::Foftntsm(FoftntsmParams::default()));
    eprintln!("observed order, Riemann–Liouville: {rl:.3?}");
    let p = FoftntsmParams::default();
    let asymptotic = 1.0 - p.beta * p.omega2;
    for o in &rl {
        // Still converging, but clearly below first order and above the asymptotic one.
        assert!(*o > asymptotic && *o < 0.6, "RL closed loop: observed order {o}, expected in ({asymptotic:.2}, 0.6)");
    }
}

fn round_sig(x: f64, digits: usize) -> f64 {
    format!("{:.*e}", digits - 1, x).parse().expect("a number")
}

/// Scenario 1, and README's sentence about it: "Without noise FoFtNTSM converges about twice as fast as FTSMC with a
/// lower IAE and a torque free of chattering (HF rms 0.002 vs 26 N·m) […]; its steady-state error is larger (7e-5 vs
/// 3e-6 rad) […]; the measured settling is 0.25 s", each at the precision it is printed (the figures are joint 1's;
/// every metric of both runs is also pinned at 3 digits by `tests/examples.rs`). Settling stays within the
/// fixed-time bound; FTSMC has none.
#[test]
fn scenario_one_reproduces_the_published_comparison() {
    let fo = run(&Scenario::paper(), &mut NoObserver).expect("foftntsm");
    let mut sc = Scenario::paper();
    sc.controller = ControllerConfig::Ftsmc(FtsmcParams::default());
    let ft = run(&sc, &mut NoObserver).expect("ftsmc");
    let (fm, tm) = (&fo.metrics, &ft.metrics);
    let bounds = fm.fixed_time_bounds.expect("bounds");
    assert!(tm.fixed_time_bounds.is_none());
    for i in 0..2 {
        let ts_fo = fm.settling_time[i].expect("FoFtNTSM settles");
        let ts_ft = tm.settling_time[i].expect("FTSMC settles");
        assert!(ts_fo < bounds.total(), "settling {ts_fo} beyond the bound {}", bounds.total());
        // "about twice as fast": the ratio is 2 at one significant digit.
        let ratio = ts_ft / ts_fo;
        assert_eq!(round_sig(ratio, 1), 2.0, "joint {}: FTSMC settles {ratio:.2}× later", i + 1);
        assert!(fm.iae[i] < tm.iae[i], "joint {}: IAE {} against {}", i + 1, fm.iae[i], tm.iae[i]);
        // "free of chattering": the HF ratio is about 10⁴ (10^3.5 to 10^4.5).
        let (hf_fo, hf_ft) = (fm.control_hf_rms[i].expect("hf"), tm.control_hf_rms[i].expect("hf"));
        let decades = (hf_ft / hf_fo).log10();
        assert!((3.5..4.5).contains(&decades), "joint {}: HF rms {hf_ft} against {hf_fo}", i + 1);
        // Steady state larger with FoFtNTSM.
        let (e_fo, e_ft) =
            (fm.rms_error_after_transient[i].expect("rms"), tm.rms_error_after_transient[i].expect("rms"));
        assert!(e_fo > 10.0 * e_ft, "joint {}: {e_fo} against {e_ft}", i + 1);
    }
    assert_eq!(round_sig(fm.control_hf_rms[0].expect("hf"), 1), 0.002);
    assert_eq!(round_sig(tm.control_hf_rms[0].expect("hf"), 2), 26.0);
    assert_eq!(round_sig(fm.rms_error_after_transient[0].expect("rms"), 1), 7e-5);
    assert_eq!(round_sig(tm.rms_error_after_transient[0].expect("rms"), 1), 3e-6);
    assert_eq!(round_sig(fm.settling_time[0].expect("settles"), 2), 0.25);
}

/// README on Scenario 2: "FoFtNTSM's torque is as noisy as FTSMC's (HF rms 33 vs 26 N·m)" (joint 1; Scenario 2's
/// noise: std 1e-3 rad and 1e-2 rad/s, seed 1 as in `examples/`).
#[test]
fn scenario_two_noise_makes_both_torques_chatter() {
    let noisy = |controller| {
        let mut sc = Scenario::paper();
        sc.controller = controller;
        sc.noise = Some(NoiseConfig { seed: 1, position_std: [1e-3; 2], velocity_std: [1e-2; 2] });
        run(&sc, &mut NoObserver).expect("run").metrics
    };
    let fo = noisy(ControllerConfig::Foftntsm(foftsim_sim::control::FoftntsmParams::default()));
    let ft = noisy(ControllerConfig::Ftsmc(FtsmcParams::default()));
    let hf = |m: &foftsim_sim::metrics::Metrics, i: usize| m.control_hf_rms[i].expect("hf");
    assert_eq!(round_sig(hf(&fo, 0), 2), 33.0);
    assert_eq!(round_sig(hf(&ft, 0), 2), 26.0);
    for i in 0..2 {
        let r = hf(&fo, i) / hf(&ft, i);
        assert!((1.0..2.0).contains(&r), "joint {}: FoFtNTSM's HF rms is {r:.2}× FTSMC's", i + 1);
    }
}

/// The default ζ = 1.3 is documented as just above sup‖M⁻¹(q)d(t)‖ for the paper's plant and disturbance
/// (Assumption 1). M depends on q₂ only, and d has the common period 2π.
#[test]
fn default_zeta_bounds_the_lumped_disturbance() {
    use foftsim_sim::control::FoftntsmParams;
    use foftsim_sim::plant::Plant;
    let arm = TwoLink::paper();
    let dist = foftsim_sim::signals::paper_disturbance();
    let mut sup = 0.0f64;
    for a in 0..=720 {
        let q = SVector::<f64, 2>::new(0.0, std::f64::consts::TAU * f64::from(a) / 720.0);
        let chol = arm.terms(&q, &SVector::zeros()).0.cholesky().expect("M is positive definite");
        for k in 0..=4000 {
            let d = dist.value(std::f64::consts::TAU * f64::from(k) / 4000.0);
            sup = sup.max(chol.solve(&d).norm());
        }
    }
    let zeta = FoftntsmParams::default().zeta;
    eprintln!("sup ‖M⁻¹d‖ = {sup:.4}, ζ = {zeta}");
    assert!(sup < zeta && sup > 0.95 * zeta, "sup ‖M⁻¹d‖ = {sup}, ζ = {zeta}");
}

/// Measurement noise: a seed reproduces a run bit for bit; another seed changes it.
#[test]
fn noise_is_reproducible_from_its_seed() {
    let noisy = |seed| {
        let mut sc = paper(2000, 1e-3);
        sc.noise = Some(NoiseConfig { seed, position_std: [1e-3; 2], velocity_std: [1e-2; 2] });
        run(&sc, &mut NoObserver).expect("run").trajectory
    };
    let (a, b, c) = (noisy(5), noisy(5), noisy(6));
    assert_eq!(a, b);
    assert_ne!(a.tau, c.tau);
    assert_ne!(a.q, paper_run_q(2000));
}

fn paper_run_q(steps: usize) -> [Vec<f64>; 2] {
    run(&paper(steps, 1e-3), &mut NoObserver).expect("run").trajectory.q
}

/// A diverging run ends with an error naming the time, not a panic: FTSMC with b = 1e-6 (its (bγ₂)⁻¹ term is
/// enormous) blows the plant state up within three steps of h = 10 ms, and the error names the end of the step
/// whose RK4 result was non-finite (t = 0.03 s), on the grid.
#[test]
fn divergence_is_an_error_with_its_time() {
    let mut sc = paper(10_000, 1e-2);
    sc.controller = ControllerConfig::Ftsmc(FtsmcParams { b: 1e-6, ..FtsmcParams::default() });
    match run(&sc, &mut NoObserver) {
        Err(e @ SimError::NonFinite { time, quantity }) => {
            assert_eq!(quantity, "plant state");
            assert!((time - 0.03).abs() < 1e-12, "{time}");
            assert_eq!(e.time(), time);
            assert_eq!(e.to_string(), format!("plant state became non-finite at t = {time} s"));
        }
        other => panic!("expected a non-finite error, got {:?}", other.map(|o| o.metrics)),
    }
    // One step shorter, the same run ends before the blow-up: the time is where it happens, not the horizon.
    let mut short = sc.clone();
    short.steps = 2;
    assert!(run(&short, &mut NoObserver).is_ok());
}

/// The observer is called while running and can stop the run.
#[test]
fn observer_sees_progress_and_can_cancel() {
    struct Stopper(Vec<f64>);
    impl Observer for Stopper {
        fn progress(&mut self, fraction: f64, _t: f64) -> Flow {
            self.0.push(fraction);
            if fraction > 0.2 { Flow::Stop } else { Flow::Continue }
        }
    }
    let mut sc = paper(200_000, 1e-4);
    sc.method = Method::Exact; // slow enough to be observed many times
    sc.steps = 60_000;
    let mut obs = Stopper(Vec::new());
    let time = match run(&sc, &mut obs) {
        Err(SimError::Cancelled { time }) => time,
        other => panic!("expected cancellation, got {:?}", other.map(|o| o.metrics)),
    };
    let f = &obs.0;
    assert!(f.len() >= 2 && f.windows(2).all(|w| w[1] >= w[0]), "{f:?}");
    // It stopped at the first report past 20 %, at that report's time (fraction × steps × h), and was not called
    // again; the step before was still at or below 20 %.
    let (last, before) = (f[f.len() - 1], f[f.len() - 2]);
    assert!(before <= 0.2 && last > 0.2, "stopped after reports {before} and {last}");
    let horizon = sc.steps as f64 * sc.dt;
    assert!((time - last * horizon).abs() < 1e-9, "stopped at {time}, the last report was at {}", last * horizon);
    // Reports come every few milliseconds of wall time (a step here is a few µs), so the stop is close to 20 %.
    assert!(time > 0.2 * horizon && time < 0.3 * horizon, "stopped at {time} of {horizon}");
}

/// Thinning the trajectory output leaves the metrics alone: they are computed on every grid point either way.
#[test]
fn output_thinning_does_not_change_the_metrics() {
    let full = run(&paper(3000, 1e-3), &mut NoObserver).expect("run");
    let mut sc = paper(3000, 1e-3);
    sc.output_every = 7;
    let thin = run(&sc, &mut NoObserver).expect("run");
    assert_eq!(thin.metrics, full.metrics);
    assert_eq!(thin.trajectory.t.len(), 3000 / 7 + 1);
    assert_eq!(thin.trajectory.tau[1][100], full.trajectory.tau[1][700]);
}

/// Torque limits clip the applied torque.
#[test]
fn torque_limit_is_respected() {
    let mut sc = paper(3000, 1e-3);
    sc.torque_limit = Some([40.0, 25.0]);
    let out = run(&sc, &mut NoObserver).expect("run");
    assert!(out.metrics.max_abs_torque[0] <= 40.0 && out.metrics.max_abs_torque[0] > 39.0);
    assert!(out.metrics.max_abs_torque[1] <= 25.0);
}

/// The first FoFtNTSM torque written out from Eq. 13 for a plant's M, C q̇, G at the paper's initial state (q̈_d(0)
/// = 0): τ = C q̇ + G − M v with v = ζ + k̄₁ψ₁₁|q̄|^(ψ₁₁−1)q̄̇ + k̄₂ψ₂₂|q̄|^(ψ₂₂−1)q̄̇ + k₁⌈e⌋^ψ₁ + k₂⌈e⌋^ψ₂ +
/// h^β(K₁⌈s₀⌋^ω₁ + K₂⌈s₀⌋^ω₂) (the first GL weight is 1), s₀ the run's own first s.
fn first_torque_by_hand(plant: &TwoLink, s0: [f64; 2], h: f64) -> SVector<f64, 2> {
    use foftsim_sim::control::{FoftntsmParams, sig};
    use foftsim_sim::plant::Plant;
    let p = FoftntsmParams::default();
    let (q, dq) = (SVector::<f64, 2>::new(0.3, 0.1), SVector::<f64, 2>::zeros());
    // q_d(0) = (0.2, 0), q̇_d(0) = (0.3, 0.15).
    let (qb, dqb) = ([0.1, 0.1], [-0.3, -0.15]);
    let (m, cq, g) = plant.terms(&q, &dq);
    let v = SVector::<f64, 2>::from_fn(|i, _| {
        let e = dqb[i] + p.kbar1 * sig(qb[i], p.psi11) + p.kbar2 * sig(qb[i], p.psi22);
        p.zeta
            + p.kbar1 * p.psi11 * qb[i].abs().powf(p.psi11 - 1.0) * dqb[i]
            + p.kbar2 * p.psi22 * qb[i].abs().powf(p.psi22 - 1.0) * dqb[i]
            + p.k1 * sig(e, p.psi1)
            + p.k2 * sig(e, p.psi2)
            + h.powf(p.beta) * (p.big_k1 * sig(s0[i], p.omega1) + p.big_k2 * sig(s0[i], p.omega2))
    });
    cq + g - m * v
}

/// Model uncertainty: a heavier true plant changes the run, and the controller computes with the nominal plant:
/// its first torque is Eq. 13 evaluated with the nominal M, C, G (to 1e-12), not with the true plant's, which
/// would differ by tens of N·m.
#[test]
fn plant_mismatch_changes_the_run() {
    let mut sc = paper(3000, 1e-3);
    sc.actual = TwoLink::new(TwoLinkParams { m2: 1.5, ..TwoLinkParams::default() }, InertiaModel::AsPrinted);
    let out = run(&sc, &mut NoObserver).expect("run").trajectory;
    assert_ne!(out.q, paper_run_q(3000));
    let tau0 = SVector::<f64, 2>::new(out.tau[0][0], out.tau[1][0]);
    let s0 = [out.s[0][0], out.s[1][0]];
    let nominal = first_torque_by_hand(&sc.nominal, s0, sc.dt);
    let actual = first_torque_by_hand(&sc.actual, s0, sc.dt);
    eprintln!("first torque {tau0:?}; by hand with the nominal plant {nominal:?}, with the true plant {actual:?}");
    assert!((tau0 - nominal).norm() < 1e-12 * nominal.norm(), "{tau0:?} against {nominal:?}");
    assert!((tau0 - actual).norm() > 10.0, "the true plant's torque would be {actual:?}");
    // README: "the large first torque (≈ 650 N·m on joint 1) […] is M(q)·k₁⌈e(0)⌋^ψ₁".
    assert_eq!(round_sig(-tau0[0], 2), 650.0);
    sc.disturbance = SumOfSinusoids::zero();
    assert!(run(&sc, &mut NoObserver).is_ok());
}

/// An analytic check of the whole FoFtNTSM loop. With d = 0, ζ = 0 and the nominal plant, substituting Eq. 13 into
/// the RL surface gives exactly ṡ = −K₁⌈s⌋^ω₁ − K₂⌈s⌋^ω₂ + e(0) t^(−1−β)/Γ(−β): the paper's Eq. 16 plus the
/// initial-value term that its step from (10) to (11) drops (d/dt D^β e = D^β ė + e(0)t^(−1−β)/Γ(−β) for RL).
/// The simulated s must follow that scalar ODE from t = 1 s on, with an error that shrinks with h.
#[test]
fn sliding_variable_follows_the_closed_loop_ode() {
    use foftsim_sim::control::{FoftntsmParams, sig};
    let p = FoftntsmParams { zeta: 0.0, ..FoftntsmParams::default() };
    let error_at = |dt: f64| -> f64 {
        let mut sc = paper((6.0 / dt).round() as usize, dt);
        sc.disturbance = SumOfSinusoids::zero();
        sc.controller = ControllerConfig::Foftntsm(p.clone());
        let out = run(&sc, &mut NoObserver).expect("run");
        let mut worst = 0.0f64;
        for j in 0..2 {
            // e(0) from q̄(0) = q(0) − q_d(0) and q̄̇(0) = −q̇_d(0).
            let qb = [0.1, 0.1][j];
            let dqb = [-0.3, -0.15][j];
            let e0 = dqb + p.kbar1 * sig(qb, p.psi11) + p.kbar2 * sig(qb, p.psi22);
            let g = libm::tgamma(-p.beta);
            let f = |t: f64, s: f64| {
                -p.big_k1 * sig(s, p.omega1) - p.big_k2 * sig(s, p.omega2) + e0 * t.powf(-1.0 - p.beta) / g
            };
            let i0 = (1.0 / dt).round() as usize;
            let mut s = out.trajectory.s[j][i0];
            let sub = 1e-4;
            let mut t = 1.0;
            for k in 1..=5 {
                while t < k as f64 + 1.0 - 1e-12 {
                    let a = f(t, s);
                    let b = f(t + sub / 2.0, s + sub / 2.0 * a);
                    let c = f(t + sub / 2.0, s + sub / 2.0 * b);
                    let d = f(t + sub, s + sub * c);
                    s += sub / 6.0 * (a + 2.0 * b + 2.0 * c + d);
                    t += sub;
                }
                let idx = ((k as f64 + 1.0) / dt).round() as usize;
                worst = worst.max((out.trajectory.s[j][idx] - s).abs() / s.abs());
            }
        }
        worst
    };
    let (e1, e2) = (error_at(1e-3), error_at(5e-4));
    eprintln!("relative deviation of s from the closed-loop ODE: {e1:.3e} (h = 1e-3), {e2:.3e} (h = 5e-4)");
    // README: "s follows this ODE to 0.43 % at h = 1 ms and 0.22 % at h = 0.5 ms".
    assert_eq!(round_sig(100.0 * e1, 2), 0.43, "relative deviation from the ODE at h = 1e-3: {e1}");
    assert_eq!(round_sig(100.0 * e2, 2), 0.22, "relative deviation from the ODE at h = 5e-4: {e2}");
}
