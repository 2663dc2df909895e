//! The PostgreSQL worker (`src/worker/`): in-process tests of its claim loop (batches, fenced completion, cancel
//! from another connection within 500 ms, wake-up by NOTIFY within 100 ms and by polling without it, shutdown,
//! rescue after the last attempt), then the multi-process fault test: three `foftsim worker` processes on one
//! throwaway cluster, 500 queued runs, one worker killed (`kill -9`) mid-run and another stopped (`SIGSTOP`) past
//! its lease and continued; then `pg_ctl restart` during a second batch. Every run must end `succeeded` exactly
//! once, committed by the worker that held its lease (a trigger records each commit's connection and the row's
//! holder), none left `running` or `queued`.
//!
//! Skipped without PostgreSQL except under CI=true (see `tests/pg_support`).

mod pg_support;

use std::process::{Child, Command, Stdio};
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

#[tokio::test]
async fn a_worker_refuses_sqlite() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let backend = Backend::connect(&format!("sqlite://{}", dir.path().join("w.db").display())).await.expect("connect");
    let e = worker::spawn(&backend, WorkerOptions::new("w", 1), CancellationToken::new()).expect_err("SQLite");
    assert!(e.to_string().contains("PostgreSQL"), "{e}");
}

// ---------------------------------------------------------------------------------------------------------------
// The multi-process fault test.

/// A `foftsim worker` process.
struct Worker {
    name: String,
    child: Option<Child>,
}

impl Worker {
    fn start(url: &str, name: &str) -> Self {
        // The URL names the connection after the worker, so the commit trigger can tell who committed.
        let url = format!("{url}&application_name={name}");
        let child = Command::new(env!("CARGO_BIN_EXE_foftsim"))
            .args(["worker", "--database", &url, "--name", name, "--concurrency", "2"])
            .args(["--lease", "1.5", "--heartbeat", "0.3", "--max-attempts", "20", "--poll-interval", "0.2"])
            .args(["--shutdown-grace", "5"])
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start foftsim worker");
        Self { name: name.into(), child: Some(child) }
    }

    fn signal(&self, sig: &str) {
        let pid = self.child.as_ref().map_or(0, Child::id).to_string();
        let ok = Command::new("kill").args([sig, &pid]).status().expect("kill").success();
        assert!(ok, "kill {sig} {}", self.name);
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

impl Drop for Worker {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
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

/// Waits until no run of the database is queued or running (or `limit`); how many succeeded.
async fn drain(backend: &Backend, limit: Duration) -> i64 {
    wait_until(limit, || async {
        count(backend, "SELECT count(*) FROM experiments WHERE status IN ('queued', 'running')").await == 0
    })
    .await;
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_worker_processes_survive_kill_stop_and_a_database_restart_with_every_result_stored_once() {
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
    // Three processes start on an empty database at once: one migrates under the advisory lock.
    let workers: Vec<Worker> = ["w1", "w2", "w3"].iter().map(|n| Worker::start(&url, n)).collect();
    // TODO(lead): with pgserve's `serve --database postgres://`, submit through an API process here instead.
    let backend = Backend::connect(&url).await.expect("connect");
    sqlx::raw_sql(COMMIT_LOG).execute(pg(&backend).pool()).await.expect("commit trigger");
    let migrations = foftsim::store::pg::MIGRATOR.iter().count() as i64;
    assert_eq!(count(&backend, "SELECT count(*) FROM _sqlx_migrations").await, migrations, "migrated once");

    // Batch 1: kill -9 one worker mid-run, SIGSTOP another past its lease, then SIGCONT it.
    let first = queue(&backend, SHORT, 500).await;
    let some_done = wait_until(Duration::from_secs(30), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await >= 100
    })
    .await;
    assert!(some_done.is_some(), "100 runs done within 30 s");
    let [w1, w2, w3]: [Worker; 3] = workers.try_into().map_err(|_| ()).expect("three workers");
    let held_by = |name: &'static str| {
        let backend = backend.clone();
        async move {
            let sql = format!("SELECT count(*) FROM experiments WHERE status = 'running' AND worker = '{name}'");
            count(&backend, &sql).await
        }
    };
    let (held1, held2) = (held_by("w1").await, held_by("w2").await);
    w1.signal("-KILL");
    w2.signal("-STOP");
    println!("batch 1: killed w1 holding {held1} runs, stopped w2 holding {held2}");
    // Past its lease (1.5 s) and a rescue (every 0.75 s).
    tokio::time::sleep(Duration::from_millis(3000)).await;
    w2.signal("-CONT");
    let succeeded = drain(&backend, Duration::from_secs(30)).await;
    println!("batch 1: {succeeded} of 500 succeeded after {:.1} s", t_start.elapsed().as_secs_f64());
    assert_exactly_once(&backend, &first).await;
    let retried = count(&backend, "SELECT count(*) FROM experiments WHERE attempts > 1").await;
    println!("batch 1: {retried} runs took more than one attempt");
    drop(w1);

    // Batch 2: the database restarts (immediate stop, as a crash) while the runs go on.
    let t_second = Instant::now();
    let second = queue(&backend, SHORT, 300).await;
    let started = wait_until(Duration::from_secs(30), || async {
        count(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await >= 500 + 60
    })
    .await;
    assert!(started.is_some(), "the second batch runs");
    cluster.restart().expect("pg_ctl restart");
    println!("batch 2: database restarted");
    // The store's pool reconnects too.
    let mut all = first.clone();
    all.extend(&second);
    let mut succeeded = 0;
    for _ in 0..300 {
        if let Ok(n) = sqlx::query_scalar::<_, i64>("SELECT count(*) FROM experiments WHERE status = 'succeeded'")
            .fetch_one(pg(&backend).pool())
            .await
        {
            succeeded = n;
            let open: i64 =
                sqlx::query_scalar("SELECT count(*) FROM experiments WHERE status IN ('queued', 'running')")
                    .fetch_one(pg(&backend).pool())
                    .await
                    .unwrap_or(1);
            if open == 0 {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    println!("batch 2: {succeeded} of 800 succeeded, {:.1} s after it was queued", t_second.elapsed().as_secs_f64());
    assert_exactly_once(&backend, &all).await;

    let (s2, s3) = (w2.stop(), w3.stop());
    println!("w2 (stopped and continued): {s2:?}");
    println!("w3: {s3:?}");
    assert!(s2.stopped + s2.refused >= 1 || held2 == 0, "w2's lost claims were noticed: {s2:?}");
    assert!(s2.db_errors + s3.db_errors >= 1, "the restart was seen as errors and retried");
    println!("fault test: {:.1} s in all", t_start.elapsed().as_secs_f64());
}
