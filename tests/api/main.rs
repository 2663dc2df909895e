//! Integration tests of the HTTP service, against the application bound to port 0 with a temporary database.

mod helpers;

use std::time::Duration;

use serde_json::{Value, json};

use helpers::{Options, assert_problem, long_spec, short_spec, spawn_app, spawn_app_with};

const COLUMNS: [&str; 15] =
    ["t", "q1", "q2", "dq1", "dq2", "q_d1", "q_d2", "q_err1", "q_err2", "tau1", "tau2", "s1", "s2", "d1", "d2"];

fn id_of(exp: &Value) -> String {
    exp["id"].as_str().expect("id").to_owned()
}

// ---------------------------------------------------------------------------------------------- happy path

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
    // Stored compactly: the blob is well below 15 columns × 20 001 rows × 8 bytes.
    let (raw, stored): (i64, i64) =
        sqlx::query_as("SELECT raw_bytes, length(data) FROM trajectories WHERE experiment_id = ?")
            .bind(&id)
            .fetch_one(app.state.store.pool())
            .await
            .expect("row");
    assert_eq!(raw, 15 * 20_001 * 8);
    assert!(stored < raw, "compressed {stored} of {raw}");
}

// --------------------------------------------------------------------------------------------------- SSE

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

// ------------------------------------------------------------------------------------------------ cancel

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_while_running_stops_the_worker() {
    let app = spawn_app_with(Options { workers: 1, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    tokio::time::timeout(Duration::from_secs(30), async {
        while let Some((_, data)) = sse.next_event().await {
            if data["status"] == "running" {
                return;
            }
        }
        panic!("stream ended early");
    })
    .await
    .expect("running within 30 s");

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

// ------------------------------------------------------------------------------------------------ errors

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_status_from_a_real_bad_request() {
    let app = spawn_app().await;
    let post = |body: &'static str, ct: Option<&'static str>| {
        let mut req = app.client.post(app.url("/experiments")).body(body);
        if let Some(ct) = ct {
            req = req.header("content-type", ct);
        }
        req.send()
    };

    // 400: malformed JSON.
    let p = assert_problem(post("{\"solver\": ", Some("application/json")).await.expect("req"), 400).await;
    assert_eq!(p["type"], "urn:foftsim:problem:malformed-json");
    assert_problem(post("", Some("application/json")).await.expect("req"), 400).await;

    // 415: wrong or missing content type.
    assert_problem(post("{}", Some("text/plain")).await.expect("req"), 415).await;
    assert_problem(post("{}", Some("application/x-www-form-urlencoded")).await.expect("req"), 415).await;
    assert_problem(post("{}", None).await.expect("req"), 415).await;
    // … while a JSON media type with parameters is fine.
    let res = post("{}", Some("application/json; charset=utf-8")).await.expect("req");
    assert_eq!(res.status(), 202);

    // 413: over 1 MiB.
    let big = format!("{{\"name\": \"{}\"}}", "x".repeat(1024 * 1024));
    let res = app
        .client
        .post(app.url("/experiments"))
        .header("content-type", "application/json")
        .body(big)
        .send()
        .await
        .expect("req");
    assert_problem(res, 413).await;

    // 422: every invalid field, with its pointer.
    let bad = json!({
        "controller": {"type": "foftntsm", "beta": 1.5, "k1": -1.0},
        "solver": {"dt": 0.5},
    });
    let p = assert_problem(app.submit(&bad).await, 422).await;
    assert_eq!(p["type"], "urn:foftsim:problem:invalid-spec");
    let pointers: Vec<&str> =
        p["errors"].as_array().expect("errors").iter().filter_map(|e| e["pointer"].as_str()).collect();
    for want in ["/controller/beta", "/controller/k1", "/solver/dt"] {
        assert!(pointers.contains(&want), "{want} missing from {pointers:?}");
    }
    assert!(
        p["errors"].as_array().expect("errors").iter().all(|e| e["message"].as_str().is_some_and(|m| !m.is_empty()))
    );
    // 422: a field of the wrong type or an unknown field (structurally valid JSON).
    let p = assert_problem(app.submit(&json!({"solver": {"dt": "fast"}})).await, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/solver/dt");
    let p = assert_problem(app.submit(&json!({"solvr": {}})).await, 422).await;
    assert_eq!(p["errors"].as_array().map(Vec::len), Some(1));
    assert_problem(app.submit(&json!([1, 2])).await, 422).await;

    // 404: unknown id, on every route that takes one; 400: not a UUID.
    let unknown = "01234567-89ab-7def-8123-456789abcdef";
    for path in ["", "/trajectory", "/events"] {
        let res = app.client.get(app.url(&format!("/experiments/{unknown}{path}"))).send().await.expect("req");
        assert_problem(res, 404).await;
    }
    let res = app.client.post(app.url(&format!("/experiments/{unknown}/cancel"))).send().await.expect("req");
    assert_problem(res, 404).await;
    let res = app.client.delete(app.url(&format!("/experiments/{unknown}"))).send().await.expect("req");
    assert_problem(res, 404).await;
    let res = app.client.get(app.url("/experiments/not-a-uuid")).send().await.expect("req");
    assert_problem(res, 400).await;

    // 409: cancel a finished experiment; delete or read the trajectory of an unfinished one.
    let id = id_of(&app.submit_ok(&short_spec()).await);
    let res = app.client.get(app.url(&format!("/experiments/{id}/trajectory"))).send().await.expect("req");
    assert_problem(res, 409).await;
    let res = app.client.delete(app.url(&format!("/experiments/{id}"))).send().await.expect("req");
    assert_problem(res, 409).await;
    app.drain().await;
    let res = app.client.post(app.url(&format!("/experiments/{id}/cancel"))).send().await.expect("req");
    let p = assert_problem(res, 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:already-finished");

    // 400: bad query parameters.
    for q in ["/experiments?limit=0", "/experiments?limit=101", "/experiments?status=done", "/experiments?cursor=x"] {
        let res = app.client.get(app.url(q)).send().await.expect("req");
        assert_problem(res, 400).await;
    }
    for q in ["max_points=1", "max_points=-3", "format=xml"] {
        let res = app.client.get(app.url(&format!("/experiments/{id}/trajectory?{q}"))).send().await.expect("req");
        assert_problem(res, 400).await;
    }

    // Unknown route and wrong method are problems too.
    assert_problem(app.client.get(app.url("/nope")).send().await.expect("req"), 404).await;
    assert_problem(app.client.put(app.url("/experiments")).send().await.expect("req"), 405).await;
}

// ---------------------------------------------------------------------------------------------- capacity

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

// ----------------------------------------------------------------------------------------------- restart

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restart_on_the_same_database_keeps_results_and_reruns_work_in_flight() {
    let app = spawn_app().await;
    let done = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    let before = app.get_json(&format!("/experiments/{done}/trajectory?format=csv")).await;
    let _ = before;
    let csv_before = app
        .client
        .get(app.url(&format!("/experiments/{done}/trajectory?format=csv")))
        .send()
        .await
        .expect("req")
        .text()
        .await
        .expect("text");
    let running = id_of(&app.submit_ok(&short_spec()).await);
    let exhausted = id_of(&app.submit_ok(&short_spec()).await);
    let queued = id_of(&app.submit_ok(&short_spec()).await);
    // Stage a crash: two experiments claimed by a worker that never finished them, one of them for the third time.
    let store = app.state.store.clone();
    for id in [&running, &exhausted] {
        let claimed = store.claim(id.parse().expect("uuid"), foftsim::store::now()).await.expect("claims");
        assert!(claimed.is_some());
    }
    sqlx::query("UPDATE experiments SET attempts = 3 WHERE id = ?")
        .bind(&exhausted)
        .execute(store.pool())
        .await
        .expect("update");
    let dir = app.stop().await;

    let app = spawn_app_with(Options { dir: Some(dir), max_attempts: 3, ..Options::default() }).await;
    let exp = app.experiment(&done).await;
    assert_eq!(exp["status"], "succeeded");
    let csv_after = app
        .client
        .get(app.url(&format!("/experiments/{done}/trajectory?format=csv")))
        .send()
        .await
        .expect("req")
        .text()
        .await
        .expect("text");
    assert_eq!(csv_after, csv_before, "the stored result survives the restart bit for bit");
    assert_eq!(app.experiment(&running).await["status"], "queued", "interrupted work is queued again");
    assert_eq!(app.experiment(&queued).await["status"], "queued");
    let failed = app.experiment(&exhausted).await;
    assert_eq!(failed["status"], "failed");
    assert!(failed["error"]["message"].as_str().is_some_and(|m| m.starts_with("interrupted")), "{failed}");
    assert_eq!(app.state.jobs.queue_len(), 2);
    assert_eq!(app.drain().await, 2);
    assert_eq!(app.experiment(&running).await["status"], "succeeded");
    assert_eq!(app.experiment(&queued).await["status"], "succeeded");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_puts_running_work_back_after_the_grace_period() {
    let app = spawn_app_with(Options { workers: 1, shutdown_grace: Duration::ZERO, ..Options::default() }).await;
    let id = id_of(&app.submit_ok(&long_spec()).await);
    let mut sse = app.events(&id).await;
    tokio::time::timeout(Duration::from_secs(30), async {
        while let Some((_, data)) = sse.next_event().await {
            if data["status"] == "running" {
                return;
            }
        }
        panic!("stream ended early");
    })
    .await
    .expect("running within 30 s");
    let dir = tokio::time::timeout(Duration::from_secs(30), app.stop()).await.expect("stops promptly");
    // The stream ended with the shutdown, without a final status.
    assert!(sse.collect().await.is_empty());

    let app = spawn_app_with(Options { dir: Some(dir), ..Options::default() }).await;
    let exp = app.experiment(&id).await;
    assert_eq!(exp["status"], "queued", "{exp}");
    assert!(exp["started_at"].is_null());
    assert_eq!(app.state.jobs.queue_len(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_of_the_real_binary_loses_nothing() {
    let dir = tempfile::tempdir().expect("dir");
    let db = format!("sqlite://{}", dir.path().join("k.db").display());
    let client = reqwest::Client::new();

    let mut server = Server::start(&db).await;
    let done = server.submit(&client, &short_spec()).await;
    server.wait_status(&client, &done, "succeeded").await;
    let long = server.submit(&client, &long_spec()).await;
    server.wait_status(&client, &long, "running").await;
    server.kill9();

    let mut server = Server::start(&db).await;
    let exp: Value =
        client.get(server.url(&format!("/experiments/{done}"))).send().await.expect("req").json().await.expect("json");
    assert_eq!(exp["status"], "succeeded");
    let res = client.get(server.url(&format!("/experiments/{done}/trajectory"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
    let traj: Value = res.json().await.expect("json");
    assert_eq!(traj["t"].as_array().map(Vec::len), Some(501));
    // The interrupted one was put back and runs again.
    server.wait_status(&client, &long, "running").await;
    let res = client.post(server.url(&format!("/experiments/{long}/cancel"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
    server.kill9();
}

/// The real binary, started on a free port.
struct Server {
    child: std::process::Child,
    base: String,
}

impl Server {
    async fn start(db: &str) -> Self {
        use std::io::{BufRead, BufReader};
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
            .args(["serve", "--bind", "127.0.0.1:0", "--database", db, "--workers", "1"])
            .env("RUST_LOG", "info")
            .stderr(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("binary starts");
        let stderr = child.stderr.take().expect("stderr");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut sent = false;
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if !sent && let Some(rest) = line.split("addr=").nth(1) {
                    let addr = rest.split_whitespace().next().unwrap_or_default().to_owned();
                    let _ = tx.send(addr);
                    sent = true;
                }
            }
        });
        let addr = tokio::task::spawn_blocking(move || rx.recv_timeout(Duration::from_secs(30)))
            .await
            .expect("joins")
            .expect("the server logs its address");
        Self { child, base: format!("http://{addr}") }
    }

    fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    async fn submit(&self, client: &reqwest::Client, spec: &Value) -> String {
        let res = client.post(self.url("/experiments")).json(spec).send().await.expect("req");
        assert_eq!(res.status(), 202);
        id_of(&res.json::<Value>().await.expect("json"))
    }

    /// Polls (bounded) until the experiment has `status`.
    async fn wait_status(&self, client: &reqwest::Client, id: &str, status: &str) {
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        loop {
            let exp: Value = client
                .get(self.url(&format!("/experiments/{id}")))
                .send()
                .await
                .expect("req")
                .json()
                .await
                .expect("json");
            if exp["status"] == status {
                return;
            }
            assert!(std::time::Instant::now() < deadline, "{id} never became {status}: {exp}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    fn kill9(&mut self) {
        // std's kill sends SIGKILL on Unix: no shutdown code runs.
        self.child.kill().expect("kill");
        self.child.wait().expect("wait");
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

// ----------------------------------------------------------------------------------------- idempotency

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

// ------------------------------------------------------------------------------------------ token guard

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_guards_mutating_routes_and_leaves_reads_open() {
    let app = spawn_app_with(Options { api_token: Some("s3cret".into()), ..Options::default() }).await;
    let spec = short_spec();
    // No token, wrong token, wrong scheme: 401 with a challenge.
    for auth in [None, Some("Bearer nope"), Some("Basic czNjcmV0"), Some("Bearer s3cret2")] {
        let mut req = app.client.post(app.url("/experiments")).json(&spec);
        if let Some(a) = auth {
            req = req.header("authorization", a);
        }
        let res = req.send().await.expect("req");
        assert_eq!(res.headers().get("www-authenticate").and_then(|v| v.to_str().ok()), Some("Bearer"));
        assert_problem(res, 401).await;
    }
    let res = app.client.post(app.url("/experiments")).bearer_auth("s3cret").json(&spec).send().await.expect("req");
    assert_eq!(res.status(), 202);
    let id = id_of(&res.json::<Value>().await.expect("json"));
    // Reads need no token.
    assert_eq!(app.experiment(&id).await["status"], "queued");
    assert_eq!(app.get_json("/experiments").await.0, 200);
    assert_eq!(app.get_json("/healthz").await.0, 200);
    // Cancel and delete need it.
    let cancel = app.url(&format!("/experiments/{id}/cancel"));
    assert_problem(app.client.post(&cancel).send().await.expect("req"), 401).await;
    let res = app.client.post(&cancel).bearer_auth("s3cret").send().await.expect("req");
    assert_eq!(res.status(), 200);
    let del = app.url(&format!("/experiments/{id}"));
    assert_problem(app.client.delete(&del).send().await.expect("req"), 401).await;
    assert_eq!(app.client.delete(&del).bearer_auth("s3cret").send().await.expect("req").status(), 204);
}

// ------------------------------------------------------------------------------------- list and delete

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
        sqlx::query_scalar("SELECT COUNT(*) FROM trajectories").fetch_one(app.state.store.pool()).await.expect("count");
    assert_eq!(left, 0);
}

// ------------------------------------------------------------------------------------- health and docs

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_readiness_docs_and_openapi() {
    let app = spawn_app().await;
    let (status, body) = app.get_json("/healthz").await;
    assert_eq!((status, body["status"].as_str()), (200, Some("ok")));
    let (status, body) = app.get_json("/readyz").await;
    assert_eq!((status, body["status"].as_str()), (200, Some("ok")));
    let (status, doc) = app.get_json("/openapi.json").await;
    assert_eq!(status, 200);
    assert_eq!(doc, serde_json::to_value(foftsim::api::openapi()).expect("doc"));
    let res = app.client.get(app.url("/docs/")).send().await.expect("req");
    assert_eq!(res.status(), 200);
    assert!(res.text().await.expect("html").contains("swagger"), "the vendored Swagger UI is served");
    // Every response carries a request id.
    let res = app.client.get(app.url("/healthz")).send().await.expect("req");
    assert!(res.headers().contains_key("x-request-id"));

    app.state.store.close().await;
    let res = app.client.get(app.url("/readyz")).send().await.expect("req");
    assert_problem(res, 503).await;
}

#[test]
fn committed_openapi_document_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let current = foftsim::api::openapi_json();
    assert!(
        committed == current,
        "openapi/openapi.json is stale: regenerate it with `cargo run --bin gen-openapi` and commit it"
    );
}

#[tokio::test]
async fn the_dashboard_is_served_at_the_root() {
    let app = spawn_app().await;
    let res = app.client.get(app.url("/")).send().await.expect("request");
    assert_eq!(res.status().as_u16(), 200);
    assert!(res.headers()["content-type"].to_str().unwrap_or_default().starts_with("text/html"));
    let body = res.text().await.expect("body");
    assert!(body.contains("<html") && body.contains("foftsim"), "{}", &body[..body.len().min(200)]);
    let js = app.client.get(app.url("/js/main.js")).send().await.expect("request");
    assert_eq!(js.status().as_u16(), 200);
    assert!(js.headers()["content-type"].to_str().unwrap_or_default().contains("javascript"));
    // Past the files, an unknown path is still a problem document.
    let missing = app.client.get(app.url("/no/such/file")).send().await.expect("request");
    assert_eq!(missing.status().as_u16(), 404);
    assert_eq!(missing.headers()["content-type"], "application/problem+json");
}
