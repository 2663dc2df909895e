//! Our RNEA, CRBA, nonlinear effects, gravity and forward dynamics (ABA and Cholesky) against Pinocchio's, on the
//! same URDF files (models/) and seeded random states, to ≤ 1e-10 relative per vector (∞-norm).
//!
//! The reference comes from `scripts/pinocchio_reference.py`, run with the python of the venv that
//! `scripts/pinocchio-venv.sh` installs; `scripts/test` puts its path in FOFTSIM_PINOCCHIO_PYTHON. Without the
//! variable the test is skipped with a message, except under CI=true, where it fails.

use std::path::Path;
use std::process::Command;

use foftsim_sim::rigid::Workspace;
use foftsim_urdf::parse;
use nalgebra::DMatrix;
use serde_json::Value;

const TOLERANCE: f64 = 1e-10;
const MODELS: [&str; 4] = ["double_pendulum", "ur5", "panda", "paper_arm"];

fn vector(v: &Value) -> Vec<f64> {
    v.as_array().expect("an array").iter().map(|x| x.as_f64().expect("a number")).collect()
}

/// ‖a − b‖∞ / ‖b‖∞.
fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let scale = b.iter().map(|y| y.abs()).fold(0.0, f64::max);
    if scale == 0.0 { diff } else { diff / scale }
}

#[test]
fn dynamics_agree_with_pinocchio() {
    let Some(python) = std::env::var_os("FOFTSIM_PINOCCHIO_PYTHON") else {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "FOFTSIM_PINOCCHIO_PYTHON is not set under CI=true: run through scripts/test, which installs Pinocchio \
             (scripts/pinocchio-venv.sh) and sets it"
        );
        eprintln!("skipped: FOFTSIM_PINOCCHIO_PYTHON is not set (scripts/test sets it; see scripts/pinocchio-venv.sh)");
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let paths: Vec<_> = MODELS.iter().map(|m| root.join(format!("models/{m}.urdf"))).collect();
    let output = Command::new(&python)
        .arg(root.join("scripts/pinocchio_reference.py"))
        .args(["--states", "25", "--seed", "20261215"])
        .args(&paths)
        .output()
        .expect("the Pinocchio reference script runs");
    assert!(output.status.success(), "pinocchio_reference.py failed: {}", String::from_utf8_lossy(&output.stderr));
    let reference: Value = serde_json::from_slice(&output.stdout).expect("JSON from the script");
    println!("Pinocchio {}", reference["pinocchio"]);
    let mut failures = Vec::new();
    for (entry, path) in reference["models"].as_array().expect("models").iter().zip(&paths) {
        let text = std::fs::read_to_string(path).expect("the model file");
        let urdf = parse(&text).expect("a valid URDF");
        let model = &urdf.model;
        let n = model.dof();
        // Pinocchio's joint order → ours.
        let pin_names: Vec<&str> =
            entry["joints"].as_array().expect("names").iter().map(|v| v.as_str().expect("a name")).collect();
        let perm: Vec<usize> = model
            .joint_names()
            .iter()
            .map(|name| {
                pin_names.iter().position(|p| p == name).unwrap_or_else(|| panic!("{name} not in Pinocchio's model"))
            })
            .collect();
        assert_eq!(pin_names.len(), n, "{}: joint count", path.display());
        let ours = |v: &Value| -> Vec<f64> {
            let v = vector(v);
            perm.iter().map(|&k| v[k]).collect()
        };
        let mut ws = Workspace::new(model);
        let mut worst = [0.0f64; 6];
        for s in entry["states"].as_array().expect("states") {
            let (q, dq, ddq, tau) = (ours(&s["q"]), ours(&s["dq"]), ours(&s["ddq"]), ours(&s["tau"]));
            let mut out = vec![0.0; n];
            model.rnea(&mut ws, &q, &dq, &ddq, &mut out);
            worst[0] = worst[0].max(rel(&out, &ours(&s["rnea"])));
            let rows: Vec<Vec<f64>> = s["crba"].as_array().expect("rows").iter().map(vector).collect();
            let pin_m: Vec<f64> = (0..n * n).map(|k| rows[perm[k / n]][perm[k % n]]).collect();
            let mut m = DMatrix::zeros(n, n);
            model.crba(&mut ws, &q, &mut m);
            let our_m: Vec<f64> = (0..n * n).map(|k| m[(k / n, k % n)]).collect();
            worst[1] = worst[1].max(rel(&our_m, &pin_m));
            model.nonlinear_effects(&mut ws, &q, &dq, &mut out);
            worst[2] = worst[2].max(rel(&out, &ours(&s["nle"])));
            model.gravity(&mut ws, &q, &mut out);
            worst[3] = worst[3].max(rel(&out, &ours(&s["gravity"])));
            model.aba(&mut ws, &q, &dq, &tau, &mut out);
            worst[4] = worst[4].max(rel(&out, &ours(&s["aba"])));
            model.forward_dynamics_cholesky(&mut ws, &q, &dq, &tau, &mut out);
            worst[5] = worst[5].max(rel(&out, &ours(&s["aba"])));
        }
        let labels = ["rnea", "crba", "nle", "gravity", "aba", "cholesky fd"];
        let line: Vec<String> = labels.iter().zip(worst).map(|(l, w)| format!("{l} {w:.1e}")).collect();
        println!("{:16} ({n} joints) worst relative ∞-norm: {}", urdf.name, line.join(", "));
        for (l, w) in labels.iter().zip(worst) {
            if w.is_nan() || w > TOLERANCE {
                failures.push(format!("{}: {l} {w:e}", urdf.name));
            }
        }
    }
    assert!(failures.is_empty(), "above {TOLERANCE:e}: {failures:?}");
}
