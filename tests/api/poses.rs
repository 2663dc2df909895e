//! `GET /experiments/{id}/poses`: the arm's points along a run. The UR5's skeleton (11 points, tool0 last), every
//! pose the forward kinematics of its trajectory row, the paper's arm against its closed form with the simulated
//! plant's lengths, and the errors (404, 409 while queued, 400 naming the range of `max_points`).

use foftsim::models::{Builtins, ModelSource};
use foftsim::sim::rigid::kinematics::{Kinematics, Skeleton};
use serde_json::{Value, json};

use crate::helpers::{assert_problem, id_of, short_spec, spawn_app};

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().expect("an array").iter().map(|x| x.as_f64().expect("a number")).collect()
}

/// Pose `k` of `key` (`q` or `q_d`) as points.
fn pose(poses: &Value, key: &str, k: usize) -> Vec<Vec<f64>> {
    poses[key][k].as_array().expect("a pose").iter().map(numbers).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ur5_poses_are_the_forward_kinematics_of_the_trajectory() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&json!({"model": "ur5", "solver": {"duration": 0.5}})).await);
    app.drain().await;
    let (status, poses) = app.get_json(&format!("/experiments/{id}/poses?max_points=50")).await;
    assert_eq!(status, 200, "{poses}");
    let links: Vec<&str> =
        poses["links"].as_array().expect("links").iter().map(|l| l.as_str().expect("a name")).collect();
    assert_eq!(links.len(), 11, "{links:?}");
    for name in ["world", "shoulder_link", "wrist_3_link", "ee_link", "tool0"] {
        assert!(links.contains(&name), "{name} in {links:?}");
    }
    let segments = poses["segments"].as_array().expect("segments");
    assert_eq!(segments.len(), links.len() - 1, "a tree: one segment per point but the root");
    assert!(segments.iter().all(|s| numbers(s).iter().all(|&i| (i as usize) < links.len())));
    let t = numbers(&poses["t"]);
    assert_eq!(t.len(), 50);
    assert_eq!((t[0], t[49]), (0.0, 0.5));
    for key in ["q", "q_d"] {
        let frames = poses[key].as_array().expect("frames");
        assert_eq!(frames.len(), 50, "{key}");
        assert!(
            frames
                .iter()
                .all(|f| f.as_array().is_some_and(|p| p.len() == 11 && p.iter().all(|x| numbers(x).len() == 3)))
        );
    }

    // The first and the last pose are the forward kinematics of the first and last rows of q and q_d.
    let (_, traj) = app.get_json(&format!("/experiments/{id}/trajectory")).await;
    let resolved = Builtins.resolve("ur5").expect("ur5");
    let model = resolved.model(&[], foftsim::sim::rigid::Model::DEFAULT_GRAVITY).expect("model");
    let skeleton = Skeleton::from_tree(&resolved.urdf.tree, &model, &[]).expect("skeleton");
    let names: Vec<&str> = skeleton.points.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, links);
    let mut fk = Kinematics::new(&model);
    for (k, row) in [(0, 0), (49, 500)] {
        for key in ["q", "q_d"] {
            let q: Vec<f64> = (0..6).map(|j| traj[key][j][row].as_f64().expect("a number")).collect();
            fk.forward(&model, &q);
            for (p, got) in pose(&poses, key, k).iter().enumerate() {
                let want = skeleton.position(&fk, p);
                // Within 1e-15 m: serde_json's default float parsing (here and in reqwest) may be 1 ulp off.
                let err = got.iter().zip([want.x, want.y, want.z]).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max);
                assert!(err <= 1e-15, "{key} pose {k}, point {}: {got:?} vs {want}", links[p]);
            }
        }
    }
    // The arm moves: tool0 is not where it started by the end of the run (and not at the reference's place).
    let tool0 = links.iter().position(|l| *l == "tool0").expect("tool0");
    let (first, last) = (&pose(&poses, "q", 0)[tool0], &pose(&poses, "q", 49)[tool0]);
    assert!(first.iter().zip(last).any(|(a, b)| (a - b).abs() > 1e-3), "{first:?} {last:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_paper_arm_is_drawn_in_closed_form_with_the_simulated_lengths() {
    let app = spawn_app().await;
    let mut spec = short_spec();
    spec["plant"] = json!({"actual": {"l1": 1.2, "l2": 0.7}});
    let id = id_of(&app.submit_ok(&spec).await);
    app.drain().await;
    assert_eq!(app.experiment(&id).await["status"], "succeeded");
    // Default max_points (300) of 501 rows.
    let (status, poses) = app.get_json(&format!("/experiments/{id}/poses")).await;
    assert_eq!(status, 200, "{poses}");
    assert_eq!(poses["links"], json!(["base", "elbow", "tip"]));
    assert_eq!(poses["segments"], json!([[0, 1], [1, 2]]));
    let t = numbers(&poses["t"]);
    assert_eq!(t.len(), 300);
    let (_, traj) = app.get_json(&format!("/experiments/{id}/trajectory")).await;
    let full_t = numbers(&traj["t"]);
    let (q1, q2, d1, d2) =
        (numbers(&traj["q"][0]), numbers(&traj["q"][1]), numbers(&traj["q_d"][0]), numbers(&traj["q_d"][1]));
    let mut worst = 0.0f64;
    for (k, tk) in t.iter().enumerate() {
        let row = full_t.iter().position(|x| x == tk).expect("a stored time");
        for (key, a, b) in [("q", q1[row], q2[row]), ("q_d", d1[row], d2[row])] {
            let p = pose(&poses, key, k);
            let elbow = [1.2 * a.cos(), 0.0, 1.2 * a.sin()];
            let tip = [elbow[0] + 0.7 * (a + b).cos(), 0.0, elbow[2] + 0.7 * (a + b).sin()];
            for (got, want) in p.iter().zip([[0.0; 3], elbow, tip]) {
                worst = worst.max(got.iter().zip(want).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max));
            }
        }
    }
    assert!(worst < 1e-12, "worst {worst:e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn poses_errors_are_problems() {
    let app = spawn_app().await;
    let res = app.client.get(app.url("/experiments/00000000-0000-4000-8000-000000000000/poses")).send().await;
    assert_problem(res.expect("request"), 404).await;
    // Queued (no worker in the test app until drained): 409.
    let id = id_of(&app.submit_ok(&short_spec()).await);
    let res = app.client.get(app.url(&format!("/experiments/{id}/poses"))).send().await.expect("request");
    let p = assert_problem(res, 409).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("queued")), "{p}");
    app.drain().await;
    for bad in ["1", "5001", "0", "x"] {
        let res = app.client.get(app.url(&format!("/experiments/{id}/poses?max_points={bad}"))).send().await;
        let p = assert_problem(res.expect("request"), 400).await;
        let d = p["detail"].as_str().expect("detail");
        assert!(d.contains("max_points"), "{d}");
        if bad != "x" {
            assert!(d.contains("[2, 5000]"), "{d}");
        }
    }
    let (status, poses) = app.get_json(&format!("/experiments/{id}/poses?max_points=5000")).await;
    assert_eq!(status, 200);
    assert_eq!(poses["t"].as_array().map(Vec::len), Some(501), "every row when max_points exceeds them");
}
