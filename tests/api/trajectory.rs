//! Reading the trajectory of a succeeded experiment: JSON, CSV, min/max decimation, compact storage.

use serde_json::{Value, json};

use crate::helpers::{id_of, short_spec, spawn_app};

const COLUMNS: [&str; 15] =
    ["t", "q1", "q2", "dq1", "dq2", "q_d1", "q_d2", "q_err1", "q_err2", "tau1", "tau2", "s1", "s2", "d1", "d2"];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trajectory_json_and_csv_full_and_decimated() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    let base = format!("/experiments/{id}/trajectory");

    // Full JSON: 501 samples of every column.
    let (status, full) = app.get_json(&base).await;
    assert_eq!(status, 200);
    let t = full["t"].as_array().expect("t");
    assert_eq!(t.len(), 501);
    assert_eq!(t[0], 0.0);
    assert!((t[500].as_f64().expect("f64") - 0.5).abs() < 1e-12);
    for key in ["q", "dq", "q_d", "q_err", "tau", "s", "disturbance"] {
        let joints = full[key].as_array().unwrap_or_else(|| panic!("{key}"));
        assert_eq!(joints.len(), 2, "{key}");
        assert!(joints.iter().all(|j| j.as_array().map(Vec::len) == Some(501)), "{key}");
    }

    // Full CSV: the fixed header, then one row per sample, equal to the JSON values.
    let res = app.client.get(app.url(&format!("{base}?format=csv"))).send().await.expect("request");
    assert_eq!(res.status(), 200);
    assert!(res.headers()["content-type"].to_str().expect("ascii").starts_with("text/csv"));
    let csv = res.text().await.expect("text");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], COLUMNS.join(","));
    assert_eq!(lines.len(), 502);
    let row100: Vec<f64> = lines[101].split(',').map(|v| v.parse().expect("number")).collect();
    assert_eq!(row100.len(), 15);
    assert_eq!(row100[0], t[100].as_f64().expect("f64"));
    assert_eq!(row100[9], full["tau"][0][100].as_f64().expect("f64"), "tau1 column");

    // Decimated JSON: at most max_points rows; ends kept; every column's envelope kept.
    let (status, dec) = app.get_json(&format!("{base}?max_points=100")).await;
    assert_eq!(status, 200);
    let dt = dec["t"].as_array().expect("t");
    assert_eq!(dt.len(), 100);
    assert_eq!(dt[0], 0.0);
    assert_eq!(dt[99], t[500]);
    let values = |v: &Value| -> Vec<f64> { v.as_array().expect("array").iter().filter_map(Value::as_f64).collect() };
    for key in ["q", "tau", "s", "disturbance"] {
        for j in 0..2 {
            let (f, d) = (values(&full[key][j]), values(&dec[key][j]));
            assert_eq!(d.len(), 100);
            let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            assert_eq!(max(&d), max(&f), "{key}[{j}] max kept");
            assert_eq!(min(&d), min(&f), "{key}[{j}] min kept");
        }
    }

    // Decimated CSV: an odd max_points gives the even number below it.
    let res = app.client.get(app.url(&format!("{base}?max_points=51&format=csv"))).send().await.expect("request");
    let csv = res.text().await.expect("text");
    assert_eq!(csv.lines().count(), 1 + 50);

    // max_points at or above the row count: full resolution.
    let (_, same) = app.get_json(&format!("{base}?max_points=5000")).await;
    assert_eq!(same, full);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn default_experiment_has_full_resolution_trajectory() {
    let app = spawn_app().await;
    let id = id_of(&app.submit_ok(&json!({})).await);
    app.drain().await;
    let exp = app.experiment(&id).await;
    assert_eq!(exp["status"], "succeeded", "{exp}");
    assert_eq!(exp["metrics"]["steps"], 20_000);
    let (_, traj) = app.get_json(&format!("/experiments/{id}/trajectory")).await;
    assert_eq!(traj["t"].as_array().map(Vec::len), Some(20_001));
    // Stored compactly: the blocks are well below 15 columns × 20 001 rows × 8 bytes.
    let (raw, stored): (i64, i64) = sqlx::query_as(
        "SELECT raw_bytes, (SELECT SUM(length(data)) FROM trajectory_chunks WHERE experiment_id = ?) \
         FROM trajectories WHERE experiment_id = ?",
    )
    .bind(&id)
    .bind(&id)
    .fetch_one(app.sqlite().pool())
    .await
    .expect("row");
    assert_eq!(raw, 15 * 20_001 * 8);
    assert!(stored > 0 && stored < raw, "compressed {stored} of {raw}");
}
