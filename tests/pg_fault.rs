//! The PostgreSQL worker (`src/worker/`): in-process tests of its claim loop (batches, fenced completion, cancel
//! from another connection within 500 ms, wake-up by NOTIFY within 100 ms and by polling without it, shutdown,
//! rescue after the last attempt, a rescue that a row locked by a stalled transaction does not block, a worker
//! process stopped at arbitrary moments never caught inside a transaction), then the multi-process fault test: one API process (`foftsim serve --workers
//! 0`) and three `foftsim worker` processes on one throwaway cluster with a `file://` blob store, 500 runs
//! submitted by `POST /experiments`, one worker killed (`kill -9`) mid-run and another stopped (`SIGSTOP`) past
//! its lease and continued; then the database stopped at once and started again (`pg_ctl restart -m immediate`,
//! in two halves so the outage is observed) during a second batch, while `/readyz` is polled and more runs are
//! submitted. Every accepted run must end `succeeded` exactly once, committed by the worker that held its lease (a
//! trigger records each commit's connection and the row's holder), none left `running` or `queued`; the API says
//! so for every id, serves the spec's trajectory from the blob store, and the store holds one blob per result.
//!
//! Skipped without PostgreSQL except under CI=true (see `tests/pg_support`).

mod pg_support;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use foftsim::store::backend::Backend;
use foftsim::store::pg::PgStore;
use foftsim::store::{NewExperiment, Status};
use foftsim::worker::{self, WorkerOptions};
use tokio_util::sync::CancellationToken;
use uuid::Uuid;

/// About 10 ms of simulation (20 000 steps), 200 rows kept.
const SHORT: &str = r#"{"solver":{"duration":20},"output":{"every":100}}"#;
/// About a second of simulation (2 000 000 steps), 2000 rows kept.
const LONG: &str = r#"{"solver":{"duration":200,"dt":0.0001},"output":{"every":1000}}"#;

fn new_run(spec: &str) -> NewExperiment {
    NewExperiment {
        id: Uuid::now_v7(),
        name: None,
        controller: "foftntsm".into(),
        spec: spec.into(),
        idempotency_key: None,
        request_hash: None,
        created_at: foftsim::store::now(),
    }
}

fn pg(backend: &Backend) -> &PgStore {
    match backend {
        Backend::Postgres(p) => p,
        Backend::Sqlite(_) => unreachable!("a PostgreSQL backend"),
    }
}

/// `n` runs of `spec`, inserted through the store, then one `foftsim_queued` notification (as the API's insert
/// sends in its transaction).
async fn queue(backend: &Backend, spec: &str, n: usize) -> Vec<Uuid> {
    let mut ids = Vec::with_capacity(n);
    for _ in 0..n {
        ids.push(backend.insert_experiment(&new_run(spec)).await.expect("insert").id);
    }
    pg(backend).notify_queued().await.expect("notify");
    ids
}

async fn count(backend: &Backend, sql: &str) -> i64 {
    sqlx::query_scalar(sqlx::AssertSqlSafe(sql.to_owned())).fetch_one(pg(backend).pool()).await.expect(sql)
}

async fn status(backend: &Backend, id: Uuid) -> Status {
    backend.status(id).await.expect("status").expect("row")
}

/// Polls `cond` every 2 ms until it holds; the time it took, or `None` after `limit`.
async fn wait_until<F, Fut>(limit: Duration, mut cond: F) -> Option<Duration>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if cond().await {
            return Some(t0.elapsed());
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    None
}

fn options(name: &str, concurrency: usize) -> WorkerOptions {
    let mut o = WorkerOptions::new(name, concurrency);
    o.lease = Duration::from_secs(5);
    o.heartbeat = Duration::from_secs(1);
    o.check = Duration::from_millis(100);
    o.poll = Duration::from_millis(200);
    o.rescue_every = Duration::from_millis(200);
    o.shutdown_grace = Duration::from_secs(5);
    o
}

async fn open() -> Option<(Backend, String)> {
    let url = pg_support::shared()?.fresh_database().await;
    Some((Backend::connect(&url).await.expect("connect"), url))
}

// ---------------------------------------------------------------------------------------------------------------
// In-process tests of the worker.

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_runs_queued_runs_once_and_stores_their_results() {
    let Some((backend, _)) = open().await else { return };
    let ids = queue(&backend, SHORT, 30).await;
    let stop = CancellationToken::new();
    let w = worker::spawn(&backend, options("w-basic", 2), stop.clone()).expect("spawn");
    let all_done = wait_until(Duration::from_secs(30), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await == 30
    })
    .await;
    assert!(all_done.is_some(), "30 runs succeeded within 30 s");
    for id in &ids {
        let row = backend.get_experiment(*id).await.expect("get").expect("row");
        assert_eq!((row.status, row.attempts, row.progress), (Status::Succeeded, 1, 1.0));
        let metrics: serde_json::Value = serde_json::from_str(row.metrics.as_deref().expect("metrics")).expect("json");
        assert!(metrics["iae"].is_array() || metrics["iae"].is_number(), "{metrics}");
        let cols = backend.trajectory_columns(*id).await.expect("read").expect("stored trajectory");
        assert_eq!(cols[0].0, "t");
        assert_eq!(cols[0].1.len(), 201, "20 s at every 100 steps of 1 ms, both ends");
    }
    stop.cancel();
    let stats = w.wait().await;
    assert_eq!((stats.claimed, stats.succeeded, stats.refused), (30, 30, 0), "{stats:?}");
    // Batches: fewer claims than runs (concurrency 2 + prefetch 2 per claim at most).
    assert!(stats.claim_calls < 30, "{stats:?}");
    assert_eq!(count(&backend, "SELECT count(*) FROM experiments WHERE lease_expires_at IS NOT NULL").await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_written_by_another_connection_stops_the_run_within_500_ms() {
    let Some((backend, url)) = open().await else { return };
    let [id] = queue(&backend, LONG, 1).await[..] else { unreachable!() };
    let stop = CancellationToken::new();
    let mut o = options("w-cancel", 1);
    // The status check alone (no notification is sent): every 200 ms, as `foftsim worker` does by default.
    o.check = Duration::from_millis(200);
    let w = worker::spawn(&backend, o, stop.clone()).expect("spawn");
    assert!(
        wait_until(Duration::from_secs(10), || async { status(&backend, id).await == Status::Running }).await.is_some()
    );
    tokio::time::sleep(Duration::from_millis(150)).await;
    // Another process's store: a connection of its own.
    let other = Backend::connect(&url).await.expect("connect");
    let t0 = Instant::now();
    other.cancel(id, foftsim::store::now()).await.expect("cancel");
    let stopped = wait_until(Duration::from_secs(5), || async { w.stats().stopped == 1 }).await;
    let took = stopped.expect("the run stopped");
    println!("cancel → run stopped on the worker: {:.1} ms", t0.elapsed().as_secs_f64() * 1e3);
    assert!(took <= Duration::from_millis(500), "stopped {took:?} after the cancel");
    stop.cancel();
    let stats = w.wait().await;
    assert_eq!((stats.succeeded, stats.stopped, stats.refused), (0, 1, 0), "{stats:?}");
    let row = backend.get_experiment(id).await.expect("get").expect("row");
    assert_eq!(row.status, Status::Cancelled);
    assert!(row.error_sim_time.is_some_and(|t| t > 0.0 && t < 200.0), "the stop time is recorded: {row:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queued_work_is_claimed_within_100_ms_of_its_notification_and_by_polling_without_one() {
    let Some((backend, _)) = open().await else { return };
    let stop = CancellationToken::new();
    let mut o = options("w-notify", 1);
    // A poll too slow to explain a quick claim: only the notification can.
    o.poll = Duration::from_secs(30);
    let w = worker::spawn(&backend, o, stop.clone()).expect("spawn");
    // Let the listener connect and the first poll find nothing.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut worst = Duration::ZERO;
    for _ in 0..5 {
        let [id] = queue(&backend, SHORT, 1).await[..] else { unreachable!() };
        let t0 = Instant::now();
        let claimed =
            wait_until(Duration::from_secs(5), || async { status(&backend, id).await != Status::Queued }).await;
        assert!(claimed.is_some(), "claimed at all");
        worst = worst.max(t0.elapsed());
        wait_until(Duration::from_secs(5), || async { status(&backend, id).await == Status::Succeeded }).await;
    }
    println!("insert + notify → claimed: worst of 5 {:.1} ms", worst.as_secs_f64() * 1e3);
    assert!(worst <= Duration::from_millis(100), "claimed {worst:?} after the notification");
    stop.cancel();
    w.wait().await;

    // Without a notification, the poll finds it.
    let stop = CancellationToken::new();
    let mut o = options("w-poll", 1);
    o.poll = Duration::from_millis(300);
    let w = worker::spawn(&backend, o, stop.clone()).expect("spawn");
    tokio::time::sleep(Duration::from_millis(400)).await;
    let id = backend.insert_experiment(&new_run(SHORT)).await.expect("insert").id;
    let t0 = Instant::now();
    let done = wait_until(Duration::from_secs(5), || async { status(&backend, id).await == Status::Succeeded }).await;
    println!("insert without notify → succeeded: {:.0} ms (poll every 300 ms)", t0.elapsed().as_secs_f64() * 1e3);
    assert!(done.is_some_and(|d| d <= Duration::from_millis(1500)), "{done:?}");
    stop.cancel();
    w.wait().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_result_whose_claim_was_lost_is_refused_by_the_fence() {
    let Some((backend, _)) = open().await else { return };
    let [id] = queue(&backend, LONG, 1).await[..] else { unreachable!() };
    let stop = CancellationToken::new();
    let mut o = options("w-fence", 1);
    // No lease check and no progress write during the run (either would stop it), and a lease that outlives the
    // test: the run finishes and only the fence stands between its result and the row.
    o.check = Duration::from_secs(3600);
    o.progress_interval = Duration::from_secs(3600);
    o.lease = Duration::from_secs(120);
    o.rescue_every = Duration::from_secs(3600);
    let w = worker::spawn(&backend, o, stop.clone()).expect("spawn");
    assert!(
        wait_until(Duration::from_secs(10), || async { status(&backend, id).await == Status::Running }).await.is_some()
    );
    // What a rescue and another worker's claim do while this one is cut off: the attempt moves on.
    sqlx::query("UPDATE experiments SET attempts = attempts + 1 WHERE id = $1")
        .bind(id)
        .execute(pg(&backend).pool())
        .await
        .expect("re-claim");
    let refused = wait_until(Duration::from_secs(20), || async { w.stats().refused == 1 }).await;
    assert!(refused.is_some(), "the late result is refused: {:?}", w.stats());
    let row = backend.get_experiment(id).await.expect("get").expect("row");
    assert_eq!((row.status, row.attempts, row.metrics), (Status::Running, 2, None), "nothing written");
    assert!(backend.trajectory_columns(id).await.expect("read").is_none(), "no trajectory written");
    stop.cancel();
    assert_eq!(w.wait().await.succeeded, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_puts_unstarted_claims_back_uncounted_and_running_ones_after_the_grace() {
    let Some((backend, _)) = open().await else { return };
    let ids = queue(&backend, LONG, 4).await;
    let stop = CancellationToken::new();
    let mut o = options("w-stop", 1);
    o.prefetch = 3;
    o.shutdown_grace = Duration::from_millis(100);
    let w = worker::spawn(&backend, o, stop.clone()).expect("spawn");
    let all_claimed = wait_until(Duration::from_secs(10), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'running'").await == 4
    })
    .await;
    assert!(all_claimed.is_some(), "one running and three claimed ahead");
    tokio::time::sleep(Duration::from_millis(100)).await;
    stop.cancel();
    let stats = w.wait().await;
    assert_eq!((stats.released, stats.succeeded), (4, 0), "{stats:?}");
    let mut attempts = Vec::new();
    for id in &ids {
        let row = backend.get_experiment(*id).await.expect("get").expect("row");
        assert_eq!(row.status, Status::Queued, "{row:?}");
        attempts.push(row.attempts);
    }
    attempts.sort_unstable();
    assert_eq!(attempts, [0, 0, 0, 1], "the started run keeps its attempt; the unstarted ones give theirs back");
    assert_eq!(count(&backend, "SELECT count(*) FROM experiments WHERE worker IS NOT NULL").await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn expired_leases_are_rescued_and_fail_after_the_last_attempt() {
    let Some((backend, _)) = open().await else { return };
    let [again, done] = queue(&backend, SHORT, 2).await[..] else { unreachable!() };
    // Two runs left `running` by a dead worker, with expired leases: one at its last attempt.
    sqlx::query(
        "UPDATE experiments SET status = 'running', worker = 'dead', lease_expires_at = now() - interval '1 s', \
         attempts = CASE WHEN id = $1 THEN 1 ELSE 3 END",
    )
    .bind(again)
    .execute(pg(&backend).pool())
    .await
    .expect("stage");
    let stop = CancellationToken::new();
    let w = worker::spawn(&backend, options("w-rescue", 1), stop.clone()).expect("spawn");
    let finished = wait_until(Duration::from_secs(10), || async {
        status(&backend, again).await == Status::Succeeded && status(&backend, done).await == Status::Failed
    })
    .await;
    assert!(finished.is_some(), "{:?} {:?}", status(&backend, again).await, status(&backend, done).await);
    let failed = backend.get_experiment(done).await.expect("get").expect("row");
    let message = failed.error_message.expect("a reason");
    assert!(message.contains("interrupted") && message.contains("dead") && message.contains("3 times"), "{message}");
    assert_eq!(backend.get_experiment(again).await.expect("get").expect("row").attempts, 2);
    stop.cancel();
    w.wait().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rescue_is_not_blocked_by_a_row_another_transaction_holds() {
    let Some((backend, url)) = open().await else { return };
    let [locked, free] = queue(&backend, SHORT, 2).await[..] else { unreachable!() };
    sqlx::query(
        "UPDATE experiments SET status = 'running', worker = 'dead', lease_expires_at = now() - interval '1 s', \
         attempts = 1",
    )
    .execute(pg(&backend).pool())
    .await
    .expect("stage");
    // Another process stalled inside a transaction that holds one of the rows (a cancel between its statements,
    // a worker of an older build between its commit's statements).
    use sqlx::Connection as _;
    let mut other = sqlx_postgres::PgConnection::connect(&url).await.expect("connect");
    sqlx::raw_sql("BEGIN").execute(&mut other).await.expect("begin");
    sqlx::query("SELECT 1 FROM experiments WHERE id = $1 FOR UPDATE")
        .bind(locked)
        .execute(&mut other)
        .await
        .expect("lock the row");
    let rescued = tokio::time::timeout(Duration::from_secs(3), pg(&backend).rescue(3, foftsim::store::now()))
        .await
        .expect("the rescue does not wait for the lock")
        .expect("rescue");
    assert_eq!((rescued.requeued, rescued.failed), (1, 0), "the row that is not locked is rescued");
    assert_eq!((status(&backend, locked).await, status(&backend, free).await), (Status::Running, Status::Queued));
    // Once the lock is gone, the next rescue takes the other row too.
    sqlx::raw_sql("ROLLBACK").execute(&mut other).await.expect("rollback");
    let rescued = pg(&backend).rescue(3, foftsim::store::now()).await.expect("rescue");
    assert_eq!((rescued.requeued, rescued.failed), (1, 0));
    assert_eq!(status(&backend, locked).await, Status::Queued);
}

#[tokio::test]
async fn a_worker_refuses_sqlite() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let backend = Backend::connect(&format!("sqlite://{}", dir.path().join("w.db").display())).await.expect("connect");
    let e = worker::spawn(&backend, WorkerOptions::new("w", 1), CancellationToken::new()).expect_err("SQLite");
    assert!(e.to_string().contains("PostgreSQL"), "{e}");
}

// ---------------------------------------------------------------------------------------------------------------
// The multi-process fault test.

const BIN: &str = env!("CARGO_BIN_EXE_foftsim");

fn blob_url(dir: &Path) -> String {
    format!("file://{}", dir.display())
}

/// A `foftsim worker` process.
struct Worker {
    name: String,
    child: Option<Child>,
}

impl Worker {
    fn start(url: &str, name: &str, blobs: &Path) -> Self {
        // The URL names the connection after the worker, so the commit trigger can tell who committed.
        let url = format!("{url}&application_name={name}");
        let child = Command::new(BIN)
            .args(["worker", "--database", &url, "--name", name, "--concurrency", "2"])
            .args(["--lease", "1.5", "--heartbeat", "0.3", "--max-attempts", "20", "--poll-interval", "0.2"])
            .args(["--shutdown-grace", "5", "--blob-store", &blob_url(blobs)])
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start foftsim worker");
        Self { name: name.into(), child: Some(child) }
    }

    fn signal(&self, sig: &str) {
        signal(self.child.as_ref(), sig, &self.name);
    }

    /// SIGTERM, then its final counters (one JSON line on standard output).
    fn stop(mut self) -> worker::StatsSnapshot {
        self.signal("-TERM");
        let out = self.child.take().expect("running").wait_with_output().expect("wait for the worker");
        assert!(out.status.success(), "{} exited with {}", self.name, out.status);
        let text = String::from_utf8_lossy(&out.stdout);
        serde_json::from_str(text.trim().lines().last().unwrap_or_default())
            .unwrap_or_else(|e| panic!("{}: counters {text:?}: {e}", self.name))
    }
}

fn signal(child: Option<&Child>, sig: &str, name: &str) {
    let pid = child.map_or(0, Child::id).to_string();
    let ok = Command::new("kill").args([sig, &pid]).status().expect("kill").success();
    assert!(ok, "kill {sig} {name}");
}

/// Kills what is still running (a failed test).
fn kill(child: &mut Option<Child>) {
    if let Some(mut child) = child.take() {
        let _ = child.kill();
        let _ = child.wait();
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        kill(&mut self.child);
    }
}

/// A `foftsim serve --workers 0` process: the API alone, on the workers' database and blob store.
struct Api {
    child: Option<Child>,
    /// The address it logs once it serves (`serving addr=…`).
    addr: std::sync::mpsc::Receiver<String>,
}

impl Api {
    /// Starts it on port 0; [`Api::serving`] waits for its address.
    fn start(url: &str, blobs: &Path) -> Self {
        let url = format!("{url}&application_name=api");
        let blob_url = blob_url(blobs);
        let (child, addr) =
            pg_support::spawn_serve(&["--workers", "0", "--database", &url, "--blob-store", &blob_url], "api");
        Self { child: Some(child), addr }
    }

    /// Waits (blocking) until the process serves; its HTTP client.
    fn serving(&self) -> Http {
        let addr = tokio::task::block_in_place(|| self.addr.recv_timeout(Duration::from_secs(60)))
            .expect("foftsim serve logs `serving addr=…` within 60 s");
        let client = reqwest::Client::builder().timeout(Duration::from_secs(30)).build().expect("HTTP client");
        Http { client, base: format!("http://{addr}") }
    }

    /// SIGTERM; it must exit cleanly.
    fn stop(mut self) {
        signal(self.child.as_ref(), "-TERM", "api");
        let status = self.child.take().expect("running").wait().expect("wait for serve");
        assert!(status.success(), "foftsim serve exited with {status}");
    }
}

impl Drop for Api {
    fn drop(&mut self) {
        kill(&mut self.child);
    }
}

/// The HTTP client of the API process.
#[derive(Clone)]
struct Http {
    client: reqwest::Client,
    base: String,
}

/// What the API answered a request.
#[derive(Debug, Clone)]
struct Answer {
    status: u16,
    /// `Content-Type: application/problem+json`.
    problem: bool,
    body: serde_json::Value,
}

impl Answer {
    fn id(&self) -> Option<Uuid> {
        self.body["id"].as_str().and_then(|s| s.parse().ok())
    }
}

impl Http {
    async fn answer(r: reqwest::Response) -> reqwest::Result<Answer> {
        let status = r.status().as_u16();
        let problem = r.headers().get("content-type").and_then(|v| v.to_str().ok()) == Some("application/problem+json");
        let body = r.json().await?;
        Ok(Answer { status, problem, body })
    }

    /// `POST /experiments` of [`SHORT`], with an `Idempotency-Key` when given.
    async fn post(&self, key: Option<&str>) -> reqwest::Result<Answer> {
        let mut req = self
            .client
            .post(format!("{}/experiments", self.base))
            .header("content-type", "application/json")
            .body(SHORT);
        if let Some(key) = key {
            req = req.header("idempotency-key", key);
        }
        Self::answer(req.send().await?).await
    }

    async fn get(&self, path: &str) -> reqwest::Result<Answer> {
        Self::answer(self.client.get(format!("{}{path}", self.base)).send().await?).await
    }
}

/// Submits `n` runs by `POST /experiments`, eight requests at a time; every one must be accepted (202).
async fn submit(http: &Http, n: usize) -> Vec<Uuid> {
    let mut tasks = tokio::task::JoinSet::new();
    for k in 0..8 {
        let http = http.clone();
        let share = n / 8 + usize::from(k < n % 8);
        tasks.spawn(async move {
            let mut ids = Vec::with_capacity(share);
            for _ in 0..share {
                let a = http.post(None).await.expect("POST /experiments");
                assert_eq!(a.status, 202, "{a:?}");
                ids.push(a.id().expect("an id"));
            }
            ids
        });
    }
    let mut ids: Vec<Uuid> = tasks.join_all().await.into_iter().flatten().collect();
    ids.sort_unstable();
    ids
}

/// `GET /experiments/{id}` of every id, eight at a time: each `succeeded`, with the metrics of `reference`.
async fn assert_api_says_succeeded(http: &Http, ids: &[Uuid], reference: &serde_json::Value) {
    let mut tasks = tokio::task::JoinSet::new();
    for part in ids.chunks(ids.len().div_ceil(8).max(1)) {
        let (http, part, metrics) = (http.clone(), part.to_vec(), reference["metrics"].clone());
        tasks.spawn(async move {
            for id in part {
                let a = http.get(&format!("/experiments/{id}")).await.expect("GET /experiments/{id}");
                assert_eq!((a.status, a.body["status"].as_str()), (200, Some("succeeded")), "{id}: {a:?}");
                assert_eq!(a.body["metrics"], metrics, "{id}: the metrics of the same spec run here");
            }
        });
    }
    tasks.join_all().await;
}

/// `GET /experiments/{id}/trajectory` (full resolution, from the blob store) of each of `ids`: the trajectory of
/// the same spec simulated here.
async fn assert_trajectories(http: &Http, ids: &[Uuid], reference: &serde_json::Value) {
    for id in ids {
        let a = http.get(&format!("/experiments/{id}/trajectory")).await.expect("GET trajectory");
        assert_eq!(a.status, 200, "{id}: {a:?}");
        assert_eq!(a.body, reference["trajectory"], "{id}: the stored trajectory is the simulated one");
    }
}

/// `foftsim simulate` of [`SHORT`]: its metrics and trajectory, which every stored run of it must give.
fn reference() -> serde_json::Value {
    use std::io::Write as _;
    let mut child = Command::new(BIN)
        .args(["simulate", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("foftsim simulate");
    child.stdin.take().expect("stdin").write_all(SHORT.as_bytes()).expect("write the spec");
    let out = child.wait_with_output().expect("simulate");
    assert!(out.status.success());
    serde_json::from_slice(&out.stdout).expect("JSON")
}

/// The files of the blob store's directory: key (the path below it) → size.
fn blob_files(dir: &Path) -> BTreeMap<String, u64> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, u64>) {
        for entry in std::fs::read_dir(dir).expect("read the blob directory").flatten() {
            let path = entry.path();
            let meta = entry.metadata().expect("metadata");
            if meta.is_dir() {
                walk(root, &path, out);
            } else {
                let key = path.strip_prefix(root).expect("below the root").to_string_lossy().into_owned();
                out.insert(key, meta.len());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// The blobs the database names: key → recorded size; and the trajectories stored in the database instead.
async fn blob_rows(backend: &Backend) -> (BTreeMap<String, u64>, i64) {
    let rows: Vec<(String, i64)> =
        sqlx::query_as("SELECT blob_key, blob_size FROM trajectories WHERE blob_key IS NOT NULL")
            .fetch_all(pg(backend).pool())
            .await
            .expect("read");
    let in_db = count(backend, "SELECT count(*) FROM trajectories WHERE blob_key IS NULL").await
        + count(backend, "SELECT count(*) FROM trajectory_chunks").await;
    (rows.into_iter().map(|(k, n)| (k, u64::try_from(n).expect("a size"))).collect(), in_db)
}

/// The experiment a blob key belongs to (`trajectories/<experiment>/<attempt>.<hash>`).
fn blob_experiment(key: &str) -> Option<Uuid> {
    key.split('/').nth(1)?.parse().ok()
}

/// Every blob the database names is a file of the recorded size, and no trajectory is in the database; the
/// files no row names (orphans).
async fn check_blobs(backend: &Backend, dir: &Path) -> Vec<String> {
    let files = blob_files(dir);
    let (rows, in_db) = blob_rows(backend).await;
    assert_eq!(in_db, 0, "with --blob-store, no trajectory block is stored in the database");
    for (key, size) in &rows {
        assert_eq!(files.get(key), Some(size), "the blob {key} is a file of the recorded size");
    }
    files.into_keys().filter(|k| !rows.contains_key(k)).collect()
}

/// Records every commit of `succeeded`: which connection wrote it and which worker held the row then.
const COMMIT_LOG: &str = "
CREATE TABLE commit_log (id UUID NOT NULL, attempt INTEGER NOT NULL, committer TEXT NOT NULL, holder TEXT);
CREATE FUNCTION log_commit() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    INSERT INTO commit_log VALUES (NEW.id, NEW.attempts, current_setting('application_name'), OLD.worker);
    RETURN NEW;
END $$;
CREATE TRIGGER log_commit AFTER UPDATE OF status ON experiments
    FOR EACH ROW WHEN (NEW.status = 'succeeded') EXECUTE FUNCTION log_commit();
";

/// Waits until no run of the database is queued or running (or `limit`); how many succeeded. The queries
/// themselves may fail while the database restarts: they are retried.
async fn drain(backend: &Backend, limit: Duration) -> i64 {
    let pool = pg(backend).pool();
    let open = || async {
        sqlx::query_scalar::<_, i64>("SELECT count(*) FROM experiments WHERE status IN ('queued', 'running')")
            .fetch_one(pool)
            .await
            .is_ok_and(|n| n == 0)
    };
    wait_until(limit, open).await;
    count(backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await
}

/// Every run of `ids` succeeded exactly once, committed by the worker holding its lease; none open.
async fn assert_exactly_once(backend: &Backend, ids: &[Uuid]) {
    let open = count(backend, "SELECT count(*) FROM experiments WHERE status IN ('queued', 'running')").await;
    assert_eq!(open, 0, "nothing left queued or running");
    let not_succeeded: Vec<(Uuid, String, Option<String>)> = sqlx::query_as(
        "SELECT id, status, error_message FROM experiments WHERE id = ANY($1) AND status <> 'succeeded' LIMIT 5",
    )
    .bind(ids)
    .fetch_all(pg(backend).pool())
    .await
    .expect("read");
    assert!(not_succeeded.is_empty(), "not succeeded: {not_succeeded:?}");
    let rows: i64 = sqlx::query_scalar("SELECT count(*) FROM experiments WHERE id = ANY($1)")
        .bind(ids)
        .fetch_one(pg(backend).pool())
        .await
        .expect("read");
    assert_eq!(rows, ids.len() as i64, "a row for every accepted id");
    let commits: Vec<(Uuid, i64)> = sqlx::query_as(
        "SELECT id, count(*) FROM commit_log WHERE id = ANY($1) GROUP BY id HAVING count(*) <> 1 LIMIT 5",
    )
    .bind(ids)
    .fetch_all(pg(backend).pool())
    .await
    .expect("read");
    assert!(commits.is_empty(), "committed other than once: {commits:?}");
    let unlogged: Vec<(Uuid, i32, Option<String>, Option<String>)> = sqlx::query_as(
        "SELECT id, attempts, worker, metrics FROM experiments e WHERE id = ANY($1) \
         AND NOT EXISTS (SELECT 1 FROM commit_log c WHERE c.id = e.id) LIMIT 5",
    )
    .bind(ids)
    .fetch_all(pg(backend).pool())
    .await
    .expect("read");
    assert!(unlogged.is_empty(), "succeeded without a logged commit: {unlogged:?}");
    let foreign: Vec<(Uuid, String, Option<String>)> =
        sqlx::query_as("SELECT id, committer, holder FROM commit_log WHERE holder IS DISTINCT FROM committer LIMIT 5")
            .fetch_all(pg(backend).pool())
            .await
            .expect("read");
    assert!(foreign.is_empty(), "committed by a worker that did not hold the lease: {foreign:?}");
    let trajectories: i64 = sqlx::query_scalar("SELECT count(*) FROM trajectories WHERE experiment_id = ANY($1)")
        .bind(ids)
        .fetch_one(pg(backend).pool())
        .await
        .expect("read");
    assert_eq!(trajectories, ids.len() as i64, "one stored trajectory per run");
}

/// The claims `worker` holds: running rows leased to it, with their attempt.
async fn held_claims(backend: &Backend, worker: &str) -> Vec<(Uuid, i32)> {
    sqlx::query_as("SELECT id, attempts FROM experiments WHERE status = 'running' AND worker = $1")
        .bind(worker)
        .fetch_all(pg(backend).pool())
        .await
        .expect("read")
}

/// What the API answered while the database restarted: `/readyz` polled every 10 ms, and submissions (each with
/// an `Idempotency-Key`) every 20 ms, each with the time it was answered.
#[derive(Default)]
struct Outage {
    ready: Vec<(Instant, u16, bool, String)>,
    posts: Vec<(Instant, String, Result<Answer, String>)>,
}

/// Polls `/readyz` and submits runs until `stop`, recording every answer in `log`.
fn observe(http: &Http, log: &Arc<Mutex<Outage>>, stop: &CancellationToken) -> tokio::task::JoinSet<()> {
    let mut tasks = tokio::task::JoinSet::new();
    let (h, l, s) = (http.clone(), Arc::clone(log), stop.clone());
    tasks.spawn(async move {
        while !s.is_cancelled() {
            if let Ok(a) = h.get("/readyz").await {
                let detail = a.body["detail"].as_str().unwrap_or_default().to_owned();
                l.lock().expect("log").ready.push((Instant::now(), a.status, a.problem, detail));
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    });
    let (h, l, s) = (http.clone(), Arc::clone(log), stop.clone());
    tasks.spawn(async move {
        for n in 0.. {
            if s.is_cancelled() {
                break;
            }
            let key = format!("outage-{n}");
            let answer = h.post(Some(&key)).await.map_err(|e| e.to_string());
            l.lock().expect("log").posts.push((Instant::now(), key, answer));
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    });
    tasks
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_api_and_three_worker_processes_survive_kill_stop_and_a_database_restart_with_every_result_stored_once() {
    let Some(cluster) = pg_support::own() else { return };
    let t_start = Instant::now();
    let url = cluster.fresh_database().await;
    // The test cluster commits asynchronously (`synchronous_commit = off`), so a crash may lose acknowledged
    // commits, a claim among them, whose attempt would then be counted again for another claim; a deployment
    // keeps PostgreSQL's default, which this database gets back.
    {
        use sqlx::Connection as _;
        let mut c = sqlx_postgres::PgConnection::connect(&url).await.expect("connect");
        sqlx::raw_sql(
            "DO $$ BEGIN EXECUTE format('ALTER DATABASE %I SET synchronous_commit = on', current_database()); END $$",
        )
        .execute(&mut c)
        .await
        .expect("synchronous_commit = on");
        c.close().await.ok();
    }
    let blobs = tempfile::tempdir().expect("blob store directory");
    let reference = reference();
    // One API process and three workers start on an empty database at once: one of them migrates under the
    // advisory lock.
    let api = Api::start(&url, blobs.path());
    let workers: Vec<Worker> = ["w1", "w2", "w3"].iter().map(|n| Worker::start(&url, n, blobs.path())).collect();
    let backend = Backend::open(&url, Some(&blob_url(blobs.path()))).await.expect("connect");
    sqlx::raw_sql(COMMIT_LOG).execute(pg(&backend).pool()).await.expect("commit trigger");
    let migrations = foftsim::store::pg::MIGRATOR.iter().count() as i64;
    assert_eq!(count(&backend, "SELECT count(*) FROM _sqlx_migrations").await, migrations, "migrated once");
    let http = api.serving();
    let ready = http.get("/readyz").await.expect("GET /readyz");
    assert_eq!((ready.status, &ready.body["queued"]), (200, &serde_json::json!(0)), "{ready:?}");

    // Batch 1: 500 runs submitted through the API; SIGSTOP two workers holding runs, kill -9 one of them, keep the
    // other stopped until its claims were rescued (past its lease), then SIGCONT it.
    let t0 = Instant::now();
    let first = submit(&http, 500).await;
    println!("batch 1: 500 runs accepted by POST /experiments in {:.2} s", t0.elapsed().as_secs_f64());
    let [w1, w2, w3]: [Worker; 3] = workers.try_into().map_err(|_| ()).expect("three workers");
    let mid_run = wait_until(Duration::from_secs(30), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await >= 100
            && !held_claims(&backend, "w1").await.is_empty()
            && !held_claims(&backend, "w2").await.is_empty()
    })
    .await;
    assert!(mid_run.is_some(), "100 runs done and w1 and w2 holding runs within 30 s");
    w1.signal("-STOP");
    w2.signal("-STOP");
    // Stopped, they can commit nothing more once the statements they sent before the stop are done (each write is
    // one statement, so none of their sessions is left inside a transaction): what they hold then must be run
    // again by another claim.
    let settled = wait_until(Duration::from_secs(10), || async {
        count(
            &backend,
            "SELECT count(*) FROM pg_stat_activity WHERE application_name IN ('w1', 'w2') AND state <> 'idle'",
        )
        .await
            == 0
    })
    .await;
    assert!(settled.is_some(), "the stopped workers' last statements finish");
    let (held1, held2) = (held_claims(&backend, "w1").await, held_claims(&backend, "w2").await);
    w1.signal("-KILL");
    let t_stop = Instant::now();
    println!("batch 1: killed w1 holding {} runs, stopped w2 holding {}", held1.len(), held2.len());
    let rescued = wait_until(Duration::from_secs(15), || async {
        let still = held_claims(&backend, "w2").await;
        !held2.iter().any(|c| still.contains(c))
    })
    .await;
    assert!(rescued.is_some(), "w2's claims rescued within 15 s: {held2:?}");
    println!("batch 1: w2's claims rescued {:.2} s after it was stopped (lease 1.5 s)", t_stop.elapsed().as_secs_f64());
    w2.signal("-CONT");
    let succeeded = drain(&backend, Duration::from_secs(30)).await;
    println!("batch 1: {succeeded} of 500 succeeded after {:.1} s", t0.elapsed().as_secs_f64());
    assert_exactly_once(&backend, &first).await;
    for (id, attempt) in held1.iter().chain(&held2) {
        let (committer, committed): (String, i32) =
            sqlx::query_as("SELECT committer, attempt FROM commit_log WHERE id = $1")
                .bind(id)
                .fetch_one(pg(&backend).pool())
                .await
                .expect("logged commit");
        assert!(committed > *attempt && committer != "w1", "{id}: run again ({committed} > {attempt}) by {committer}");
    }
    let retried = count(&backend, "SELECT count(*) FROM experiments WHERE attempts > 1").await;
    println!("batch 1: {retried} runs took more than one attempt");
    // Through the API: every run succeeded with the metrics of the spec; the trajectories, read from the blob
    // store, are the spec's (the runs taken from the stopped workers among them).
    assert_api_says_succeeded(&http, &first, &reference).await;
    let mut sample: Vec<Uuid> = held1.iter().chain(&held2).map(|c| c.0).take(8).collect();
    sample.extend([first[0], first[first.len() - 1]]);
    assert_trajectories(&http, &sample, &reference).await;
    // The blob store: a file per stored result. w2's refused results deleted their blobs at once; w1, killed
    // between writing a blob and committing it, may have left some: only blobs of runs it held, which the sweep
    // deletes.
    let orphans = check_blobs(&backend, blobs.path()).await;
    let of_w1: Vec<Uuid> = held1.iter().map(|c| c.0).collect();
    assert!(
        orphans.iter().all(|k| blob_experiment(k).is_some_and(|id| of_w1.contains(&id))),
        "blobs no row names, other than of runs w1 held when it was killed: {orphans:?}"
    );
    let swept = backend.sweep_orphan_blobs(Duration::ZERO).await.expect("sweep");
    assert_eq!(swept.deleted, orphans.len() as u64, "{swept:?}");
    assert!(check_blobs(&backend, blobs.path()).await.is_empty());
    assert_eq!(blob_files(blobs.path()).len(), 500, "one blob per stored result");
    println!("batch 1: 500 blob files, one per result; {} orphan(s) of the killed worker swept", orphans.len());
    drop(w1);

    // Batch 2: the database stops at once (as a crash) while runs go on and the API is asked for readiness and
    // given submissions, and starts again.
    let t_second = Instant::now();
    let second = submit(&http, 300).await;
    let started = wait_until(Duration::from_secs(30), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await >= 500 + 60
    })
    .await;
    assert!(started.is_some(), "the second batch runs");
    let log = Arc::new(Mutex::new(Outage::default()));
    let stop_observing = CancellationToken::new();
    let observers = observe(&http, &log, &stop_observing);
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t_down = Instant::now();
    tokio::task::block_in_place(|| cluster.stop_immediately()).expect("pg_ctl stop -m immediate");
    let seen = wait_until(Duration::from_secs(20), || async {
        let l = log.lock().expect("log");
        l.ready.iter().any(|r| r.0 > t_down && r.1 == 503) && l.posts.iter().filter(|p| p.0 > t_down).count() >= 3
    })
    .await;
    assert!(seen.is_some(), "/readyz answered 503 and three submissions were answered while the database was down");
    let t_up = Instant::now();
    tokio::task::block_in_place(|| cluster.start_again()).expect("pg_ctl start");
    let t_started = Instant::now();
    let back = wait_until(Duration::from_secs(30), || async {
        log.lock().expect("log").ready.iter().any(|r| r.0 > t_started && r.1 == 200)
    })
    .await;
    assert!(back.is_some(), "/readyz answered 200 within 30 s of the database's start");
    tokio::time::sleep(Duration::from_millis(300)).await;
    stop_observing.cancel();
    observers.join_all().await;
    let outage = std::mem::take(&mut *log.lock().expect("log"));

    // /readyz: 200 before, 503 problems naming the database while it is down, 200 again after.
    let down: Vec<_> = outage.ready.iter().filter(|r| r.0 > t_down && r.0 < t_started).collect();
    assert!(down.iter().any(|r| r.1 == 503), "no 503 while down: {down:?}");
    for (_, status, problem, detail) in &outage.ready {
        assert!(
            *status == 200 || (*status == 503 && *problem && detail.contains("database")),
            "/readyz answered {status} (problem: {problem}) {detail:?}"
        );
    }
    assert_eq!(outage.ready.last().map(|r| r.1), Some(200), "ready again at the end");
    let first_503 = outage.ready.iter().find(|r| r.0 > t_down && r.1 == 503).map(|r| r.0 - t_down);
    let last_503 = outage.ready.iter().rev().find(|r| r.1 == 503).map(|r| r.0);
    let ready_again = outage.ready.iter().find(|r| r.0 > t_started && r.1 == 200).map(|r| r.0 - t_started);
    // Submissions: accepted (202), or refused with a 503 problem; the refused ones are submitted again with their
    // key once the database is back: 202 if nothing was stored, 200 (a replay) if it was after all.
    let (mut accepted, mut refused) = (Vec::new(), Vec::new());
    for (_, key, answer) in &outage.posts {
        let a = answer.as_ref().unwrap_or_else(|e| panic!("{key}: no answer: {e}"));
        match (a.status, a.problem) {
            (202, false) => accepted.push(a.id().expect("an id")),
            (503, true) => refused.push(key.clone()),
            _ => panic!("{key}: a submission during the outage answered {a:?}"),
        }
    }
    let mut replayed = 0;
    for key in &refused {
        let a = http.post(Some(key)).await.expect("POST again");
        assert!(matches!(a.status, 200 | 202), "{key}: {a:?}");
        replayed += usize::from(a.status == 200);
        accepted.push(a.id().expect("an id"));
    }
    println!(
        "batch 2: database down {:.2} s (stopped at +0, `pg_ctl start` from +{:.2} s to +{:.2} s); /readyz: {} \
         answers meanwhile, {} of them 503, the first at +{:.0} ms, the last at +{:.0} ms; 200 again {:.0} ms after \
         the start; submissions during the outage: {} answered, {} accepted (202), {} refused (503 problem), of \
         which {replayed} had been stored after all (200, a replay of the key)",
        (t_started - t_down).as_secs_f64(),
        (t_up - t_down).as_secs_f64(),
        (t_started - t_down).as_secs_f64(),
        down.len(),
        down.iter().filter(|r| r.1 == 503).count(),
        first_503.unwrap_or_default().as_secs_f64() * 1e3,
        last_503.map_or(f64::NAN, |t| t.saturating_duration_since(t_down).as_secs_f64() * 1e3),
        ready_again.unwrap_or_default().as_secs_f64() * 1e3,
        outage.posts.len(),
        outage.posts.len() - refused.len(),
        refused.len(),
    );
    let mut all = first.clone();
    all.extend(&second);
    all.extend(&accepted);
    let succeeded = drain(&backend, Duration::from_secs(30)).await;
    println!(
        "batch 2: {succeeded} of {} succeeded, {:.1} s after it was queued",
        all.len(),
        t_second.elapsed().as_secs_f64()
    );
    assert_exactly_once(&backend, &all).await;
    assert_eq!(
        count(&backend, "SELECT count(*) FROM experiments").await,
        all.len() as i64,
        "no row that no client was given"
    );
    let later: Vec<Uuid> = second.iter().chain(&accepted).copied().collect();
    assert_api_says_succeeded(&http, &later, &reference).await;
    assert_trajectories(&http, &[later[0], later[later.len() - 1]], &reference).await;
    let orphans = check_blobs(&backend, blobs.path()).await;
    assert!(orphans.is_empty(), "blobs no row names after the restart: {orphans:?}");
    assert_eq!(blob_files(blobs.path()).len(), all.len(), "one blob per stored result");

    let (s2, s3) = (w2.stop(), w3.stop());
    api.stop();
    println!("w2 (stopped and continued): {s2:?}");
    println!("w3: {s3:?}");
    assert!(s2.stopped + s2.refused >= 1, "w2's lost claims were noticed: {s2:?}");
    assert!(s2.db_errors + s3.db_errors >= 1, "the restart was seen as errors and retried");
    println!("fault test: {:.1} s in all", t_start.elapsed().as_secs_f64());
}

/// A worker stopped (SIGSTOP) at any moment holds no row lock: each of its writes is one statement, never a
/// transaction left open between round trips, so a stalled worker (a pause, a partition) cannot block the rescue
/// of its claims or anyone's commit. Stopped forty times at arbitrary moments of a busy queue, none of its
/// sessions is ever `idle in transaction`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_stopped_at_any_moment_is_never_inside_a_transaction() {
    let Some((backend, url)) = open().await else { return };
    let blobs = tempfile::tempdir().expect("blob store directory");
    queue(&backend, SHORT, 600).await;
    let w = Worker::start(&url, "ws", blobs.path());
    let busy = wait_until(Duration::from_secs(30), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await >= 20
    })
    .await;
    assert!(busy.is_some(), "the worker runs");
    let (mut stops, mut caught) = (0, Vec::new());
    for k in 0..40u64 {
        tokio::time::sleep(Duration::from_millis(3 + (k * 7) % 13)).await;
        w.signal("-STOP");
        stops += 1;
        // A statement sent just before the stop may still be running: look for 20 ms.
        for _ in 0..4 {
            let open: Vec<(String, String)> = sqlx::query_as(
                "SELECT state, query FROM pg_stat_activity WHERE application_name = 'ws' \
                 AND state LIKE 'idle in transaction%'",
            )
            .fetch_all(pg(&backend).pool())
            .await
            .expect("read");
            if !open.is_empty() {
                caught.extend(open);
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        w.signal("-CONT");
    }
    let done = count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await;
    println!(
        "worker stopped {stops} times while it ran ({done} runs done): caught inside a transaction {} times",
        caught.len()
    );
    assert!(caught.is_empty(), "a stopped worker held a transaction open: {caught:?}");
    w.stop();
}
