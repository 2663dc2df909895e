//! The spec options README describes where the paper is silent, each run through the published spec and
//! asserted at README's precision: `robust_term: "sign"`, `singular_term: "step_averaged"`,
//! `fractional_definition: "caputo"`, `plant.inertia_model: "textbook"`.

use foftsim::runner::{RunOutcome, run_spec};
use foftsim::sim::run::NoObserver;
use foftsim::spec::{Limits, parse_checked};
use serde_json::{Value, json};

fn run(spec: Value) -> RunOutcome {
    let limits = Limits::default();
    let spec = parse_checked(spec.to_string().as_bytes(), &limits).expect("a valid spec");
    run_spec(&spec, &limits, &mut NoObserver).expect("the run succeeds")
}

fn foftntsm(options: Value) -> RunOutcome {
    let mut controller = json!({"type": "foftntsm"});
    controller.as_object_mut().expect("object").extend(options.as_object().expect("object").clone());
    run(json!({ "controller": controller }))
}

fn column<'a>(out: &'a RunOutcome, name: &str) -> &'a [f64] {
    &out.columns.iter().find(|(n, _)| n == name).expect("column").1
}

fn round_sig(x: f64, digits: usize) -> f64 {
    format!("{:.*e}", digits - 1, x).parse().expect("a number")
}

const NOISE: &str = r#"{"position_std": [0.001, 0.001], "velocity_std": [0.01, 0.01], "seed": 1}"#;

fn noise() -> Value {
    serde_json::from_str(NOISE).expect("JSON")
}

fn first(out: &RunOutcome, name: &str) -> f64 {
    column(out, name)[0]
}

/// README: "`robust_term: "sign"` gives 5e-5 rad at the price of chattering" (the steady-state RMS error of joint 1,
/// t ≥ 5 s, against 7e-5 rad with the printed constant term).
#[test]
fn sign_robust_term_lowers_the_steady_state_error_and_chatters() {
    let constant = foftntsm(json!({}));
    let sign = foftntsm(json!({"robust_term": "sign"}));
    let rms = |o: &RunOutcome, i: usize| o.metrics.rms_error_after_transient[i].expect("rms");
    let hf = |o: &RunOutcome, i: usize| o.metrics.control_hf_rms[i].expect("hf");
    assert_eq!(round_sig(rms(&constant, 0), 1), 7e-5);
    assert_eq!(round_sig(rms(&sign, 0), 1), 5e-5);
    for i in 0..2 {
        assert!(rms(&sign, i) < rms(&constant, i), "joint {}: {} against {}", i + 1, rms(&sign, i), rms(&constant, i));
        assert!(
            hf(&sign, i) > 1000.0 * hf(&constant, i),
            "joint {}: HF rms {} against {}",
            i + 1,
            hf(&sign, i),
            hf(&constant, i)
        );
    }
}

/// README: `singular_term: "step_averaged"` is "(⌈q̄ₙ⌋^ψ₁₁ − ⌈q̄ₙ₋₁⌋^ψ₁₁)/h; bounded, but it differentiates
/// measurement noise". It is the paper's term at the first step (there is no previous sample), a different run
/// afterwards, and with Scenario 2's noise its torque is about ten times as noisy as with the paper's term
/// (measured HF rms 415 against 33 N·m on joint 1).
#[test]
fn step_averaged_singular_term_differentiates_noise() {
    let paper = foftntsm(json!({}));
    let averaged = foftntsm(json!({"singular_term": "step_averaged"}));
    assert_eq!(first(&averaged, "tau1"), first(&paper, "tau1"));
    assert_eq!(first(&averaged, "tau2"), first(&paper, "tau2"));
    assert_ne!(column(&averaged, "tau1")[1], column(&paper, "tau1")[1]);
    let noisy = |term: &str| {
        run(json!({"noise": noise(), "controller": {"type": "foftntsm", "singular_term": term}})).metrics.control_hf_rms
    };
    let (p, a) = (noisy("paper"), noisy("step_averaged"));
    for i in 0..2 {
        let (p, a) = (p[i].expect("hf"), a[i].expect("hf"));
        assert!(a > 5.0 * p, "joint {}: HF rms {a} (step-averaged) against {p} (paper)", i + 1);
    }
}

/// README: RL start-up "s(0) ≈ e(0)/h^β (≈ 560 at h = 1 ms)"; `"caputo"` uses D^β(e − e(0)); "the large first torque
/// (≈ 650 N·m on joint 1) […] appears with Caputo too".
#[test]
fn caputo_removes_the_start_up_peak_of_s_but_not_the_first_torque() {
    let rl = foftntsm(json!({}));
    let caputo = foftntsm(json!({"fractional_definition": "caputo"}));
    assert_eq!(round_sig(first(&rl, "s1"), 2), 560.0);
    assert!(first(&caputo, "s1").abs() < 0.05 * first(&rl, "s1"), "Caputo s(0) = {}", first(&caputo, "s1"));
    assert!(first(&caputo, "s2").abs() < 0.05 * first(&rl, "s2"), "Caputo s(0) = {}", first(&caputo, "s2"));
    assert_eq!(round_sig(-first(&rl, "tau1"), 2), 650.0);
    assert_eq!(round_sig(-first(&caputo, "tau1"), 2), 650.0);
}

/// README: `plant.inertia_model: "textbook"` has m₂(l₁² + r₂²) in M₁₁ in place of m₁(r₁² + l₁²) (the values of M
/// themselves are pinned in `crates/sim/tests/plant_and_signals.rs`). At t = 0 (q̇ = 0, q̈_d = 0) the torque is
/// τ = G − M v with v the same for both models (it depends on the error only), so only τ₁ changes, by −ΔM₁₁·v₁
/// with ΔM₁₁ = 1.2·(1 + 0.85²) − 0.4·(0.5² + 1) = 1.567 kg·m².
#[test]
fn textbook_inertia_changes_m11_only() {
    let printed = run(json!({}));
    let textbook = run(json!({"plant": {"inertia_model": "textbook"}}));
    // M and G of the printed model at q(0) = (0.3, 0.1), from the paper's formulas (see the plant test).
    let (m11, m12, m22) = (12.629808497167172, 6.881904248583586, 5.867);
    let (g1, g2) = (22.314142326856153, 9.20692569605284);
    let (r1, r2) = (g1 - first(&printed, "tau1"), g2 - first(&printed, "tau2"));
    let det = m11 * m22 - m12 * m12;
    let v1 = (m22 * r1 - m12 * r2) / det;
    let want = first(&printed, "tau1") - 1.567 * v1;
    assert!((first(&textbook, "tau1") - want).abs() < 1e-9 * want.abs(), "{} against {want}", first(&textbook, "tau1"));
    assert_eq!(first(&textbook, "tau2"), first(&printed, "tau2"));
    assert_ne!(textbook.metrics.iae, printed.metrics.iae);
    // The simulated plant is the textbook one too: the first step of the run is one RK4 step of that plant.
    use foftsim::sim::plant::{InertiaModel, TwoLink, TwoLinkParams};
    use foftsim::sim::signals::paper_disturbance;
    type V = nalgebra::SVector<f64, 2>;
    let arm = TwoLink::new(TwoLinkParams::default(), InertiaModel::Textbook);
    let d = paper_disturbance();
    let tau = V::new(first(&textbook, "tau1"), first(&textbook, "tau2"));
    let (q, _) = foftsim::sim::run::rk4_step(
        &arm,
        1e-3,
        V::new(0.3, 0.1),
        V::zeros(),
        &tau,
        &d.value(0.0),
        &d.value(5e-4),
        &d.value(1e-3),
    );
    let step = |o: &RunOutcome| V::new(column(o, "q1")[1], column(o, "q2")[1]);
    assert!(
        (step(&textbook) - q).norm() < 1e-15,
        "{:?} against one RK4 step of the textbook arm {q:?}",
        step(&textbook)
    );
}
