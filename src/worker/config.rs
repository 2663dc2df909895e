//! `foftsim worker`: its flags (clap, with environment fallbacks like `serve`'s) and the process around
//! [`super::spawn`]: connect (retrying while the database is down), run until SIGINT/SIGTERM, shut down, print
//! the counters as one JSON line on standard output.

use std::time::Duration;

use clap::Args;
use clap::builder::RangedU64ValueParser;
use tokio_util::sync::CancellationToken;

use super::{StatsSnapshot, WorkerOptions};
use crate::store::backend::Backend;
use crate::store::pg::{PgStore, is_postgres_url};

/// `foftsim worker --database postgres://… [--concurrency N] [--blob-store URL] …`.
#[derive(Debug, Clone, Args)]
pub struct WorkerArgs {
    /// PostgreSQL database URL (`postgres://…` or `postgresql://…`) shared with the API processes; migrated on
    /// start under an advisory lock if this process is the first.
    #[arg(long, env = "FOFTSIM_DATABASE")]
    pub database: String,
    /// Simulations at once, 1 to 1024. Default: the number of cores.
    #[arg(long, env = "FOFTSIM_CONCURRENCY", value_parser = RangedU64ValueParser::<usize>::new().range(1..=1024))]
    pub concurrency: Option<usize>,
    /// Object store for trajectories (`file:///dir` or `s3://bucket/prefix`; endpoint and credentials from the
    /// environment). Unset: trajectories are stored in the database.
    #[arg(long, env = "FOFTSIM_BLOB_STORE", value_parser = blob_store_url)]
    pub blob_store: Option<String>,
    /// Name stamped on this worker's claims. Default: host, process id and a random suffix.
    #[arg(long, env = "FOFTSIM_WORKER_NAME")]
    pub name: Option<String>,
    /// Seconds a claim lives without a heartbeat before any worker takes it back; in [0.2, 3600].
    #[arg(long, env = "FOFTSIM_LEASE", default_value_t = 30.0, value_parser = seconds(0.2, 3600.0))]
    pub lease: f64,
    /// Seconds between lease extensions; in [0.05, 3600], below the lease. Default: a third of the lease.
    #[arg(long, env = "FOFTSIM_HEARTBEAT", value_parser = seconds(0.05, 3600.0))]
    pub heartbeat: Option<f64>,
    /// Seconds between the worker's polls of the queue while idle (the fallback of LISTEN/NOTIFY); in [0.05, 600].
    #[arg(long, env = "FOFTSIM_POLL_INTERVAL", default_value_t = 1.0, value_parser = seconds(0.05, 600.0))]
    pub poll_interval: f64,
    /// The limits of a run, its progress writes, its attempts and the shutdown grace: the same flags as
    /// `foftsim serve`'s.
    #[command(flatten)]
    pub run: crate::config::RunArgs,
}

/// `--blob-store`: a `file://` or `s3://` URL.
fn blob_store_url(text: &str) -> Result<String, String> {
    if text.starts_with("file://") || text.starts_with("s3://") {
        Ok(text.to_owned())
    } else {
        Err(format!("must be a file:// or s3:// URL, got {text:?}"))
    }
}

/// A number of seconds in `[lo, hi]`, finite.
fn seconds(lo: f64, hi: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text| match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && (lo..=hi).contains(&v) => Ok(v),
        _ => Err(format!("must be a number of seconds in [{lo}, {hi}], got {text}")),
    }
}

impl WorkerArgs {
    /// The worker's options; `Err` names the flag when two flags disagree or the database is not PostgreSQL.
    pub fn options(&self) -> Result<WorkerOptions, String> {
        if !is_postgres_url(&self.database) {
            return Err(format!(
                "--database must be a PostgreSQL URL (postgres://… or postgresql://…), got {:?}; with SQLite the \
                 workers run inside `foftsim serve`",
                self.database
            ));
        }
        let lease = Duration::from_secs_f64(self.lease);
        let heartbeat = self.heartbeat.map_or(lease / 3, Duration::from_secs_f64);
        if heartbeat >= lease {
            return Err(format!(
                "--heartbeat ({} s) must be below --lease ({} s)",
                heartbeat.as_secs_f64(),
                self.lease
            ));
        }
        let concurrency = self.concurrency.unwrap_or_else(crate::config::default_workers);
        let mut o = WorkerOptions::new(self.name.clone().unwrap_or_else(super::default_name), concurrency);
        o.lease = lease;
        o.heartbeat = heartbeat;
        // Checks (cancel by another process) at least every 200 ms, and several times per heartbeat.
        o.check = (heartbeat / 3).min(Duration::from_millis(200));
        o.max_attempts = self.run.max_attempts();
        o.limits = self.run.limits();
        o.progress_interval = self.run.progress_interval();
        o.poll = Duration::from_secs_f64(self.poll_interval);
        // Expired leases are found within half a lease (at most every 5 s).
        o.rescue_every = (lease / 2).min(Duration::from_secs(5));
        o.shutdown_grace = self.run.shutdown_grace();
        o.blob_store = self.blob_store.clone();
        Ok(o)
    }
}

/// Runs `foftsim worker` until SIGINT/SIGTERM; its final counters.
pub async fn run(args: WorkerArgs) -> anyhow::Result<StatsSnapshot> {
    let opts = args.options().map_err(anyhow::Error::msg)?;
    // A bad --blob-store is named before any connection is tried.
    let blobs = opts.blob_store.as_deref().map(crate::store::blob::BlobStore::from_url).transpose()?;
    let shutdown = CancellationToken::new();
    tokio::spawn(signal(shutdown.clone()));
    // Claims, the lease task, the listener, the rescuer, and a progress write and a commit per slot.
    let connections = u32::try_from(opts.concurrency * 2 + 4).unwrap_or(u32::MAX).min(64);
    let mut wait = Duration::from_millis(100);
    let store = loop {
        match PgStore::connect_with(&args.database, connections).await {
            Ok(store) => break store,
            Err(e) => {
                tracing::warn!(error = %e, retry_in_ms = wait.as_millis() as u64, "cannot reach the database; retrying");
                tokio::select! {
                    () = shutdown.cancelled() => anyhow::bail!("stopped before the database could be reached: {e}"),
                    () = tokio::time::sleep(wait) => {}
                }
                wait = (wait * 2).min(Duration::from_secs(5));
            }
        }
    };
    let backend = Backend::Postgres(store).with_blob_store(blobs)?;
    let handle = super::spawn(&backend, opts, shutdown)?;
    let stats = handle.wait().await;
    backend.close().await;
    Ok(stats)
}

/// Cancels `stop` on SIGINT or SIGTERM.
async fn signal(stop: CancellationToken) {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
    tracing::info!("shutting down");
    stop.cancel();
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    use super::*;
    use crate::config::{Cli, Command};

    fn parse(args: &[&str]) -> Result<WorkerArgs, clap::Error> {
        let mut all = vec!["foftsim", "worker"];
        all.extend_from_slice(args);
        match Cli::try_parse_from(all)?.into_command() {
            Command::Worker(w) => Ok(w),
            other => panic!("expected worker, got {other:?}"),
        }
    }

    #[test]
    fn worker_flags_and_their_checks() {
        let w =
            parse(&["--database", "postgres:///x?host=/tmp", "--concurrency", "3", "--lease", "2"]).expect("parses");
        let o = w.options().expect("valid");
        assert_eq!((o.concurrency, o.lease, o.max_attempts), (3, Duration::from_secs(2), 3));
        assert_eq!(o.heartbeat, Duration::from_secs(2) / 3, "a third of the lease by default");
        assert!(o.check <= Duration::from_millis(200));

        let sqlite = parse(&["--database", "sqlite://x.db"]).expect("parses").options().expect_err("not PostgreSQL");
        assert!(sqlite.contains("--database") && sqlite.contains("PostgreSQL"), "{sqlite}");
        let beat = parse(&["--database", "postgres:///x", "--lease", "1", "--heartbeat", "1"])
            .expect("parses")
            .options()
            .expect_err("heartbeat not below the lease");
        assert!(beat.contains("--heartbeat") && beat.contains("--lease"), "{beat}");
        let e = parse(&["--database", "postgres:///x", "--lease", "0.01"]).expect_err("lease out of range");
        assert!(e.to_string().contains("[0.2, 3600]"), "{e}");
        let e = parse(&["--database", "postgres:///x", "--concurrency", "0"]).expect_err("no workers");
        assert!(e.to_string().contains("--concurrency"), "{e}");
        let e = parse(&["--database", "postgres:///x", "--blob-store", "ftp://x"]).expect_err("bad blob store");
        assert!(e.to_string().contains("file:// or s3://"), "{e}");
        assert_eq!(
            parse(&["--database", "postgres:///x", "--blob-store", "file:///tmp/b"]).expect("parses").blob_store,
            Some("file:///tmp/b".into())
        );
    }
}
