//! Restart, graceful shutdown and kill -9: stored results survive, interrupted work runs again.

use serde_json::Value;
use std::time::Duration;

use crate::helpers::{Options, id_of, long_spec, short_spec, spawn_app, spawn_app_with};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restart_on_the_same_database_keeps_results_and_reruns_work_in_flight() {
    let app = spawn_app().await;
    let done = id_of(&app.submit_ok(&short_spec()).await);
    app.drain().await;
    let csv_before = app.get_text(&format!("/experiments/{done}/trajectory?format=csv")).await;
    let running = id_of(&app.submit_ok(&short_spec()).await);
    let exhausted = id_of(&app.submit_ok(&short_spec()).await);
    let queued = id_of(&app.submit_ok(&short_spec()).await);
    // Stage a crash: two experiments claimed by a worker that never finished them, one of them for the third time.
    let store = app.sqlite().clone();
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
    let csv_after = app.get_text(&format!("/experiments/{done}/trajectory?format=csv")).await;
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
    sse.wait_running().await;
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

/// An experiment that runs for a second or two on one worker: 40 000 steps of the full-memory operator.
fn medium_spec() -> Value {
    serde_json::json!({"name": "medium", "solver": {"duration": 40.0, "fractional_method": "exact"}})
}

/// README: "On SIGINT/SIGTERM the service stops accepting, ends event streams, lets running experiments finish
/// within the grace period". A real SIGTERM to the real binary with `--shutdown-grace 60`: the running experiment
/// ends `succeeded` (with its trajectory) and the process exits 0; after a restart nothing is `running`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_lets_a_running_experiment_finish_within_the_grace() {
    let dir = tempfile::tempdir().expect("dir");
    let db = format!("sqlite://{}", dir.path().join("t.db").display());
    let client = reqwest::Client::new();
    let mut server = Server::start_with(&db, &["--shutdown-grace", "60"]).await;
    let id = server.submit(&client, &medium_spec()).await;
    server.wait_status(&client, &id, "running").await;
    let (status, took) = server.terminate().await;
    eprintln!("exited {status} {:.2} s after SIGTERM", took.as_secs_f64());
    assert!(status.success(), "exit status {status}");

    let server = Server::start(&db).await;
    let exp = server.get(&client, &id).await;
    assert_eq!(exp["status"], "succeeded", "{exp}");
    let res =
        client.get(server.url(&format!("/experiments/{id}/trajectory?max_points=100"))).send().await.expect("req");
    assert_eq!(res.status(), 200);
}

/// With a grace period too short for the running experiment, SIGTERM stops it and puts it back in the queue, as
/// README says ("puts the rest back in the queue for the next start"): after a restart it is `queued` or already
/// `running` again (never left `running` by the dead process: its start time is new), not failed, and it runs to
/// the end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_after_a_short_grace_requeues_the_running_experiment() {
    let dir = tempfile::tempdir().expect("dir");
    let db = format!("sqlite://{}", dir.path().join("t.db").display());
    let client = reqwest::Client::new();
    let mut server = Server::start_with(&db, &["--shutdown-grace", "0.2"]).await;
    let id = server.submit(&client, &long_spec()).await;
    server.wait_status(&client, &id, "running").await;
    let (status, took) = server.terminate().await;
    eprintln!("exited {status} {:.2} s after SIGTERM", took.as_secs_f64());
    assert!(status.success(), "exit status {status}");
    assert!(took < Duration::from_secs(10), "a 0.2 s grace took {took:?}");

    // Read the row from the file before a new process can claim it (a service needs at least one worker).
    let pool = sqlx::SqlitePool::connect(&db).await.expect("open the database");
    let (status, started_at, error): (String, Option<String>, Option<String>) =
        sqlx::query_as("SELECT status, started_at, error_message FROM experiments WHERE id = ?")
            .bind(&id)
            .fetch_one(&pool)
            .await
            .expect("the row");
    pool.close().await;
    assert_eq!(status, "queued");
    assert!(started_at.is_none() && error.is_none(), "started_at {started_at:?}, error {error:?}");
    // And a restarted service runs it.
    let mut server = Server::start(&db).await;
    server.wait_status(&client, &id, "running").await;
    server.terminate().await;
}

/// The real binary, started on a free port.
struct Server {
    child: std::process::Child,
    base: String,
}

impl Server {
    async fn start(db: &str) -> Self {
        Self::start_with(db, &[]).await
    }

    async fn start_with(db: &str, extra: &[&str]) -> Self {
        use std::io::{BufRead, BufReader};
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
            .args(["serve", "--bind", "127.0.0.1:0", "--database", db])
            .args(if extra.contains(&"--workers") { &[][..] } else { &["--workers", "1"][..] })
            .args(extra)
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

    /// Sends SIGTERM and waits (bounded) for the process to exit; returns its exit status and how long it took.
    async fn terminate(&mut self) -> (std::process::ExitStatus, Duration) {
        let pid = self.child.id().to_string();
        let sent = std::time::Instant::now();
        let kill = std::process::Command::new("kill").args(["-TERM", &pid]).status().expect("kill runs");
        assert!(kill.success(), "kill -TERM {pid}");
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return (status, sent.elapsed());
            }
            assert!(sent.elapsed() < Duration::from_secs(60), "still running 60 s after SIGTERM");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn get(&self, client: &reqwest::Client, id: &str) -> Value {
        client.get(self.url(&format!("/experiments/{id}"))).send().await.expect("req").json().await.expect("json")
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
