//! Experiments on a URDF model through `POST /experiments`: the UR5 runs to success with six joints in the
//! metrics and the trajectory; a vector of the wrong length is a 422 naming the pointer and the joints; a model
//! mismatch (a payload the controller does not know of) is stored in the spec and changes the run.

use serde_json::json;

use crate::helpers::{assert_problem, id_of, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ur5_experiment_runs_end_to_end() {
    let app = spawn_app().await;
    let spec = json!({"name": "ur5", "model": "ur5", "solver": {"duration": 0.5},
                      "robot": {"torque_limit": "urdf", "gains": {"k1": [28, 28, 28, 20, 20, 20]}}});
    let exp = app.submit_ok(&spec).await;
    let id = id_of(&exp);
    assert_eq!(exp["spec"]["model"], "ur5");
    assert_eq!(exp["spec"]["robot"]["torque_limit"], "urdf");
    assert!(exp["spec"].get("plant").is_none(), "{}", exp["spec"]);
    assert_eq!(app.drain().await, 1);
    let done = app.experiment(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["metrics"]["iae"].as_array().map(Vec::len), Some(6));
    assert_eq!(done["metrics"]["joints"][5], "wrist_3_joint");
    assert!(done["metrics"]["joint_limit_violation"].is_null());
    let (status, traj) = app.get_json(&format!("/experiments/{id}/trajectory")).await;
    assert_eq!(status, 200);
    assert_eq!(traj["q"].as_array().map(Vec::len), Some(6));
    assert_eq!(traj["tau"][5].as_array().map(Vec::len), Some(501));
    let csv = app.get_text(&format!("/experiments/{id}/trajectory?format=csv")).await;
    let header = csv.lines().next().expect("header");
    assert!(header.starts_with("t,q1,q2,q3,q4,q5,q6,dq1,") && header.ends_with(",d5,d6"), "{header}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_joint_count_is_a_422_naming_the_joints() {
    let app = spawn_app().await;
    let res = app.submit(&json!({"model": "ur5", "robot": {"initial_state": {"dq": [0, 0]}}})).await;
    let p = assert_problem(res, 422).await;
    let e = &p["errors"][0];
    assert_eq!(e["pointer"], "/robot/initial_state/dq", "{p}");
    let m = e["message"].as_str().expect("message");
    assert!(m.contains("exactly 6 entries") && m.contains("shoulder_pan_joint"), "{m}");
    let res = app.submit(&json!({"model": "nope"})).await;
    let p = assert_problem(res, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/model", "{p}");
}

/// `POST /experiments` on the UR5 with a 2 kg payload at `tool0`: the normalised spec echoes `mismatch`, the run
/// succeeds with a larger (bounded) tracking error than the nominal run; an unknown link is a 422 at its pointer
/// naming the model's links.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_payload_mismatch_runs_and_an_unknown_link_is_a_422() {
    let app = spawn_app().await;
    let base = json!({"model": "ur5", "solver": {"duration": 1.5}, "metrics": {"transient_time": 1}});
    let mut loaded = base.clone();
    loaded["robot"] = json!({"mismatch": {"payload": {"link": "tool0", "mass": 2, "com": [0, 0, 0.05]}}});
    let (a, b) = (id_of(&app.submit_ok(&base).await), app.submit_ok(&loaded).await);
    assert_eq!(b["spec"]["robot"]["mismatch"]["payload"]["com"], json!([0.0, 0.0, 0.05]), "{}", b["spec"]);
    assert_eq!(b["spec"]["robot"]["mismatch"]["inertia_scale"], json!([]));
    let b = id_of(&b);
    assert_eq!(app.drain().await, 2);
    let (a, b) = (app.experiment(&a).await, app.experiment(&b).await);
    assert_eq!((a["status"].as_str(), b["status"].as_str()), (Some("succeeded"), Some("succeeded")), "{b}");
    let worst = |e: &serde_json::Value| {
        e["metrics"]["max_abs_error_after_transient"]
            .as_array()
            .expect("array")
            .iter()
            .filter_map(|x| x.as_f64())
            .fold(0.0, f64::max)
    };
    assert!(worst(&b) > 5.0 * worst(&a) && worst(&b) < 0.05, "nominal {}, with the payload {}", worst(&a), worst(&b));
    let res =
        app.submit(&json!({"model": "ur5", "robot": {"mismatch": {"payload": {"link": "gripper", "mass": 2}}}})).await;
    let p = assert_problem(res, 422).await;
    let e = &p["errors"][0];
    assert_eq!(e["pointer"], "/robot/mismatch/payload/link", "{p}");
    let m = e["message"].as_str().expect("message");
    assert!(m.contains("must name a link of model `ur5`") && m.contains("tool0") && m.contains("`gripper`"), "{m}");
}
