//! Cancelling a queued or running experiment.

use serde_json::Value;

use crate::helpers::{Options, assert_problem, id_of, long_spec, short_spec, spawn_app, spawn_app_with};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_while_running_stops_the_worker() {
    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    sse.wait_running().await;

    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("cancel");
    assert_eq!(res.status(), 200);
    let exp: Value = res.json().await.expect("json");
    assert_eq!(exp["status"], "cancelled");
    assert!(exp["finished_at"].is_string());
    assert_eq!(exp["error"]["message"], "cancelled by request");
    let rest = sse.collect().await;
    assert_eq!(rest.last().map(|(n, _)| n.as_str()), Some("status"));

    // The only worker is free again: a short experiment runs to the end. If the long run had not stopped,
    // this would wait for minutes and hit the timeout.
    let next = id_of(&app.submit_ok(&short_spec()).await);
    let fin = app.wait_final(&next).await;
    assert_eq!(fin["status"], "succeeded");
    // The cancelled run recorded where it stopped, well before its end.
    let exp = app.experiment(&id).await;
    assert_eq!(exp["status"], "cancelled");
    let stopped_at = exp["error"]["sim_time"].as_f64().expect("sim_time recorded");
    assert!(stopped_at < 100.0, "{stopped_at}");
    let res = app.client.get(app.url(&format!("/experiments/{id}/trajectory"))).send().await.expect("request");
    assert_problem(res, 409).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_while_queued_means_it_never_runs() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&short_spec()).await);
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("cancel");
    assert_eq!(res.status(), 200);
    assert_eq!(app.state.jobs.queue_len(), 0, "removed from the queue");
    app.drain().await;
    let exp = app.experiment(&id).await;
    assert_eq!(exp["status"], "cancelled");
    assert!(exp["started_at"].is_null(), "never started");
    assert!(exp["error"]["sim_time"].is_null());
}

/// The figure the README and ARCHITECTURE.md quote: a cancel stops a running simulation within 100 ms. The core
/// polls the cancel flag once 5 ms of wall time have passed (looking at the clock every 16 steps), so the stop
/// itself takes a few milliseconds; measured here through the API is everything from the cancel's commit to the
/// only worker starting the next experiment (flag, stop, recording the stop time, claiming the next row), with
/// room for a machine busy with other builds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_run_frees_its_worker_within_100_ms() {
    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    let long = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&long).await;
    sse.wait_running().await;
    // Queued behind the long run, so the worker takes it the moment it is free.
    let next = id_of(&app.submit_ok(&short_spec()).await);

    let res = app.client.post(app.url(&format!("/experiments/{long}/cancel"))).send().await.expect("cancel");
    assert_eq!(res.status(), 200);
    let cancelled: Value = res.json().await.expect("json");
    let fin = app.wait_final(&next).await;
    assert_eq!(fin["status"], "succeeded");

    let time =
        |v: &Value| chrono::DateTime::parse_from_rfc3339(v.as_str().expect("timestamp")).expect("RFC 3339 timestamp");
    let freed_after = time(&fin["started_at"]) - time(&cancelled["finished_at"]);
    eprintln!("cancel to the next start on the same worker: {} ms", freed_after.num_milliseconds());
    assert!(freed_after.num_milliseconds() <= 100, "the worker was busy {freed_after:?} after the cancel");
}
