//! The stateless worker of a PostgreSQL deployment (`foftsim worker`, or inside `foftsim serve` on PostgreSQL):
//! it claims runs from the `experiments` table, simulates them, and commits their results, fenced by the claim's
//! attempt. Any number of workers on any number of machines may share one database; any of them may die at any
//! time.
//!
//! One worker is a few tokio tasks around shared state ([`spawn`]):
//! - the **claim loop** claims batches (`FOR UPDATE SKIP LOCKED`, [`PgStore::claim_runs`]) of up to
//!   `concurrency + prefetch` minus what it holds, runs at most `concurrency` at once on the blocking pool, and
//!   keeps the rest claimed ahead (leased and heartbeated like the running ones); when the queue is drained it
//!   waits for a `foftsim_queued` notification, a freed slot, or the polling fallback ([`WorkerOptions::poll`]);
//! - the **lease task** checks every [`WorkerOptions::check`] that the claims are still held ([`PgStore::held`],
//!   a read) and every [`WorkerOptions::heartbeat`] extends their leases instead ([`PgStore::heartbeat_many`]);
//!   a claim that is no longer `running` under its attempt (cancelled by any process, rescued, re-claimed) is
//!   stopped at the simulation's next callback (≤ 10 ms): a cancel stops its run within `check` + 10 ms even
//!   without the notification;
//! - the **listener** ([`crate::store::pg::notify`]) wakes the claim loop on `foftsim_queued` and stops a run on
//!   `foftsim_cancel`; after each (re)connection the claim loop polls, since notifications sent meanwhile are lost;
//! - the **rescuer** takes back expired leases of every worker every [`WorkerOptions::rescue_every`] (queued
//!   again, or `failed` with the reason after `max_attempts` claims), and wakes the workers if it requeued any.
//!
//! Completion is fenced: a result is committed only while the row is `running` under the claim's attempt, so a
//! run whose lease was lost (the worker was stopped past its lease, or cut off from the database) and that ran
//! again elsewhere is dropped and logged, never written. A finished result is kept in memory and its commit
//! retried with backoff through a database outage (the pool reconnects); if meanwhile its lease expired and
//! another worker took the run, the fence refuses it when the database is back. Execution is at least once, the
//! stored result exactly once.
//!
//! Shutdown (the token given to [`spawn`] is cancelled): no more claims; the runs claimed ahead and not started go
//! back to `queued` with their attempt given back; running ones get [`WorkerOptions::shutdown_grace`] to finish and
//! commit, then are stopped and put back to `queued` (their attempt stays counted).

pub mod config;
mod run;

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::{Notify, OwnedSemaphorePermit, Semaphore};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use uuid::Uuid;

use crate::jobs::{Done, run_blocking};
use crate::spec::Limits;
use crate::store::backend::{Backend, Claim};
use crate::store::pg::notify::Wake;
use crate::store::pg::{ClaimedRun, PgStore};
use crate::store::{self as db, StoreError};

/// First and longest wait between retries of a failed database call.
const RETRY_FIRST: Duration = Duration::from_millis(50);
const RETRY_MAX: Duration = Duration::from_secs(2);

/// Settings of a worker.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// The name stamped on its claims (`worker` column): unique per process.
    pub name: String,
    /// Simulations at once (blocking threads).
    pub concurrency: usize,
    /// Runs claimed ahead of a free slot (claims are batched, so a short run does not wait for a round trip).
    pub prefetch: usize,
    /// A claim's lease: past it without a heartbeat, any worker's rescue takes the run back.
    pub lease: Duration,
    /// Time between lease extensions (well below `lease`).
    pub heartbeat: Duration,
    /// Time between checks that the claims are still held (cancel by another process, lost lease).
    pub check: Duration,
    /// Claims per run before a rescued run is `failed` instead of queued again.
    pub max_attempts: u32,
    pub limits: Limits,
    /// Minimum time between progress writes of one run.
    pub progress_interval: Duration,
    /// Polling fallback: claim at least this often while idle, whatever the notifications say.
    pub poll: Duration,
    /// Time between rescues of expired leases.
    pub rescue_every: Duration,
    /// Time running simulations get to finish at shutdown before they are stopped and put back.
    pub shutdown_grace: Duration,
    /// `--blob-store` (`file://…`, `s3://…`): where trajectories go instead of the database.
    // The store itself is the backend's (`Backend::with_blob_store`); this is the URL `foftsim worker` opens.
    pub blob_store: Option<String>,
}

impl WorkerOptions {
    /// The defaults: a 30-s lease heartbeated every 10 s, checked every 200 ms, 3 attempts, polling every second.
    pub fn new(name: impl Into<String>, concurrency: usize) -> Self {
        let concurrency = concurrency.max(1);
        Self {
            name: name.into(),
            concurrency,
            prefetch: concurrency,
            lease: Duration::from_secs(30),
            heartbeat: Duration::from_secs(10),
            check: Duration::from_millis(200),
            max_attempts: 3,
            limits: Limits::default(),
            progress_interval: Duration::from_millis(500),
            poll: Duration::from_secs(1),
            rescue_every: Duration::from_secs(5),
            shutdown_grace: Duration::from_secs(10),
            blob_store: None,
        }
    }
}

/// A default worker name: host, process id and a few random hex digits (unique enough across restarts).
pub fn default_name() -> String {
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "localhost".into());
    let tail = Uuid::now_v7().simple().to_string();
    format!("{host}:{}:{}", std::process::id(), &tail[tail.len() - 6..])
}

/// Counters of a worker since it started (what the fault test and the benchmark read).
#[derive(Debug, Default)]
struct Stats {
    claim_calls: AtomicU64,
    claimed: AtomicU64,
    succeeded: AtomicU64,
    failed: AtomicU64,
    /// Runs stopped because their claim was lost (cancelled, rescued) while they ran.
    stopped: AtomicU64,
    /// Results refused by the fence (the lease was lost and the run taken by another claim): dropped.
    refused: AtomicU64,
    /// Runs put back by shutdown: claimed ahead and unstarted, and stopped after the grace.
    released: AtomicU64,
    rescued: AtomicU64,
    heartbeat_calls: AtomicU64,
    check_calls: AtomicU64,
    progress_writes: AtomicU64,
    commit_calls: AtomicU64,
    /// Failed database calls that were retried.
    db_errors: AtomicU64,
}

/// A copy of a worker's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StatsSnapshot {
    pub claim_calls: u64,
    pub claimed: u64,
    pub succeeded: u64,
    pub failed: u64,
    pub stopped: u64,
    pub refused: u64,
    pub released: u64,
    pub rescued: u64,
    pub heartbeat_calls: u64,
    pub check_calls: u64,
    pub progress_writes: u64,
    /// Fenced completions tried (each one statement: the row's update with the trajectory's inserts).
    pub commit_calls: u64,
    pub db_errors: u64,
}

impl Stats {
    fn snapshot(&self) -> StatsSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        StatsSnapshot {
            claim_calls: g(&self.claim_calls),
            claimed: g(&self.claimed),
            succeeded: g(&self.succeeded),
            failed: g(&self.failed),
            stopped: g(&self.stopped),
            refused: g(&self.refused),
            released: g(&self.released),
            rescued: g(&self.rescued),
            heartbeat_calls: g(&self.heartbeat_calls),
            check_calls: g(&self.check_calls),
            progress_writes: g(&self.progress_writes),
            commit_calls: g(&self.commit_calls),
            db_errors: g(&self.db_errors),
        }
    }
}

fn add(a: &AtomicU64, n: u64) {
    a.fetch_add(n, Ordering::Relaxed);
}

/// Why a worker cannot start.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error(
        "`foftsim worker` needs a PostgreSQL database (--database postgres://…); with SQLite, the workers run inside \
         `foftsim serve`"
    )]
    NotPostgres,
}

/// A running worker.
#[derive(Debug)]
pub struct WorkerHandle {
    task: tokio::task::JoinHandle<()>,
    stats: Arc<Stats>,
    name: String,
}

impl WorkerHandle {
    /// The worker's counters so far.
    pub fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot()
    }

    /// The name stamped on its claims.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Waits until the worker has shut down (after its shutdown token was cancelled); its final counters.
    pub async fn wait(self) -> StatsSnapshot {
        if let Err(e) = self.task.await {
            tracing::error!(error = %e, "the worker's task failed");
        }
        self.stats.snapshot()
    }
}

/// What a worker holds: claims running or claimed ahead, with their stop flags.
#[derive(Debug)]
struct Active {
    /// The claim without its spec (id and attempt: what the lease checks send).
    claim: Claim,
    stop: Arc<AtomicBool>,
}

struct Shared {
    store: PgStore,
    /// What a spec's `model` names: the shared database's registry, then the built-ins.
    models: Arc<dyn crate::models::ModelSource>,
    opts: WorkerOptions,
    active: Mutex<HashMap<Uuid, Active>>,
    /// Work may be queued: claim (a notification, a rescue, a reconnection).
    wake: Notify,
    /// A simulation slot was freed.
    freed: Notify,
    stats: Arc<Stats>,
    /// Cancelled when the shutdown grace is over: running simulations stop and go back.
    abort: CancellationToken,
    runs: TaskTracker,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Starts a worker on the current tokio runtime over `backend` (PostgreSQL only). It runs until `shutdown` is
/// cancelled, then puts back what it has not finished (see the module's doc); [`WorkerHandle::wait`] waits for
/// that.
pub fn spawn(backend: &Backend, opts: WorkerOptions, shutdown: CancellationToken) -> Result<WorkerHandle, WorkerError> {
    let Backend::Postgres(store) = backend else { return Err(WorkerError::NotPostgres) };
    // With a blob store, orphaned blobs (of workers that died between writing a blob and committing it) are swept
    // every 10 minutes once older than the grace; every worker sweeps, which is harmless (a delete of a deleted key
    // is no error).
    if backend.blob_store().is_some() {
        tokio::spawn(backend.clone().run_orphan_sweeps(
            Duration::from_secs(600),
            crate::store::pg::DEFAULT_ORPHAN_GRACE,
            shutdown.clone(),
        ));
    }
    let stats = Arc::new(Stats::default());
    let name = opts.name.clone();
    let models: Arc<dyn crate::models::ModelSource> =
        Arc::new(crate::models::Chain(crate::registry::ModelRegistry::new(backend.clone()), crate::models::Builtins));
    let shared = Arc::new(Shared {
        store: store.clone(),
        models,
        opts,
        active: Mutex::default(),
        wake: Notify::new(),
        freed: Notify::new(),
        stats: Arc::clone(&stats),
        abort: CancellationToken::new(),
        runs: TaskTracker::new(),
    });
    let task = tokio::spawn(shared.main(shutdown));
    Ok(WorkerHandle { task, stats, name })
}

/// Sleeps for `d` unless `token` is cancelled first; `false` if it was.
async fn pause(d: Duration, token: &CancellationToken) -> bool {
    tokio::select! {
        () = token.cancelled() => false,
        () = tokio::time::sleep(d) => true,
    }
}

impl Shared {
    async fn main(self: Arc<Self>, shutdown: CancellationToken) {
        let name = self.opts.name.clone();
        tracing::info!(worker = %name, concurrency = self.opts.concurrency, "worker started");
        let background = CancellationToken::new();
        let tasks = TaskTracker::new();
        tasks.spawn(Arc::clone(&self).lease_loop(background.clone()));
        tasks.spawn(Arc::clone(&self).listen_loop(background.clone()));
        tasks.spawn(Arc::clone(&self).rescue_loop(background.clone()));
        tasks.close();

        let buffer = self.claim_loop(&shutdown).await;

        // Shutdown: the runs claimed ahead go back without counting an attempt.
        let unstarted: Vec<Claim> = buffer.iter().map(|r| r.claim.clone()).collect();
        if !unstarted.is_empty() {
            let back = self.release(&unstarted, true).await;
            tracing::info!(worker = %name, runs = back, "claimed runs not started put back in the queue");
        }
        for r in &buffer {
            self.forget(r.claim.id);
        }
        self.runs.close();
        if tokio::time::timeout(self.opts.shutdown_grace, self.runs.wait()).await.is_err() {
            tracing::warn!(
                worker = %name,
                grace_s = self.opts.shutdown_grace.as_secs_f64(),
                "grace period over; putting running experiments back"
            );
            self.abort.cancel();
            self.runs.wait().await;
        }
        background.cancel();
        tasks.wait().await;
        tracing::info!(worker = %name, stats = ?self.stats.snapshot(), "worker stopped");
    }

    /// Claims and starts runs until `shutdown`; returns the claims not started.
    async fn claim_loop(self: &Arc<Self>, shutdown: &CancellationToken) -> VecDeque<ClaimedRun> {
        let opts = &self.opts;
        let slots = Arc::new(Semaphore::new(opts.concurrency));
        let mut buffer: VecDeque<ClaimedRun> = VecDeque::new();
        // The last claim found fewer runs than it asked for: wait for a wake-up before claiming again.
        let mut drained = false;
        let mut backoff = RETRY_FIRST;
        let mut next_poll = tokio::time::Instant::now() + opts.poll;
        loop {
            if shutdown.is_cancelled() {
                return buffer;
            }
            while !buffer.is_empty() {
                let Ok(permit) = Arc::clone(&slots).try_acquire_owned() else { break };
                if let Some(run) = buffer.pop_front() {
                    let me = Arc::clone(self);
                    self.runs.spawn(async move { me.run_one(run, permit).await });
                }
            }
            let running = opts.concurrency - slots.available_permits();
            let want = (opts.concurrency + opts.prefetch).saturating_sub(running + buffer.len());
            if buffer.is_empty() && want > 0 && !drained {
                add(&self.stats.claim_calls, 1);
                let n = u32::try_from(want).unwrap_or(u32::MAX);
                match self.store.claim_runs(&opts.name, n, opts.lease, db::now()).await {
                    Ok(runs) => {
                        backoff = RETRY_FIRST;
                        drained = runs.len() < want;
                        add(&self.stats.claimed, runs.len() as u64);
                        {
                            let mut active = lock(&self.active);
                            for r in &runs {
                                let claim = Claim { id: r.claim.id, spec: String::new(), attempt: r.claim.attempt };
                                active.insert(r.claim.id, Active { claim, stop: Arc::new(AtomicBool::new(false)) });
                            }
                        }
                        if !runs.is_empty() {
                            tracing::debug!(runs = runs.len(), "claimed");
                        }
                        buffer.extend(runs);
                        next_poll = tokio::time::Instant::now() + opts.poll;
                    }
                    Err(e) => {
                        self.db_error("claim", &e, backoff);
                        if !pause(backoff, shutdown).await {
                            return buffer;
                        }
                        backoff = (backoff * 2).min(RETRY_MAX);
                    }
                }
                continue;
            }
            tokio::select! {
                biased;
                () = shutdown.cancelled() => return buffer,
                () = self.wake.notified() => drained = false,
                () = self.freed.notified() => {}
                () = tokio::time::sleep_until(next_poll) => {
                    drained = false;
                    next_poll = tokio::time::Instant::now() + opts.poll;
                }
            }
        }
    }

    fn db_error(&self, what: &str, e: &StoreError, retry_in: Duration) {
        let n = self.stats.db_errors.fetch_add(1, Ordering::Relaxed) + 1;
        if n == 1 || n.is_power_of_two() {
            tracing::warn!(error = %e, failures = n, retry_in_ms = retry_in.as_millis() as u64, "{what} failed; retrying");
        }
    }

    fn forget(&self, id: Uuid) {
        lock(&self.active).remove(&id);
    }

    /// The stop flag of a claim this worker holds.
    fn stop_flag(&self, id: Uuid) -> Arc<AtomicBool> {
        lock(&self.active).get(&id).map_or_else(|| Arc::new(AtomicBool::new(true)), |a| Arc::clone(&a.stop))
    }

    /// Puts claims back in the queue (a few tries: if the database is down, their leases expire and a rescue
    /// takes them back instead, counting the attempt).
    async fn release(&self, claims: &[Claim], uncount: bool) -> u64 {
        let mut wait = RETRY_FIRST;
        for _ in 0..5 {
            match self.store.release(claims, &self.opts.name, uncount).await {
                Ok(n) => {
                    add(&self.stats.released, n);
                    if n > 0 {
                        // Other workers may take them at once.
                        let _ = self.store.notify_queued().await;
                    }
                    return n;
                }
                Err(e) => {
                    self.db_error("release", &e, wait);
                    tokio::time::sleep(wait).await;
                    wait = (wait * 2).min(RETRY_MAX);
                }
            }
        }
        0
    }

    /// Runs one claim on the blocking pool, frees its slot, commits its outcome.
    async fn run_one(self: Arc<Self>, run: ClaimedRun, permit: OwnedSemaphorePermit) {
        let id = run.claim.id;
        let stop = self.stop_flag(id);
        if stop.load(Ordering::Acquire) {
            // Lost (cancelled, rescued) before it started.
            drop(permit);
            self.freed.notify_one();
            self.forget(id);
            return;
        }
        let started = Instant::now();
        let observer = run::RunObserver {
            claim: Claim { id, spec: String::new(), attempt: run.claim.attempt },
            store: self.store.clone(),
            stop,
            abort: self.abort.clone(),
            interrupted: false,
            runtime: tokio::runtime::Handle::current(),
            last_db: started,
            db_every: self.opts.progress_interval,
            db_write_in_flight: Arc::new(AtomicBool::new(false)),
            writes: Arc::new(AtomicU64::new(0)),
        };
        let writes = Arc::clone(&observer.writes);
        let (spec, limits) = (run.claim.spec.clone(), self.opts.limits);
        let child = run.study.map(|_| run.keep_trajectory);
        let models = Arc::clone(&self.models);
        let done = tokio::task::spawn_blocking(move || run_blocking(&spec, &limits, &*models, observer, child))
            .await
            .unwrap_or_else(|e| Done::Failed { message: format!("internal error: {e}"), sim_time: None });
        add(&self.stats.progress_writes, writes.load(Ordering::Relaxed));
        // The slot is free while the result commits: the next simulation overlaps this round trip.
        drop(permit);
        self.freed.notify_one();
        self.complete(&run.claim, done, started.elapsed()).await;
        self.forget(id);
    }

    /// Commits a run's outcome, fenced by its claim, retrying through database errors until it is written or
    /// refused, or the shutdown grace is over.
    async fn complete(&self, claim: &Claim, done: Done, elapsed: Duration) {
        let store = &self.store;
        let span = tracing::info_span!("run", experiment_id = %claim.id, attempt = claim.attempt);
        let _enter = span.enter();
        let elapsed_ms = elapsed.as_millis() as u64;
        match done {
            Done::Succeeded { metrics_json, trajectory, buckets } => {
                let now = db::now();
                let written = self
                    .retry("commit the result", || {
                        store.finish_succeeded(claim, &metrics_json, trajectory.as_ref(), buckets.as_deref(), now)
                    })
                    .await;
                match written {
                    Some(true) => {
                        add(&self.stats.succeeded, 1);
                        tracing::info!(elapsed_ms, "experiment succeeded");
                    }
                    Some(false) => {
                        add(&self.stats.refused, 1);
                        tracing::warn!(
                            elapsed_ms,
                            "the claim was lost (its lease expired, or it was cancelled or re-claimed): the result is \
                             dropped, not written"
                        );
                    }
                    None => {
                        tracing::warn!("the result could not be stored before shutdown; its lease expiry re-runs it")
                    }
                }
            }
            Done::Failed { message, sim_time } => {
                let now = db::now();
                match self.retry("mark failed", || store.finish_failed(claim, &message, sim_time, now)).await {
                    Some(true) => {
                        add(&self.stats.failed, 1);
                        tracing::info!(%message, "experiment failed");
                    }
                    Some(false) => {
                        add(&self.stats.refused, 1);
                        tracing::warn!("the claim was lost: its failure is not written");
                    }
                    None => {}
                }
            }
            Done::Stopped { sim_time } => {
                add(&self.stats.stopped, 1);
                tracing::info!(sim_time, "run stopped: the experiment was cancelled or its claim lost");
                // Only a cancelled row takes it (a conditional update).
                if let Err(e) = store.set_cancel_time(claim.id, sim_time).await {
                    tracing::debug!(error = %e, "recording the cancel time failed");
                }
            }
            Done::Interrupted => {
                let back = self.release(std::slice::from_ref(claim), false).await;
                tracing::info!(back, "experiment interrupted by shutdown; back in the queue");
            }
        }
    }

    /// Calls `call` until it answers, with backoff; `None` once the shutdown grace is over.
    async fn retry<T, F, Fut>(&self, what: &str, mut call: F) -> Option<T>
    where
        F: FnMut() -> Fut,
        Fut: std::future::Future<Output = Result<T, StoreError>>,
    {
        let mut wait = RETRY_FIRST;
        loop {
            add(&self.stats.commit_calls, 1);
            match call().await {
                Ok(v) => return Some(v),
                Err(e) => {
                    self.db_error(what, &e, wait);
                    if !pause(wait, &self.abort).await {
                        return None;
                    }
                    wait = (wait * 2).min(RETRY_MAX);
                }
            }
        }
    }

    /// Checks the claims every `check` (a read) and extends their leases every `heartbeat`; stops the runs of
    /// claims no longer held.
    async fn lease_loop(self: Arc<Self>, stop: CancellationToken) {
        let mut last_beat = Instant::now();
        loop {
            if !pause(self.opts.check, &stop).await {
                return;
            }
            let claims: Vec<Claim> = lock(&self.active).values().map(|a| a.claim.clone()).collect();
            if claims.is_empty() {
                last_beat = Instant::now();
                continue;
            }
            let beat = last_beat.elapsed() >= self.opts.heartbeat;
            let held = if beat {
                add(&self.stats.heartbeat_calls, 1);
                self.store.heartbeat_many(&claims, &self.opts.name, self.opts.lease).await
            } else {
                add(&self.stats.check_calls, 1);
                self.store.held(&claims).await
            };
            match held {
                Ok(held) => {
                    if beat {
                        last_beat = Instant::now();
                    }
                    let held: HashSet<Uuid> = held.into_iter().collect();
                    let active = lock(&self.active);
                    for c in claims.iter().filter(|c| !held.contains(&c.id)) {
                        if let Some(a) = active.get(&c.id).filter(|a| a.claim.attempt == c.attempt)
                            && !a.stop.swap(true, Ordering::AcqRel)
                        {
                            tracing::info!(experiment_id = %c.id, "claim lost (cancelled, rescued or re-claimed); stopping");
                        }
                    }
                }
                // The runs go on; their results wait in memory for the database (see `complete`).
                Err(e) => self.db_error(if beat { "heartbeat" } else { "lease check" }, &e, self.opts.check),
            }
        }
    }

    /// Listens for `foftsim_queued` and `foftsim_cancel`; reconnects with backoff.
    async fn listen_loop(self: Arc<Self>, stop: CancellationToken) {
        let mut listener = self.store.listener();
        let mut wait = RETRY_FIRST;
        loop {
            let heard = tokio::select! {
                () = stop.cancelled() => return,
                heard = listener.recv() => heard,
            };
            match heard {
                Ok(Wake::Queued | Wake::Reconnected) => {
                    wait = RETRY_FIRST;
                    self.wake.notify_one();
                }
                Ok(Wake::Cancel(id)) => {
                    if let Some(a) = lock(&self.active).get(&id) {
                        a.stop.store(true, Ordering::Release);
                        tracing::info!(experiment_id = %id, "cancel notified; stopping");
                    }
                }
                Err(e) => {
                    tracing::debug!(error = %e, "listening failed; reconnecting");
                    if !pause(wait, &stop).await {
                        return;
                    }
                    wait = (wait * 2).min(RETRY_MAX);
                }
            }
        }
    }

    /// Rescues expired leases (of any worker) every `rescue_every`.
    async fn rescue_loop(self: Arc<Self>, stop: CancellationToken) {
        loop {
            if !pause(self.opts.rescue_every, &stop).await {
                return;
            }
            match self.store.rescue(self.opts.max_attempts, db::now()).await {
                Ok(r) => {
                    add(&self.stats.rescued, r.requeued + r.failed);
                    if r.requeued + r.failed > 0 {
                        tracing::info!(requeued = r.requeued, failed = r.failed, "rescued expired leases");
                    }
                    if r.requeued > 0 {
                        self.wake.notify_one();
                        let _ = self.store.notify_queued().await;
                    }
                }
                Err(e) => self.db_error("rescue", &e, self.opts.rescue_every),
            }
        }
    }
}
