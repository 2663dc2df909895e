//! `foftsim dynamics`: the JSON keys, the identities between its outputs (τ = M q̈ + C q̇ + G, forward dynamics
//! inverts RNEA, zeros for missing vectors), a URDF path against the closed-form paper arm, and exit 2 with a clear
//! message on bad input.

use std::process::Command;

use foftsim::sim::plant::{InertiaModel, Plant, TwoLink, TwoLinkParams};
use nalgebra::SVector;
use serde_json::Value;

fn run(args: &[&str]) -> (i32, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_foftsim")).arg("dynamics").args(args).output().expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let value = if out.status.success() { serde_json::from_str(&stdout).expect("JSON") } else { Value::Null };
    (out.status.code().unwrap_or(-1), value, String::from_utf8_lossy(&out.stderr).to_string())
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("rows").iter().map(vector).collect()
}

fn csv(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(",")
}

#[test]
fn prints_exactly_the_documented_keys_and_consistent_values() {
    let q = "0.1,-1.2,1.0,-0.5,0.7,0.2";
    let (code, out, err) =
        run(&["ur5", "--q", q, "--dq", "1,-0.8,1.5,2,-1,0.5", "--ddq", "0.3,0.2,-0.1,1,2,-3", "--tau", "1,2,3,4,5,6"]);
    assert_eq!(code, 0, "{err}");
    let keys: Vec<&str> = out.as_object().expect("object").keys().map(String::as_str).collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(sorted, ["ddq", "gravity", "joints", "mass_matrix", "nonlinear_effects", "tau"]);
    assert_eq!(out["joints"][0], "shoulder_pan_joint");
    let (m, nle, tau) = (matrix(&out["mass_matrix"]), vector(&out["nonlinear_effects"]), vector(&out["tau"]));
    let ddq = [0.3, 0.2, -0.1, 1.0, 2.0, -3.0];
    for i in 0..6 {
        let expected: f64 = nle[i] + (0..6).map(|j| m[i][j] * ddq[j]).sum::<f64>();
        assert!((tau[i] - expected).abs() < 1e-12 * (1.0 + expected.abs()), "τ = M q̈ + C q̇ + G at {i}");
        assert_eq!(m[i].len(), 6);
        assert!((m[i][(i + 1) % 6] - m[(i + 1) % 6][i]).abs() == 0.0, "symmetric");
    }
    // Forward dynamics inverts RNEA: τ = RNEA(q, q̇, FD(q, q̇, τ)).
    let fd = vector(&out["ddq"]);
    let (code, back, err) = run(&["ur5", "--q", q, "--dq", "1,-0.8,1.5,2,-1,0.5", "--ddq", &csv(&fd)]);
    assert_eq!(code, 0, "{err}");
    let back = vector(&back["tau"]);
    for (i, t) in back.iter().enumerate() {
        assert!((t - (i + 1) as f64).abs() < 1e-9, "τ back {back:?}");
    }
    // Missing --dq and --ddq are zeros: τ is G and there is no ddq key without --tau.
    let (code, still, _) = run(&["ur5", "--q", q]);
    assert_eq!(code, 0);
    assert!(still.get("ddq").is_none());
    assert_eq!(still["tau"], still["gravity"]);
    assert_eq!(still["nonlinear_effects"], still["gravity"]);
}

#[test]
fn a_urdf_path_with_table_1_gravity_matches_the_closed_form_arm() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper_arm.urdf");
    let (code, out, err) =
        run(&[path, "--q", "-0.4,1.1", "--dq", "0.7,-1.3", "--gravity", "0,0,-9.8", "--tau", "5,-2"]);
    assert_eq!(code, 0, "{err}");
    let arm = TwoLink::new(TwoLinkParams::default(), InertiaModel::Textbook);
    let (q, dq) = (SVector::<f64, 2>::new(-0.4, 1.1), SVector::<f64, 2>::new(0.7, -1.3));
    let (m, cq, g) = arm.terms(&q, &dq);
    let ddq = arm.acceleration(&q, &dq, &SVector::<f64, 2>::new(5.0, -2.0));
    let printed_m = matrix(&out["mass_matrix"]);
    let (nle, grav, fd) = (vector(&out["nonlinear_effects"]), vector(&out["gravity"]), vector(&out["ddq"]));
    for i in 0..2 {
        for j in 0..2 {
            assert!((printed_m[i][j] - m[(i, j)]).abs() < 1e-12 * m.amax());
        }
        assert!((nle[i] - (cq[i] + g[i])).abs() < 1e-12 * (cq + g).amax());
        assert!((grav[i] - g[i]).abs() < 1e-12 * g.amax());
        assert!((fd[i] - ddq[i]).abs() < 1e-12 * ddq.amax());
    }
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("bad.urdf");
    std::fs::write(&bad, "<robot name=\"x\"><link name=\"a\"/><joint name=\"j\" type=\"ball\"/></robot>")
        .expect("write");
    let bad = bad.to_string_lossy().to_string();
    let cases: [(&[&str], &str); 7] = [
        (
            &["panda", "--q", "0,0,0"],
            "--q has 3 values, the model `panda` has 9 joints: panda_joint1, panda_joint2, panda_joint3, panda_joint4, \
             panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2",
        ),
        (
            &["double_pendulum", "--q", "0,0", "--dq", "1"],
            "--dq has 1 value, the model `2dof_planar` has 2 joints: joint1, joint2",
        ),
        (&["double_pendulum", "--q", "0,x"], "--q: entry 2 `x` is not a finite number"),
        (&["double_pendulum", "--q", "0,inf"], "--q: entry 2 `inf` is not a finite number"),
        (&["double_pendulum", "--q", "0,0", "--gravity", "0,-9.8"], "--gravity has 2 values, it takes three"),
        (
            &["kuka", "--q", "0"],
            "MODEL `kuka` is neither a URDF file nor a built-in model (double_pendulum, ur5, panda, paper_arm)",
        ),
        (&[&bad, "--q", "0"], "invalid URDF: <joint name=\"j\"> (line 1): unknown joint type \"ball\""),
    ];
    for (args, message) in cases {
        let (code, _, err) = run(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(message), "{args:?}: {err:?} should contain {message:?}");
    }
    // clap's own usage errors exit 2 too.
    let (code, _, err) = run(&["ur5"]);
    assert_eq!(code, 2);
    assert!(err.contains("--q"), "{err}");
}
