//! Closed-loop and end-to-end checks of the numerical core, the spec and the `simulate` command.

use foftsim::runner::run_spec;
use foftsim::sim::control::{ControllerConfig, FtsmcParams};
use foftsim::sim::fractional::Method;
use foftsim::sim::plant::{InertiaModel, TwoLink, TwoLinkParams};
use foftsim::sim::run::{NoObserver, NoiseConfig, Scenario, energy, rk4_step};
use foftsim::sim::signals::SumOfSinusoids;
use foftsim::sim::{Flow, Observer, SimError, run};
use foftsim::spec::{self, ExperimentSpec, Limits};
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
        let dist = foftsim::sim::signals::paper_disturbance();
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

/// The fast operators give the same closed loop as full-memory GL over the paper's 20 s run.
#[test]
fn fast_and_exact_closed_loops_agree() {
    let fast = run(&Scenario::paper(), &mut NoObserver).expect("fast run");
    let mut sc = Scenario::paper();
    sc.method = Method::Exact;
    let exact = run(&sc, &mut NoObserver).expect("exact run");
    for i in 0..2 {
        for (col_f, col_e, name) in [
            (&fast.trajectory.q[i], &exact.trajectory.q[i], "q"),
            (&fast.trajectory.tau[i], &exact.trajectory.tau[i], "tau"),
            (&fast.trajectory.s[i], &exact.trajectory.s[i], "s"),
        ] {
            let scale = col_e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let worst = col_f.iter().zip(col_e).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(worst <= 1e-9 * scale, "{name}{i}: worst {worst:e}, scale {scale}");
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
    use foftsim::sim::control::FoftntsmParams;
    use foftsim::sim::plant::Plant;
    let arm = TwoLink::paper();
    let dist = foftsim::sim::signals::paper_disturbance();
    let mut sup = 0.0f64;
    for a in 0..=720 {
        let q = SVector::<f64, 2>::new(0.0, std::f64::consts::TAU * f64::from(a) / 720.0);
        let chol = arm.mass(&q).cholesky().expect("M is positive definite");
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

// ---------------------------------------------------------------------------------------------------------------
// The spec.

#[test]
fn empty_spec_is_the_papers_scenario_one() {
    let s = spec::parse_json("{}").expect("parse");
    assert_eq!(s, ExperimentSpec::default());
    let sc = s.to_scenario(&Limits::default()).expect("valid");
    assert_eq!(sc, Scenario::paper());
    // The normalised spec names every default.
    let v = serde_json::to_value(&s).expect("json");
    assert_eq!(v["controller"]["type"], "foftntsm");
    assert_eq!(v["controller"]["k1"], 28.0);
    assert_eq!(v["controller"]["beta"], 0.9);
    assert_eq!(v["solver"]["dt"], 1e-3);
    assert_eq!(v["initial_state"]["q"], serde_json::json!([0.3, 0.1]));
    assert_eq!(v["reference"]["type"], "paper");
    // The normalised spec parses back to itself.
    assert_eq!(spec::parse_json(&v.to_string()).expect("round trip"), s);
}

#[test]
fn unknown_fields_are_rejected_with_their_pointer() {
    let e = spec::parse_json(r#"{"controller": {"type": "foftntsm", "k9": 1}}"#).expect_err("unknown field");
    assert_eq!(e.pointer, "/controller/k9");
    assert!(e.message.contains("k9"), "{}", e.message);
    let e = spec::parse_json(r#"{"solver": {"dt": "fast"}}"#).expect_err("wrong type");
    assert_eq!(e.pointer, "/solver/dt");
    // Inside the internally tagged controller, the pointer still names the field.
    let e = spec::parse_json(r#"{"controller": {"type": "foftntsm", "beta": "x"}}"#).expect_err("wrong type");
    assert_eq!(e.pointer, "/controller/beta", "{}", e.message);
    let e =
        spec::parse_json(r#"{"controller": {"type": "ftsmc", "k1": 3}}"#).expect_err("gain of the other controller");
    assert_eq!(e.pointer, "/controller/k1", "{}", e.message);
    assert!(e.message.contains("k1"), "{}", e.message);
    let e = spec::parse_json(r#"{"reference": {"type": "sinusoids", "joints": [[{"amplitude": "big"}], []]}}"#)
        .expect_err("wrong type in a sinusoid");
    assert_eq!(e.pointer, "/reference/joints/0/0/amplitude", "{}", e.message);
    let e = spec::parse_json(r#"{"controller": {"type": "pid"}}"#).expect_err("unknown controller");
    assert_eq!(e.pointer, "/controller/type");
    assert!(e.message.contains("foftntsm"), "{}", e.message);
    let e = spec::parse_json(r#"{"bogus": 1}"#).expect_err("unknown top-level field");
    assert!(e.message.contains("bogus"));
}

#[test]
fn validation_reports_every_problem_with_pointer_and_range() {
    let s = spec::parse_json(
        r#"{"controller": {"type": "foftntsm", "beta": 1.5, "k1": -1, "psi2": 0.5},
            "solver": {"dt": 0.5}, "initial_state": {"q": [0.1]}, "noise": {"position_std": [-1, 0]}}"#,
    )
    .expect("parse");
    let errors = s.validate(&Limits::default()).expect_err("invalid");
    let pointers: Vec<&str> = errors.iter().map(|e| e.pointer.as_str()).collect();
    for p in [
        "/controller/beta",
        "/controller/k1",
        "/controller/psi2",
        "/solver/dt",
        "/initial_state/q",
        "/noise/position_std/0",
    ] {
        assert!(pointers.contains(&p), "missing {p} in {pointers:?}");
    }
    let beta = errors.iter().find(|e| e.pointer == "/controller/beta").expect("beta");
    assert!(beta.message.contains("(0, 1)"), "{}", beta.message);
}

#[test]
fn omega2_beta_and_limits_are_enforced() {
    let s = spec::parse_json(r#"{"controller": {"type": "foftntsm", "omega2": 1.2}}"#).expect("parse");
    let errors = s.validate(&Limits::default()).expect_err("omega2·beta ≥ 1");
    assert_eq!(errors[0].pointer, "/controller/omega2");
    let s =
        spec::parse_json(r#"{"solver": {"dt": 1e-5, "duration": 100, "fractional_method": "exact"}}"#).expect("parse");
    let errors = s.validate(&Limits::default()).expect_err("too many steps");
    let pointers: Vec<&str> = errors.iter().map(|e| e.pointer.as_str()).collect();
    assert!(pointers.contains(&"/solver/fractional_method"), "{pointers:?}");
    let s = spec::parse_json(r#"{"plant": {"actual": {"m2": 2}, "actual_scale": {"m2": 1.1}}}"#).expect("parse");
    assert_eq!(s.validate(&Limits::default()).expect_err("both")[0].pointer, "/plant/actual/m2");
}

#[test]
fn run_spec_returns_wire_metrics_and_columns() {
    let s =
        spec::parse_json(r#"{"solver": {"duration": 1}, "output": {"every": 10}, "controller": {"type": "ftsmc"}}"#)
            .expect("parse");
    let out = run_spec(&s, &Limits::default(), &mut NoObserver).expect("run");
    assert_eq!(out.columns.len(), 15);
    assert_eq!(out.columns[0].0, "t");
    assert_eq!(out.columns[14].0, "d2");
    assert_eq!(out.columns[0].1.len(), 101);
    assert_eq!(out.metrics.steps, 1000);
    assert!(out.metrics.fixed_time_bounds.is_none());
}

// ---------------------------------------------------------------------------------------------------------------
// The simulate command.

fn simulate(stdin: &str, extra: &[&str]) -> std::process::Output {
    use std::io::Write;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
        .arg("simulate")
        .args(extra)
        .arg("-")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn foftsim");
    child.stdin.take().expect("stdin").write_all(stdin.as_bytes()).expect("write");
    child.wait_with_output().expect("wait")
}

#[test]
fn simulate_prints_spec_metrics_and_trajectory() {
    let out = simulate(r#"{"solver": {"duration": 0.5}}"#, &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["spec"]["solver"]["duration"], 0.5);
    assert_eq!(v["spec"]["controller"]["k1"], 28.0);
    assert_eq!(v["metrics"]["steps"], 500);
    assert_eq!(v["trajectory"]["t"].as_array().map(Vec::len), Some(501));
    assert_eq!(v["trajectory"]["q"].as_array().map(Vec::len), Some(2));
    assert!(v["metrics"]["fixed_time_bounds"]["t1"].as_f64().is_some_and(|t| t > 0.0));
}

#[test]
fn simulate_csv_has_a_header_row() {
    let out = simulate(r#"{"solver": {"duration": 0.01}}"#, &["--format", "csv"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("utf8");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,q1,q2,dq1,dq2,q_d1,q_d2,q_err1,q_err2,tau1,tau2,s1,s2,d1,d2"));
    let first: Vec<f64> = lines.next().expect("row").split(',').map(|x| x.parse().expect("number")).collect();
    assert_eq!(first[..3], [0.0, 0.3, 0.1]);
    assert_eq!(text.lines().count(), 12);
}

#[test]
fn simulate_rejects_a_bad_spec_on_stderr() {
    let out = simulate(r#"{"controller": {"type": "foftntsm", "beta": 2, "k2": 0}}"#, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/controller/beta") && err.contains("/controller/k2"), "{err}");
    assert!(out.stdout.is_empty());
}

// ---------------------------------------------------------------------------------------------------------------
// Architecture.

/// `src/sim` stays free of HTTP, database, async and JSON code.
#[test]
fn sim_has_no_io_dependencies() {
    let forbidden =
        ["axum", "sqlx", "tokio", "utoipa", "serde_json", "serde", "reqwest", "hyper", "std::fs", "std::net"];
    let mut stack = vec![std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/src/sim"))];
    let mut checked = 0;
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("read src/sim") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("read");
            for word in forbidden {
                let hit = text.lines().any(|l| {
                    let l = l.trim_start();
                    !l.starts_with("//") && (l.contains(&format!("{word}::")) || l.contains(&format!("use {word}")))
                });
                assert!(!hit, "{} uses `{word}`", path.display());
            }
            checked += 1;
        }
    }
    assert!(checked >= 8, "only {checked} files checked");
}

/// An analytic check of the whole FoFtNTSM loop. With d = 0, ζ = 0 and the nominal plant, substituting Eq. 13 into
/// the RL surface gives exactly ṡ = −K₁⌈s⌋^ω₁ − K₂⌈s⌋^ω₂ + e(0) t^(−1−β)/Γ(−β): the paper's Eq. 16 plus the
/// initial-value term that its step from (10) to (11) drops (d/dt D^β e = D^β ė + e(0)t^(−1−β)/Γ(−β) for RL).
/// The simulated s must follow that scalar ODE from t = 1 s on, with an error that shrinks with h.
#[test]
fn sliding_variable_follows_the_closed_loop_ode() {
    use foftsim::sim::control::{FoftntsmParams, sig};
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
