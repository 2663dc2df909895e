//! Forward kinematics (`foftsim_sim::rigid::kinematics`) against Pinocchio's `framesForwardKinematics` on the UR5,
//! the Panda (fingers locked at 0.02 m, as foftsim does by default, and free) and the double pendulum: every body's
//! placement against `oMi`, every point of the skeleton against `oMf` of the link of that name (or, for a
//! centre-of-mass point, `oMi` applied to the joint's inertia lever), to ≤ 1e-12 m; and the paper's arm against its
//! closed form. No call allocates once the workspace is built.
//!
//! The reference comes from `scripts/pinocchio_kinematics.py`, run with the python of `scripts/pinocchio-venv.sh`
//! (FOFTSIM_PINOCCHIO_PYTHON, set by scripts/test); without it the Pinocchio test is skipped, except under CI=true.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::process::Command;

use foftsim_sim::rigid::kinematics::{Kinematics, Skeleton, two_link_points};
use foftsim_urdf::{builtin, parse};
use nalgebra::{Matrix3, Vector3};
use serde_json::Value;

const TOLERANCE: f64 = 1e-12;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// Counts the allocations of the calling thread, so tests running in parallel do not see each other's.
struct Counting;

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn vector3(v: &Value) -> Vector3<f64> {
    let a: Vec<f64> = v.as_array().expect("an array").iter().map(|x| x.as_f64().expect("a number")).collect();
    Vector3::new(a[0], a[1], a[2])
}

fn matrix3(v: &Value) -> Matrix3<f64> {
    let rows: Vec<Vector3<f64>> = v.as_array().expect("rows").iter().map(vector3).collect();
    Matrix3::from_rows(&[rows[0].transpose(), rows[1].transpose(), rows[2].transpose()])
}

#[test]
fn kinematics_agree_with_pinocchio() {
    let Some(python) = std::env::var_os("FOFTSIM_PINOCCHIO_PYTHON") else {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "FOFTSIM_PINOCCHIO_PYTHON is not set under CI=true: run through scripts/test, which installs Pinocchio"
        );
        eprintln!("skipped: FOFTSIM_PINOCCHIO_PYTHON is not set (scripts/test sets it; see scripts/pinocchio-venv.sh)");
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let fingers: &[(&str, f64)] = &[("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.02)];
    let cases: [(&str, &[(&str, f64)]); 4] =
        [("ur5", &[]), ("panda", fingers), ("panda", &[]), ("double_pendulum", &[])];
    let args: Vec<String> = cases
        .iter()
        .map(|(m, locked)| {
            let path = root.join(format!("models/{m}.urdf")).display().to_string();
            let lock: Vec<String> = locked.iter().map(|(j, v)| format!("{j}={v}")).collect();
            if lock.is_empty() { path } else { format!("{path}@{}", lock.join(",")) }
        })
        .collect();
    let output = Command::new(&python)
        .arg(root.join("scripts/pinocchio_kinematics.py"))
        .args(["--states", "20", "--seed", "20261215"])
        .args(&args)
        .output()
        .expect("the Pinocchio kinematics script runs");
    assert!(output.status.success(), "pinocchio_kinematics.py failed: {}", String::from_utf8_lossy(&output.stderr));
    let reference: Value = serde_json::from_slice(&output.stdout).expect("JSON from the script");
    println!("Pinocchio {}", reference["pinocchio"]);
    for (entry, (name, locked)) in reference["models"].as_array().expect("models").iter().zip(cases) {
        let urdf = parse(builtin(name).expect("built in")).expect("a valid URDF");
        let model = urdf.model_locked(locked).expect("the model");
        let skeleton = Skeleton::from_tree(&urdf.tree, &model, locked).expect("the skeleton");
        let n = model.dof();
        let pin_joints: Vec<&str> =
            entry["joints"].as_array().expect("joints").iter().map(|v| v.as_str().expect("a name")).collect();
        let pin_frames: Vec<&str> =
            entry["frames"].as_array().expect("frames").iter().map(|v| v.as_str().expect("a name")).collect();
        assert_eq!(pin_joints.len(), n, "{name}: joint count");
        // Pinocchio's joint k for our body i.
        let perm: Vec<usize> = model
            .joint_names()
            .iter()
            .map(|j| pin_joints.iter().position(|p| p == j).unwrap_or_else(|| panic!("{j} not in Pinocchio's model")))
            .collect();
        // Every leaf link of the URDF is drawn (tool0, the fingers, the hand's TCP).
        for leaf in ["tool0", "panda_hand_tcp", "panda_leftfinger", "link2"] {
            if pin_frames.contains(&leaf) {
                assert!(skeleton.points.iter().any(|p| p.name == leaf), "{name}: {leaf} is not a point");
            }
        }
        let mut fk = Kinematics::new(&model);
        let (mut worst_body, mut worst_point, mut checked) = (0.0f64, 0.0f64, 0);
        for s in entry["states"].as_array().expect("states") {
            let theta: Vec<f64> = s["q"].as_array().expect("q").iter().map(|x| x.as_f64().expect("a number")).collect();
            let q: Vec<f64> = perm.iter().map(|&k| theta[k]).collect();
            fk.forward(&model, &q);
            for (i, &k) in perm.iter().enumerate() {
                let oi = &s["joints"][k];
                worst_body = worst_body.max((fk.position(i) - vector3(&oi["t"])).amax());
                worst_body = worst_body.max((fk.rotation(i) - matrix3(&oi["r"])).amax());
            }
            for (p, point) in skeleton.points.iter().enumerate() {
                let got = skeleton.position(&fk, p);
                let err = if let Some(link) = point.name.strip_suffix(" (centre of mass)") {
                    let b = point.body.expect("a centre of mass moves with a body");
                    assert!(skeleton.points.iter().any(|o| o.name == link), "{link}");
                    (got - vector3(&s["coms"][perm[b]])).amax()
                } else {
                    let f = pin_frames
                        .iter()
                        .position(|f| *f == point.name)
                        .unwrap_or_else(|| panic!("{name}: point {} is no frame of Pinocchio's", point.name));
                    let of = &s["frames"][f];
                    let rot = (skeleton.rotation(&fk, p) - matrix3(&of["r"])).amax();
                    (got - vector3(&of["t"])).amax().max(rot)
                };
                worst_point = worst_point.max(err);
                checked += 1;
            }
        }
        println!(
            "{name:16} ({n} joints, {} points, {checked} checked) worst |Δ|: bodies {worst_body:.1e}, points \
             {worst_point:.1e}",
            skeleton.points.len()
        );
        assert!(worst_body <= TOLERANCE && worst_point <= TOLERANCE, "{name}: above {TOLERANCE:e}");
    }
}

#[test]
fn the_paper_arm_is_its_closed_form() {
    let urdf = parse(builtin("paper_arm").expect("built in")).expect("valid");
    let model = &urdf.model;
    let mut skeleton = Skeleton::from_tree(&urdf.tree, model, &[]).expect("skeleton");
    let names: Vec<&str> = skeleton.points.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["base", "link1", "link2", "link2 (centre of mass)"]);
    // Table 1: l₁ = l₂ = 1 m; the URDF gives no length for link 2, so its tip is added at l₂ along its x axis.
    let tip = skeleton.add_point("tip", Some(1), Vector3::new(1.0, 0.0, 0.0), 2);
    let mut fk = Kinematics::new(model);
    let mut worst = 0.0f64;
    for k in 0..50 {
        let q = [-3.0 + 0.13 * k as f64, 2.5 - 0.11 * k as f64];
        fk.forward(model, &q);
        let [base, elbow, end] = two_link_points(1.0, 1.0, q[0], q[1]);
        worst = worst.max((skeleton.position(&fk, 0) - base).amax());
        worst = worst.max((skeleton.position(&fk, 2) - elbow).amax());
        worst = worst.max((skeleton.position(&fk, tip) - end).amax());
        // The centre of mass of link 2 is r₂ = 0.85 m along it.
        let com = elbow + (end - elbow) * 0.85;
        worst = worst.max((skeleton.position(&fk, 3) - com).amax());
    }
    assert!(worst < 1e-14, "worst {worst:e}");
}

#[test]
fn forward_kinematics_does_not_allocate() {
    let urdf = parse(builtin("panda").expect("built in")).expect("valid");
    let model = &urdf.model;
    let skeleton = Skeleton::from_tree(&urdf.tree, model, &[]).expect("skeleton");
    let mut fk = Kinematics::new(model);
    let mut out = vec![Vector3::zeros(); skeleton.points.len()];
    let q = vec![0.3; model.dof()];
    let before = ALLOCATIONS.with(Cell::get);
    for _ in 0..10 {
        fk.forward(model, &q);
        skeleton.positions(&fk, &mut out);
    }
    let after = ALLOCATIONS.with(Cell::get);
    assert!(out.iter().all(|p| p.iter().all(|x| x.is_finite())));
    assert_eq!(after - before, 0, "allocations in 10 calls");
}
