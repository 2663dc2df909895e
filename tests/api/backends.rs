//! The core of the HTTP contract on both stores (issue 10): each test below runs on a temporary SQLite file with
//! the in-process queue, and on a fresh database of the throwaway PostgreSQL cluster with `--workers 0`, where the
//! API owns no queue (a submission is a `queued` row; `drain()` claims from the database as a worker process
//! would, under a lease, fenced). Submit, get, list with its cursor, cancel, delete, idempotency, trajectory,
//! events, studies and models; then what only PostgreSQL has: progress read from the row, a cancel that fences a
//! claim held elsewhere, NOTIFY on submit and cancel, and `/readyz` naming why the database cannot serve.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::helpers::{Db, Options, TestApp, assert_problem, id_of, long_spec, on_both, short_spec, spawn_on};

on_both!(
    submit_get_list_and_delete,
    idempotency,
    cancel_of_a_queued_run,
    a_cancel_fences_a_claim_held_elsewhere,
    trajectory,
    events_follow_a_run_to_its_status,
    progress_and_cancel_of_a_running_run,
    studies,
    models,
);

async fn app(db: Db) -> Option<TestApp> {
    spawn_on(db, Options::default()).await
}

async fn delete(app: &TestApp, path: &str) -> reqwest::Response {
    app.client.delete(app.url(path)).send().await.expect("request")
}

async fn post(app: &TestApp, path: &str) -> reqwest::Response {
    app.client.post(app.url(path)).send().await.expect("request")
}

async fn submit_get_list_and_delete(db: Db) {
    let Some(app) = app(db).await else { return };
    assert_eq!(app.db(), db);
    let a = app.submit_ok(&short_spec()).await;
    assert_eq!(a["status"], "queued");
    let b = app
        .submit_ok(&json!({"name": "b", "controller": {"type": "ftsmc"}, "solver": {"duration": 0.3},
                                  "metrics": {"transient_time": 0.1}}))
        .await;
    let c = app.submit_ok(&short_spec()).await;
    // Queued, not yet run: a delete is refused.
    let p = assert_problem(delete(&app, &format!("/experiments/{}", id_of(&c))).await, 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:not-finished");
    assert_eq!(app.drain().await, 3);
    let got = app.experiment(&id_of(&a)).await;
    assert_eq!(got["status"], "succeeded", "{got}");
    assert_eq!(got["progress"], 1.0);
    assert!(got["metrics"]["iae"][0].as_f64().is_some_and(|v| v > 0.0), "{got}");
    assert_eq!(got["spec"], a["spec"], "the normalised spec is stored byte for byte");
    assert!(got["started_at"].is_string() && got["finished_at"].is_string());

    // Newest first, two to a page, the cursor the last id of the page.
    let (code, page) = app.get_json("/experiments?limit=2").await;
    assert_eq!(code, 200);
    let ids: Vec<&str> =
        page["items"].as_array().expect("items").iter().map(|e| e["id"].as_str().expect("id")).collect();
    assert_eq!(ids, [id_of(&c), id_of(&b)]);
    assert_eq!(page["next_cursor"], json!(id_of(&b)));
    let (_, rest) = app.get_json(&format!("/experiments?limit=2&cursor={}", id_of(&b))).await;
    assert_eq!(rest["items"].as_array().map(Vec::len), Some(1));
    assert_eq!(rest["items"][0]["id"], a["id"]);
    assert_eq!(rest["next_cursor"], Value::Null);
    let (_, ftsmc) = app.get_json("/experiments?controller=ftsmc").await;
    assert_eq!(ftsmc["items"].as_array().map(Vec::len), Some(1));
    assert_eq!(ftsmc["items"][0]["id"], b["id"]);
    let (_, queued) = app.get_json("/experiments?status=queued").await;
    assert_eq!(queued["items"], json!([]));

    assert_eq!(delete(&app, &format!("/experiments/{}", id_of(&a))).await.status(), 204);
    assert_eq!(app.get_json(&format!("/experiments/{}", id_of(&a))).await.0, 404);
    assert_eq!(app.get_json(&format!("/experiments/{}/trajectory", id_of(&a))).await.0, 404);
    assert_eq!(delete(&app, &format!("/experiments/{}", id_of(&a))).await.status(), 404);
}

async fn idempotency(db: Db) {
    let Some(app) = app(db).await else { return };
    let send =
        |spec: Value| app.client.post(app.url("/experiments")).header("idempotency-key", "k-1").json(&spec).send();
    let first = send(short_spec()).await.expect("request");
    assert_eq!(first.status(), 202);
    let first: Value = first.json().await.expect("json");
    let again = send(short_spec()).await.expect("request");
    assert_eq!(again.status(), 200);
    let again: Value = again.json().await.expect("json");
    assert_eq!(again["id"], first["id"]);
    let p = assert_problem(send(json!({"solver": {"duration": 0.4}})).await.expect("request"), 422).await;
    assert_eq!(p["type"], "urn:foftsim:problem:idempotency-key-reused");
    let (_, all) = app.get_json("/experiments").await;
    assert_eq!(all["items"].as_array().map(Vec::len), Some(1), "one row for the key");
}

async fn cancel_of_a_queued_run(db: Db) {
    let Some(app) = app(db).await else { return };
    let exp = app.submit_ok(&short_spec()).await;
    let id = id_of(&exp);
    let res = post(&app, &format!("/experiments/{id}/cancel")).await;
    assert_eq!(res.status(), 200);
    let body: Value = res.json().await.expect("json");
    assert_eq!(body["status"], "cancelled");
    assert_eq!(body["error"]["message"], "cancelled by request");
    let p = assert_problem(post(&app, &format!("/experiments/{id}/cancel")).await, 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:already-finished");
    app.drain().await;
    let after = app.experiment(&id).await;
    assert_eq!((after["status"].clone(), after["metrics"].clone()), (json!("cancelled"), Value::Null), "never ran");
    assert_eq!(post(&app, &format!("/experiments/{}/cancel", uuid::Uuid::now_v7())).await.status(), 404);
}

/// A worker elsewhere holds the run (claimed straight from the store); a cancel through the API ends it at once,
/// and that worker's result is then refused (fenced), so nothing is stored over the cancel.
async fn a_cancel_fences_a_claim_held_elsewhere(db: Db) {
    let Some(app) = app(db).await else { return };
    let exp = app.submit_ok(&short_spec()).await;
    let id = id_of(&exp);
    let store = &app.state.store;
    let claims =
        store.claim_batch("elsewhere", 1, Duration::from_secs(30), foftsim::store::now()).await.expect("claim");
    assert_eq!(claims.len(), 1);
    assert_eq!(app.experiment(&id).await["status"], "running");
    let res = post(&app, &format!("/experiments/{id}/cancel")).await;
    assert_eq!(res.status(), 200);
    let ok = store.finish_succeeded(&claims[0], "{}", None, None, foftsim::store::now()).await.expect("finish");
    assert!(!ok, "the cancelled claim's result must not be stored");
    let after = app.experiment(&id).await;
    assert_eq!((after["status"].clone(), after["metrics"].clone()), (json!("cancelled"), Value::Null));
}

async fn trajectory(db: Db) {
    let Some(app) = app(db).await else { return };
    let exp = app.submit_ok(&json!({"solver": {"duration": 0.5}, "metrics": {"transient_time": 0.2}})).await;
    let id = id_of(&exp);
    let p = assert_problem(
        app.client.get(app.url(&format!("/experiments/{id}/trajectory"))).send().await.expect("req"),
        409,
    )
    .await;
    assert_eq!(p["type"], "urn:foftsim:problem:no-trajectory");
    app.drain().await;
    let (code, full) = app.get_json(&format!("/experiments/{id}/trajectory")).await;
    assert_eq!(code, 200);
    let n = full["t"].as_array().expect("t").len();
    assert!(n > 100, "{n} rows");
    assert_eq!(full["q"].as_array().map(Vec::len), Some(2));
    assert_eq!(full["q"][0].as_array().map(Vec::len), Some(n));
    assert_eq!(full["t"][0], 0.0);
    let (_, small) = app.get_json(&format!("/experiments/{id}/trajectory?max_points=20")).await;
    let m = small["t"].as_array().expect("t").len();
    assert!((2..=20).contains(&m), "{m} points");
    let csv = app.get_text(&format!("/experiments/{id}/trajectory?format=csv")).await;
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,q1,q2,dq1,dq2,q_d1,q_d2,q_err1,q_err2,tau1,tau2,s1,s2,d1,d2"));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), n);
    let last_q1: f64 = rows[n - 1].split(',').nth(1).expect("q1").parse().expect("number");
    assert_eq!(last_q1, full["q"][0][n - 1].as_f64().expect("q1"), "CSV and JSON are the same values");
}

async fn events_follow_a_run_to_its_status(db: Db) {
    let Some(app) = app(db).await else { return };
    let exp = app.submit_ok(&short_spec()).await;
    let id = id_of(&exp);
    let mut sse = app.events(&id).await;
    let (name, first) = sse.next_event().await.expect("an event");
    assert_eq!((name.as_str(), first["status"].as_str()), ("progress", Some("queued")));
    let drained = tokio::spawn({
        let jobs = app.state.jobs.clone();
        async move { jobs.try_execute_job().await.expect("runs") }
    });
    let started = Instant::now();
    let events = sse.collect().await;
    let (name, last) = events.last().expect("a final event").clone();
    assert_eq!(name, "status", "{events:?}");
    assert_eq!(last["status"], "succeeded");
    assert!(last["metrics"].is_object());
    drained.await.expect("join");
    println!("{db:?}: the stream ended {} ms after the run was taken", started.elapsed().as_millis());
    // A finished experiment's stream is its status at once.
    let events = app.events(&id).await.collect().await;
    assert_eq!(events.len(), 1);
    assert_eq!(events[0].0, "status");
}

/// A long run taken by `drain()` in the background: `GET` and SSE show its progress (on PostgreSQL read from the
/// row the run writes, there being no live channel in another process), and a cancel stops it.
async fn progress_and_cancel_of_a_running_run(db: Db) {
    let Some(app) = app(db).await else { return };
    let exp = app.submit_ok(&long_spec()).await;
    let id = id_of(&exp);
    let run = tokio::spawn({
        let jobs = app.state.jobs.clone();
        async move { jobs.try_execute_job().await.expect("runs") }
    });
    let mut sse = app.events(&id).await;
    sse.wait_running().await;
    // Progress moves in the database row (written every 100 ms here).
    let deadline = Instant::now() + Duration::from_secs(30);
    let progress = loop {
        let got = app.experiment(&id).await;
        let p = got["progress"].as_f64().expect("progress");
        if got["status"] == "running" && p > 0.0 {
            break p;
        }
        assert!(Instant::now() < deadline, "no progress within 30 s: {got}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(progress < 1.0);
    // The row follows within a few progress intervals (GET may answer from the live registry first).
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let row = app.state.store.get_experiment(id.parse().expect("uuid")).await.expect("read").expect("row");
        if row.progress > 0.0 {
            break;
        }
        assert!(Instant::now() < deadline, "the progress never reached the database: {}", row.progress);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let cancelled_at = Instant::now();
    let res = post(&app, &format!("/experiments/{id}/cancel")).await;
    assert_eq!(res.status(), 200);
    tokio::time::timeout(Duration::from_secs(10), run).await.expect("the run stops").expect("join");
    println!("{db:?}: the run stopped {} ms after the cancel", cancelled_at.elapsed().as_millis());
    let events = sse.collect().await;
    assert_eq!(events.last().map(|(n, d)| (n.as_str(), d["status"].clone())), Some(("status", json!("cancelled"))));
    let after = app.experiment(&id).await;
    assert_eq!(after["status"], "cancelled");
    assert!(after["error"]["sim_time"].as_f64().is_some_and(|t| t > 0.0 && t < 100.0), "{after}");
}

async fn studies(db: Db) {
    let Some(app) = app(db).await else { return };
    let spec = json!({
        "name": "mc",
        "base": {"solver": {"duration": 0.3}, "metrics": {"transient_time": 0.1, "settling_tolerance": 0.05}, "noise": {}},
        "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
        "replicates": {"count": 5, "base_seed": 100},
        "keep_trajectories": "representatives"
    });
    let res = app.client.post(app.url("/studies")).json(&spec).send().await.expect("request");
    assert_eq!(res.status(), 202);
    let study: Value = res.json().await.expect("json");
    let id = study["id"].as_str().expect("id").to_owned();
    assert_eq!(study["counts"]["queued"], 10);
    assert_eq!(app.drain().await, 10);
    let (code, s) = app.get_json(&format!("/studies/{id}")).await;
    assert_eq!(code, 200);
    assert_eq!(s["status"], "succeeded", "{s}");
    assert_eq!(s["counts"], json!({"queued": 0, "running": 0, "succeeded": 10, "failed": 0, "cancelled": 0}));
    assert_eq!(s["summary"]["complete"], true);
    let (_, runs) = app.get_json(&format!("/studies/{id}/runs?limit=1000")).await;
    let runs = runs["items"].as_array().expect("items").clone();
    assert_eq!(runs.len(), 10);
    let seeds: Vec<u64> = runs.iter().map(|r| r["seed"].as_u64().expect("seed")).collect();
    assert_eq!(seeds.iter().filter(|&&s| s == 100).count(), 2, "paired seeds: {seeds:?}");
    let (code, bands) = app.get_json(&format!("/studies/{id}/bands?variant=ftsmc&signal=tau")).await;
    assert_eq!(code, 200, "{bands}");
    assert_eq!((bands["n"].clone(), bands["t"].as_array().map(Vec::len)), (json!(5), Some(301)), "{bands}");
    // Representatives (nominal, best, median, worst per variant) keep their trajectory; the others do not.
    for r in &runs {
        let representative = r["representative"].as_array().is_some_and(|a| !a.is_empty());
        assert_eq!(r["has_trajectory"], json!(representative), "{r}");
    }
    assert!(runs.iter().any(|r| r["has_trajectory"] == false), "{runs:?}");
    let (_, list) = app.get_json("/studies").await;
    assert_eq!(list["items"][0]["id"], json!(id));
    assert_eq!(delete(&app, &format!("/studies/{id}")).await.status(), 204);
    assert_eq!(app.get_json(&format!("/studies/{id}")).await.0, 404);
    assert_eq!(app.get_json(&format!("/experiments/{}", runs[0]["experiment_id"].as_str().expect("id"))).await.0, 404);

    // A cancel ends a study with its queued children.
    let res = app.client.post(app.url("/studies")).json(&spec).send().await.expect("request");
    let other: Value = res.json().await.expect("json");
    let oid = other["id"].as_str().expect("id");
    let res = post(&app, &format!("/studies/{oid}/cancel")).await;
    assert_eq!(res.status(), 200);
    let (_, s) = app.get_json(&format!("/studies/{oid}")).await;
    assert_eq!(s["status"], "cancelled");
    assert_eq!(s["counts"]["cancelled"], 10);
    assert_eq!(app.drain().await, 0, "nothing left to run");
}

async fn models(db: Db) {
    let Some(app) = app(db).await else { return };
    let text = foftsim_urdf::builtin("double_pendulum").expect("built in").to_owned();
    let upload = || app.client.post(app.url("/models")).json(&json!({"name": "dp", "urdf": text})).send();
    let res = upload().await.expect("request");
    assert_eq!(res.status(), 201);
    let model: Value = res.json().await.expect("json");
    let model_id = model["id"].as_str().expect("id").to_owned();
    assert_eq!(model["summary"]["joints"].as_array().map(Vec::len), Some(2), "{model}");
    let again = upload().await.expect("request");
    assert_eq!(again.status(), 200, "the same text and name is the same model");
    assert_eq!(again.json::<Value>().await.expect("json")["id"], json!(model_id));
    let (_, list) = app.get_json("/models?limit=100").await;
    assert!(list["items"].as_array().expect("items").iter().any(|m| m["id"] == json!(model_id)), "{list}");
    assert_eq!(app.get_text(&format!("/models/{model_id}/urdf")).await, text);

    let spec = json!({"model": model_id, "solver": {"duration": 0.3}, "metrics": {"transient_time": 0.1}});
    let exp = app.submit_ok(&spec).await;
    assert_eq!(app.drain().await, 1);
    assert_eq!(app.experiment(&id_of(&exp)).await["status"], "succeeded");
    let p = assert_problem(delete(&app, &format!("/models/{model_id}")).await, 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:model-in-use");
    assert_eq!(delete(&app, &format!("/experiments/{}", id_of(&exp))).await.status(), 204);
    assert_eq!(delete(&app, &format!("/models/{model_id}")).await.status(), 204);
    assert_eq!(app.get_json(&format!("/models/{model_id}")).await.0, 404);
}

/// On PostgreSQL a submission and a cancel notify the channels the worker processes listen on
/// (`foftsim_queued`, `foftsim_cancel` with the id), delivered once the transaction commits.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_notifies_the_workers_of_submissions_and_cancels() {
    let Some(app) = app(Db::Postgres).await else { return };
    let foftsim::store::backend::Backend::Postgres(pg) = &app.state.store else { panic!("PostgreSQL") };
    let mut listener = sqlx_postgres::PgListener::connect_with(pg.pool()).await.expect("listener");
    listener.listen_all(["foftsim_queued", "foftsim_cancel"]).await.expect("listen");
    let exp = app.submit_ok(&short_spec()).await;
    let n = next(&mut listener).await;
    assert_eq!((n.channel(), n.payload()), ("foftsim_queued", ""));
    assert_eq!(post(&app, &format!("/experiments/{}/cancel", id_of(&exp))).await.status(), 200);
    let n = next(&mut listener).await;
    assert_eq!((n.channel(), n.payload()), ("foftsim_cancel", id_of(&exp).as_str()));
}

async fn next(l: &mut sqlx_postgres::PgListener) -> sqlx_postgres::PgNotification {
    tokio::time::timeout(Duration::from_secs(5), l.recv()).await.expect("notified").expect("recv")
}

/// `/readyz` on PostgreSQL: 200 while it serves; a 503 naming the SQLSTATE when the database turns read-only, and
/// the schema version when it is not this build's; `/healthz` stays 200 throughout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_readyz_names_the_sqlstate_and_the_schema_version() {
    let Some(app) = app(Db::Postgres).await else { return };
    let foftsim::store::backend::Backend::Postgres(pg) = &app.state.store else { panic!("PostgreSQL") };
    assert_eq!(app.get_json("/readyz").await.0, 200);
    // An administrator's session of its own (not one of the pool's, which it ends).
    use sqlx::Connection as _;
    let mut admin = sqlx_postgres::PgConnection::connect_with(&pg.pool().connect_options()).await.expect("connect");
    let db: String = sqlx::query_scalar("SELECT current_database()").fetch_one(&mut admin).await.expect("name");
    let read_only = format!("ALTER DATABASE {db} SET default_transaction_read_only = on");
    sqlx::raw_sql(sqlx::AssertSqlSafe(read_only)).execute(&mut admin).await.expect("alter");
    // The pool's sessions predate the setting: end them, so that new ones read it.
    let end_others =
        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = $1 AND pid <> pg_backend_pid()";
    sqlx::query(end_others).bind(&db).execute(&mut admin).await.expect("terminate");
    let deadline = Instant::now() + Duration::from_secs(10);
    let body = loop {
        let res = app.client.get(app.url("/readyz")).send().await.expect("request");
        if res.status() == 503 {
            break assert_problem(res, 503).await;
        }
        assert!(Instant::now() < deadline, "still ready");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(body["detail"].as_str().is_some_and(|d| d.contains("read-only")), "{body}");
    let p = assert_problem(app.submit(&short_spec()).await, 503).await;
    let detail = p["detail"].as_str().expect("detail");
    assert!(detail.contains("SQLSTATE 25006") && detail.contains("read_only_sql_transaction"), "{p}");
    // It names the retry that is safe whether or not a commit happened behind the error.
    assert!(detail.contains("retry with the same Idempotency-Key"), "{p}");
    assert_eq!(app.get_json("/healthz").await.0, 200);
    let (_, list) = app.get_json("/experiments").await;
    assert_eq!(list["items"], json!([]), "nothing was accepted");

    let writable = format!("ALTER DATABASE {db} SET default_transaction_read_only = off");
    sqlx::raw_sql(sqlx::AssertSqlSafe(writable)).execute(&mut admin).await.expect("alter back");
    sqlx::query("DELETE FROM _sqlx_migrations WHERE version = (SELECT MAX(version) FROM _sqlx_migrations)")
        .execute(&mut admin)
        .await
        .expect("delete");
    sqlx::query(end_others).bind(&db).execute(&mut admin).await.expect("terminate");
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let res = app.client.get(app.url("/readyz")).send().await.expect("request");
        let body = assert_problem(res, 503).await;
        let detail = body["detail"].as_str().unwrap_or_default().to_owned();
        if detail.contains("schema is at migration") {
            assert!(detail.contains("this build needs"), "{body}");
            break;
        }
        assert!(Instant::now() < deadline, "{body}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(app.get_json("/healthz").await.0, 200);
}

/// `/readyz` on PostgreSQL when the server is gone: a 503 naming the failed connection, within the probe's
/// timeout; `/healthz` stays up and a submission is a 503 (nothing accepted). A cluster of its own, stopped.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_readyz_names_a_refused_connection() {
    let Some(cluster) = crate::pg_support::own() else { return };
    let url = cluster.fresh_database().await;
    let app = crate::helpers::spawn_app_with(Options { database: Some(url), ..Options::default() }).await;
    assert_eq!(app.get_json("/readyz").await.0, 200);
    let pid = cluster.server_pid().expect("the server runs");
    // SIGINT: PostgreSQL's fast shutdown (sessions ended, socket removed).
    let ok = std::process::Command::new("kill").args(["-INT", &pid.to_string()]).status().expect("kill");
    assert!(ok.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    while cluster.server_pid().is_some() {
        assert!(Instant::now() < deadline, "the server did not stop");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let asked = Instant::now();
    let res = app.client.get(app.url("/readyz")).send().await.expect("request");
    let took = asked.elapsed();
    let body = assert_problem(res, 503).await;
    let detail = body["detail"].as_str().expect("detail");
    assert!(detail.contains("unreachable"), "{body}");
    println!("readyz with the server gone: {} ms: {detail}", took.as_millis());
    assert!(took < Duration::from_secs(6), "{took:?}");
    assert_eq!(app.get_json("/healthz").await.0, 200);
    let res = app.submit(&short_spec()).await;
    assert_eq!(res.status(), 503, "{}", res.text().await.unwrap_or_default());
}

/// `serve --database postgres://… --workers 2`: the API process runs the claim loop of `foftsim worker` in
/// process, so a submission (the paper arm, and a model uploaded to the shared registry) ends `succeeded` with no
/// other process, its trajectory readable, and a graceful stop leaves nothing `running`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_serve_with_in_process_workers_runs_submissions() {
    let Some(app) = spawn_on(Db::Postgres, Options { workers: 2, ..Options::default() }).await else { return };
    let text = foftsim_urdf::builtin("double_pendulum").expect("built in").to_owned();
    let res = app.client.post(app.url("/models")).json(&json!({"name": "dp", "urdf": text})).send().await;
    let res = res.expect("request");
    assert_eq!(res.status(), 201);
    let model_id = res.json::<Value>().await.expect("json")["id"].as_str().expect("id").to_owned();
    let paper = app.submit_ok(&short_spec()).await;
    let uploaded = app
        .submit_ok(&json!({"model": model_id, "solver": {"duration": 0.2}, "metrics": {"transient_time": 0.1}}))
        .await;
    for exp in [&paper, &uploaded] {
        let id = id_of(exp);
        let deadline = Instant::now() + Duration::from_secs(60);
        let done = loop {
            let body = app.experiment(&id).await;
            if body["status"] != "queued" && body["status"] != "running" {
                break body;
            }
            assert!(Instant::now() < deadline, "still {} after 60 s", body["status"]);
            tokio::time::sleep(Duration::from_millis(50)).await;
        };
        assert_eq!(done["status"], "succeeded", "{done}");
        assert_eq!(done["progress"], 1.0);
        let (status, traj) = app.get_json(&format!("/experiments/{id}/trajectory?max_points=50")).await;
        assert_eq!(status, 200, "{traj}");
        assert_eq!(traj["q"].as_array().expect("q").len(), 2);
    }
}
