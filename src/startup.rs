//! Building and running the service: `Application::build(cfg)` opens the database, recovers interrupted work and
//! binds; `port()` reports the bound port (tests bind port 0); `run_until_stopped()` serves until SIGINT,
//! SIGTERM or [`Application::stop_token`], then shuts down gracefully.

use std::convert::Infallible;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use anyhow::Context as _;
use axum::body::{Body, Bytes, HttpBody};
use axum::http::{Request, Response};
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, OwnedSemaphorePermit, Semaphore};
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower::ServiceExt;

use crate::api::{self, AppState, Settings};
use crate::config::Config;
use crate::jobs::{Jobs, JobsConfig};
use crate::store::backend::Backend;

/// A future compiled in this library (see [`Application::build`]).
pub type BoxFuture<T> = Pin<Box<dyn std::future::Future<Output = T> + Send + 'static>>;

/// `foftsim worker`'s process ([`crate::worker::config::run`]) as a future compiled here, once (see
/// [`Application::build`]), rather than in the binary.
pub fn run_worker(args: crate::worker::config::WorkerArgs) -> BoxFuture<anyhow::Result<crate::worker::StatsSnapshot>> {
    Box::pin(crate::worker::config::run(args))
}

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
    ///
    /// Boxed, as [`Self::run_until_stopped`] and [`run_worker`]: an async fn's state machine is compiled where it is
    /// polled, so the binary and every test binary that awaits it would compile it (and everything it awaits)
    /// once more; a boxed future is compiled here, once, and its callers only poll through the box.
    pub fn build(cfg: Config) -> BoxFuture<anyhow::Result<Self>> {
        Box::pin(Self::build_here(cfg))
    }

    async fn build_here(cfg: Config) -> anyhow::Result<Self> {
        let store = Backend::open(&cfg.database, cfg.blob_store.as_deref())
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
                max_study_runs: cfg.max_study_runs,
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
        jobs.recover_studies().await.context("resuming studies")?;
        let listener = TcpListener::bind(cfg.bind).await.with_context(|| format!("binding {}", cfg.bind))?;
        let addr = listener.local_addr()?;
        let settings = Settings {
            api_token: cfg.api_token.clone(),
            body_limit: cfg.body_limit,
            body_timeout: Some(cfg.body_timeout),
            allowed_hosts: Arc::new(api::defence::AllowedHosts::new(&cfg.allowed_hosts, addr.ip())),
            cors_origins: cfg.cors_origins.clone(),
            web_dir: cfg.web_dir.clone().filter(|dir| {
                let ok = dir.join("index.html").is_file();
                if !ok {
                    tracing::warn!(dir = %dir.display(), "no index.html in the web folder: serving the built-in dashboard");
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

    /// Starts the workers and serves until stopped; then stops accepting, ends event streams, lets open
    /// connections finish their requests, gives running experiments the grace period, puts the rest back in the
    /// queue, and closes the database.
    pub fn run_until_stopped(self) -> BoxFuture<anyhow::Result<()>> {
        Box::pin(self.run_here())
    }

    async fn run_here(self) -> anyhow::Result<()> {
        let Self { listener, addr, state, stop, cfg } = self;
        let worker_stop = CancellationToken::new();
        let mut worker = None;
        if state.jobs.queues_in_memory() {
            state.jobs.spawn_workers(cfg.workers);
        } else {
            // PostgreSQL: the API owns no queue; `--workers N > 0` runs the claim loop of `foftsim worker` in this
            // process (N simulations at once), `--workers 0` the API alone.
            state.jobs.spawn_study_sweep();
            if cfg.workers > 0 {
                let mut opts = crate::worker::WorkerOptions::new(crate::worker::default_name(), cfg.workers);
                opts.limits = cfg.limits;
                opts.max_attempts = cfg.max_attempts;
                opts.progress_interval = cfg.progress_interval;
                opts.shutdown_grace = cfg.shutdown_grace;
                worker = Some(crate::worker::spawn(&state.store, opts, worker_stop.clone())?);
            }
        }
        tracing::info!(%addr, workers = cfg.workers, queue_capacity = cfg.queue_capacity, "serving");
        let app = api::router(state.clone());
        let jobs = state.jobs.clone();
        let timeouts = Timeouts { header: cfg.header_timeout, idle: cfg.idle_timeout };
        let stopping = CancellationToken::new();
        let signal = {
            let stopping = stopping.clone();
            async move {
                shutdown_signal(stop).await;
                tracing::info!("shutting down: no new requests or jobs");
                jobs.begin_shutdown();
                stopping.cancel();
            }
        };
        serve(listener, app, timeouts, cfg.max_connections, stopping, signal).await;
        worker_stop.cancel();
        if let Some(worker) = worker {
            worker.wait().await;
        }
        state.jobs.shutdown(cfg.shutdown_grace).await;
        state.store.close().await;
        tracing::info!("stopped");
        Ok(())
    }
}

/// How long a connection may take to send a request head, and wait idle for its next request.
#[derive(Debug, Clone, Copy)]
struct Timeouts {
    header: Duration,
    idle: Duration,
}

/// The accept loop: at most `max_connections` served at once (the next client waits in the listen backlog until
/// one closes), each HTTP/1.1 connection watched for its timeouts, accept errors (EMFILE, …) answered by a
/// growing pause instead of a busy loop. Returns once `signal` has fired and every connection has closed; the
/// open connections finish the request they are serving (hyper's graceful shutdown).
async fn serve(
    listener: TcpListener,
    app: axum::Router,
    timeouts: Timeouts,
    max_connections: usize,
    stopping: CancellationToken,
    signal: impl std::future::Future<Output = ()> + Send + 'static,
) {
    let connections = TaskTracker::new();
    let slots = Arc::new(Semaphore::new(max_connections));
    tokio::spawn(signal);
    let mut pause = ACCEPT_PAUSE_MIN;
    loop {
        let slot = tokio::select! {
            slot = Arc::clone(&slots).acquire_owned() => match slot {
                Ok(slot) => slot,
                Err(_) => break,
            },
            () = stopping.cancelled() => break,
        };
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = stopping.cancelled() => break,
        };
        let stream = match accepted {
            Ok((stream, _peer)) => {
                pause = ACCEPT_PAUSE_MIN;
                stream
            }
            Err(e) if is_connection_error(&e) => continue,
            Err(e) => {
                // Out of file descriptors or memory: accepting again at once would fail again at once.
                tracing::warn!(error = %e, pause_ms = pause.as_millis(), "accept failed; pausing");
                tokio::select! {
                    () = tokio::time::sleep(pause) => {},
                    () = stopping.cancelled() => break,
                }
                pause = (pause * 2).min(ACCEPT_PAUSE_MAX);
                continue;
            }
        };
        if let Err(e) = stream.set_nodelay(true) {
            tracing::debug!(error = %e, "TCP_NODELAY");
        }
        connections.spawn(serve_connection(stream, app.clone(), timeouts, stopping.clone(), slot));
    }
    drop(listener);
    connections.close();
    connections.wait().await;
}

const ACCEPT_PAUSE_MIN: Duration = Duration::from_millis(10);
const ACCEPT_PAUSE_MAX: Duration = Duration::from_secs(1);

/// Errors of one connection that the peer caused; the listener is fine.
fn is_connection_error(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(e.kind(), ConnectionRefused | ConnectionAborted | ConnectionReset)
}

/// Serves one connection until the client closes it, a timeout of [`Activity`] expires (the connection is then
/// dropped), or the service stops (the request in progress is finished first).
async fn serve_connection(
    stream: TcpStream,
    app: axum::Router,
    timeouts: Timeouts,
    stopping: CancellationToken,
    _slot: OwnedSemaphorePermit,
) {
    let activity = Arc::new(Activity::new());
    let io = TokioIo::new(Watched { inner: stream, activity: Arc::clone(&activity) });
    let service = ConnService { app, activity: Arc::clone(&activity) };
    // hyper's own header timer is off: it would also count the wait between kept-alive requests as header time.
    let conn = http1::Builder::new().header_read_timeout(None).serve_connection(io, service);
    let mut conn = std::pin::pin!(conn);
    let mut shutting_down = false;
    loop {
        let check = activity.deadline(timeouts).unwrap_or_else(|| Instant::now() + timeouts.header.min(timeouts.idle));
        tokio::select! {
            result = conn.as_mut() => {
                if let Err(e) = result {
                    tracing::debug!(error = %e, "connection ended with an error");
                }
                return;
            }
            () = stopping.cancelled(), if !shutting_down => {
                conn.as_mut().graceful_shutdown();
                shutting_down = true;
            }
            // A request began or ended, or the first byte of a head came: the deadline moved.
            () = activity.changed.notified() => {}
            () = tokio::time::sleep_until(check) => {
                if activity.deadline(timeouts).is_some_and(|d| d <= Instant::now()) {
                    tracing::debug!("closing a connection past its header or idle timeout");
                    return;
                }
            }
        }
    }
}

/// What a connection is doing, for its timeouts: requests in progress (from the head read to the end of the
/// response body), when it last became idle, and when the first byte of its next request came.
#[derive(Debug)]
struct Activity {
    state: Mutex<ActivityState>,
    changed: Notify,
}

#[derive(Debug)]
struct ActivityState {
    busy: usize,
    idle_since: Instant,
    first_byte: Option<Instant>,
    served: bool,
}

impl Activity {
    fn new() -> Self {
        let state = ActivityState { busy: 0, idle_since: Instant::now(), first_byte: None, served: false };
        Self { state: Mutex::new(state), changed: Notify::new() }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, ActivityState> {
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// When the connection is to be closed: never while a request is in progress; a request head must be
    /// complete `header` after its first byte, or after the opening of the connection; a kept-alive connection
    /// may wait `idle` for the next request.
    fn deadline(&self, t: Timeouts) -> Option<Instant> {
        let st = self.lock();
        if st.busy > 0 {
            return None;
        }
        Some(match st.first_byte {
            Some(first) => first + t.header,
            None if st.served => st.idle_since + t.idle,
            None => st.idle_since + t.header,
        })
    }

    fn read(&self) {
        let mut st = self.lock();
        if st.busy == 0 && st.first_byte.is_none() {
            st.first_byte = Some(Instant::now());
            self.changed.notify_one();
        }
    }

    fn begin(self: &Arc<Self>) -> RequestGuard {
        let mut st = self.lock();
        st.busy += 1;
        st.first_byte = None;
        self.changed.notify_one();
        RequestGuard(Arc::clone(self))
    }
}

/// Held by a response body: dropped once hyper has sent it (or the client went away).
struct RequestGuard(Arc<Activity>);

impl Drop for RequestGuard {
    fn drop(&mut self) {
        let mut st = self.0.lock();
        st.busy = st.busy.saturating_sub(1);
        if st.busy == 0 {
            st.idle_since = Instant::now();
            st.first_byte = None;
            st.served = true;
            self.0.changed.notify_one();
        }
    }
}

/// The socket, noting each read for [`Activity`].
struct Watched {
    inner: TcpStream,
    activity: Arc<Activity>,
}

impl AsyncRead for Watched {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let polled = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(polled, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.activity.read();
        }
        polled
    }
}

impl AsyncWrite for Watched {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// The router as hyper's service for one connection, marking each request busy until its body is sent.
#[derive(Clone)]
struct ConnService {
    app: axum::Router,
    activity: Arc<Activity>,
}

impl hyper::service::Service<Request<Incoming>> for ConnService {
    type Response = Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn std::future::Future<Output = Result<Response<Body>, Infallible>> + Send>>;

    fn call(&self, req: Request<Incoming>) -> Self::Future {
        let guard = self.activity.begin();
        let app = self.app.clone();
        Box::pin(async move {
            let res = app.oneshot(req.map(Body::new)).await?;
            Ok(res.map(|body| Body::new(Guarded { body, _guard: guard })))
        })
    }
}

/// A response body that holds its request's [`RequestGuard`].
struct Guarded {
    body: Body,
    _guard: RequestGuard,
}

impl HttpBody for Guarded {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        Pin::new(&mut self.body).poll_frame(cx)
    }
    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }
    fn size_hint(&self) -> http_body::SizeHint {
        self.body.size_hint()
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
