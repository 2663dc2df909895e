//! Streamed trajectory bodies: byte for byte what `serde_json` and `write_csv` make of the whole trajectory, for
//! results stored in blocks (several of them) and in the one blob of results stored before; full resolution and
//! decimated; and a bounded number of full-resolution reads at once.

use foftsim::api::decimate;
use foftsim::result::{Trajectory, write_csv};
use foftsim::sim::run::NoObserver;
use foftsim::spec::Limits;
use foftsim::store::codec;
use serde_json::{Value, json};

use crate::helpers::{id_of, spawn_app};

/// The body of a GET, expecting 200.
async fn body(app: &crate::helpers::TestApp, path: &str) -> Vec<u8> {
    let res = app.client.get(app.url(path)).send().await.expect("request");
    assert_eq!(res.status(), 200, "GET {path}");
    res.bytes().await.expect("body").to_vec()
}

fn csv(columns: &[(String, Vec<f64>)]) -> Vec<u8> {
    let mut out = vec![];
    write_csv(columns, &mut out).expect("csv");
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streamed_bodies_are_the_bytes_of_the_whole_trajectory() {
    let app = spawn_app().await;
    // 70 001 rows: two blocks of 65 536 rows, the second partial.
    let spec: Value = json!({"name": "blocks", "solver": {"duration": 70.0}, "metrics": {"transient_time": 1.0}, "output": {"every": 1}});
    let id = id_of(&app.submit_ok(&spec).await);
    app.drain().await;
    let stored = app.experiment(&id).await["spec"].to_string();
    let parsed = foftsim::spec::parse_json(&stored).expect("stored spec parses");
    let columns = foftsim::runner::run_spec(&parsed, &Limits::default(), &mut NoObserver).expect("runs").columns;
    assert_eq!(columns[0].1.len(), 70_001);
    assert!(columns[0].1.len() > codec::CHUNK_ROWS);
    let json_full = serde_json::to_vec(&Trajectory::from_columns(&columns)).expect("json");
    let csv_full = csv(&columns);
    let dec = decimate::min_max(&columns, 1000);
    let json_dec = serde_json::to_vec(&Trajectory::from_columns(&dec)).expect("json");
    let csv_dec = csv(&dec);

    let base = format!("/experiments/{id}/trajectory");
    let check = |label: &'static str| {
        let (app, base) = (&app, base.clone());
        let (json_full, csv_full, json_dec, csv_dec) = (&json_full, &csv_full, &json_dec, &csv_dec);
        async move {
            assert!(body(app, &base).await == *json_full, "{label}: full JSON differs");
            assert!(body(app, &format!("{base}?format=csv")).await == *csv_full, "{label}: full CSV differs");
            assert!(body(app, &format!("{base}?max_points=1000")).await == *json_dec, "{label}: decimated JSON");
            assert!(
                body(app, &format!("{base}?max_points=1000&format=csv")).await == *csv_dec,
                "{label}: decimated CSV"
            );
            assert!(body(app, &format!("{base}?max_points=100000")).await == *json_full, "{label}: max_points ≥ rows");
        }
    };
    let (blocks, chunk_rows): (i64, Option<i64>) = sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM trajectory_chunks WHERE experiment_id = ?), chunk_rows FROM trajectories \
         WHERE experiment_id = ?",
    )
    .bind(&id)
    .bind(&id)
    .fetch_one(app.sqlite().pool())
    .await
    .expect("row");
    assert_eq!((blocks, chunk_rows), (15 * 2, Some(codec::CHUNK_ROWS as i64)), "stored in blocks of rows");
    check("blocks").await;

    // The same result stored as one blob, as results were before the blocks: read the same.
    let blob = codec::encode(&columns).expect("encodes");
    let pool = app.sqlite().pool();
    sqlx::query("DELETE FROM trajectory_chunks WHERE experiment_id = ?").bind(&id).execute(pool).await.expect("delete");
    sqlx::query("UPDATE trajectories SET encoding = ?, data = ?, chunk_rows = NULL WHERE experiment_id = ?")
        .bind(&blob.encoding)
        .bind(&blob.data)
        .bind(&id)
        .execute(pool)
        .await
        .expect("update");
    check("one blob").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_resolution_reads_past_the_limit_wait_for_a_turn() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&json!({"solver": {"duration": 1.0}, "metrics": {"transient_time": 0.5}})).await);
    app.drain().await;
    let limit = app.state.store.full_reads().available_permits();
    assert!(limit >= 1);
    // Every turn taken (as by slow clients): a full read waits, and is answered once a turn is free.
    let held =
        std::sync::Arc::clone(app.state.store.full_reads()).acquire_many_owned(limit as u32).await.expect("permits");
    let url = app.url(&format!("/experiments/{id}/trajectory"));
    let pending = tokio::spawn({
        let client = app.client.clone();
        async move { client.get(url).send().await.expect("request").status().as_u16() }
    });
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    assert!(!pending.is_finished(), "a full read past the limit waits");
    // A decimated read is not limited.
    let (status, _) = app.get_json(&format!("/experiments/{id}/trajectory?max_points=100")).await;
    assert_eq!(status, 200);
    drop(held);
    assert_eq!(pending.await.expect("joins"), 200);
}
