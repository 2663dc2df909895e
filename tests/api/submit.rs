//! Submitting an experiment: accepted, queued, run to success; a full queue refuses without storing.

use serde_json::Value;

use crate::helpers::{Options, assert_problem, id_of, short_spec, spawn_app, spawn_app_with};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_then_poll_to_success() {
    let app = spawn_app().await;
    let res = app.submit(&short_spec()).await;
    assert_eq!(res.status(), 202);
    let location = res.headers()["location"].to_str().expect("ascii").to_owned();
    let exp: Value = res.json().await.expect("json");
    let id = id_of(&exp);
    assert_eq!(location, format!("/experiments/{id}"));
    assert_eq!(exp["status"], "queued");
    assert_eq!(exp["progress"], 0.0);
    assert_eq!(exp["name"], "short");
    assert!(exp["metrics"].is_null() && exp["error"].is_null() && exp["started_at"].is_null());
    assert_eq!(exp["links"]["trajectory"], format!("/experiments/{id}/trajectory"));
    assert_eq!(exp["links"]["events"], format!("/experiments/{id}/events"));
    assert_eq!(exp["links"]["cancel"], format!("/experiments/{id}/cancel"));
    // The normalised spec has every default filled in.
    assert_eq!(exp["spec"]["controller"]["type"], "foftntsm");
    assert_eq!(exp["spec"]["controller"]["beta"], 0.9);
    assert_eq!(exp["spec"]["solver"]["dt"], 0.001);

    assert_eq!(app.experiment(&id).await["status"], "queued");
    assert_eq!(app.drain().await, 1);

    let done = app.experiment(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["metrics"]["steps"], 500);
    assert_eq!(done["metrics"]["iae"].as_array().map(Vec::len), Some(2));
    assert!(done["error"].is_null());
    let (created, started, finished) = (
        done["created_at"].as_str().expect("created"),
        done["started_at"].as_str().expect("started"),
        done["finished_at"].as_str().expect("finished"),
    );
    assert!(created <= started && started <= finished, "{created} {started} {finished}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_queue_answers_503_with_retry_after_and_drops_nothing() {
    let app = spawn_app_with(Options { queue_capacity: 2, ..Options::default() }).await;
    let a = id_of(&app.submit_ok(&short_spec()).await);
    let b = id_of(&app.submit_ok(&short_spec()).await);
    let res = app.submit(&short_spec()).await;
    let retry: u64 = res.headers()["retry-after"].to_str().expect("ascii").parse().expect("seconds");
    assert!(retry >= 1);
    let p = assert_problem(res, 503).await;
    assert_eq!(p["type"], "urn:foftsim:problem:queue-full");
    let (_, list) = app.get_json("/experiments").await;
    assert_eq!(list["items"].as_array().map(Vec::len), Some(2), "the refused one was not stored");

    // One place frees up after one job runs.
    let jobs = app.state.jobs.clone();
    jobs.try_execute_job().await.expect("runs");
    let c = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    for id in [a, b, c] {
        assert_eq!(app.experiment(&id).await["status"], "succeeded");
    }
}
