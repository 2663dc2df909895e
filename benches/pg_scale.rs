//! Scale-out benchmark (harness = false): completed runs per second with 1 and 2 `foftsim worker` processes on a
//! throwaway PostgreSQL cluster, against the single SQLite process (`foftsim serve`) on the same machine, in one
//! run, with the ratios; the claim latency (insert + NOTIFY → `running`, idle worker); database round trips,
//! transactions, rows and bytes per run.
//!
//! `cargo bench --bench pg_scale` (`PG_SCALE_RUNS=N` runs per case, default 400; each about 10 ms of simulation).
//! Skipped with a message without PostgreSQL.

#[path = "../tests/pg_support/mod.rs"]
mod pg_support;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use foftsim::store::NewExperiment;
use foftsim::store::backend::Backend;
use foftsim::store::pg::PgStore;
use foftsim::worker::StatsSnapshot;
use uuid::Uuid;

/// About 10 ms of simulation (20 000 steps), 201 rows kept: the queue, not the simulation, is what is measured.
const SPEC: &str = r#"{"solver":{"duration":20},"output":{"every":100}}"#;

struct Proc(Option<Child>);

impl Proc {
    fn worker(url: &str, name: &str, concurrency: usize) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_foftsim"))
            .args(["worker", "--database", &format!("{url}&application_name={name}"), "--name", name])
            .args(["--concurrency", &concurrency.to_string()])
            .env("RUST_LOG", "error")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start foftsim worker");
        Self(Some(child))
    }

    /// SIGTERM and wait; the process's standard output.
    fn stop(mut self) -> String {
        let mut child = self.0.take().expect("running");
        let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
        let _ = child.stdin.take();
        let out = child.wait_with_output().expect("wait");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn pg(b: &Backend) -> &PgStore {
    match b {
        Backend::Postgres(p) => p,
        Backend::Sqlite(_) => unreachable!(),
    }
}

fn new_run() -> NewExperiment {
    NewExperiment {
        id: Uuid::now_v7(),
        name: None,
        controller: "foftntsm".into(),
        spec: SPEC.into(),
        idempotency_key: None,
        request_hash: None,
        created_at: foftsim::store::now(),
    }
}

async fn scalar(b: &Backend, sql: &str) -> i64 {
    sqlx::query_scalar(sqlx::AssertSqlSafe(sql.to_owned())).fetch_one(pg(b).pool()).await.expect(sql)
}

/// What one PostgreSQL case measured.
struct PgCase {
    runs_per_s: f64,
    stats: StatsSnapshot,
    xacts_per_run: f64,
    rows_per_run: f64,
    bytes_per_run: f64,
    claim_ms: Vec<f64>,
}

async fn pg_case(cluster: &pg_support::Cluster, processes: usize, concurrency: usize, runs: usize) -> PgCase {
    let url = cluster.fresh_database().await;
    let backend = Backend::connect(&url).await.expect("connect");
    let workers: Vec<Proc> = (0..processes).map(|k| Proc::worker(&url, &format!("bench{k}"), concurrency)).collect();
    // Let them connect and go idle.
    tokio::time::sleep(Duration::from_millis(1500)).await;

    // Claim latency: one run at a time into idle workers.
    let mut claim_ms = Vec::new();
    for _ in 0..20 {
        let id = backend.insert_experiment(&new_run()).await.expect("insert").id;
        let t0 = Instant::now();
        pg(&backend).notify_queued().await.expect("notify");
        loop {
            let s = backend.status(id).await.expect("status");
            if s != Some(foftsim::store::Status::Queued) {
                break;
            }
            tokio::time::sleep(Duration::from_micros(500)).await;
        }
        claim_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        while backend.status(id).await.expect("status") != Some(foftsim::store::Status::Succeeded) {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    claim_ms.sort_by(f64::total_cmp);

    let xact0 = scalar(&backend, "SELECT xact_commit FROM pg_stat_database WHERE datname = current_database()").await;
    let t0 = Instant::now();
    for _ in 0..runs {
        backend.insert_experiment(&new_run()).await.expect("insert");
    }
    pg(&backend).notify_queued().await.expect("notify");
    let total = runs as i64 + 20;
    while scalar(&backend, "SELECT count(*) FROM experiments WHERE status = 'succeeded'").await < total {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let elapsed = t0.elapsed();
    // pg_stat_database lags by up to a second (statistics are flushed at most every second).
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let xact1 = scalar(&backend, "SELECT xact_commit FROM pg_stat_database WHERE datname = current_database()").await;
    let chunks = scalar(&backend, "SELECT count(*) FROM trajectory_chunks").await as f64;
    let bytes = scalar(
        &backend,
        "SELECT pg_total_relation_size('experiments') + pg_total_relation_size('trajectories') \
         + pg_total_relation_size('trajectory_chunks')",
    )
    .await as f64;
    let mut stats = StatsSnapshot::default();
    for w in workers {
        let out = w.stop();
        let s: StatsSnapshot = serde_json::from_str(out.trim().lines().last().unwrap_or("{}")).expect("counters");
        stats.claim_calls += s.claim_calls;
        stats.claimed += s.claimed;
        stats.succeeded += s.succeeded;
        stats.heartbeat_calls += s.heartbeat_calls;
        stats.check_calls += s.check_calls;
        stats.progress_writes += s.progress_writes;
        stats.commit_calls += s.commit_calls;
        stats.rescued += s.rescued;
        stats.refused += s.refused;
    }
    backend.close().await;
    PgCase {
        runs_per_s: runs as f64 / elapsed.as_secs_f64(),
        stats,
        // Less the test's own: the inserts (one each) and its count queries are not transactions of the workers'
        // only, so this is an upper bound per run.
        xacts_per_run: (xact1 - xact0) as f64 / runs as f64,
        rows_per_run: 2.0 + chunks / total as f64,
        bytes_per_run: bytes / total as f64,
        claim_ms,
    }
}

/// The single SQLite process: `foftsim serve`, runs submitted by HTTP; runs per second.
async fn sqlite_case(runs: usize) -> f64 {
    let dir = tempfile::tempdir().expect("temporary directory");
    let port = std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port();
    let db = format!("sqlite://{}", dir.path().join("bench.db").display());
    let _serve = Proc(Some(
        Command::new(env!("CARGO_BIN_EXE_foftsim"))
            .args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--database", &db])
            .env("RUST_LOG", "error")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .expect("start foftsim serve"),
    ));
    let base = format!("http://127.0.0.1:{port}");
    let client = reqwest::Client::new();
    let t_up = Instant::now();
    while client.get(format!("{base}/healthz")).send().await.is_err() {
        assert!(t_up.elapsed() < Duration::from_secs(30), "serve did not start");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let t0 = Instant::now();
    let mut last = String::new();
    for _ in 0..runs {
        let r = client
            .post(format!("{base}/experiments"))
            .header("content-type", "application/json")
            .body(SPEC)
            .send()
            .await
            .expect("POST");
        assert_eq!(r.status(), 202);
        let v: serde_json::Value = r.json().await.expect("json");
        last = v["id"].as_str().expect("id").to_owned();
    }
    // Runs finish roughly in order: wait for the last, then for every one.
    loop {
        let v: serde_json::Value =
            client.get(format!("{base}/experiments/{last}")).send().await.expect("GET").json().await.expect("json");
        if v["status"] == "succeeded" {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    loop {
        let v: serde_json::Value = client
            .get(format!("{base}/experiments?status=queued&limit=1"))
            .send()
            .await
            .expect("GET")
            .json()
            .await
            .expect("json");
        let w: serde_json::Value = client
            .get(format!("{base}/experiments?status=running&limit=1"))
            .send()
            .await
            .expect("GET")
            .json()
            .await
            .expect("json");
        if v["items"].as_array().is_some_and(Vec::is_empty) && w["items"].as_array().is_some_and(Vec::is_empty) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    runs as f64 / t0.elapsed().as_secs_f64()
}

fn main() {
    let runs: usize = std::env::var("PG_SCALE_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(400);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let Some(cluster) = pg_support::own() else { return };
        println!("pg_scale: {runs} runs per case of {SPEC} (about 10 ms of simulation each), {cores} cores");
        let sqlite = sqlite_case(runs).await;
        let one = pg_case(&cluster, 1, cores, runs).await;
        let two = pg_case(&cluster, 2, cores, runs).await;
        println!("| deployment | runs/s | × SQLite |");
        println!("|---|---|---|");
        println!("| SQLite, `foftsim serve` ({cores} in-process workers) | {sqlite:.0} | 1.00 |");
        for (label, c) in [("1", &one), ("2", &two)] {
            println!(
                "| PostgreSQL, {label} `foftsim worker` × {cores} | {:.0} | {:.2} |",
                c.runs_per_s,
                c.runs_per_s / sqlite
            );
        }
        println!("2 workers / 1 worker: {:.2}", two.runs_per_s / one.runs_per_s);
        for (label, c) in [("1 worker", &one), ("2 workers", &two)] {
            let s = &c.stats;
            let n = s.claimed.max(1) as f64;
            let p = |q: f64| c.claim_ms[((c.claim_ms.len() - 1) as f64 * q).round() as usize];
            // Statements: claim 1, lease check / heartbeat 1, progress 1, fenced commit 5 (BEGIN, UPDATE, the two
            // trajectory INSERTs, COMMIT); besides, one rescue per process every 5 s (4: BEGIN, 2 UPDATEs, COMMIT).
            let statements = s.claim_calls + s.heartbeat_calls + s.check_calls + s.progress_writes + 5 * s.commit_calls;
            println!(
                "{label}: claim latency (insert + NOTIFY → running, idle) p50 {:.1} ms, max {:.1} ms; per run: \
                 {:.2} claim calls, {:.2} lease calls, {:.2} commits, ≈ {:.1} worker round trips; {:.1} \
                 transactions (all sessions); {:.1} rows, {:.1} KiB stored; {} refused",
                p(0.5),
                p(1.0),
                s.claim_calls as f64 / n,
                (s.heartbeat_calls + s.check_calls) as f64 / n,
                s.commit_calls as f64 / n,
                statements as f64 / n,
                c.xacts_per_run,
                c.rows_per_run,
                c.bytes_per_run / 1024.0,
                s.refused,
            );
        }
    });
}
