//! Scale-out benchmark (harness = false). Three deployments on the same machine, in one run, each measured by one
//! function ([`measure`]) through the same HTTP client:
//! - SQLite: one `foftsim serve` process with its in-process workers (the embedded default);
//! - PostgreSQL: one `foftsim serve --workers 0` (the API alone) and 1 or 2 `foftsim worker` processes, with a
//!   `file://` blob store, on a throwaway cluster (`tests/pg_support`).
//!
//! For each: completed runs per second (runs submitted by `POST /experiments`, eight at a time, until every one
//! succeeded), the latency from a submission to an idle service until `GET` says `running` (the claim latency),
//! `GET /experiments/{id}` latency percentiles from a client loop while the workers are busy, and the bytes stored
//! per run. For PostgreSQL besides: the workers' database calls per run (their counters), transactions per run
//! (`pg_stat_database`), rows and bytes per run in the database (relation sizes) and in the blob store (the
//! recorded blob sizes). Then the queue's own bound (PostgreSQL, 2 workers, runs of a few steps), and the paragraph on
//! what bounds the throughput and how it would scale to N machines, written from these figures.
//!
//! `cargo bench --bench pg_scale` (`PG_SCALE_RUNS=N` runs per deployment, default 400, each about 10 ms of
//! simulation). Skipped with a message without PostgreSQL.

#[path = "../tests/pg_support/mod.rs"]
mod pg_support;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use foftsim::runner::run_spec;
use foftsim::sim::run::NoObserver;
use foftsim::spec::Limits;
use foftsim::store::backend::Backend;
use foftsim::store::pg::PgStore;
use foftsim::worker::StatsSnapshot;
use tokio_util::sync::CancellationToken;

/// About 10 ms of simulation (20 000 steps), 201 rows kept: the queue, not the simulation, is what is measured.
const SPEC: &str = r#"{"solver":{"duration":20},"output":{"every":100}}"#;
/// A run of 20 steps: what the queue costs when the simulation costs nothing.
const TINY: &str = r#"{"solver":{"duration":0.02},"output":{"every":1}}"#;
/// Pause of the `GET` client loop between requests (a client polling hard, not a flood that would take the cores
/// from the workers).
const GET_PAUSE: Duration = Duration::from_millis(2);
/// Submissions to an idle service for the claim latency.
const CLAIM_PROBES: usize = 20;

const BIN: &str = env!("CARGO_BIN_EXE_foftsim");

/// A child process, killed if still running when dropped.
struct Proc(Option<Child>);

impl Proc {
    fn worker(url: &str, name: &str, concurrency: usize, blobs: &Path) -> Self {
        let child = Command::new(BIN)
            .args(["worker", "--database", &format!("{url}&application_name={name}"), "--name", name])
            .args(["--concurrency", &concurrency.to_string()])
            .args(["--blob-store", &format!("file://{}", blobs.display())])
            .env("RUST_LOG", "error")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start foftsim worker");
        Self(Some(child))
    }

    /// `foftsim serve` on port 0; the base URL it logs (`serving addr=…`).
    fn serve(database: &str, workers: usize, blobs: Option<&Path>) -> (Self, String) {
        let workers = workers.to_string();
        let blob_url = blobs.map(|dir| format!("file://{}", dir.display()));
        let mut args = vec!["--database", database, "--workers", &workers];
        if let Some(url) = &blob_url {
            args.extend(["--blob-store", url]);
        }
        let (child, rx) = pg_support::spawn_serve(&args, "serve");
        let addr = rx.recv_timeout(Duration::from_secs(60)).expect("foftsim serve logs its address");
        (Self(Some(child)), format!("http://{addr}"))
    }

    /// SIGTERM and wait; the process's standard output.
    fn stop(mut self) -> String {
        let child = self.0.take().expect("running");
        let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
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

async fn scalar(b: &Backend, sql: &str) -> i64 {
    sqlx::query_scalar(sqlx::AssertSqlSafe(sql.to_owned())).fetch_one(pg(b).pool()).await.expect(sql)
}

/// The HTTP client of a service.
#[derive(Clone)]
struct Http {
    client: reqwest::Client,
    base: String,
}

impl Http {
    async fn post(&self, spec: &'static str) -> String {
        let r = self
            .client
            .post(format!("{}/experiments", self.base))
            .header("content-type", "application/json")
            .body(spec)
            .send()
            .await
            .expect("POST");
        assert_eq!(r.status(), 202);
        let v: serde_json::Value = r.json().await.expect("json");
        v["id"].as_str().expect("id").to_owned()
    }

    async fn status(&self, id: &str) -> String {
        let v: serde_json::Value = self
            .client
            .get(format!("{}/experiments/{id}", self.base))
            .send()
            .await
            .expect("GET")
            .json()
            .await
            .expect("json");
        v["status"].as_str().unwrap_or_default().to_owned()
    }

    async fn wait_succeeded(&self, id: &str) {
        loop {
            match self.status(id).await.as_str() {
                "succeeded" => return,
                "queued" | "running" => tokio::time::sleep(Duration::from_millis(5)).await,
                other => panic!("{id} ended {other}"),
            }
        }
    }
}

/// A deployment to measure.
#[derive(Clone, Copy)]
enum Deployment {
    /// `foftsim serve` on SQLite with one in-process worker per core.
    Sqlite,
    /// `foftsim serve --workers 0` and this many `foftsim worker` processes (one simulation per core each).
    Postgres(usize),
}

/// What one deployment measured.
struct Figures {
    runs_per_s: f64,
    /// Sorted, ms.
    claim_ms: Vec<f64>,
    /// Sorted, ms.
    get_ms: Vec<f64>,
    /// Bytes in the database per run (SQLite: the file; PostgreSQL: the relations with their indexes).
    db_bytes_per_run: f64,
    pg: Option<PgFigures>,
}

struct PgFigures {
    /// The workers' counters, summed.
    stats: StatsSnapshot,
    /// Every session's committed transactions (the API's inserts and reads, the workers', this client's few).
    xacts_per_run: f64,
    rows_per_run: f64,
    /// Recorded blob sizes.
    blob_bytes_per_run: f64,
    /// Blob bytes written per second of the timed batch.
    blob_bytes_per_s: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn sum(stats: &mut StatsSnapshot, s: &StatsSnapshot) {
    stats.claim_calls += s.claim_calls;
    stats.claimed += s.claimed;
    stats.succeeded += s.succeeded;
    stats.heartbeat_calls += s.heartbeat_calls;
    stats.check_calls += s.check_calls;
    stats.progress_writes += s.progress_writes;
    stats.commit_calls += s.commit_calls;
    stats.rescued += s.rescued;
    stats.refused += s.refused;
    stats.db_errors += s.db_errors;
}

/// Starts `deployment` (on `cluster` for PostgreSQL), measures it with `runs` runs of `spec`, stops it.
async fn measure(
    deployment: Deployment,
    cluster: &pg_support::Cluster,
    spec: &'static str,
    runs: usize,
    cores: usize,
) -> Figures {
    let dir = tempfile::tempdir().expect("temporary directory");
    let blobs = dir.path().join("blobs");
    std::fs::create_dir(&blobs).expect("blob directory");
    let sqlite_file = dir.path().join("bench.db");
    let (url, processes) = match deployment {
        Deployment::Sqlite => (format!("sqlite://{}", sqlite_file.display()), 0),
        Deployment::Postgres(n) => (cluster.fresh_database().await, n),
    };
    let backend = match deployment {
        Deployment::Sqlite => None,
        Deployment::Postgres(_) => Some(Backend::connect(&url).await.expect("connect")),
    };
    let (serve, base) = match deployment {
        Deployment::Sqlite => Proc::serve(&url, cores, None),
        Deployment::Postgres(_) => Proc::serve(&format!("{url}&application_name=api"), 0, Some(&blobs)),
    };
    let workers: Vec<Proc> = (0..processes).map(|k| Proc::worker(&url, &format!("bench{k}"), cores, &blobs)).collect();
    let http = Http { client: reqwest::Client::new(), base };
    // Let the workers connect and go idle.
    tokio::time::sleep(Duration::from_millis(1500)).await;

    // Claim latency: one run at a time into an idle service, POST sent → GET says `running` (polled every 0.5 ms).
    let mut claim_ms = Vec::new();
    for _ in 0..CLAIM_PROBES {
        let t0 = Instant::now();
        let id = http.post(spec).await;
        while http.status(&id).await == "queued" {
            tokio::time::sleep(Duration::from_micros(500)).await;
        }
        claim_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        http.wait_succeeded(&id).await;
    }
    claim_ms.sort_by(f64::total_cmp);

    let xacts = "SELECT xact_commit FROM pg_stat_database WHERE datname = current_database()";
    let xact0 = match &backend {
        Some(b) => scalar(b, xacts).await,
        None => 0,
    };
    // The timed batch, with a client loop reading runs of it meanwhile.
    let ids = Arc::new(Mutex::new(Vec::<String>::with_capacity(runs)));
    let done = CancellationToken::new();
    let reader = {
        let (http, ids, done) = (http.clone(), Arc::clone(&ids), done.clone());
        tokio::spawn(async move {
            let mut ms = Vec::new();
            let mut k = 0usize;
            while !done.is_cancelled() {
                let id = {
                    let ids = ids.lock().expect("ids");
                    (!ids.is_empty()).then(|| ids[k % ids.len()].clone())
                };
                if let Some(id) = id {
                    let t = Instant::now();
                    let _ = http.status(&id).await;
                    ms.push(t.elapsed().as_secs_f64() * 1e3);
                    k = k.wrapping_add(7);
                }
                tokio::time::sleep(GET_PAUSE).await;
            }
            ms
        })
    };
    let t0 = Instant::now();
    let mut submitters = tokio::task::JoinSet::new();
    for k in 0..8 {
        let (http, ids) = (http.clone(), Arc::clone(&ids));
        let share = runs / 8 + usize::from(k < runs % 8);
        submitters.spawn(async move {
            for _ in 0..share {
                let id = http.post(spec).await;
                ids.lock().expect("ids").push(id);
            }
        });
    }
    submitters.join_all().await;
    let all: Vec<String> = ids.lock().expect("ids").clone();
    for id in &all {
        http.wait_succeeded(id).await;
    }
    let elapsed = t0.elapsed();
    done.cancel();
    let mut get_ms = reader.await.expect("the GET loop");
    get_ms.sort_by(f64::total_cmp);

    let total = (runs + CLAIM_PROBES) as f64;
    let mut stats = StatsSnapshot::default();
    for w in workers {
        let out = w.stop();
        let s: StatsSnapshot = serde_json::from_str(out.trim().lines().last().unwrap_or("{}")).expect("counters");
        sum(&mut stats, &s);
    }
    serve.stop();
    let (db_bytes, pg_figures) = match &backend {
        None => {
            let size = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len());
            let wal = dir.path().join("bench.db-wal");
            ((size(&sqlite_file) + size(&wal)) as f64, None)
        }
        Some(b) => {
            // pg_stat_database lags by up to a second (statistics are flushed at most every second).
            tokio::time::sleep(Duration::from_millis(1200)).await;
            let xact1 = scalar(b, xacts).await;
            let trajectory_rows = scalar(b, "SELECT count(*) FROM trajectories").await as f64;
            let chunks = scalar(b, "SELECT count(*) FROM trajectory_chunks").await as f64;
            let blob_bytes = scalar(b, "SELECT COALESCE(sum(blob_size), 0)::bigint FROM trajectories").await as f64;
            let bytes = scalar(
                b,
                "SELECT pg_total_relation_size('experiments') + pg_total_relation_size('trajectories') \
                 + pg_total_relation_size('trajectory_chunks')",
            )
            .await as f64;
            b.close().await;
            let figures = PgFigures {
                stats,
                xacts_per_run: (xact1 - xact0) as f64 / runs as f64,
                rows_per_run: 1.0 + (trajectory_rows + chunks) / total,
                blob_bytes_per_run: blob_bytes / total,
                blob_bytes_per_s: blob_bytes / total * runs as f64 / elapsed.as_secs_f64(),
            };
            (bytes, Some(figures))
        }
    };
    Figures {
        runs_per_s: runs as f64 / elapsed.as_secs_f64(),
        claim_ms,
        get_ms,
        db_bytes_per_run: db_bytes / total,
        pg: pg_figures,
    }
}

/// The mean time of one run of `spec` on one core, in this process, now.
fn single_run_ms(spec: &str) -> f64 {
    let spec = foftsim::spec::parse(spec.as_bytes()).expect("spec");
    let limits = Limits::default();
    run_spec(&spec, &limits, &mut NoObserver).expect("run");
    let t = Instant::now();
    for _ in 0..10 {
        run_spec(&spec, &limits, &mut NoObserver).expect("run");
    }
    t.elapsed().as_secs_f64() * 1e3 / 10.0
}

fn kib(bytes: f64) -> f64 {
    bytes / 1024.0
}

fn main() {
    let runs: usize = std::env::var("PG_SCALE_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(400);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let Some(cluster) = pg_support::own() else { return };
        let sim_ms = single_run_ms(SPEC);
        println!(
            "pg_scale: {runs} runs per deployment of {SPEC} ({sim_ms:.1} ms of simulation each on one core, here), \
             {cores} cores, load average {}",
            load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
        );
        let cases = [
            ("SQLite: `foftsim serve`", Deployment::Sqlite),
            ("PostgreSQL: serve --workers 0 + 1 `foftsim worker`", Deployment::Postgres(1)),
            ("PostgreSQL: serve --workers 0 + 2 `foftsim worker`", Deployment::Postgres(2)),
        ];
        let mut figures = Vec::new();
        for (label, deployment) in cases {
            figures.push((label, measure(deployment, &cluster, SPEC, runs, cores).await));
        }
        let tiny = measure(Deployment::Postgres(2), &cluster, TINY, runs, cores).await;
        let sqlite = figures[0].1.runs_per_s;
        println!();
        println!(
            "| deployment ({cores} simulations at once per process) | runs/s | × SQLite | submission → running p50 / \
             max | GET /experiments/{{id}} under load p50 / p99 / max (n) | stored per run |"
        );
        println!("|---|---|---|---|---|---|");
        for (label, f) in &figures {
            let stored = match &f.pg {
                None => format!("{:.1} KiB in the file", kib(f.db_bytes_per_run)),
                Some(p) => format!(
                    "{:.1} KiB in the database + {:.1} KiB of blob",
                    kib(f.db_bytes_per_run),
                    kib(p.blob_bytes_per_run)
                ),
            };
            println!(
                "| {label} | {:.0} | {:.2} | {:.1} / {:.1} ms | {:.1} / {:.1} / {:.1} ms ({}) | {stored} |",
                f.runs_per_s,
                f.runs_per_s / sqlite,
                percentile(&f.claim_ms, 0.5),
                percentile(&f.claim_ms, 1.0),
                percentile(&f.get_ms, 0.5),
                percentile(&f.get_ms, 0.99),
                percentile(&f.get_ms, 1.0),
                f.get_ms.len(),
            );
        }
        let (one, two) = (&figures[1].1, &figures[2].1);
        println!("2 workers / 1 worker: {:.2}", two.runs_per_s / one.runs_per_s);
        let pg_rows: Vec<(&str, &Figures)> = figures
            .iter()
            .skip(1)
            .map(|(label, f)| (*label, f))
            .chain(std::iter::once(("PostgreSQL, 2 workers, runs of 20 steps", &tiny)))
            .collect();
        for (label, f) in pg_rows {
            let Some(p) = &f.pg else { continue };
            let s = &p.stats;
            let n = s.claimed.max(1) as f64;
            // Every worker call is one statement, one round trip: claim, lease check or heartbeat, progress,
            // fenced commit (besides: one rescue per process every 5 s, and its LISTEN connection).
            let trips = s.claim_calls + s.heartbeat_calls + s.check_calls + s.progress_writes + s.commit_calls;
            println!(
                "{label}: {:.0} runs/s; per run {:.2} claim calls (batches of {:.1}), {:.2} lease calls, {:.2} \
                 progress writes, {:.2} commits: {:.2} worker round trips (each a statement of its own), 1 blob put; \
                 with the API's insert {:.1} write transactions; {:.1} transactions of all sessions (the reads of the \
                 GET loop and of this client's polling included); {:.1} rows, {:.1} KiB in the database, {:.1} KiB \
                 of blob ({:.2} MB/s written to the blob store); {} refused",
                f.runs_per_s,
                s.claim_calls as f64 / n,
                n / s.claim_calls.max(1) as f64,
                (s.heartbeat_calls + s.check_calls) as f64 / n,
                s.progress_writes as f64 / n,
                s.commit_calls as f64 / n,
                trips as f64 / n,
                1.0 + trips as f64 / n,
                p.xacts_per_run,
                p.rows_per_run,
                kib(f.db_bytes_per_run),
                kib(p.blob_bytes_per_run),
                p.blob_bytes_per_s / 1e6,
                s.refused,
            );
        }
        paragraph(cores, sim_ms, sqlite, two, &tiny);
    });
}

/// What bounds the throughput here and how it would scale to N machines, from the figures.
fn paragraph(cores: usize, sim_ms: f64, sqlite: f64, two: &Figures, tiny: &Figures) {
    let bound = cores as f64 * 1e3 / sim_ms;
    let Some(p) = &two.pg else { return };
    let trips = {
        let s = &p.stats;
        (s.claim_calls + s.heartbeat_calls + s.check_calls + s.progress_writes + s.commit_calls) as f64
            / s.claimed.max(1) as f64
    };
    let machines = 100.0;
    let rate = machines * bound;
    println!();
    println!(
        "What bounds it. Here, the {cores} cores: the simulation bound is {bound:.0} runs/s ({cores} × 1 / \
         {sim_ms:.1} ms); SQLite reaches {:.2} of it, PostgreSQL with two worker processes {:.2}, with the database, the \
         API, this client ({} GETs) and the workers sharing the same cores. With runs of 20 steps, when the simulation \
         costs nothing, the same deployment completes {:.0} runs/s: that is the queue's own cost on this machine \
         (HTTP submission, insert, claim, commit, reads), {:.1} ms of the two cores per run. Per run the database \
         sees {trips:.1} round trips from the workers (one claim per batch, one fenced commit: one statement each; \
         the lease reads and heartbeats are per worker every 200 ms, shared by all the runs it holds), {:.1} \
         write transactions with the API's insert (reads come on top, as many as clients ask), {:.1} rows and \
         {:.1} KiB; the trajectory goes to the blob store ({:.1} KiB per run, \
         one put). On N machines the simulation scales with the workers and the database's share per run stays \
         as above: {machines:.0} machines like this one at their simulation bound would complete {rate:.0} runs/s, \
          which asks PostgreSQL for about {:.0} write transactions/s and {:.1} MB/s of rows, and the blob store for \
         {rate:.0} puts/s and {:.1} MB/s. What the database takes is measured here only as a lower bound: with \
         everything on these {cores} cores, the queue alone ran {:.0} runs/s ({:.0} write transactions/s), the \
         output of {:.1} machines like this one at their simulation bound; a dedicated PostgreSQL server takes \
         more (its group commit batches the WAL flushes of concurrent commits), but its commit rate and its WAL \
         bandwidth, not the workers, are what bound the deployment as machines are added, while the blob store \
         scales on its own (an object store, or a shared file system).",
        sqlite / bound,
        two.runs_per_s / bound,
        two.get_ms.len(),
        tiny.runs_per_s,
        cores as f64 * 1e3 / tiny.runs_per_s,
        1.0 + trips,
        p.rows_per_run,
        kib(two.db_bytes_per_run),
        kib(p.blob_bytes_per_run),
        rate * (1.0 + trips),
        rate * two.db_bytes_per_run / 1e6,
        rate * p.blob_bytes_per_run / 1e6,
        tiny.runs_per_s,
        tiny.runs_per_s
            * tiny.pg.as_ref().map_or(f64::NAN, |t| {
                let s = &t.stats;
                1.0 + (s.claim_calls + s.heartbeat_calls + s.check_calls + s.progress_writes + s.commit_calls) as f64
                    / s.claimed.max(1) as f64
            }),
        tiny.runs_per_s / bound,
    );
}
