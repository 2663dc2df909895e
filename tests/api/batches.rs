//! Study children claimed and committed in batches: a held batch goes back to `queued` at shutdown and runs
//! again, a cancel while a batch is held drops it at once, results committed in batches are all there after a
//! restart, and the store's batch methods skip what a cancel took.

use std::time::Duration;

use serde_json::{Value, json};

use crate::helpers::{Options, TestApp, spawn_app, spawn_app_with};
use foftsim::store::studies::{ChildOutcome, FinishedChild};

/// A study of three children in claim order: one of minutes (100 000 steps of the full-memory operator) and two
/// of 200 steps. One worker that has claimed them all runs the first and holds the other two.
fn long_then_short() -> Value {
    json!({
        "name": "held",
        "base": {"solver": {"fractional_method": "exact"}, "metrics": {"transient_time": 0.1, "settling_tolerance": 0.05}},
        "axes": [{"pointer": "/solver/duration", "values": [100.0, 0.2, 0.2]}]
    })
}

/// Runs a few tiny single experiments so that the mean run time is known and small: a worker then claims many
/// children at a time.
async fn warm_up(app: &TestApp) {
    for _ in 0..3 {
        let exp = app.submit_ok(&json!({"solver": {"duration": 0.05}, "metrics": {"transient_time": 0.01}})).await;
        let done = app.wait_final(exp["id"].as_str().expect("id")).await;
        assert_eq!(done["status"], "succeeded");
    }
}

async fn submit_study(app: &TestApp, body: &Value) -> String {
    let res = app.client.post(app.url("/studies")).json(body).send().await.expect("request");
    let code = res.status();
    let study: Value = res.json().await.expect("json");
    assert_eq!(code, 202, "{study}");
    study["id"].as_str().expect("id").to_owned()
}

/// Waits until the study has `n` children `running` (claimed) on disk.
async fn wait_running(app: &TestApp, id: &str, n: u64) -> Value {
    for _ in 0..300 {
        let (_, s) = app.get_json(&format!("/studies/{id}")).await;
        if s["counts"]["running"] == n {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("the study never had {n} children running");
}

/// (cell, id, status, attempts, started_at is null, error_sim_time) of a study's children, read from the file.
async fn children(pool: &sqlx::SqlitePool, id: &str) -> Vec<(i64, String, String, i64, bool, Option<f64>)> {
    sqlx::query_as(
        "SELECT study_cell, id, status, attempts, started_at IS NULL, error_sim_time FROM experiments \
         WHERE study_id = ? ORDER BY study_cell",
    )
    .bind(id)
    .fetch_all(pool)
    .await
    .expect("children")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_held_batch_goes_back_to_the_queue_at_shutdown_and_runs_again() {
    let app = spawn_app_with(Options { workers: 1, shutdown_grace: Duration::ZERO, ..Options::default() }).await;
    warm_up(&app).await;
    let id = submit_study(&app, &long_then_short()).await;
    // One worker, three children `running` on disk: one claim took them all.
    wait_running(&app, &id, 3).await;
    let dir = tokio::time::timeout(Duration::from_secs(30), app.stop()).await.expect("stops promptly");

    // Before any recovery: all three are queued again, their starts not counted (the long one was interrupted,
    // the held ones never started).
    let url = format!("sqlite://{}", dir.path().join("test.db").display());
    let store = foftsim::store::Store::connect(&url).await.expect("opens");
    let rows = children(store.pool(), &id).await;
    assert_eq!(rows.len(), 3);
    for (cell, _, status, attempts, not_started, _) in &rows {
        assert_eq!((status.as_str(), *attempts, *not_started), ("queued", 0, true), "child of cell {cell}");
    }
    store.close().await;

    // After the restart they run again (the long one is cancelled here, not waited for).
    let app = spawn_app_with(Options { dir: Some(dir), ..Options::default() }).await;
    let res = app.client.post(app.url(&format!("/experiments/{}/cancel", rows[0].1))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    assert_eq!(app.drain().await, 2);
    let (_, s) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(s["status"], "succeeded", "{s}");
    assert_eq!(s["counts"], json!({"queued": 0, "running": 0, "succeeded": 2, "failed": 0, "cancelled": 1}));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_while_a_batch_is_held_drops_the_held_children_at_once() {
    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    warm_up(&app).await;
    let id = submit_study(&app, &long_then_short()).await;
    wait_running(&app, &id, 3).await;
    let rows = children(app.sqlite().pool(), &id).await;

    // One held child cancelled on its own: final at once.
    let res = app.client.post(app.url(&format!("/experiments/{}/cancel", rows[2].1))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    let exp: Value = res.json().await.expect("json");
    assert_eq!(exp["status"], "cancelled");
    // Then the study: the running child stops, the other held one never runs.
    let res = app.client.post(app.url(&format!("/studies/{id}/cancel"))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    let s: Value = res.json().await.expect("json");
    assert_eq!(s["status"], "cancelled");
    assert_eq!(s["counts"], json!({"queued": 0, "running": 0, "succeeded": 0, "failed": 0, "cancelled": 3}));

    // The one worker is free at once: a new experiment runs to the end (each held child would have taken as
    // long as this one, the long one minutes).
    let exp = app.submit_ok(&json!({"solver": {"duration": 0.05}, "metrics": {"transient_time": 0.01}})).await;
    let done = tokio::time::timeout(Duration::from_secs(20), app.wait_final(exp["id"].as_str().expect("id")))
        .await
        .expect("the worker is free");
    assert_eq!(done["status"], "succeeded");
    let rows = children(app.sqlite().pool(), &id).await;
    assert!(rows[0].5.is_some_and(|t| t > 0.0 && t < 100.0), "the running child stopped part-way: {rows:?}");
    for row in &rows[1..] {
        assert_eq!((row.2.as_str(), row.5), ("cancelled", None), "a held child never ran: {row:?}");
    }
    assert_eq!(app.state.jobs.batch_stats().children, 0, "no child's result was committed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_committed_in_batches_are_all_there_after_a_restart() {
    let app = spawn_app_with(Options { workers: 2, ..Options::default() }).await;
    let writes_before = app.sqlite().write_transactions();
    let body = json!({
        "name": "mc",
        "base": {"solver": {"duration": 0.3}, "metrics": {"transient_time": 0.1, "settling_tolerance": 0.05}, "noise": {}},
        "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
        "replicates": {"count": 20, "base_seed": 7}
    });
    let id = submit_study(&app, &body).await;
    let mut s = Value::Null;
    for _ in 0..600 {
        s = app.get_json(&format!("/studies/{id}")).await.1;
        if s["status"] == "succeeded" {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(s["status"], "succeeded", "{s}");
    let stats = app.state.jobs.batch_stats();
    assert_eq!(stats.children, 40);
    assert!(stats.largest >= 2 && stats.commits < 40, "results were committed together: {stats:?}");
    // Claims, commits, the study's rows and its end: well under the three write transactions per child of one
    // claim, one commit and one finalisation check each.
    let writes = app.sqlite().write_transactions() - writes_before;
    assert!(writes < 60, "{writes} write transactions for 40 children");
    let (_, runs) = app.get_json(&format!("/studies/{id}/runs?limit=1000")).await;
    let (_, summary) = app.get_json(&format!("/studies/{id}/summary")).await;
    let dir = app.stop().await;

    let app = spawn_app_with(Options { dir: Some(dir), ..Options::default() }).await;
    let (_, after) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(after["counts"], json!({"queued": 0, "running": 0, "succeeded": 40, "failed": 0, "cancelled": 0}));
    assert_eq!(app.get_json(&format!("/studies/{id}/runs?limit=1000")).await.1, runs, "every result, unchanged");
    assert_eq!(app.get_json(&format!("/studies/{id}/summary")).await.1, summary);
    assert_eq!(app.drain().await, 0, "nothing runs again");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_batch_commit_skips_a_child_cancelled_meanwhile_and_ends_its_study() {
    let app = spawn_app().await;
    let id = submit_study(
        &app,
        &json!({"replicates": {"count": 4}, "base": {"solver": {"duration": 0.2}, "metrics": {"transient_time": 0.1}, "noise": {}}}),
    )
    .await;
    let store = app.sqlite().clone();
    let now = foftsim::store::now();
    let claimed = store.claim_children(3, now).await.expect("claims");
    assert_eq!(claimed.len(), 3);
    let (_, runs) = app.get_json(&format!("/studies/{id}/runs")).await;
    let oldest: Vec<&str> = runs["items"].as_array().expect("items")[..3]
        .iter()
        .map(|r| r["experiment_id"].as_str().expect("id"))
        .collect();
    let ids: Vec<String> = claimed.iter().map(|c| c.id.to_string()).collect();
    assert_eq!(ids, oldest, "the oldest three, oldest first");
    // The second is cancelled before the batch commits.
    let res = app.client.post(app.url(&format!("/experiments/{}/cancel", ids[1]))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    let failed = |c: &foftsim::store::studies::ClaimedChild| FinishedChild {
        id: c.id,
        study_id: c.study_id,
        outcome: ChildOutcome::Failed { message: "batch test".into(), sim_time: Some(0.1) },
    };
    let batch: Vec<FinishedChild> = claimed.iter().map(failed).collect();
    let out = store.finish_children(&batch, now).await.expect("commits");
    assert_eq!(out.applied, vec![true, false, true]);
    assert!(out.finalizing.is_empty(), "one child is still queued");
    assert_eq!(app.experiment(&ids[1]).await["status"], "cancelled", "the cancel stands");
    assert_eq!(app.experiment(&ids[0]).await["error"]["message"], "batch test");

    let last = store.claim_children(3, now).await.expect("claims");
    assert_eq!(last.len(), 1);
    let out = store.finish_children(&[failed(&last[0])], now).await.expect("commits");
    assert_eq!(out.finalizing, vec![id.parse::<uuid::Uuid>().expect("uuid")], "the study's last child ends it");
    assert!(store.claim_children(3, now).await.expect("claims").is_empty());
}
