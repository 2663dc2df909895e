//! Jobs: the queue, the workers, progress and cancellation. Simulations run off the async threads.
//!
//! Life of an experiment: a submission reserves a place in the bounded [`queue::Queue`], inserts the row
//! (`queued`) and pushes its id. A worker (one of N async tasks, N = cores by default) pops the id, claims the row
//! (`queued → running`, a conditional update that loses against a cancel), and runs the simulation on tokio's
//! blocking pool, so at most N simulations run at once and none on the async threads. The simulation calls back
//! at least every 10 ms ([`JobObserver`]): the callback publishes live progress in memory (every 50 ms), writes
//! progress to the database at a bounded rate (`progress_interval`), and stops the run when the experiment was
//! cancelled or the grace period of a shutdown has passed. The result (metrics and compressed trajectory) is
//! encoded on the blocking thread and committed in one transaction with the status.
//!
//! Restart: on start-up [`Jobs::recover`] puts experiments found `running` back in the queue (they were
//! interrupted), up to `max_attempts` starts, after which they are marked `failed` with `interrupted`.
//! Shutdown: workers stop taking jobs, running ones get `shutdown_grace` to finish, then are stopped and put back
//! to `queued` for the next start.

pub mod live;
pub mod queue;
pub mod studies;

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use uuid::Uuid;

use crate::runner::{self, RunError};
use crate::sim::{Flow, Observer, SimError};
use crate::spec::{self, Limits};
use crate::store::codec::{self, EncodedTrajectory};
use crate::store::{self as db, Status, Store, StoreError};

pub use live::{Entry, Live, Registry};
pub use queue::{Permit, Queue};

/// How often live progress (memory) is refreshed while a simulation runs.
pub const LIVE_INTERVAL: Duration = Duration::from_millis(50);

/// How long a worker keeps trying to store a result (the disk may be full for a moment) before it marks the
/// experiment `failed` with the reason instead.
pub const RESULT_RETRY: Duration = Duration::from_secs(30);

/// First wait and longest wait between retries of a failed store call.
const RETRY_FIRST: Duration = Duration::from_millis(50);
const RETRY_MAX: Duration = Duration::from_secs(2);

/// What a client reads about a store error in an experiment's `error.message`.
fn reason(e: &StoreError) -> String {
    e.unavailable().unwrap_or_else(|| e.to_string())
}

/// Settings of the job system.
#[derive(Debug, Clone)]
pub struct JobsConfig {
    pub limits: Limits,
    pub queue_capacity: usize,
    /// Minimum time between progress writes to the database, per experiment.
    pub progress_interval: Duration,
    pub max_attempts: u32,
    /// Most runs per study.
    pub max_study_runs: u64,
}

/// What [`Jobs::try_execute_job`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExecutionOutcome {
    /// Took one experiment from the queue and ran it (or skipped it: it was cancelled); carries its id.
    Completed(Uuid),
    EmptyQueue,
}

/// The job system; cheap to clone.
#[derive(Debug, Clone)]
pub struct Jobs {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    store: Store,
    cfg: JobsConfig,
    queue: Arc<Queue>,
    registry: Registry,
    /// Uploaded models, parsed once (`POST /models`): the API's spec checks and the workers resolve through it.
    models: crate::registry::ModelRegistry,
    /// Cancelled at shutdown: workers take no more jobs and submissions are refused.
    stopping: CancellationToken,
    /// Cancelled when the grace period is over: running simulations stop and go back to the queue.
    abort: CancellationToken,
    /// Exponential moving average of the wall time of one run, in µs (for Retry-After).
    avg_run_micros: AtomicU64,
    /// The worker tasks; shutdown closes it and waits for them to end.
    workers: TaskTracker,
    worker_count: AtomicU64,
    /// Woken when study children are inserted: workers take them from the database.
    study_work: tokio::sync::Notify,
}

/// How a run on the blocking pool ended.
enum Done {
    Succeeded {
        metrics_json: String,
        /// `None` for a study child that does not keep its trajectory.
        trajectory: Option<EncodedTrajectory>,
        /// A study child's bucket summary.
        buckets: Option<Vec<u8>>,
    },
    Failed {
        message: String,
        sim_time: Option<f64>,
    },
    Cancelled {
        sim_time: f64,
    },
    /// Stopped by shutdown: goes back to the queue.
    Interrupted,
}

impl Jobs {
    pub fn new(store: Store, cfg: JobsConfig) -> Self {
        let queue = Queue::new(cfg.queue_capacity.max(1));
        let models = crate::registry::ModelRegistry::new(store.clone());
        Self {
            inner: Arc::new(Inner {
                store,
                cfg,
                queue,
                registry: Registry::default(),
                models,
                stopping: CancellationToken::new(),
                abort: CancellationToken::new(),
                avg_run_micros: AtomicU64::new(0),
                workers: TaskTracker::new(),
                worker_count: AtomicU64::new(0),
                study_work: tokio::sync::Notify::new(),
            }),
        }
    }

    /// The model registry's resolver (uploaded models, cached).
    pub fn models(&self) -> &crate::registry::ModelRegistry {
        &self.inner.models
    }

    pub fn limits(&self) -> &Limits {
        &self.inner.cfg.limits
    }

    /// Most runs per study.
    pub fn max_study_runs(&self) -> u64 {
        self.inner.cfg.max_study_runs
    }

    /// Experiments waiting for a worker.
    pub fn queue_len(&self) -> usize {
        self.inner.queue.len()
    }

    pub fn queue_capacity(&self) -> usize {
        self.inner.queue.capacity()
    }

    /// Reserves a place in the queue; `None` when the queue is full or the service is stopping.
    pub fn try_reserve(&self) -> Option<Permit> {
        if self.inner.stopping.is_cancelled() {
            return None;
        }
        self.inner.queue.try_reserve()
    }

    /// Queues an inserted experiment in a reserved place.
    pub fn enqueue(&self, permit: Permit, id: Uuid) {
        self.inner.registry.entry(id);
        permit.push(id);
    }

    /// Seconds after which a refused submission may find room: about one run per worker.
    pub fn retry_after_secs(&self) -> u64 {
        let avg = Duration::from_micros(self.inner.avg_run_micros.load(Ordering::Relaxed));
        let workers = self.inner.worker_count.load(Ordering::Relaxed).max(1);
        let secs = (avg.as_secs_f64() / workers as f64).ceil() as u64;
        secs.clamp(1, 60)
    }

    /// Live state of a queued or running experiment.
    pub fn live(&self, id: Uuid) -> Option<Live> {
        self.inner.registry.get(id).map(|e| e.current())
    }

    /// Watches a queued or running experiment.
    pub fn subscribe(&self, id: Uuid) -> Option<tokio::sync::watch::Receiver<Live>> {
        self.inner.registry.subscribe(id)
    }

    /// Called after the store has marked `id` cancelled: drops it from the queue, or stops its simulation (the
    /// simulation polls the flag at least every 10 ms), and tells watchers.
    pub fn cancelled(&self, id: Uuid) {
        self.inner.queue.remove(id);
        if let Some(entry) = self.inner.registry.get(id) {
            entry.request_cancel();
        }
        self.inner.registry.finish(id, Status::Cancelled);
    }

    /// Start-up recovery: see [`Store::recover`]. Queues what is to run, oldest first.
    pub async fn recover(&self) -> Result<db::experiments::Recovery, StoreError> {
        let rec = self.inner.store.recover(self.inner.cfg.max_attempts, db::now()).await?;
        for id in &rec.queued {
            self.inner.registry.entry(*id);
            self.inner.queue.push_unchecked(*id);
        }
        Ok(rec)
    }

    /// Starts `n` workers on the current runtime.
    pub fn spawn_workers(&self, n: usize) {
        for k in 0..n {
            let jobs = self.clone();
            self.inner.workers.spawn(async move { jobs.worker_loop(k).await });
        }
        self.inner.worker_count.fetch_add(n as u64, Ordering::Relaxed);
    }

    async fn worker_loop(self, k: usize) {
        tracing::debug!(worker = k, "worker started");
        loop {
            if self.inner.stopping.is_cancelled() {
                break;
            }
            // Single submissions first, then study children from the database, then wait for either (or a
            // second: a missed wake-up costs at most that).
            if let Some(id) = self.inner.queue.pop() {
                if let Err(e) = self.execute(id).await {
                    tracing::error!(experiment_id = %id, error = %e, "job failed in the store");
                }
                continue;
            }
            match self.execute_next_child().await {
                Ok(Some(_)) => continue,
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "taking a study child failed"),
            }
            tokio::select! {
                biased;
                () = self.inner.stopping.cancelled() => break,
                id = self.inner.queue.pop_wait() => {
                    if let Err(e) = self.execute(id).await {
                        tracing::error!(experiment_id = %id, error = %e, "job failed in the store");
                    }
                }
                () = self.inner.study_work.notified() => {}
                () = tokio::time::sleep(Duration::from_secs(1)) => {}
            }
        }
        tracing::debug!(worker = k, "worker stopped");
    }

    /// Runs one queued experiment on this task, if there is one. Lets tests drain the queue without sleeping.
    /// Takes queued experiments first, then queued study children.
    pub async fn try_execute_job(&self) -> Result<ExecutionOutcome, StoreError> {
        let Some(id) = self.inner.queue.pop() else {
            return Ok(match self.execute_next_child().await? {
                Some(id) => ExecutionOutcome::Completed(id),
                None => ExecutionOutcome::EmptyQueue,
            });
        };
        self.execute(id).await?;
        Ok(ExecutionOutcome::Completed(id))
    }

    /// Claims the oldest queued study child and runs it; `None` when there is none.
    async fn execute_next_child(&self) -> Result<Option<Uuid>, StoreError> {
        if self.inner.stopping.is_cancelled() {
            return Ok(None);
        }
        let Some(child) = self.inner.store.claim_next_child(db::now()).await? else {
            return Ok(None);
        };
        let id = child.id;
        let entry = self.inner.registry.entry(id);
        let info = ChildInfo { keep_trajectory: child.keep_trajectory };
        let res = self.run_claimed(id, entry, child.spec, Some(info)).await;
        if let Err(e) = self.finalize_if_done(child.study_id).await {
            tracing::warn!(study_id = %child.study_id, error = %e, "finalising the study failed; retried at the next child or restart");
        }
        res.map(|()| Some(id))
    }

    /// Wakes the workers: study children were inserted.
    pub(crate) fn study_work(&self) {
        self.inner.study_work.notify_waiters();
    }

    /// Claims, runs and stores one experiment. A store error never strands it: the claim is retried until it
    /// commits (or shutdown: a `queued` row is run after the restart), the result until [`RESULT_RETRY`] has
    /// passed, after which the experiment is marked `failed` with the reason, retried until that commits (or the
    /// grace period of a shutdown is over: a `running` row is re-queued at the restart).
    #[tracing::instrument(skip_all, fields(experiment_id = %id))]
    async fn execute(&self, id: Uuid) -> Result<(), StoreError> {
        let inner = &self.inner;
        let entry = inner.registry.entry(id);
        let store = &inner.store;
        let claimed = self.retry("claim", None, &inner.stopping, move || store.claim(id, db::now())).await;
        let spec_text = match claimed {
            Ok(Some(spec)) => spec,
            Ok(None) => {
                // Cancelled (or deleted) while it waited.
                inner.registry.forget(id);
                return Ok(());
            }
            Err(e) => {
                // Only at shutdown: the row is still `queued` and runs after the restart.
                inner.registry.forget(id);
                return Err(e);
            }
        };
        self.run_claimed(id, entry, spec_text, None).await
    }

    /// Runs and stores an experiment this worker has claimed (`running` on disk).
    async fn run_claimed(
        &self,
        id: Uuid,
        entry: Arc<Entry>,
        spec_text: String,
        child: Option<ChildInfo>,
    ) -> Result<(), StoreError> {
        let inner = &self.inner;
        let store = &inner.store;
        // A cancel that won the race between claim and now is still seen: the flag is checked first thing.
        entry.publish(Live { status: Status::Running, progress: 0.0, sim_time: 0.0 });
        tracing::info!("experiment started");
        let started = Instant::now();

        let observer = JobObserver {
            id,
            entry: Arc::clone(&entry),
            abort: inner.abort.clone(),
            interrupted: false,
            store: inner.store.clone(),
            runtime: tokio::runtime::Handle::current(),
            last_live: started,
            last_db: started,
            db_every: inner.cfg.progress_interval,
            db_write_in_flight: Arc::new(AtomicBool::new(false)),
        };
        let limits = inner.cfg.limits;
        let models = inner.models.clone();
        let done = tokio::task::spawn_blocking(move || run_blocking(&spec_text, &limits, &models, observer, child))
            .await
            .unwrap_or_else(|e| Done::Failed { message: format!("internal error: {e}"), sim_time: None });

        let elapsed = started.elapsed();
        let abort = &inner.abort;
        let stored = match done {
            Done::Succeeded { metrics_json, trajectory, buckets } => {
                let deadline = Some(Instant::now() + RESULT_RETRY);
                let now = db::now();
                let res = self
                    .retry("store the result", deadline, abort, || {
                        store.finish_succeeded_with(id, &metrics_json, trajectory.as_ref(), buckets.as_deref(), now)
                    })
                    .await;
                drop(trajectory);
                match res {
                    Ok(true) => {
                        tracing::info!(elapsed_ms = elapsed.as_millis() as u64, "experiment succeeded");
                        Ok(Some(Status::Succeeded))
                    }
                    // No longer running: cancelled between the last progress callback and the commit, or changed
                    // otherwise. The row says which.
                    Ok(false) => self.status_after_lost_race(id).await,
                    Err(e) if abort.is_cancelled() => Err(e),
                    Err(e) => {
                        let message = format!("internal error: the result could not be stored: {}", reason(&e));
                        tracing::error!(error = %e, "storing the result failed; marking the experiment failed");
                        self.fail(id, &message, None).await
                    }
                }
            }
            Done::Failed { message, sim_time } => {
                tracing::info!(%message, "experiment failed");
                self.fail(id, &message, sim_time).await
            }
            Done::Cancelled { sim_time } => {
                tracing::info!(sim_time, "experiment cancelled");
                self.retry("record the cancel time", None, abort, move || store.set_cancel_time(id, sim_time))
                    .await
                    .map(|()| Some(Status::Cancelled))
            }
            Done::Interrupted => {
                tracing::info!("experiment interrupted by shutdown; back in the queue");
                // Not retried: the grace period is over, and a row left `running` is re-queued at the restart.
                store.requeue(id).await.map(|_| None)
            }
        };
        self.record_run_time(elapsed);
        match stored {
            Ok(Some(status)) => inner.registry.finish(id, status),
            Ok(None) => inner.registry.forget(id),
            Err(e) => {
                // Only once the grace period of a shutdown is over: the row stays `running`, and start-up recovery
                // re-queues it.
                inner.registry.forget(id);
                return Err(e);
            }
        }
        Ok(())
    }

    /// Marks a running experiment `failed`, retrying until it commits or the grace period of a shutdown is over.
    async fn fail(&self, id: Uuid, message: &str, sim_time: Option<f64>) -> Result<Option<Status>, StoreError> {
        let store = &self.inner.store;
        let now = db::now();
        let done = self
            .retry("mark failed", None, &self.inner.abort, move || store.finish_failed(id, message, sim_time, now))
            .await?;
        if done { Ok(Some(Status::Failed)) } else { self.status_after_lost_race(id).await }
    }

    /// The status of an experiment whose final update matched no `running` row: a cancel won (the usual case), or
    /// it was changed or removed otherwise, which is logged rather than taken for a cancel.
    async fn status_after_lost_race(&self, id: Uuid) -> Result<Option<Status>, StoreError> {
        let store = &self.inner.store;
        let status = self.retry("read the status", None, &self.inner.abort, move || store.status(id)).await?;
        match status {
            Some(Status::Cancelled) => Ok(Some(Status::Cancelled)),
            Some(other) => {
                tracing::warn!(status = %other, "the experiment was no longer running when its run ended");
                Ok(if other.is_final() { Some(other) } else { None })
            }
            None => {
                tracing::warn!("the experiment's row is gone; its run is dropped");
                Ok(None)
            }
        }
    }

    /// Runs a store call until it succeeds, with exponential backoff ([`RETRY_FIRST`] doubling to [`RETRY_MAX`]),
    /// until `deadline` passes or `until` is cancelled; then returns the last error. Every error is retried: a
    /// full disk, an I/O error or a busy database pass, and giving up would strand the experiment.
    async fn retry<T, F, Fut>(
        &self,
        what: &str,
        deadline: Option<Instant>,
        until: &CancellationToken,
        mut call: F,
    ) -> Result<T, StoreError>
    where
        F: FnMut() -> Fut,
        Fut: std::future::Future<Output = Result<T, StoreError>>,
    {
        let mut wait = RETRY_FIRST;
        let mut failures = 0u32;
        loop {
            let err = match call().await {
                Ok(v) => {
                    if failures > 0 {
                        tracing::info!(failures, "{what}: the database wrote again");
                    }
                    return Ok(v);
                }
                Err(e) => e,
            };
            failures += 1;
            if failures == 1 || failures.is_power_of_two() {
                tracing::warn!(error = %err, failures, retry_in_ms = wait.as_millis() as u64, "{what} failed; retrying");
            }
            if until.is_cancelled() || deadline.is_some_and(|d| Instant::now() + wait > d) {
                return Err(err);
            }
            tokio::select! {
                () = until.cancelled() => return Err(err),
                () = tokio::time::sleep(wait) => {}
            }
            wait = (wait * 2).min(RETRY_MAX);
        }
    }

    fn record_run_time(&self, elapsed: Duration) {
        let us = elapsed.as_micros().min(u128::from(u64::MAX)) as u64;
        let old = self.inner.avg_run_micros.load(Ordering::Relaxed);
        let new = if old == 0 { us } else { (old * 7 + us) / 8 };
        self.inner.avg_run_micros.store(new, Ordering::Relaxed);
    }

    /// First step of a shutdown: refuse submissions, let workers take no more jobs.
    pub fn begin_shutdown(&self) {
        self.inner.stopping.cancel();
    }

    /// A token cancelled when shutdown begins (SSE streams end on it).
    pub fn stopping(&self) -> CancellationToken {
        self.inner.stopping.clone()
    }

    /// Waits up to `grace` for running simulations, then stops the rest and puts them back in the queue.
    pub async fn shutdown(&self, grace: Duration) {
        self.begin_shutdown();
        // Closed, the tracker's wait ends once every worker has returned; workers started later would still be
        // tracked, but nothing starts them after shutdown.
        self.inner.workers.close();
        if tokio::time::timeout(grace, self.inner.workers.wait()).await.is_err() {
            tracing::warn!(grace_s = grace.as_secs_f64(), "grace period over; putting running experiments back");
            self.inner.abort.cancel();
            self.inner.workers.wait().await;
        }
    }
}

/// What a worker knows of a study child it runs.
#[derive(Debug, Clone, Copy)]
struct ChildInfo {
    keep_trajectory: bool,
}

/// Runs the simulation and encodes its result, on a blocking thread. Never panics. A study child runs at full
/// output resolution (when the limits allow it) for its bucket summary; a kept trajectory is then thinned to the
/// spec's `output.every` (the core keeps rows n with n % every = 0, so the rows are the same).
fn run_blocking(
    spec_text: &str,
    limits: &Limits,
    models: &crate::registry::ModelRegistry,
    mut observer: JobObserver,
    child: Option<ChildInfo>,
) -> Done {
    let mut spec = match spec::parse_json(spec_text) {
        Ok(spec) => spec,
        Err(e) => {
            return Done::Failed { message: format!("the stored spec no longer parses: {e}"), sim_time: None };
        }
    };
    let every = spec.output.every.max(1);
    let steps = (spec.solver.duration / spec.solver.dt).round().max(1.0) as u64;
    let thin = child.is_some() && every > 1 && steps < limits.max_output_points;
    if thin {
        spec.output.every = 1;
    }
    let run = std::panic::catch_unwind(AssertUnwindSafe(|| {
        let models = crate::models::Chain(models.clone(), crate::models::Builtins);
        runner::run_spec_with(&spec, limits, &models, &mut observer)
    }));
    match run {
        Ok(Ok(mut outcome)) => {
            let buckets = child.map(|_| crate::study::buckets::Buckets::from_columns(&outcome.columns).encode());
            if thin {
                for (_, col) in &mut outcome.columns {
                    *col = col.iter().step_by(every as usize).copied().collect();
                }
            }
            let metrics_json = match serde_json::to_string(&outcome.metrics) {
                Ok(m) => m,
                Err(e) => {
                    return Done::Failed { message: format!("internal error: metrics: {e}"), sim_time: None };
                }
            };
            if child.is_some_and(|c| !c.keep_trajectory) {
                return Done::Succeeded { metrics_json, trajectory: None, buckets };
            }
            match codec::encode_chunks(&outcome.columns, codec::CHUNK_ROWS) {
                Ok(trajectory) => Done::Succeeded { metrics_json, trajectory: Some(trajectory), buckets },
                Err(e) => Done::Failed { message: format!("internal error: encoding: {e}"), sim_time: None },
            }
        }
        Ok(Err(RunError::Sim(SimError::Cancelled { time }))) => {
            if observer.interrupted {
                Done::Interrupted
            } else {
                Done::Cancelled { sim_time: time }
            }
        }
        Ok(Err(RunError::Sim(e))) => Done::Failed { message: e.to_string(), sim_time: Some(e.time()) },
        // Validated at submission; the limits may have changed since (a restart with other flags).
        Ok(Err(e @ RunError::Invalid(_))) => Done::Failed { message: e.to_string(), sim_time: None },
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            tracing::error!(panic = %what, "simulation panicked");
            Done::Failed { message: "internal error: the simulation panicked".into(), sim_time: None }
        }
    }
}

/// The observer a worker gives the simulation: live progress, bounded-rate database progress, cancellation.
struct JobObserver {
    id: Uuid,
    entry: Arc<Entry>,
    abort: CancellationToken,
    interrupted: bool,
    store: Store,
    runtime: tokio::runtime::Handle,
    last_live: Instant,
    last_db: Instant,
    db_every: Duration,
    db_write_in_flight: Arc<AtomicBool>,
}

impl Observer for JobObserver {
    fn progress(&mut self, fraction: f64, sim_time: f64) -> Flow {
        if self.entry.cancel_requested() {
            return Flow::Stop;
        }
        if self.abort.is_cancelled() {
            self.interrupted = true;
            return Flow::Stop;
        }
        let now = Instant::now();
        if now.duration_since(self.last_live) >= LIVE_INTERVAL {
            self.last_live = now;
            self.entry.publish(Live { status: Status::Running, progress: fraction.clamp(0.0, 1.0), sim_time });
        }
        // At most one progress write in flight per experiment, and at most one per interval.
        if now.duration_since(self.last_db) >= self.db_every && !self.db_write_in_flight.swap(true, Ordering::AcqRel) {
            self.last_db = now;
            let (store, id, flag) = (self.store.clone(), self.id, Arc::clone(&self.db_write_in_flight));
            self.runtime.spawn(async move {
                if let Err(e) = store.set_progress(id, fraction).await {
                    tracing::warn!(experiment_id = %id, error = %e, "progress write failed");
                }
                flag.store(false, Ordering::Release);
            });
        }
        Flow::Continue
    }
}
