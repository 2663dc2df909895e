//! Requests that race each other: a trajectory read against the delete of its experiment (a 404, or the whole
//! trajectory; never a 500 or a body cut short).

use serde_json::json;

use crate::helpers::{id_of, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_trajectory_read_racing_a_delete_is_200_or_404() {
    let app = spawn_app().await;
    let spec = json!({"name": "race", "solver": {"duration": 1.0}, "metrics": {"transient_time": 0.5}});
    let mut seen = std::collections::BTreeMap::<u16, usize>::new();
    for _ in 0..40 {
        let id = id_of(&app.submit_ok(&spec).await);
        app.drain().await;
        let traj = app.url(&format!("/experiments/{id}/trajectory"));
        let gets: Vec<_> = (0..4)
            .map(|k| {
                let (client, url) =
                    (app.client.clone(), if k % 2 == 0 { traj.clone() } else { format!("{traj}?format=csv") });
                tokio::spawn(async move {
                    let res = client.get(url).send().await.expect("request");
                    let status = res.status().as_u16();
                    // A body once begun is whole: it comes from the snapshot that found the experiment.
                    let body = res.text().await.expect("a complete body");
                    if status == 200 {
                        if k % 2 == 0 {
                            let v: serde_json::Value = serde_json::from_str(&body).expect("whole JSON");
                            assert_eq!(v["t"].as_array().map(Vec::len), Some(1001));
                        } else {
                            assert_eq!(body.lines().count(), 1 + 1001, "whole CSV");
                        }
                    }
                    status
                })
            })
            .collect();
        let delete = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("request");
        assert_eq!(delete.status(), 204);
        for g in gets {
            let status = g.await.expect("joins");
            assert!(status == 200 || status == 404, "a read racing a delete answered {status}");
            *seen.entry(status).or_default() += 1;
        }
        let after = app.client.get(&traj).send().await.expect("request");
        assert_eq!(after.status(), 404);
    }
    println!("trajectory reads racing deletes: {seen:?}");
}
