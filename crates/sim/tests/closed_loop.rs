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
    let fast = run(&Scenario::paper(), &mut NoObserver).expect("fast run");
    let mut sc = Scenario::paper();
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
    for (name, all_tol, quiet_tol) in TOLERANCES {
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

/// The closed loop converges as h shrinks: q at fixed times changes by O(h) (first-order GL dominates).
#[test]
fn closed_loop_converges_in_the_step_size() {
    let at = |dt: f64| -> Vec<f64> {
        let steps = (4.0 / dt).round() as usize;
        let out = run(&paper(steps, dt), &mut NoObserver).expect("run");
        [1.0, 2.0, 4.0]
            .iter()
            .flat_map(|t| {
                let k = (t / dt).round() as usize;
                [out.trajectory.q[0][k], out.trajectory.q[1][k]]
            })
            .collect()
    };
    let fine = at(1.25e-4);
    let err = |dt: f64| at(dt).iter().zip(&fine).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let (e1, e2) = (err(1e-3), err(5e-4));
    assert!(e1 < 1e-5, "q(h = 1e-3) differs from the fine run by {e1}");
    assert!(e2 < e1, "no convergence: {e1} then {e2}");
}

/// Scenario 1: both controllers track, FoFtNTSM settles within the paper's bounds and its torque is smoother.
#[test]
fn scenario_one_reproduces_the_papers_qualitative_claims() {
    let fo = run(&Scenario::paper(), &mut NoObserver).expect("foftntsm");
    let mut sc = Scenario::paper();
    sc.controller = ControllerConfig::Ftsmc(FtsmcParams::default());
    let ft = run(&sc, &mut NoObserver).expect("ftsmc");
    let bounds = fo.metrics.fixed_time_bounds.expect("bounds");
    for i in 0..2 {
        let ts = fo.metrics.settling_time[i].expect("FoFtNTSM settles");
        assert!(ts < bounds.total(), "settling {ts} beyond the bound {}", bounds.total());
        assert!(ts < 2.0, "joint {i} settles late: {ts}");
        assert!(fo.metrics.max_abs_error_after_transient[i].is_some_and(|e| e < 1e-3));
        assert!(ft.metrics.max_abs_error_after_transient[i].is_some_and(|e| e < 1e-3));
        // Chattering index: FTSMC's sign() term switches every step.
        let (hf_ft, hf_fo) =
            (ft.metrics.control_hf_rms[i].unwrap_or(0.0), fo.metrics.control_hf_rms[i].unwrap_or(f64::MAX));
        assert!(hf_ft > 100.0 * hf_fo, "{hf_ft} vs {hf_fo}");
    }
    assert!(ft.metrics.fixed_time_bounds.is_none());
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

/// A diverging run ends with an error naming the time, not a panic.
#[test]
fn divergence_is_an_error_with_its_time() {
    let mut sc = paper(10_000, 1e-2);
    sc.controller = ControllerConfig::Ftsmc(FtsmcParams { b: 1e-6, ..FtsmcParams::default() });
    match run(&sc, &mut NoObserver) {
        Err(SimError::NonFinite { time, .. }) => assert!(time > 0.0 && time <= 100.0, "{time}"),
        other => panic!("expected a non-finite error, got {:?}", other.map(|o| o.metrics)),
    }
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
    match run(&sc, &mut obs) {
        Err(SimError::Cancelled { time }) => assert!(time > 0.0 && time < 6.0),
        other => panic!("expected cancellation, got {:?}", other.map(|o| o.metrics)),
    }
    assert!(obs.0.len() >= 2 && obs.0.windows(2).all(|w| w[1] >= w[0]));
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

/// Model uncertainty: a heavier true plant changes the run; the nominal one is what the controller uses.
#[test]
fn plant_mismatch_changes_the_run() {
    let mut sc = paper(3000, 1e-3);
    sc.actual = TwoLink::new(TwoLinkParams { m2: 1.5, ..TwoLinkParams::default() }, InertiaModel::AsPrinted);
    let mismatched = run(&sc, &mut NoObserver).expect("run").trajectory.q;
    assert_ne!(mismatched, paper_run_q(3000));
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
    assert!(e1 < 5e-3, "relative deviation from the ODE at h = 1e-3: {e1}");
    assert!(e2 < 0.7 * e1, "no convergence in h: {e1} then {e2}");
}
