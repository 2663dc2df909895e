//! Our RNEA, CRBA, nonlinear effects, gravity and forward dynamics (ABA and Cholesky) against Pinocchio's, on the
//! same URDF files (models/) and seeded random states, to ≤ 1e-10 relative per vector (∞-norm).
//!
//! The reference comes from `scripts/pinocchio_reference.py`, run with the python of the venv that
//! `scripts/pinocchio-venv.sh` installs; `scripts/test` puts its path in FOFTSIM_PINOCCHIO_PYTHON. Without the
//! variable the test is skipped with a message, except under CI=true, where it fails.

use std::ffi::OsString;
use std::path::Path;
use std::process::Command;

use foftsim_sim::rigid::{Model, Workspace};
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

/// The python of the Pinocchio venv, or `None` (skip) outside CI when it is not set.
fn pinocchio_python() -> Option<OsString> {
    let python = std::env::var_os("FOFTSIM_PINOCCHIO_PYTHON");
    if python.is_none() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "FOFTSIM_PINOCCHIO_PYTHON is not set under CI=true: run through scripts/test, which installs Pinocchio \
             (scripts/pinocchio-venv.sh) and sets it"
        );
        eprintln!("skipped: FOFTSIM_PINOCCHIO_PYTHON is not set (scripts/test sets it; see scripts/pinocchio-venv.sh)");
    }
    python
}

/// What each state compares: the slice algorithms on a `Workspace`, then the hot loop's layout (`RigidPlant<N>`:
/// `FixedModel<N>`): M, C q̇ + G, G and q̈ (Cholesky).
const COMPARED: [&str; 10] = [
    "rnea",
    "crba",
    "nle",
    "gravity",
    "aba",
    "cholesky fd",
    "fixed crba",
    "fixed nle",
    "fixed gravity",
    "fixed cholesky fd",
];

/// Pinocchio's joint order (its joint names, in its order) mapped to ours.
struct JointOrder(Vec<usize>);

impl JointOrder {
    fn new(model: &Model, joints: &Value) -> Self {
        let pin: Vec<&str> = joints.as_array().expect("names").iter().map(|v| v.as_str().expect("a name")).collect();
        assert_eq!(pin.len(), model.dof(), "joint count");
        JointOrder(
            model
                .joint_names()
                .iter()
                .map(|name| pin.iter().position(|p| p == name).unwrap_or_else(|| panic!("{name} not in Pinocchio's")))
                .collect(),
        )
    }

    /// A vector of Pinocchio's, in our joint order.
    fn ours(&self, v: &Value) -> Vec<f64> {
        let v = vector(v);
        self.0.iter().map(|&k| v[k]).collect()
    }
}

/// The worst relative ∞-norm of each of [`COMPARED`] over a reference's seeded states (each with Pinocchio's RNEA,
/// CRBA, nonlinear effects, gravity and ABA).
fn worst_over_states(model: &Model, order: &JointOrder, states: &Value) -> [f64; 10] {
    let n = model.dof();
    let (ours, perm) = (|v: &Value| order.ours(v), &order.0);
    let mut ws = Workspace::new(model);
    let mut worst = [0.0f64; 10];
    for s in states.as_array().expect("states") {
        let (q, dq, ddq, tau) = (ours(&s["q"]), ours(&s["dq"]), ours(&s["ddq"]), ours(&s["tau"]));
        let rows: Vec<Vec<f64>> = s["crba"].as_array().expect("rows").iter().map(vector).collect();
        let pin_m: Vec<f64> = (0..n * n).map(|k| rows[perm[k / n]][perm[k % n]]).collect();
        let (rnea, nle, gravity, aba) = (ours(&s["rnea"]), ours(&s["nle"]), ours(&s["gravity"]), ours(&s["aba"]));
        let mut got = Vec::with_capacity(COMPARED.len());
        let mut out = vec![0.0; n];
        model.rnea(&mut ws, &q, &dq, &ddq, &mut out);
        got.push(rel(&out, &rnea));
        let mut m = DMatrix::zeros(n, n);
        model.crba(&mut ws, &q, &mut m);
        got.push(rel(&(0..n * n).map(|k| m[(k / n, k % n)]).collect::<Vec<_>>(), &pin_m));
        model.nonlinear_effects(&mut ws, &q, &dq, &mut out);
        got.push(rel(&out, &nle));
        model.gravity(&mut ws, &q, &mut out);
        got.push(rel(&out, &gravity));
        model.aba(&mut ws, &q, &dq, &tau, &mut out);
        got.push(rel(&out, &aba));
        model.forward_dynamics_cholesky(&mut ws, &q, &dq, &tau, &mut out);
        got.push(rel(&out, &aba));
        let fixed = match n {
            2 => fixed_plant::<2>(model, &q, &dq, &tau),
            6 => fixed_plant::<6>(model, &q, &dq, &tau),
            9 => fixed_plant::<9>(model, &q, &dq, &tau),
            n => panic!("no fixed-layout instance for {n} joints"),
        };
        for (f, want) in fixed.iter().zip([&pin_m, &nle, &gravity, &aba]) {
            got.push(rel(f, want));
        }
        // `f64::max` would drop a NaN; this keeps one, so that the tolerance check fails on it.
        for (w, g) in worst.iter_mut().zip(got) {
            if !w.is_nan() && (g.is_nan() || g > *w) {
                *w = g;
            }
        }
    }
    worst
}

/// "label value, …" for a printed line, and the labels above [`TOLERANCE`] (or NaN).
fn report(worst: &[f64; 10]) -> (String, Vec<String>) {
    let line = COMPARED.iter().zip(worst).map(|(l, w)| format!("{l} {w:.1e}")).collect::<Vec<_>>().join(", ");
    let above = COMPARED
        .iter()
        .zip(worst)
        .filter(|(_, w)| w.is_nan() || **w > TOLERANCE)
        .map(|(l, w)| format!("{l} {w:e}"))
        .collect();
    (line, above)
}

#[test]
fn dynamics_agree_with_pinocchio() {
    let Some(python) = pinocchio_python() else { return };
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
        let worst = worst_over_states(&urdf.model, &JointOrder::new(&urdf.model, &entry["joints"]), &entry["states"]);
        let (line, above) = report(&worst);
        println!("{:16} ({} joints) worst relative ∞-norm: {line}", urdf.name, urdf.model.dof());
        failures.extend(above.into_iter().map(|a| format!("{}: {a}", urdf.name)));
    }
    assert!(failures.is_empty(), "above {TOLERANCE:e}: {failures:?}");
}

/// M (row-major), C q̇ + G, G and q̈ = M⁻¹(τ − C q̇ − G) from the integrator's plant (`RigidPlant<N>`, the fixed
/// layout), at one state given in our joint order.
fn fixed_plant<const N: usize>(model: &Model, q: &[f64], dq: &[f64], tau: &[f64]) -> [Vec<f64>; 4] {
    use foftsim_sim::plant::Plant;
    use foftsim_sim::rigid::RigidPlant;
    use nalgebra::SVector;
    let plant = RigidPlant::<N>::new(model.clone()).expect("N joints");
    let (q, dq, tau) =
        (SVector::<f64, N>::from_column_slice(q), SVector::from_column_slice(dq), SVector::from_column_slice(tau));
    let (m, cq, g) = plant.terms(&q, &dq);
    let ddq = plant.acceleration(&q, &dq, &tau);
    let rows = (0..N * N).map(|k| m[(k / N, k % N)]).collect();
    [rows, (cq + g).as_slice().to_vec(), g.as_slice().to_vec(), ddq.as_slice().to_vec()]
}

/// The simulated plant of a model mismatch (`TreeDesc::changed`) against Pinocchio's model with the same changes
/// (`scripts/pinocchio_mismatch.py`: `appendBodyToJoint` at the link's frame for a payload, the joint body's inertia
/// scaled): a payload with an offset centre of mass and a full inertia at the UR5's `tool0` (a fixed child of
/// `wrist_3_link`) together with a mass and an inertia scale; a payload at the Panda's `panda_hand` (two fixed
/// joints below `panda_link7`). To ≤ 1e-10 relative, as the nominal models.
#[test]
fn mismatch_agrees_with_pinocchio() {
    use foftsim_sim::rigid::Inertia;
    use foftsim_sim::rigid::model::LinkChange;
    use nalgebra::{Matrix3, Vector3};
    let Some(python) = pinocchio_python() else { return };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    // (model, payload (link, mass, com, [ixx, iyy, izz, ixy, ixz, iyz]), scales (link, mass?, factor)).
    type Case<'a> = (&'a str, (&'a str, f64, [f64; 3], [f64; 6]), &'a [(&'a str, bool, f64)]);
    let cases: [Case; 2] = [
        (
            "ur5",
            ("tool0", 2.0, [0.01, -0.02, 0.05], [0.004, 0.003, 0.002, 0.0005, -0.0002, 0.0001]),
            &[("forearm_link", true, 1.3), ("wrist_1_link", false, 2.5), ("wrist_3_link", true, 0.7)],
        ),
        ("panda", ("panda_hand", 1.2, [0.0, 0.03, 0.08], [0.002, 0.002, 0.001, 0.0, 0.0, 0.0003]), &[]),
    ];
    let csv = |v: &[f64]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
    for (name, (link, mass, com, inertia), scales) in cases {
        let path = root.join(format!("models/{name}.urdf"));
        let mut cmd = Command::new(&python);
        cmd.arg(root.join("scripts/pinocchio_mismatch.py")).arg(&path).args(["--states", "10"]);
        cmd.arg("--payload").arg(format!("{link}:{mass}:{}:{}", csv(&com), csv(&inertia)));
        for (l, m, f) in scales {
            cmd.arg("--scale").arg(format!("{l}:{}:{f}", if *m { "mass" } else { "inertia" }));
        }
        let output = cmd.output().expect("the Pinocchio mismatch script runs");
        assert!(output.status.success(), "pinocchio_mismatch.py: {}", String::from_utf8_lossy(&output.stderr));
        let reference: Value = serde_json::from_slice(&output.stdout).expect("JSON from the script");
        let urdf = parse(&std::fs::read_to_string(&path).expect("model file")).expect("valid URDF");
        let index = |l: &str| urdf.tree.links.iter().position(|x| x.name == l).expect("a link of the model");
        let [ixx, iyy, izz, ixy, ixz, iyz] = inertia;
        let i_com = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let mut changes: Vec<(usize, LinkChange)> = scales
            .iter()
            .map(|(l, m, f)| (index(l), if *m { LinkChange::MassScale(*f) } else { LinkChange::InertiaScale(*f) }))
            .collect();
        changes.push((index(link), LinkChange::Payload(Inertia::from_com(mass, Vector3::from(com), i_com))));
        let model = Model::from_tree(&urdf.tree.changed(&changes).expect("changes"), &[]).expect("model");
        if scales.is_empty() {
            assert!(
                (model.moving_mass() - urdf.model.moving_mass() - mass).abs() < 1e-12,
                "{name}: the payload's mass"
            );
        }
        let order = JointOrder::new(&model, &reference["joints"]);
        let worst = worst_over_states(&model, &order, &reference["states"]);
        let (line, above) = report(&worst);
        println!("{name} with its mismatch: worst relative ∞-norm: {line}");
        assert!(above.is_empty(), "{name}: above {TOLERANCE:e}: {above:?}");
        // And the mismatch matters: the nominal model is far from Pinocchio's changed one.
        let s = &reference["states"][0];
        let mut g = vec![0.0; model.dof()];
        urdf.model.gravity(&mut Workspace::new(&urdf.model), &order.ours(&s["q"]), &mut g);
        assert!(rel(&g, &order.ours(&s["gravity"])) > 1e-3, "{name}: the nominal gravity is not the changed one");
    }
}
