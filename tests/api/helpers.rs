//! Test harness: `spawn_app()` builds the application on a temporary SQLite file, binds port 0 and serves it on
//! the test's runtime. By default it starts no workers, so a test drains the queue with `drain()` and never
//! sleeps; tests about workers (SSE while running, cancel, shutdown) ask for some.

use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use futures_util::{Stream, StreamExt};
use serde_json::{Value, json};
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

use foftsim::api::AppState;
use foftsim::config::Config;
use foftsim::jobs::ExecutionOutcome;
use foftsim::startup::Application;

/// The id of an experiment as returned by the API.
pub fn id_of(exp: &Value) -> String {
    exp["id"].as_str().expect("id").to_owned()
}

/// A short experiment: 500 steps.
pub fn short_spec() -> Value {
    json!({"name": "short", "solver": {"duration": 0.5}, "metrics": {"transient_time": 0.2}})
}

/// An experiment that takes minutes unless cancelled: 100 000 steps of the full-memory operator (O(n²)).
pub fn long_spec() -> Value {
    json!({"name": "long", "solver": {"duration": 100.0, "fractional_method": "exact"}})
}

/// Settings of a test application.
#[derive(Debug, Clone)]
pub struct Options {
    pub workers: usize,
    pub queue_capacity: usize,
    pub api_token: Option<String>,
    pub shutdown_grace: Duration,
    pub max_attempts: u32,
    /// Origins allowed by CORS (empty: CORS off, the default).
    pub cors_origins: Vec<String>,
    /// Milliseconds between progress writes to the database.
    pub progress_interval_ms: u64,
    /// Reuse this directory's database (restart tests); `None`: a fresh one.
    pub dir: Option<Arc<tempfile::TempDir>>,
    /// A database URL to serve instead of the directory's SQLite file (a PostgreSQL database, see [`spawn_on`]).
    pub database: Option<String>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            workers: 0,
            queue_capacity: 64,
            api_token: None,
            shutdown_grace: Duration::from_secs(5),
            max_attempts: 3,
            cors_origins: Vec::new(),
            progress_interval_ms: 100,
            dir: None,
            database: None,
        }
    }
}

/// A running application and a client for it.
pub struct TestApp {
    pub address: String,
    pub client: reqwest::Client,
    pub state: AppState,
    pub stop: CancellationToken,
    pub handle: JoinHandle<anyhow::Result<()>>,
    pub dir: Arc<tempfile::TempDir>,
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(Options::default()).await
}

pub async fn spawn_app_with(opts: Options) -> TestApp {
    foftsim::telemetry::init_subscriber("warn");
    let dir = opts.dir.clone().unwrap_or_else(|| Arc::new(tempfile::tempdir().expect("temp dir")));
    let db_path = dir.path().join("test.db");
    // Limits, body limit and the dashboard folder are those of `foftsim serve` without flags.
    let cfg = Config {
        bind: "127.0.0.1:0".parse().expect("address"),
        database: opts.database.clone().unwrap_or_else(|| format!("sqlite://{}", db_path.display())),
        workers: opts.workers,
        queue_capacity: opts.queue_capacity,
        api_token: opts.api_token.clone(),
        shutdown_grace: opts.shutdown_grace,
        progress_interval: Duration::from_millis(opts.progress_interval_ms),
        max_attempts: opts.max_attempts,
        cors_origins: opts.cors_origins.clone(),
        ..Config::default()
    };
    let app = Application::build(cfg).await.expect("application builds");
    let address = format!("http://127.0.0.1:{}", app.port());
    let state = app.state().clone();
    let stop = app.stop_token();
    let handle = tokio::spawn(app.run_until_stopped());
    TestApp { address, client: reqwest::Client::builder().build().expect("client"), state, stop, handle, dir }
}

/// The database a test application serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Db {
    /// A temporary SQLite file, with the in-process queue.
    Sqlite,
    /// A fresh database of this binary's throwaway PostgreSQL cluster (`tests/pg_support`), served with
    /// `--workers 0`: `drain()` then claims from the database as a worker process would.
    Postgres,
}

/// Instantiates each named `async fn(Db)` as a test per backend: `NAME::sqlite` and `NAME::postgres`.
macro_rules! on_both {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                super::$name(crate::helpers::Db::Sqlite).await;
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                super::$name(crate::helpers::Db::Postgres).await;
            }
        }
    )*};
}
pub(crate) use on_both;

/// The application on `db` with `opts`; `None` when PostgreSQL is missing outside CI (the test is skipped; under
/// CI=true a missing PostgreSQL fails, as in `tests/pg_store.rs`).
pub async fn spawn_on(db: Db, mut opts: Options) -> Option<TestApp> {
    if db == Db::Postgres {
        opts.database = Some(crate::pg_support::shared()?.fresh_database().await);
    }
    Some(spawn_app_with(opts).await)
}

impl TestApp {
    /// Which backend it serves.
    pub fn db(&self) -> Db {
        if self.state.store.sqlite().is_some() { Db::Sqlite } else { Db::Postgres }
    }

    /// The SQLite store (tests of the embedded deployment stage states through its pool).
    pub fn sqlite(&self) -> &foftsim::store::Store {
        self.state.store.sqlite().expect("a SQLite application")
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.address, path)
    }

    /// POST /experiments with a JSON body.
    pub async fn submit(&self, body: &Value) -> reqwest::Response {
        self.client.post(self.url("/experiments")).json(body).send().await.expect("request")
    }

    /// POST /experiments, expecting 202; returns the experiment.
    pub async fn submit_ok(&self, body: &Value) -> Value {
        let res = self.submit(body).await;
        assert_eq!(res.status(), 202, "submit: {}", res.text().await.unwrap_or_default());
        res.json().await.expect("json")
    }

    pub async fn get_json(&self, path: &str) -> (u16, Value) {
        let res = self.client.get(self.url(path)).send().await.expect("request");
        let status = res.status().as_u16();
        (status, res.json().await.unwrap_or(Value::Null))
    }

    /// GET `path` as text, expecting 200.
    pub async fn get_text(&self, path: &str) -> String {
        let res = self.client.get(self.url(path)).send().await.expect("request");
        assert_eq!(res.status(), 200, "GET {path}");
        res.text().await.expect("text")
    }

    /// GET /experiments/{id}, expecting 200.
    pub async fn experiment(&self, id: &str) -> Value {
        let (status, body) = self.get_json(&format!("/experiments/{id}")).await;
        assert_eq!(status, 200, "{body}");
        body
    }

    /// Runs queued experiments on this task until the queue is empty; returns how many were taken.
    pub async fn drain(&self) -> usize {
        let mut n = 0;
        while let ExecutionOutcome::Completed(_) = self.state.jobs.try_execute_job().await.expect("job runs") {
            n += 1;
        }
        n
    }

    /// Opens the SSE stream of an experiment.
    pub async fn events(&self, id: &str) -> SseReader {
        let res = self.client.get(self.url(&format!("/experiments/{id}/events"))).send().await.expect("request");
        assert_eq!(res.status(), 200);
        let ct = res.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
        assert!(ct.starts_with("text/event-stream"), "content type {ct}");
        SseReader { stream: Box::pin(res.bytes_stream()), buf: String::new() }
    }

    /// Follows the SSE stream to the final `status` event and returns its experiment.
    pub async fn wait_final(&self, id: &str) -> Value {
        let mut sse = self.events(id).await;
        let fut = async {
            while let Some((name, data)) = sse.next_event().await {
                if name == "status" {
                    return data;
                }
            }
            panic!("stream ended without a status event");
        };
        tokio::time::timeout(Duration::from_secs(60), fut).await.expect("finishes within 60 s")
    }

    /// Stops the application as SIGTERM would and waits for it.
    pub async fn stop(self) -> Arc<tempfile::TempDir> {
        self.stop.cancel();
        self.handle.await.expect("joins").expect("stops cleanly");
        self.dir
    }
}

/// Reads `event:`/`data:` pairs from an SSE body.
pub struct SseReader {
    stream: Pin<Box<dyn Stream<Item = reqwest::Result<axum::body::Bytes>> + Send>>,
    buf: String,
}

impl SseReader {
    /// The next event with a name (comments and keep-alives are skipped); `None` when the stream ends.
    pub async fn next_event(&mut self) -> Option<(String, Value)> {
        loop {
            if let Some(end) = self.buf.find("\n\n") {
                let block: String = self.buf.drain(..end + 2).collect();
                let mut name = None;
                let mut data = String::new();
                for line in block.lines() {
                    if let Some(v) = line.strip_prefix("event:") {
                        name = Some(v.trim().to_owned());
                    } else if let Some(v) = line.strip_prefix("data:") {
                        data.push_str(v.strip_prefix(' ').unwrap_or(v));
                    }
                }
                if let Some(name) = name {
                    return Some((name, serde_json::from_str(&data).expect("event data is JSON")));
                }
                continue;
            }
            match self.stream.next().await {
                Some(Ok(chunk)) => self.buf.push_str(&String::from_utf8_lossy(&chunk)),
                Some(Err(e)) => panic!("stream error: {e}"),
                None => return None,
            }
        }
    }

    /// Waits (at most 30 s) for a progress event that says the experiment is running; panics if the stream ends first.
    pub async fn wait_running(&mut self) {
        let running = async {
            while let Some((_, data)) = self.next_event().await {
                if data["status"] == "running" {
                    return;
                }
            }
            panic!("stream ended early");
        };
        tokio::time::timeout(Duration::from_secs(30), running).await.expect("running within 30 s");
    }

    /// Reads every remaining event until the stream ends (bounded by a timeout).
    pub async fn collect(mut self) -> Vec<(String, Value)> {
        let fut = async {
            let mut out = vec![];
            while let Some(ev) = self.next_event().await {
                out.push(ev);
            }
            out
        };
        tokio::time::timeout(Duration::from_secs(60), fut).await.expect("stream ends within 60 s")
    }
}

/// Asserts a problem+json response and returns its body.
pub async fn assert_problem(res: reqwest::Response, status: u16) -> Value {
    assert_eq!(res.status().as_u16(), status);
    let ct = res.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
    assert_eq!(ct, "application/problem+json");
    let body: Value = res.json().await.expect("problem body is JSON");
    assert_eq!(body["status"], status, "{body}");
    assert!(body["type"].as_str().is_some_and(|t| t.starts_with("urn:foftsim:problem:")), "{body}");
    assert!(body["title"].is_string() && body["detail"].is_string(), "{body}");
    body
}
