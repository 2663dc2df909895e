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

/// Every validation rule, one line each: a spec, the pointer of the problem, and a fragment of its message.
/// Each case is also run through `foftsim simulate` and through the API's parse, which must report the same.
const CASES: &[(&str, &str, &str)] = &[
    // Syntax.
    ("not json", "", "not valid JSON at line 1, column 2"),
    (r#"{"solver": "#, "", "ends before the JSON value is complete"),
    (r#"{"controller": {"k1": 1, "k1": 2}}"#, "/controller/k1", "appears more than once"),
    // Shape: types, unknown and missing fields, tags, structs given as arrays.
    (r#"{"bogus": 1}"#, "/bogus", "unknown field `bogus`"),
    (r#"{"controller": {"type": "foftntsm", "k9": 1}}"#, "/controller/k9", "unknown field `k9`; expected one of"),
    (r#"{"controller": {"type": "ftsmc", "k1": 3}}"#, "/controller/k1", "unknown field `k1`"),
    (r#"{"controller": {"type": "pid"}}"#, "/controller/type", "must be one of `foftntsm`, `ftsmc`, got `pid`"),
    (r#"{"controller": {"beta": 0.5}}"#, "/controller/type", "is required: one of `foftntsm`, `ftsmc`"),
    (r#"{"controller": {"type": "foftntsm", "beta": "x"}}"#, "/controller/beta", "must be a number, got a string"),
    (r#"{"solver": {"dt": "fast"}}"#, "/solver/dt", "must be a number, got a string"),
    (r#"{"solver": {"fractional_method": "slow"}}"#, "/solver/fractional_method", "one of `fast`, `exact`"),
    (r#"{"output": {"every": 1.0}}"#, "/output/every", "must be an integer, got 1.0"),
    (r#"{"name": 5}"#, "/name", "must be a string or null, got 5"),
    (r#"{"plant": {"actual_scale": [1.1, null]}}"#, "/plant/actual_scale", "must be an object, got an array"),
    (r#"{"reference": {"type": "sinusoids"}}"#, "/reference/joints", "is required"),
    (r#"{"reference": {"type": "sinusoids", "joints": [[], []], "x": 1}}"#, "/reference/x", "unknown field `x`"),
    (
        r#"{"reference": {"type": "sinusoids", "joints": [[{"amplitude": "big"}], []]}}"#,
        "/reference/joints/0/0/amplitude",
        "must be a number",
    ),
    ("[1, 2]", "", "must be an object, got an array"),
    (r#"{"reference": {"type": "paper", "x": 1}}"#, "/reference/x", "unknown field `x`; expected one of `type`"),
    (r#"{"disturbance": {"type": "none", "x": 1}}"#, "/disturbance/x", "unknown field `x`; expected one of `type`"),
    (r#"{"disturbance": {"type": "paper", "x": 1}}"#, "/disturbance/x", "unknown field `x`"),
    (r#"{"controller": {"beta": 1.5}}"#, "/controller/type", "is required: one of `foftntsm`, `ftsmc`"),
    // A type error does not hide the range errors of other fields (three lines, one document).
    (
        r#"{"solver": {"dt": "x", "duration": -1}, "output": {"every": 0}}"#,
        "/solver/dt",
        "must be a number, got a string",
    ),
    (r#"{"solver": {"dt": "x", "duration": -1}, "output": {"every": 0}}"#, "/solver/duration", "must be in (0, 600]"),
    (r#"{"solver": {"dt": "x", "duration": -1}, "output": {"every": 0}}"#, "/output/every", "an integer ≥ 1, got 0"),
    // Ranges, from the one table in src/spec/ranges.rs.
    (r#"{"controller": {"type": "foftntsm", "beta": 1.5}}"#, "/controller/beta", "must be in (0, 1), got 1.5"),
    (r#"{"controller": {"type": "foftntsm", "k1": -1}}"#, "/controller/k1", "must be in (0, 1000000], got -1"),
    (r#"{"controller": {"type": "foftntsm", "psi2": 0.5}}"#, "/controller/psi2", "must be in (1, 10], got 0.5"),
    (r#"{"controller": {"type": "foftntsm", "omega1": 1}}"#, "/controller/omega1", "must be in (0, 1), got 1"),
    (r#"{"controller": {"type": "foftntsm", "zeta": -1}}"#, "/controller/zeta", "must be in [0, 1000000], got -1"),
    (r#"{"controller": {"type": "ftsmc", "gamma2": 0.5}}"#, "/controller/gamma2", "must be in (1, 2), got 0.5"),
    (r#"{"controller": {"type": "ftsmc", "gamma1": 11}}"#, "/controller/gamma1", "must be in (1, 10], got 11"),
    (r#"{"solver": {"dt": 0.5}}"#, "/solver/dt", "must be in [0.00001, 0.01], got 0.5"),
    (r#"{"solver": {"duration": 0}}"#, "/solver/duration", "must be in (0, 600], got 0"),
    (r#"{"output": {"every": 0}}"#, "/output/every", "must be an integer ≥ 1, got 0"),
    (r#"{"metrics": {"transient_time": -1}}"#, "/metrics/transient_time", "must be in [0, 3600], got -1"),
    (r#"{"metrics": {"settling_tolerance": 0}}"#, "/metrics/settling_tolerance", "must be in (0, inf), got 0"),
    (r#"{"metrics": {"hf_window": 11}}"#, "/metrics/hf_window", "must be in (0, 10], got 11"),
    (r#"{"plant": {"params": {"m1": 0}}}"#, "/plant/params/m1", "must be in (0, 1000000], got 0"),
    (r#"{"plant": {"params": {"g": -1}}}"#, "/plant/params/g", "must be in [0, 1000], got -1"),
    (r#"{"plant": {"actual": {"m2": -1}}}"#, "/plant/actual/m2", "must be in (0, 1000000], got -1"),
    (r#"{"plant": {"actual_scale": {"m1": 0}}}"#, "/plant/actual_scale/m1", "must be in (0, 1000], got 0"),
    (r#"{"plant": {"torque_limit": [1]}}"#, "/plant/torque_limit", "must have exactly 2 entries, got 1"),
    (r#"{"plant": {"torque_limit": [0, 1]}}"#, "/plant/torque_limit/0", "must be in (0, inf), got 0"),
    (r#"{"initial_state": {"q": [0.1]}}"#, "/initial_state/q", "must have exactly 2 entries, got 1"),
    (r#"{"initial_state": {"q": [0, 200]}}"#, "/initial_state/q/1", "must be in [-100, 100], got 200"),
    (r#"{"initial_state": {"dq": [0, 2000]}}"#, "/initial_state/dq/1", "must be in [-1000, 1000], got 2000"),
    (
        r#"{"reference": {"type": "sinusoids", "joints": [[{"omega": -1}], []]}}"#,
        "/reference/joints/0/0/omega",
        "must be in [0, 1000], got -1",
    ),
    (r#"{"reference": {"type": "sinusoids", "joints": [[]]}}"#, "/reference/joints", "exactly 2 entries, got 1"),
    (r#"{"noise": {"position_std": [-1, 0]}}"#, "/noise/position_std/0", "must be in [0, 10], got -1"),
    (r#"{"noise": {"velocity_std": [0]}}"#, "/noise/velocity_std", "must have exactly 2 entries, got 1"),
    (r#"{"noise": {"seed": 9007199254740992}}"#, "/noise/seed", "an integer in [0, 9007199254740992)"),
    // Rules between fields, and the service's limits.
    (r#"{"controller": {"type": "foftntsm", "omega2": 1.2}}"#, "/controller/omega2", "omega2·beta must be < 1"),
    (
        r#"{"controller": {"type": "ftsmc", "gamma1": 1.2}}"#,
        "/controller/gamma1",
        "must be in (gamma2, 10] = (1.5, 10], got 1.2",
    ),
    (r#"{"solver": {"duration": 1.0005}}"#, "/solver/duration", "whole number of steps"),
    (r#"{"solver": {"dt": 1e-4, "duration": 600}}"#, "/solver/duration", "exceeds the limit of 2000000 steps"),
    (
        r#"{"solver": {"dt": 1e-5, "duration": 100, "fractional_method": "exact"}}"#,
        "/solver/fractional_method",
        "`exact` allows at most 200000 steps",
    ),
    (r#"{"solver": {"dt": 1e-5, "duration": 20}}"#, "/output/every", "use every ≥ 3"),
    (r#"{"plant": {"actual": {"m2": 2}, "actual_scale": {"m2": 1.1}}}"#, "/plant/actual/m2", "not both"),
    (
        r#"{"plant": {"params": {"m1": 1e5}, "actual_scale": {"m1": 1000}}}"#,
        "/plant/actual_scale/m1",
        "must be in (0, 1000000] once applied, got 100000000",
    ),
];

/// The problems as `foftsim simulate` prints them, one per line; a syntax error as its sentence after "is ".
fn api_lines(text: &str) -> Vec<String> {
    match foftsim::api::schema::parse_spec(text.as_bytes(), &Limits::default()) {
        Ok(_) => vec![],
        Err(foftsim::api::error::ApiError::InvalidSpec(errors)) => errors.iter().map(|e| e.to_string()).collect(),
        Err(e) => vec![e.to_string().split_once(" is ").map(|(_, m)| m.to_owned()).unwrap_or_else(|| e.to_string())],
    }
}

fn cli_lines(text: &str) -> Vec<String> {
    let out = simulate(text, &[]);
    assert_eq!(out.status.code(), Some(2), "{text}: {}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    match err.strip_prefix("invalid spec: the input is ") {
        Some(sentence) => vec![sentence.trim_end().to_owned()],
        None => err.lines().skip(1).map(|l| l.trim().to_owned()).collect(),
    }
}

#[test]
fn each_rule_reports_its_pointer_and_range_the_same_in_the_cli_and_the_api() {
    for (text, pointer, fragment) in CASES {
        let api = api_lines(text);
        let want = if pointer.is_empty() { "/".to_owned() } else { (*pointer).to_owned() };
        let syntax = fragment.starts_with("not valid JSON") || fragment.contains("ends before");
        let hit = api.iter().any(|l| {
            if syntax { l.contains(fragment) } else { l.starts_with(&format!("{want}: ")) && l.contains(fragment) }
        });
        assert!(hit, "{text}: no problem at {want} containing {fragment:?} in {api:#?}");
        let pointers: Vec<&str> = api.iter().filter_map(|l| l.split_once(": ").map(|(p, _)| p)).collect();
        for (i, p) in pointers.iter().enumerate() {
            assert!(!pointers[..i].contains(p), "{text}: {p} reported twice in {api:#?}");
        }
        assert_eq!(cli_lines(text), api, "{text}: the CLI and the API disagree");
    }
}

#[test]
fn a_type_error_does_not_hide_the_range_errors_of_other_fields() {
    let api = api_lines(r#"{"solver": {"dt": "x", "duration": -1}, "output": {"every": 0}}"#);
    for p in ["/solver/dt: ", "/solver/duration: ", "/output/every: "] {
        assert!(api.iter().any(|l| l.starts_with(p)), "{p} missing from {api:?}");
    }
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
fn a_spec_built_in_rust_is_held_to_the_same_ranges() {
    let mut s = ExperimentSpec::default();
    if let spec::ControllerSpec::Foftntsm(g) = &mut s.controller {
        g.beta = 1.5;
    }
    let errors = s.to_scenario(&Limits::default()).expect_err("beta out of range");
    assert_eq!(errors[0].pointer, "/controller/beta");
}

#[test]
fn a_hostile_body_is_answered_with_a_bounded_list() {
    let q = vec!["\"x\""; 20_000].join(",");
    let api = api_lines(&format!(r#"{{"initial_state": {{"q": [{q}]}}}}"#));
    assert_eq!(api.len(), spec::MAX_REPORTED + 1);
    assert!(api[spec::MAX_REPORTED].contains("more problems are not listed"), "{}", api[spec::MAX_REPORTED]);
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
fn simulate_says_when_the_input_is_not_json() {
    let out = simulate("not json", &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("invalid spec: the input is not valid JSON at line 1, column 2: "), "{err}");
}

#[test]
fn simulate_rejects_a_bad_spec_on_stderr() {
    let out = simulate(r#"{"controller": {"type": "foftntsm", "beta": 2, "k2": 0}}"#, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/controller/beta") && err.contains("/controller/k2"), "{err}");
    assert!(out.stdout.is_empty());
}

/// A fixed-time bound that overflows a double (allowed gains near 0) is reported as null, as the schema says, not
/// as a non-finite number that JSON would turn into a `null` where the document promises a number.
#[test]
fn an_overflowing_fixed_time_bound_is_null() {
    let s = spec::parse_json(r#"{"solver": {"duration": 0.01}, "controller": {"type": "foftntsm", "big_k1": 1e-310}}"#)
        .expect("parse");
    let out = run_spec(&s, &Limits::default(), &mut NoObserver).expect("run");
    let b = out.metrics.fixed_time_bounds.expect("FoFtNTSM has bounds");
    assert_eq!(b.t1, None, "T₁ = 1/(2^a K₁ (1 − a)) overflows for K₁ = 1e-310");
    assert_eq!(b.total, None);
    assert!(b.t2.is_some_and(|t| (t - 20.13).abs() < 0.01), "{:?}", b.t2);
    assert!(b.t3.is_some_and(|t| (t - 17.74).abs() < 0.01), "{:?}", b.t3);
}

/// `foftsim simulate … --format csv | head -3`: a pipe closed early is a normal end, as for `cat` — exit code 0 and
/// nothing on standard error (which is not a terminal here, so no progress either).
#[test]
fn simulate_exits_quietly_when_its_output_pipe_closes_early() {
    use std::io::{BufRead, Write};
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
        .args(["simulate", "-", "--format", "csv"])
        .env("RUST_BACKTRACE", "1")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn foftsim");
    // 20 001 rows, about 5 MB: far more than a pipe holds.
    child.stdin.take().expect("stdin").write_all(br#"{"solver": {"duration": 20}}"#).expect("write");
    let mut lines = std::io::BufReader::new(child.stdout.take().expect("stdout")).lines();
    for _ in 0..3 {
        lines.next().expect("a line").expect("read");
    }
    drop(lines);
    let out = child.wait_with_output().expect("wait");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stderr), "");
}

// ---------------------------------------------------------------------------------------------------------------
// n-joint runs on a URDF `model` (issue 8).

/// `foftsim simulate` on the built-in UR5: six joints in the metrics and the trajectory, the columns in the
/// documented order, the default reference inside each joint's limits, q(0) = q_d(0) + 0.1 rad, tracking.
#[test]
fn simulate_runs_the_ur5() {
    let spec =
        r#"{"model": "ur5", "solver": {"duration": 4}, "output": {"every": 10}, "metrics": {"transient_time": 3}}"#;
    let out = simulate(spec, &[]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let m = &v["metrics"];
    let joints: Vec<&str> = m["joints"].as_array().expect("joints").iter().filter_map(|j| j.as_str()).collect();
    assert_eq!(joints[0], "shoulder_pan_joint");
    assert_eq!(joints.len(), 6);
    assert_eq!(m["iae"].as_array().map(Vec::len), Some(6));
    assert!(m["joint_limit_violation"].is_null(), "the key is there, null: {m}");
    assert_eq!(m["fixed_time_bounds_per_joint"].as_array().map(Vec::len), Some(6));
    for e in m["max_abs_error_after_transient"].as_array().expect("array") {
        assert!(e.as_f64().expect("steady window") < 2e-3, "{m}");
    }
    let t = &v["trajectory"];
    assert_eq!(t["q"].as_array().map(Vec::len), Some(6));
    assert_eq!(t["t"].as_array().map(Vec::len), Some(401));
    // q(0) − q_d(0) = 0.1 on every joint.
    for j in 0..6 {
        let (q0, qd0) = (t["q"][j][0].as_f64().expect("q"), t["q_d"][j][0].as_f64().expect("q_d"));
        assert!((q0 - qd0 - 0.1).abs() < 1e-12, "joint {j}: {q0} vs {qd0}");
    }
    // The normalised spec has `model` and `robot`, and none of the paper arm's sections.
    assert_eq!(v["spec"]["model"], "ur5");
    assert_eq!(v["spec"]["robot"]["gravity"], serde_json::json!([0.0, 0.0, -9.81]));
    assert!(v["spec"].get("plant").is_none() && v["spec"].get("initial_state").is_none(), "{}", v["spec"]);
    let csv = simulate(spec, &["--format", "csv"]);
    let text = String::from_utf8(csv.stdout).expect("utf8");
    let header = text.lines().next().expect("header");
    let mut expect = vec!["t".to_string()];
    for base in ["q", "dq", "q_d", "q_err", "tau", "s", "d"] {
        expect.extend((1..=6).map(|j| format!("{base}{j}")));
    }
    assert_eq!(header, expect.join(","));
}

/// A spec without `model` serialises exactly as before n-joint runs existed (no `model`, no `robot` key).
#[test]
fn a_paper_spec_has_no_model_keys() {
    let text = serde_json::to_string(&ExperimentSpec::default()).expect("json");
    let at = |key: &str| text.find(&format!("\"{key}\":")).unwrap_or_else(|| panic!("{key} in {text}"));
    let order = [
        "name",
        "controller",
        "plant",
        "initial_state",
        "reference",
        "disturbance",
        "noise",
        "solver",
        "output",
        "metrics",
    ];
    assert!(order.windows(2).all(|w| at(w[0]) < at(w[1])), "{text}");
    assert!(text.starts_with(r#"{"name":null,"controller":{"type":"foftntsm","#), "{text}");
    assert!(!text.contains("\"model\"") && !text.contains("\"robot\""), "{text}");
}

/// `torque_limit: "urdf"` clips each joint at its URDF effort (the UR5: 150 N·m on the first three joints, 28 on
/// the wrists); per-joint gains change only what they name.
#[test]
fn urdf_torque_limits_clip_at_the_effort() {
    let spec = |extra: &str| {
        let text = format!(r#"{{"model": "ur5", "solver": {{"duration": 0.5}}, "robot": {{{extra}}}}}"#);
        let s = spec::parse_checked(text.as_bytes(), &Limits::default()).expect("valid");
        run_spec(&s, &Limits::default(), &mut NoObserver).expect("runs")
    };
    let free = spec("");
    let max = |o: &foftsim::runner::RunOutcome| o.metrics.max_abs_torque.clone();
    assert!(max(&free)[1] > 150.0, "the unlimited shoulder lift exceeds its effort: {:?}", max(&free));
    let limited = spec(r#""torque_limit": "urdf""#);
    let effort = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0];
    for (j, (m, e)) in max(&limited).iter().zip(effort).enumerate() {
        assert!(*m <= e, "joint {j}: {m} > {e}");
    }
    assert_eq!(max(&limited)[1], 150.0, "clipped exactly at the effort");
    let one = spec(r#""torque_limit": 20"#);
    assert!(max(&one).iter().all(|m| *m <= 20.0));
    let gains = spec(r#""gains": {"kbar1": [5, 5, 5, 5, 5, 9]}"#);
    let iae = |o: &foftsim::runner::RunOutcome| o.metrics.iae.clone();
    // Computed torque decouples the joints (exact model, no noise): joint 1 moves only by round-off through M, C, G.
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs();
    assert!(rel(iae(&free)[0], iae(&gains)[0]) < 1e-6, "joint 1: {} vs {}", iae(&free)[0], iae(&gains)[0]);
    assert!(rel(iae(&free)[5], iae(&gains)[5]) > 1e-2, "joint 6: {} vs {}", iae(&free)[5], iae(&gains)[5]);
}

/// A joint that leaves its URDF limits is reported: the UR5's elbow locked nowhere, but its range made tiny by an
/// initial state beyond it.
#[test]
fn the_first_joint_limit_violation_is_in_the_metrics() {
    // The elbow's range is [−π, π]; starting at 3.2 rad is outside at t = 0.
    let text = r#"{"model": "ur5", "solver": {"duration": 0.1},
                   "robot": {"initial_state": {"q": [0, -1.5, 3.2, 0, 0, 0]}}}"#;
    let s = spec::parse_checked(text.as_bytes(), &Limits::default()).expect("valid");
    let out = run_spec(&s, &Limits::default(), &mut NoObserver).expect("runs");
    let v = out.metrics.joint_limit_violation.clone().expect("model run").expect("a violation");
    assert_eq!((v.joint, v.name.as_str(), v.time), (3, "elbow_joint", 0.0));
    assert_eq!(v.position, 3.2);
    assert!((v.upper - std::f64::consts::PI).abs() < 1e-9);
}

/// Every n-joint rule names its pointer, the allowed values and, for a length, the model's joint count and names.
#[test]
fn n_joint_specs_are_checked_against_the_model() {
    let cases: &[(&str, &str, &str)] = &[
        (r#"{"model": "ur9"}"#, "/model", "no model `ur9`: expected a built-in model (double_pendulum, ur5, panda"),
        (r#"{"robot": {}}"#, "/robot", "applies to a `model` run only"),
        (r#"{"model": "ur5", "plant": {}}"#, "/plant", "must be absent with a `model`"),
        (r#"{"model": "ur5", "initial_state": {}}"#, "/initial_state", "set it per joint in /robot/initial_state"),
        (
            r#"{"model": "ur5", "robot": {"initial_state": {"q": [0, 0]}}}"#,
            "/robot/initial_state/q",
            "must have exactly 6 entries, one per joint (6 joints of model `ur5`: shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint), got 2",
        ),
        (r#"{"model": "ur5", "robot": {"gains": {"k1": [1, 2]}}}"#, "/robot/gains/k1", "must have exactly 6 entries"),
        (r#"{"model": "ur5", "robot": {"gains": {"k1": 0}}}"#, "/robot/gains/k1", "must be in (0, 1000000]"),
        (r#"{"model": "ur5", "robot": {"gains": {"k1": [1, 1, 1, 1, 1, -1]}}}"#, "/robot/gains/k1/5", "(0, 1000000]"),
        (r#"{"model": "ur5", "robot": {"gains": {"k1": "x"}}}"#, "/robot/gains/k1", "must be a number or an array"),
        (r#"{"model": "ur5", "robot": {"gains": {"a": 1}}}"#, "/robot/gains/a", "is not a gain of the `foftntsm`"),
        (r#"{"model": "ur5", "robot": {"torque_limit": "max"}}"#, "/robot/torque_limit", "must be one of `urdf`"),
        (r#"{"model": "ur5", "robot": {"torque_limit": 0}}"#, "/robot/torque_limit", "(0, inf)"),
        (r#"{"model": "ur5", "robot": {"torque_limit": [1, 2, 3]}}"#, "/robot/torque_limit", "exactly 6 entries"),
        (r#"{"model": "ur5", "robot": {"gravity": [0, 0]}}"#, "/robot/gravity", "exactly 3 entries"),
        (
            r#"{"model": "ur5", "robot": {"locked": [{"joint": "elbow", "value": 0}]}}"#,
            "/robot/locked/0/joint",
            "must name a movable joint of model `ur5` (shoulder_pan_joint",
        ),
        (
            r#"{"model": "panda", "robot": {"reference": {"type": "sinusoids", "joints": [[], []]}}}"#,
            "/robot/reference/joints",
            "7 joints of model `panda`: panda_joint1",
        ),
        (r#"{"model": "ur5", "robot": {"noise": {"position_std": [0.1]}}}"#, "/robot/noise/position_std", "6 entries"),
        // Model mismatch: links of the model, each once, that move and have something to scale; a valid payload.
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"payload": {"link": "hand", "mass": 2}}}}"#,
            "/robot/mismatch/payload/link",
            "must name a link of model `ur5` (base_link, shoulder_link, upper_arm_link, forearm_link, wrist_1_link, wrist_2_link, wrist_3_link, ee_link, base, tool0, world), got `hand`",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"mass_scale": [{"link": "forearm_link", "factor": 2}, {"link": "forearm_link", "factor": 3}]}}}"#,
            "/robot/mismatch/mass_scale/1/link",
            "names link `forearm_link` a second time (first at /robot/mismatch/mass_scale/0/link)",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"mass_scale": [{"link": "base_link", "factor": 2}]}}}"#,
            "/robot/mismatch/mass_scale/0/link",
            "link `base_link` is fixed to the world, so a change there acts on no joint; links that move: shoulder_link",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"inertia_scale": [{"link": "tool0", "factor": 2}]}}}"#,
            "/robot/mismatch/inertia_scale/0/link",
            "link `tool0` has no mass or inertia to scale",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"mass_scale": [{"link": "forearm_link", "factor": 0}]}}}"#,
            "/robot/mismatch/mass_scale/0/factor",
            "must be in (0, 1000], got 0",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"inertia_scale": [{"link": "forearm_link", "factor": 1001}]}}}"#,
            "/robot/mismatch/inertia_scale/0/factor",
            "must be in (0, 1000], got 1001",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"mass_scale": [{"factor": 2}]}}}"#,
            "/robot/mismatch/mass_scale/0/link",
            "is required",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"payload": {"link": "tool0", "mass": 0}}}}"#,
            "/robot/mismatch/payload/mass",
            "must be in (0, 1000000], got 0",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"payload": {"link": "tool0", "mass": 2, "com": [0, 0]}}}}"#,
            "/robot/mismatch/payload/com",
            "exactly 3 entries",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"payload": {"link": "tool0", "mass": 2, "inertia": [1, 1, 3, 0, 0, 0]}}}}"#,
            "/robot/mismatch/payload/inertia",
            "principal moments ≥ 0 and each at most the sum of the other two; got principal moments 1.0000e0, 1.0000e0, 3.0000e0",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"payload": {"link": "tool0", "mass": 2, "inertia": [1, 1, 1, 2, 0, 0]}}}}"#,
            "/robot/mismatch/payload/inertia",
            "got principal moments -1.0000e0, 1.0000e0, 3.0000e0",
        ),
        (
            r#"{"model": "ur5", "robot": {"mismatch": {"payload": {"link": "world", "mass": 2}}}}"#,
            "/robot/mismatch/payload/link",
            "link `world` is fixed to the world",
        ),
        (r#"{"model": "ur5", "robot": {"mismatch": {"payloads": []}}}"#, "/robot/mismatch/payloads", "unknown field"),
    ];
    for (text, pointer, fragment) in cases {
        let errors = match spec::parse_checked(text.as_bytes(), &Limits::default()) {
            Err(spec::SpecError::Invalid(e)) => e,
            other => panic!("{text}: expected a validation error, got {other:?}"),
        };
        assert!(
            errors.iter().any(|e| e.pointer == *pointer && e.message.contains(fragment)),
            "{text}: expected {pointer} with {fragment:?}, got {errors:?}"
        );
    }
    // The Panda's fingers are locked by default (7 joints); unlocking them gives 9.
    let panda = r#"{"model": "panda", "solver": {"duration": 0.01}, "robot": {"locked": []}}"#;
    let s = spec::parse_checked(panda.as_bytes(), &Limits::default()).expect("valid");
    assert_eq!(run_spec(&s, &Limits::default(), &mut NoObserver).expect("runs").metrics.iae.len(), 9);
}

/// Model mismatch end to end through `foftsim simulate`: a 2 kg payload at the UR5's `tool0` (fixed to the last
/// link) that the controller does not know of makes the tracking error larger, most on the wrist joints, but it
/// stays bounded; the normalised spec echoes the mismatch with its defaults.
#[test]
fn simulate_runs_the_ur5_with_an_unknown_payload() {
    let run = |robot: &str| {
        let spec = format!(
            r#"{{"model": "ur5", "solver": {{"duration": 4}}, "output": {{"every": 100}},
                 "metrics": {{"transient_time": 3}}{robot}}}"#
        );
        let out = simulate(&spec, &[]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("json")
    };
    let nominal = run("");
    let loaded = run(r#", "robot": {"mismatch": {"payload": {"link": "tool0", "mass": 2}}}"#);
    assert!(nominal["spec"]["robot"].get("mismatch").is_none(), "no mismatch, no key: {}", nominal["spec"]);
    assert_eq!(
        loaded["spec"]["robot"]["mismatch"],
        serde_json::json!({"mass_scale": [], "inertia_scale": [],
                           "payload": {"link": "tool0", "mass": 2.0, "com": [0.0, 0.0, 0.0],
                                       "inertia": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}})
    );
    let steady = |v: &serde_json::Value| -> Vec<f64> {
        v["metrics"]["max_abs_error_after_transient"]
            .as_array()
            .expect("array")
            .iter()
            .map(|e| e.as_f64().expect("number"))
            .collect()
    };
    let (a, b) = (steady(&nominal), steady(&loaded));
    // The payload pulls on every joint that carries the tool; the largest error grows tenfold and more.
    let worst = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    assert!(worst(&b) > 10.0 * worst(&a), "nominal {a:?}, with the payload {b:?}");
    assert!(b[2..].iter().zip(&a[2..]).all(|(x, y)| x > y), "elbow and wrists: {a:?} vs {b:?}");
    // Bounded: the robust term keeps the error within 0.05 rad, and no joint leaves its limits.
    assert!(worst(&b) < 0.05, "{b:?}");
    assert!(loaded["metrics"]["joint_limit_violation"].is_null());
}

/// A mismatch that changes nothing (factors of 1) runs the nominal bits: the simulated plant is rebuilt from the
/// description, and its model is the nominal one to the last bit.
#[test]
fn a_mismatch_of_factors_one_gives_the_nominal_bits() {
    let run = |robot: &str| {
        let text = format!(r#"{{"model": "ur5", "solver": {{"duration": 0.3}}{robot}}}"#);
        let s = spec::parse_checked(text.as_bytes(), &Limits::default()).expect("valid");
        run_spec(&s, &Limits::default(), &mut NoObserver).expect("runs")
    };
    let bits = |o: &foftsim::runner::RunOutcome| -> Vec<u64> {
        o.columns.iter().flat_map(|(_, c)| c.iter().map(|x| x.to_bits())).collect()
    };
    let nominal = run("");
    let ones = run(r#", "robot": {"mismatch": {"mass_scale": [{"link": "forearm_link", "factor": 1}],
                                    "inertia_scale": [{"link": "wrist_3_link", "factor": 1}]}}"#);
    assert_eq!(bits(&ones), bits(&nominal));
    let changed = run(r#", "robot": {"mismatch": {"mass_scale": [{"link": "forearm_link", "factor": 1.2}]}}"#);
    assert_ne!(bits(&changed), bits(&nominal));
}

/// `foftsim simulate` takes a URDF file path as the spec's `model` (as well as a built-in name); a bad file is a
/// usage error (exit 2) naming the file and the element.
#[test]
fn simulate_takes_a_urdf_file_as_the_model() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dp.urdf");
    std::fs::write(&path, foftsim_urdf::builtin("double_pendulum").expect("built in")).expect("write");
    let spec = serde_json::json!({"model": path.to_str().expect("utf-8"), "solver": {"duration": 0.2},
                                  "metrics": {"transient_time": 0.1}});
    let out = simulate(&spec.to_string(), &[]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["spec"]["model"], path.to_str().expect("utf-8"));
    assert_eq!(v["metrics"]["iae"].as_array().map(Vec::len), Some(2), "two joints of the double pendulum");
    // The same file, broken: refused naming the file and the element.
    std::fs::write(&path, "<robot name=\"x\"><link name=\"a\"/><joint name=\"j\" type=\"ball\"/></robot>")
        .expect("write");
    let out = simulate(&spec.to_string(), &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("dp.urdf") && err.contains("<joint name=\"j\">"), "{err}");
}
