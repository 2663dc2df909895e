//! Listing (newest first, filtered, paginated) and deleting experiments.

use serde_json::json;

use crate::helpers::{id_of, short_spec, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn list_is_newest_first_filtered_and_paginated() {
    let app = spawn_app().await;
    let mut ids = vec![];
    for k in 0..5 {
        let spec = if k % 2 == 0 {
            short_spec()
        } else {
            json!({"controller": {"type": "ftsmc"}, "solver": {"duration": 0.5}, "metrics": {"transient_time": 0.2}})
        };
        ids.push(id_of(&app.submit_ok(&spec).await));
    }
    // Run the first two only.
    app.state.jobs.try_execute_job().await.expect("runs");
    app.state.jobs.try_execute_job().await.expect("runs");

    let mut seen = vec![];
    let mut cursor: Option<String> = None;
    let mut pages = 0;
    loop {
        let path = match &cursor {
            Some(c) => format!("/experiments?limit=2&cursor={c}"),
            None => "/experiments?limit=2".to_owned(),
        };
        let (status, page) = app.get_json(&path).await;
        assert_eq!(status, 200);
        pages += 1;
        seen.extend(page["items"].as_array().expect("items").iter().map(id_of));
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_owned()),
            None => break,
        }
    }
    assert_eq!(pages, 3);
    let newest_first: Vec<String> = ids.iter().rev().cloned().collect();
    assert_eq!(seen, newest_first);

    let (_, ftsmc) = app.get_json("/experiments?controller=ftsmc").await;
    let got: Vec<String> = ftsmc["items"].as_array().expect("items").iter().map(id_of).collect();
    assert_eq!(got, vec![ids[3].clone(), ids[1].clone()]);
    let (_, succeeded) = app.get_json("/experiments?status=succeeded").await;
    let got: Vec<String> = succeeded["items"].as_array().expect("items").iter().map(id_of).collect();
    assert_eq!(got, vec![ids[1].clone(), ids[0].clone()]);
    // Metrics appear in the list, without loading trajectories.
    assert!(succeeded["items"][0]["metrics"]["iae"].is_array());
    let (_, both) = app.get_json("/experiments?status=queued&controller=foftntsm").await;
    let got: Vec<String> = both["items"].as_array().expect("items").iter().map(id_of).collect();
    assert_eq!(got, vec![ids[4].clone(), ids[2].clone()]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delete_removes_a_finished_experiment_and_its_results() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    let res = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
    assert_eq!(res.status(), 204);
    assert_eq!(app.get_json(&format!("/experiments/{id}")).await.0, 404);
    assert_eq!(app.get_json(&format!("/experiments/{id}/trajectory")).await.0, 404);
    let left: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM trajectories").fetch_one(app.sqlite().pool()).await.expect("count");
    assert_eq!(left, 0);
}
