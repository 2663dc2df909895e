//! Study benchmark: the paper's Scenario 2 (noise on q and q̇), `STUDYBENCH_SEEDS` (default 1000) seeds ×
//! FoFtNTSM and FTSMC, through the service (in-process, port 0, temporary embedded database, one worker per core).
//! Prints the wall time, runs per second, the ratio to the simulation bound (cores ÷ the mean single-run time
//! measured in the same run, before the study), the p99 of `GET /studies/{id}` and `GET /experiments/{id}` while
//! it runs, the write transactions per child (claims, commits, the study's own rows; load-independent) and the
//! children per batched result commit, the latency of the summary and of a band request once it has finished, the
//! bytes stored per child, and the study's headline numbers. Fails (exit code ≠ 0) when the study does not succeed or a GET fails.
//!
//! Run: `cargo bench --bench study` (`STUDYBENCH_SEEDS=100` for a short run).

use std::time::{Duration, Instant};

use foftsim::config::{Config, default_workers};
use foftsim::runner::run_spec;
use foftsim::sim::run::NoObserver;
use foftsim::spec::{ExperimentSpec, Limits, NoiseSpec};
use foftsim::startup::Application;
use serde_json::{Value, json};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn p99(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v.get(((v.len().max(1) - 1) as f64 * 0.99).round() as usize).copied().unwrap_or_default()
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() -> anyhow::Result<()> {
    let seeds = env_u64("STUDYBENCH_SEEDS", 1000);
    let cores = default_workers();
    // The bound: the mean single-run time of both controllers on one core, in this process, now.
    let limits = Limits::default();
    let mut single = Vec::new();
    for controller in ["foftntsm", "ftsmc"] {
        let mut spec: ExperimentSpec = serde_json::from_value(json!({"controller": {"type": controller}}))?;
        spec.noise = Some(NoiseSpec::default());
        for _ in 0..5 {
            let t = Instant::now();
            run_spec(&spec, &limits, &mut NoObserver).map_err(|e| anyhow::anyhow!("{e}"))?;
            single.push(t.elapsed());
        }
    }
    let mean_run = single.iter().sum::<Duration>() / single.len() as u32;
    let total = 2 * seeds;
    let bound = Duration::from_secs_f64(mean_run.as_secs_f64() * total as f64 / cores as f64);

    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move {
        let dir = tempfile::tempdir()?;
        let cfg = Config {
            bind: "127.0.0.1:0".parse()?,
            database: format!("sqlite://{}", dir.path().join("bench.db").display()),
            workers: cores,
            ..Config::default()
        };
        let app = Application::build(cfg).await?;
        let base = format!("http://127.0.0.1:{}", app.port());
        let stop = app.stop_token();
        let store = app.state().store.sqlite().expect("SQLite").clone();
        let jobs = app.state().jobs.clone();
        let server = tokio::spawn(app.run_until_stopped());
        let client = reqwest::Client::builder().build()?;
        let body = json!({
            "name": "Scenario 2, FoFtNTSM vs FTSMC",
            "base": {"noise": {}},
            "variants": [{"name": "foftntsm"}, {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
            "replicates": {"count": seeds, "base_seed": 1}
        });
        let writes_before = store.write_transactions();
        let started = Instant::now();
        let res = client.post(format!("{base}/studies")).json(&body).send().await?;
        anyhow::ensure!(res.status() == 202, "submit: {}", res.status());
        let study: Value = res.json().await?;
        let id = study["id"].as_str().unwrap_or_default().to_owned();
        let (mut study_gets, mut exp_gets) = (Vec::new(), Vec::new());
        let mut child: Option<String> = None;
        loop {
            let t = Instant::now();
            let s: Value = client.get(format!("{base}/studies/{id}")).send().await?.error_for_status()?.json().await?;
            study_gets.push(t.elapsed());
            if child.is_none() {
                let r: Value = client.get(format!("{base}/experiments?study={id}&limit=1")).send().await?.json().await?;
                child = r["items"][0]["id"].as_str().map(str::to_owned);
            }
            if let Some(c) = &child {
                let t = Instant::now();
                client.get(format!("{base}/experiments/{c}")).send().await?.error_for_status()?;
                exp_gets.push(t.elapsed());
            }
            match s["status"].as_str() {
                Some("succeeded") => break,
                Some("failed" | "cancelled") => anyhow::bail!("the study ended {}", s["status"]),
                _ => tokio::time::sleep(Duration::from_millis(20)).await,
            }
        }
        let wall = started.elapsed();
        let writes = store.write_transactions() - writes_before;
        let t = Instant::now();
        let summary: Value = client.get(format!("{base}/studies/{id}/summary")).send().await?.error_for_status()?.json().await?;
        let summary_latency = t.elapsed();
        let t = Instant::now();
        client.get(format!("{base}/studies/{id}/bands?variant=ftsmc&signal=abs_q_err")).send().await?.error_for_status()?;
        let band_latency = t.elapsed();
        let runs_per_s = total as f64 / wall.as_secs_f64();
        println!("study benchmark: Scenario 2, {seeds} seeds × 2 controllers = {total} runs of 20 s at h = 1 ms, {cores} workers");
        println!("  mean single run (same process, before)   {:8.2} ms", ms(mean_run));
        println!("  simulation bound (cores ÷ mean run)      {:8.2} s", bound.as_secs_f64());
        println!("  wall time                                {:8.2} s", wall.as_secs_f64());
        println!("  runs per second                          {runs_per_s:8.1}");
        println!("  ratio to the bound                       {:8.3}  (target ≥ 0.85)", bound.as_secs_f64() / wall.as_secs_f64());
        println!("  write transactions per child             {:8.3}  ({writes} for {total} runs)", writes as f64 / total as f64);
        let batches = jobs.batch_stats();
        println!(
            "  children per result commit               {:8.2}  ({} commits, largest {})",
            batches.children as f64 / batches.commits.max(1) as f64, batches.commits, batches.largest
        );
        println!("  GET /studies/{{id}} p99 while running      {:8.2} ms  ({} requests)", ms(p99(study_gets.clone())), study_gets.len());
        println!("  GET /experiments/{{id}} p99 while running  {:8.2} ms  ({} requests)", ms(p99(exp_gets.clone())), exp_gets.len());
        println!("  GET /studies/{{id}}/summary (stored)       {:8.2} ms", ms(summary_latency));
        println!("  GET /studies/{{id}}/bands                  {:8.2} ms", ms(band_latency));
        let t = Instant::now();
        let row = store.get_study(id.parse()?).await?.ok_or_else(|| anyhow::anyhow!("gone"))?;
        let plan = foftsim::jobs::studies::plan_of(&row, &limits, std::sync::Arc::new(foftsim::models::Builtins)).await?;
        let rows = store.study_children(row.id, None, None).await?;
        let runs = foftsim::jobs::studies::run_metrics(&rows)?;
        let _ = foftsim::study::summary::aggregate(&plan.variant_names(), 1, seeds, 2, &runs);
        println!("  summary computed afresh from the store   {:8.2} ms  (target ≤ 200 ms)", ms(t.elapsed()));
        let (spec_b, metrics_b, buckets_b) = store.child_bytes(row.id).await?;
        let per_child = spec_b.unwrap_or(0.0) + metrics_b.unwrap_or(0.0) + buckets_b.unwrap_or(0.0);
        println!(
            "  bytes per child without trajectory       {per_child:8.0}  (spec {:.0}, metrics {:.0}, buckets {:.0}; target ≤ 20 KB)",
            spec_b.unwrap_or(0.0), metrics_b.unwrap_or(0.0), buckets_b.unwrap_or(0.0)
        );
        for m in ["settling_time", "rms_error_after_transient", "control_hf_rms"] {
            for v in ["foftntsm", "ftsmc"] {
                if let Some(e) = summary["metrics"].as_array().and_then(|a| a.iter().find(|e| e["metric"] == m && e["variant"] == v && e["joint"] == 1)) {
                    println!("  {m}[1] {v:8}: mean {} ci95 {} (n_valid {})", e["summary"]["mean"], e["summary"]["ci95"], e["summary"]["n_valid"]);
                }
            }
            if let Some(c) = summary["comparisons"].as_array().and_then(|a| a.iter().find(|c| c["metric"] == m && c["joint"] == 1)) {
                println!("  {m}[1] foftntsm − ftsmc: mean {} ci95 {}; foftntsm better in {} of {} pairs; Wilcoxon p {}", c["mean_difference"], c["ci95"], c["a_better"], c["n_pairs"], c["wilcoxon_p"]);
            }
        }
        stop.cancel();
        server.await??;
        anyhow::Ok(())
    })?;
    Ok(())
}
