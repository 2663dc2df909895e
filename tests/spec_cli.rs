//! End-to-end checks of the spec (defaults, parse errors, validation) and of the `simulate` command.

use foftsim::runner::run_spec;
use foftsim::sim::run::{NoObserver, Scenario};
use foftsim::spec::{self, ExperimentSpec, Limits};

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
