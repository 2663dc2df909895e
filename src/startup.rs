//! Building and running the service: `Application::build(cfg)` opens the database, recovers interrupted work and
//! binds; `port()` reports the bound port (tests bind port 0); `run_until_stopped()` serves until SIGINT,
//! SIGTERM or [`Application::stop_token`], then shuts down gracefully.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Context;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

use crate::api::{self, AppState, Settings};
use crate::config::Config;
use crate::jobs::{Jobs, JobsConfig};
use crate::store::Store;

/// A built, bound, not yet serving application.
pub struct Application {
    listener: TcpListener,
    addr: SocketAddr,
    state: AppState,
    stop: CancellationToken,
    cfg: Config,
}

impl Application {
    /// Opens and migrates the database, re-queues interrupted experiments, and binds the listener.
    pub async fn build(cfg: Config) -> anyhow::Result<Self> {
        let store = Store::connect(&cfg.database)
            .await
            .with_context(|| format!("opening {}", cfg.database))?
            .with_max_full_reads(cfg.max_full_reads);
        let jobs = Jobs::new(
            store.clone(),
            JobsConfig {
                limits: cfg.limits,
                queue_capacity: cfg.queue_capacity,
                progress_interval: cfg.progress_interval,
                max_attempts: cfg.max_attempts,
            },
        );
        let rec = jobs.recover().await.context("recovering interrupted experiments")?;
        if rec.requeued_running > 0 || rec.failed_interrupted > 0 || !rec.queued.is_empty() {
            tracing::info!(
                queued = rec.queued.len(),
                requeued_running = rec.requeued_running,
                failed_interrupted = rec.failed_interrupted,
                "recovered experiments from the previous run"
            );
        }
        let listener = TcpListener::bind(cfg.bind).await.with_context(|| format!("binding {}", cfg.bind))?;
        let addr = listener.local_addr()?;
        let settings = Settings {
            api_token: cfg.api_token.clone(),
            body_limit: cfg.body_limit,
            cors_origins: cfg.cors_origins.clone(),
            web_dir: cfg.web_dir.clone().filter(|dir| {
                let ok = dir.join("index.html").is_file();
                if !ok {
                    tracing::warn!(dir = %dir.display(), "no index.html in the web folder: the dashboard is not served");
                }
                ok
            }),
        };
        let state = AppState { store, jobs, settings: Arc::new(settings) };
        Ok(Self { listener, addr, state, stop: CancellationToken::new(), cfg })
    }

    /// The bound port.
    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// The shared state (tests reach the job system and the store through it).
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Cancel this token to stop the application as SIGTERM would.
    pub fn stop_token(&self) -> CancellationToken {
        self.stop.clone()
    }

    /// Starts the workers and serves until stopped; then stops accepting, ends event streams, gives running
    /// experiments the grace period, puts the rest back in the queue, and closes the database.
    pub async fn run_until_stopped(self) -> anyhow::Result<()> {
        let Self { listener, addr, state, stop, cfg } = self;
        state.jobs.spawn_workers(cfg.workers);
        tracing::info!(%addr, workers = cfg.workers, queue_capacity = cfg.queue_capacity, "serving");
        let app = api::router(state.clone());
        let jobs = state.jobs.clone();
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                shutdown_signal(stop).await;
                tracing::info!("shutting down: no new requests or jobs");
                jobs.begin_shutdown();
            })
            .await
            .context("serving HTTP")?;
        state.jobs.shutdown(cfg.shutdown_grace).await;
        state.store.close().await;
        tracing::info!("stopped");
        Ok(())
    }
}

async fn shutdown_signal(stop: CancellationToken) {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
        () = stop.cancelled() => {},
    }
}
