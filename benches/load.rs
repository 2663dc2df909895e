//! Load benchmark of the service: prints figures, and fails (exit code ≠ 0) when what it times fails: a submission
//! that is not 202, a probe GET that errs or is not 200, an experiment that does not succeed.
//!
//! Starts the application in-process on port 0 with a temporary database and the default worker count (the
//! number of cores), submits `LOADBENCH_N` (default 400) default experiments (`{}`: 20 000 steps, 20 001-row
//! trajectories) from `LOADBENCH_CONCURRENCY` (default 16) concurrent clients, and while the workers are
//! saturated measures the latency of `GET /experiments/{id}` from one client that asks every 2 ms. Prints
//! completed experiments per second end to end, the latency percentiles, and a breakdown of one experiment's
//! cost (simulation, encoding, commit) that says what bounds the throughput.
//!
//! Run: `cargo bench --bench load` (set `LOADBENCH_N` for a longer run).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use foftsim::config::{Config, default_workers};
use foftsim::runner::run_spec;
use foftsim::sim::run::NoObserver;
use foftsim::spec::{ExperimentSpec, Limits};
use foftsim::startup::Application;
use foftsim::store::codec;
use serde_json::Value;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let idx = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() -> anyhow::Result<()> {
    // `cargo bench` passes `--bench`; nothing else is accepted.
    let n = env_usize("LOADBENCH_N", 400);
    let concurrency = env_usize("LOADBENCH_CONCURRENCY", 16);
    let workers = env_usize("LOADBENCH_WORKERS", default_workers());

    // Cost of one default experiment on one core, outside the service.
    let spec = ExperimentSpec::default();
    let limits = Limits::default();
    let mut sim_times = vec![];
    let mut enc_times = vec![];
    let mut blob = 0;
    for _ in 0..5 {
        let t = Instant::now();
        let out = run_spec(&spec, &limits, &mut NoObserver).map_err(|e| anyhow::anyhow!("{e}"))?;
        sim_times.push(t.elapsed());
        let t = Instant::now();
        let enc = codec::encode(&out.columns)?;
        enc_times.push(t.elapsed());
        blob = enc.data.len();
    }
    sim_times.sort();
    enc_times.sort();
    let (sim, enc) = (sim_times[2], enc_times[2]);

    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move {
        let dir = tempfile::tempdir()?;
        let cfg = Config {
            bind: "127.0.0.1:0".parse()?,
            database: format!("sqlite://{}", dir.path().join("load.db").display()),
            workers,
            queue_capacity: n + 16,
            ..Config::default()
        };
        let app = Application::build(cfg).await?;
        let base = format!("http://127.0.0.1:{}", app.port());
        let store = app.state().store.sqlite().expect("SQLite").clone();
        let stop = app.stop_token();
        let server = tokio::spawn(app.run_until_stopped());
        let client = reqwest::Client::builder().pool_max_idle_per_host(64).build()?;

        let started = Instant::now();
        let ids = Arc::new(tokio::sync::Mutex::new(Vec::<String>::with_capacity(n)));
        let saturated = Arc::new(AtomicBool::new(true));

        // The latency probe: GET /experiments/{id} of an accepted experiment, every 2 ms, while saturated.
        let probe = {
            let (client, base, ids, saturated) = (client.clone(), base.clone(), ids.clone(), saturated.clone());
            tokio::spawn(async move {
                let mut lat = vec![];
                let mut failures = vec![];
                let mut k = 0usize;
                while saturated.load(Ordering::Relaxed) {
                    let id = {
                        let ids = ids.lock().await;
                        if ids.is_empty() {
                            None
                        } else {
                            k = k.wrapping_mul(31).wrapping_add(7);
                            Some(ids[k % ids.len()].clone())
                        }
                    };
                    if let Some(id) = id {
                        let t = Instant::now();
                        // A failed request is not a fast one: it is counted and fails the benchmark, never dropped.
                        match client.get(format!("{base}/experiments/{id}")).send().await {
                            Ok(res) => {
                                let status = res.status();
                                let body = res.bytes().await;
                                match body {
                                    Ok(_) if status == 200 => lat.push(t.elapsed()),
                                    Ok(_) => failures.push(format!("GET answered {status}")),
                                    Err(e) => failures.push(format!("GET body: {e}")),
                                }
                            }
                            Err(e) => failures.push(format!("GET: {e}")),
                        }
                    }
                    tokio::time::sleep(Duration::from_millis(2)).await;
                }
                (lat, failures)
            })
        };

        // Submitters.
        let per = n.div_ceil(concurrency);
        let mut subs = vec![];
        for c in 0..concurrency {
            let (client, base, ids) = (client.clone(), base.clone(), ids.clone());
            let count = per.min(n.saturating_sub(c * per));
            subs.push(tokio::spawn(async move {
                for _ in 0..count {
                    let res = client
                        .post(format!("{base}/experiments"))
                        .header("content-type", "application/json")
                        .body("{}")
                        .send()
                        .await?;
                    anyhow::ensure!(res.status() == 202, "submit answered {}", res.status());
                    let exp: Value = res.json().await?;
                    ids.lock().await.push(exp["id"].as_str().unwrap_or_default().to_owned());
                }
                anyhow::Ok(())
            }));
        }
        for s in subs {
            s.await??;
        }
        let submitted = started.elapsed();

        // Wait for the last one to finish.
        loop {
            let done: i64 = sqlx::query_scalar(
                "SELECT COUNT(*) FROM experiments WHERE status IN ('succeeded', 'failed', 'cancelled')",
            )
            .fetch_one(store.pool())
            .await?;
            if done as usize >= n {
                break;
            }
            anyhow::ensure!(started.elapsed() < Duration::from_secs(600), "only {done} of {n} finished in 600 s");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let total = started.elapsed();
        saturated.store(false, Ordering::Relaxed);
        let (mut lat, probe_failures) = probe.await?;
        lat.sort();
        anyhow::ensure!(
            probe_failures.is_empty(),
            "{} of {} probe requests failed, e.g. {}",
            probe_failures.len(),
            probe_failures.len() + lat.len(),
            probe_failures[0]
        );
        anyhow::ensure!(!lat.is_empty(), "the latency probe made no request while the workers were saturated");

        let failed: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM experiments WHERE status <> 'succeeded'")
            .fetch_one(store.pool())
            .await?;
        let db_bytes: i64 = sqlx::query_scalar("SELECT COALESCE(SUM(length(data)), 0) FROM trajectories")
            .fetch_one(store.pool())
            .await?;
        stop.cancel();
        server.await??;
        anyhow::ensure!(failed == 0, "{failed} of {n} experiments did not succeed: the throughput would be a lie");

        let rate = n as f64 / total.as_secs_f64();
        let per_exp = total / n as u32 * workers as u32;
        println!(
            "load benchmark: {n} default experiments (20 000 steps each), {concurrency} submitters, {workers} workers"
        );
        println!("  submitted in {:.2} s ({:.0}/s)", submitted.as_secs_f64(), n as f64 / submitted.as_secs_f64());
        println!(
            "  completed in {:.2} s: {rate:.1} experiments/s end to end, every one succeeded",
            total.as_secs_f64()
        );
        println!(
            "  GET /experiments/{{id}} while saturated: n = {}, p50 {:.2} ms, p95 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            lat.len(),
            ms(percentile(&lat, 50.0)),
            ms(percentile(&lat, 95.0)),
            ms(percentile(&lat, 99.0)),
            ms(lat.last().copied().unwrap_or_default())
        );
        println!(
            "  one experiment on one core: simulation {:.1} ms + encoding {:.1} ms (blob {:.0} KiB of {:.0} KiB raw)",
            ms(sim),
            ms(enc),
            blob as f64 / 1024.0,
            15.0 * 20_001.0 * 8.0 / 1024.0
        );
        println!(
            "  in the service: {:.1} ms of worker time per experiment; bound by CPU: at most {:.1}/s from \
             simulation + encoding alone on {workers} cores",
            ms(per_exp),
            workers as f64 / (sim + enc).as_secs_f64()
        );
        println!("  stored trajectories: {:.1} MiB in total", db_bytes as f64 / 1024.0 / 1024.0);
        anyhow::Ok(())
    })?;
    Ok(())
}
