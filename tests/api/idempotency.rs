//! The Idempotency-Key header of a submission.

use serde_json::Value;

use crate::helpers::{assert_problem, id_of, spawn_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idempotency_key_returns_the_same_experiment() {
    let app = spawn_app().await;
    let send = |key: &'static str, body: &'static str| {
        app.client
            .post(app.url("/experiments"))
            .header("content-type", "application/json")
            .header("idempotency-key", key)
            .body(body)
            .send()
    };
    let first = send("k-1", r#"{"name": "a", "solver": {"duration": 0.5}, "metrics": {"transient_time": 0.2}}"#)
        .await
        .expect("req");
    assert_eq!(first.status(), 202);
    let first: Value = first.json().await.expect("json");
    // Same key, same spec (other whitespace, a default spelled out): the same experiment, 200.
    let again =
        send("k-1", r#"{ "metrics": {"transient_time": 0.2}, "solver": {"duration": 0.5, "dt": 0.001}, "name": "a" }"#)
            .await
            .expect("req");
    assert_eq!(again.status(), 200);
    assert_eq!(again.headers()["location"].to_str().expect("ascii"), format!("/experiments/{}", id_of(&first)));
    let again: Value = again.json().await.expect("json");
    assert_eq!(again["id"], first["id"]);
    // Same key, other spec: refused.
    let other = send("k-1", r#"{"name": "b"}"#).await.expect("req");
    let p = assert_problem(other, 422).await;
    assert_eq!(p["type"], "urn:foftsim:problem:idempotency-key-reused");
    // Other key: a new experiment.
    let new = send("k-2", r#"{"name": "a", "solver": {"duration": 0.5}, "metrics": {"transient_time": 0.2}}"#)
        .await
        .expect("req");
    assert_eq!(new.status(), 202);
    let (_, list) = app.get_json("/experiments").await;
    assert_eq!(list["items"].as_array().map(Vec::len), Some(2));
    assert_eq!(app.state.jobs.queue_len(), 2, "the replay queued nothing");
    // Concurrent retries with one key create one experiment.
    let futs: Vec<_> = (0..8).map(|_| send("k-3", "{}")).collect();
    let results = futures_util::future::join_all(futs).await;
    let ids: std::collections::BTreeSet<String> = futures_util::future::join_all(
        results.into_iter().map(|r| async { id_of(&r.expect("req").json::<Value>().await.expect("json")) }),
    )
    .await
    .into_iter()
    .collect();
    assert_eq!(ids.len(), 1, "{ids:?}");
    // A bad key is a bad request.
    let res = send("", "{}").await.expect("req");
    assert_problem(res, 400).await;
}
