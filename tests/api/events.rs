//! Server-Sent Events of one experiment: progress events, then one final status, then the end of the stream.

use serde_json::json;
use std::time::Duration;

use crate::helpers::{Options, id_of, long_spec, short_spec, spawn_app, spawn_app_with};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sse_sends_progress_then_one_final_status_then_ends() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&json!({"solver": {"duration": 5.0}, "metrics": {"transient_time": 1.0}})).await);
    let sse = app.events(&id).await;
    // The stream is open and has sent its first progress event; now let a worker run the experiment.
    let collector = tokio::spawn(sse.collect());
    // The subscription happened before the response headers were sent, so draining now cannot miss the end.
    app.drain().await;
    let events = collector.await.expect("joins");
    let names: Vec<&str> = events.iter().map(|(n, _)| n.as_str()).collect();
    assert!(names.len() >= 2, "{names:?}");
    assert_eq!(names.last(), Some(&"status"), "{names:?}");
    assert!(names[..names.len() - 1].iter().all(|n| *n == "progress"), "{names:?}");
    let mut last = -1.0;
    for (_, data) in &events[..events.len() - 1] {
        assert_eq!(data["id"], id.as_str());
        assert!(data["status"] == "queued" || data["status"] == "running", "{data}");
        let p = data["progress"].as_f64().expect("progress");
        assert!((0.0..=1.0).contains(&p) && p >= last, "progress {p} after {last}");
        last = p;
    }
    let (_, fin) = events.last().expect("final");
    assert_eq!(fin["id"], id.as_str());
    assert_eq!(fin["status"], "succeeded");
    assert_eq!(fin["metrics"]["steps"], 5000);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sse_of_a_finished_experiment_sends_its_status_at_once() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    let events = app.events(&id).await.collect().await;
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(events[0].0, "status");
    assert_eq!(events[0].1["status"], "succeeded");
    assert_eq!(events[0].1, app.experiment(&id).await);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sse_reports_running_progress_from_a_worker() {
    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    // Wait (bounded) for a progress event with status running and progress above zero.
    let seen = tokio::time::timeout(Duration::from_secs(30), async {
        while let Some((name, data)) = sse.next_event().await {
            assert_eq!(name, "progress");
            if data["status"] == "running" && data["progress"].as_f64().unwrap_or(0.0) > 0.0 {
                return data;
            }
        }
        panic!("stream ended early");
    })
    .await
    .expect("progress within 30 s");
    assert_eq!(seen["id"], id.as_str());
    // GET shows the live progress too.
    let exp = app.experiment(&id).await;
    assert_eq!(exp["status"], "running");
    assert!(exp["progress"].as_f64().unwrap_or(0.0) > 0.0, "{exp}");
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("cancel");
    assert_eq!(res.status(), 200);
    let rest = sse.collect().await;
    assert_eq!(rest.last().map(|(n, d)| (n.as_str(), d["status"].clone())), Some(("status", json!("cancelled"))));
}
