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
//! Study children are taken from the database in batches: a worker with nothing to do claims the oldest queued
//! children in one transaction (as many as fill about [`CLAIM_SPAN`] at the mean run time, at most
//! [`CLAIM_MAX`]), runs the first and holds the others for the next free worker (a cancel drops a held child
//! from memory at once; shutdown puts held ones back to `queued`). A finished child's result goes to one commit
//! task, which commits the results that arrive within [`COMMIT_DELAY`] together, in one transaction that also
//! moves a study whose last child that was to `finalizing`; watchers hear the final status once it is committed.
//!
//! Restart: on start-up [`Jobs::recover`] puts experiments found `running` back in the queue (they were
//! interrupted), up to `max_attempts` starts, after which they are marked `failed` with `interrupted`.
//! Shutdown: workers stop taking jobs, running ones get `shutdown_grace` to finish, then are stopped and put back
//! to `queued` for the next start.

pub mod live;
pub mod queue;
pub mod studies;

use std::collections::{HashSet, VecDeque};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use uuid::Uuid;

use crate::runner::{self, RunError};
use crate::sim::{Flow, Observer, SimError};
use crate::spec::{self, Limits};
use crate::store::backend::Backend;
use crate::store::codec::{self, EncodedTrajectory};
use crate::store::studies::{ChildOutcome, ClaimedChild, FinishedChild};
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

/// Study children claimed in one transaction cover about this much simulation at the mean run time, so a
/// claimed child waits for a worker about this long at most (and a cancel drops it from memory at once).
pub const CLAIM_SPAN: Duration = Duration::from_millis(100);

/// Most study children claimed in one transaction.
pub const CLAIM_MAX: u32 = 32;

/// Longest time a study child's result waits for its commit: the commit task gathers the results that finish
/// meanwhile into the same transaction.
pub const COMMIT_DELAY: Duration = Duration::from_millis(20);

/// Most study children, and about the most bytes (kept trajectories are MBs each), per commit.
pub const COMMIT_MAX: usize = 64;
pub const COMMIT_MAX_BYTES: usize = 16 << 20;

/// Results waiting for the commit task; a worker with a result waits while it is full.
const COMMIT_QUEUE: usize = 256;

/// A submission's place: in the in-memory queue (SQLite), or in the database alone (PostgreSQL).
#[derive(Debug)]
pub enum Reservation {
    Queue(Permit),
    Database,
}

/// Where workers send finished study children.
type Commits = tokio::sync::mpsc::Sender<FinishedChild>;

/// A lock that a panic elsewhere does not poison for good.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A study child claimed and registered, not started yet.
#[derive(Debug)]
struct Held {
    child: ClaimedChild,
    entry: Arc<Entry>,
}

/// Claims in flight, and the ids cancelled meanwhile.
#[derive(Debug, Default)]
struct Claiming {
    in_flight: usize,
    cancelled: HashSet<Uuid>,
}

/// Batched commits of study children since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BatchStats {
    /// Transactions.
    pub commits: u64,
    /// Children committed in them.
    pub children: u64,
    /// The most children in one.
    pub largest: u64,
}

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
    /// The store, on either backend. The in-process queue and workers below are SQLite's ([`Inner::local`]): on
    /// PostgreSQL the API process owns no queue (a submission is a `queued` row that any worker process claims).
    store: Backend,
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
    /// Woken when study children are inserted (or claimed and held): workers take them.
    study_work: tokio::sync::Notify,
    /// Study children claimed in a batch and not started yet (`running` on disk), oldest first.
    held: Mutex<VecDeque<Held>>,
    claiming: Mutex<Claiming>,
    batch_commits: AtomicU64,
    batch_children: AtomicU64,
    batch_largest: AtomicU64,
}

impl Inner {
    /// The SQLite store of the in-process queue; an error on PostgreSQL, whose workers are `foftsim worker`
    /// processes (and, in `serve --workers N`, their claim loop), not this queue.
    fn local(&self) -> Result<&Store, StoreError> {
        self.store.sqlite().ok_or(StoreError::Unsupported(
            "the in-process queue runs on SQLite; on PostgreSQL workers claim runs from the database",
        ))
    }

    /// Whether submissions go through the in-memory queue (SQLite) rather than the database alone (PostgreSQL).
    fn queues_in_memory(&self) -> bool {
        self.store.sqlite().is_some()
    }
}

/// How a run on the blocking pool ended ([`run_blocking`]): the one outcome of the in-process jobs and of the
/// worker processes (`crate::worker`), each mapping it to its store's calls.
pub(crate) enum Done {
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
    /// Stopped by its observer: cancelled (in process), or its claim lost (a cancel, a rescue, a re-claim) in a
    /// worker process.
    Stopped {
        sim_time: f64,
    },
    /// Stopped by the end of a shutdown's grace: goes back to the queue.
    Interrupted,
}

/// The observer of a run on the blocking pool: says whether it stopped the run because a shutdown's grace was
/// over ([`Done::Interrupted`]) rather than for a cancel or a lost claim ([`Done::Stopped`]).
pub(crate) trait RunObserver: Observer {
    fn interrupted(&self) -> bool;
}

impl Jobs {
    pub fn new(store: Backend, cfg: JobsConfig) -> Self {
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
                held: Mutex::default(),
                claiming: Mutex::default(),
                batch_commits: AtomicU64::new(0),
                batch_children: AtomicU64::new(0),
                batch_largest: AtomicU64::new(0),
            }),
        }
    }

    /// The model registry's resolver (uploaded models, cached).
    pub fn models(&self) -> &crate::registry::ModelRegistry {
        &self.inner.models
    }

    /// What a spec's `model` is resolved among: the registry, then the built-ins.
    pub fn model_source(&self) -> std::sync::Arc<dyn crate::models::ModelSource> {
        std::sync::Arc::new(crate::models::Chain(self.inner.models.clone(), crate::models::Builtins))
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

    /// Reserves a place in the queue; `None` when the queue is full or the service is stopping. On PostgreSQL
    /// there is no queue in this process to fill ([`Reservation::Database`]): the `queued` row is the queue.
    pub fn try_reserve(&self) -> Option<Reservation> {
        if self.inner.stopping.is_cancelled() {
            return None;
        }
        if !self.inner.queues_in_memory() {
            return Some(Reservation::Database);
        }
        self.inner.queue.try_reserve().map(Reservation::Queue)
    }

    /// Queues an inserted experiment in a reserved place (on PostgreSQL, nothing to do: the insert notified the
    /// workers).
    pub fn enqueue(&self, reservation: Reservation, id: Uuid) {
        if let Reservation::Queue(permit) = reservation {
            self.inner.registry.entry(id);
            permit.push(id);
        }
    }

    /// Whether this process runs submissions from its in-memory queue (SQLite) rather than leaving them to the
    /// workers that claim from the database (PostgreSQL).
    pub fn queues_in_memory(&self) -> bool {
        self.inner.queues_in_memory()
    }

    /// The store the jobs work on.
    pub fn store(&self) -> &Backend {
        &self.inner.store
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

    /// Called after the store has marked `id` cancelled: drops it from the queue or from the children claimed
    /// and not started, or stops its simulation (the simulation polls the flag at least every 10 ms), and tells
    /// watchers.
    pub fn cancelled(&self, id: Uuid) {
        self.inner.queue.remove(id);
        {
            let mut claiming = lock(&self.inner.claiming);
            if claiming.in_flight > 0 {
                claiming.cancelled.insert(id);
            }
        }
        let dropped = {
            let mut held = lock(&self.inner.held);
            held.iter().position(|h| h.child.id == id).and_then(|k| held.remove(k))
        };
        if let Some(entry) = self.inner.registry.get(id) {
            entry.request_cancel();
        }
        self.inner.registry.finish(id, Status::Cancelled);
        if let Some(h) = dropped {
            // It may have been its study's last open child.
            let jobs = self.clone();
            self.inner.workers.spawn(async move { jobs.finalize_logged(h.child.study_id).await });
        }
    }

    /// Start-up recovery: see [`Store::recover`]. Queues what is to run, oldest first. On PostgreSQL, where other
    /// processes may hold running rows, only the expired leases are rescued ([`Backend::rescue`]) and nothing is
    /// queued in memory.
    pub async fn recover(&self) -> Result<db::experiments::Recovery, StoreError> {
        let Some(store) = self.inner.store.sqlite() else {
            let r = self.inner.store.rescue(self.inner.cfg.max_attempts, db::now()).await?;
            return Ok(db::experiments::Recovery {
                queued: Vec::new(),
                requeued_running: r.requeued,
                failed_interrupted: r.failed,
            });
        };
        let rec = store.recover(self.inner.cfg.max_attempts, db::now()).await?;
        for id in &rec.queued {
            self.inner.registry.entry(*id);
            self.inner.queue.push_unchecked(*id);
        }
        Ok(rec)
    }

    /// Starts `n` workers on the current runtime, and the task that commits their study children's results.
    pub fn spawn_workers(&self, n: usize) {
        if n == 0 {
            return;
        }
        let (commits, results) = tokio::sync::mpsc::channel(COMMIT_QUEUE);
        let jobs = self.clone();
        self.inner.workers.spawn(async move { jobs.commit_loop(results).await });
        for k in 0..n {
            let jobs = self.clone();
            let commits = commits.clone();
            self.inner.workers.spawn(async move { jobs.worker_loop(k, commits).await });
        }
        self.inner.worker_count.fetch_add(n as u64, Ordering::Relaxed);
    }

    async fn worker_loop(self, k: usize, commits: Commits) {
        tracing::debug!(worker = k, "worker started");
        loop {
            if self.inner.stopping.is_cancelled() {
                break;
            }
            // Armed before looking for work, so a wake-up sent while this worker looks is not missed.
            let study_work = self.inner.study_work.notified();
            tokio::pin!(study_work);
            study_work.as_mut().enable();
            // Single submissions first, then study children from the database, then wait for either (or a
            // second: a missed wake-up costs at most that).
            if let Some(id) = self.inner.queue.pop() {
                if let Err(e) = self.execute(id).await {
                    tracing::error!(experiment_id = %id, error = %e, "job failed in the store");
                }
                continue;
            }
            match self.next_child(self.claim_size()).await {
                Ok(Some(child)) => {
                    let id = child.child.id;
                    if let Err(e) = self.run_child(child, Some(&commits)).await {
                        tracing::error!(experiment_id = %id, error = %e, "job failed in the store");
                    }
                    continue;
                }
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
                () = study_work => {}
                () = tokio::time::sleep(Duration::from_secs(1)) => {}
            }
        }
        tracing::debug!(worker = k, "worker stopped");
    }

    /// Runs one queued experiment on this task, if there is one. Lets tests drain the queue without sleeping.
    /// Takes queued experiments first, then study children (one claimed at a time, its result committed before
    /// it returns).
    pub async fn try_execute_job(&self) -> Result<ExecutionOutcome, StoreError> {
        if !self.inner.queues_in_memory() {
            return self.try_execute_claim().await;
        }
        if let Some(id) = self.inner.queue.pop() {
            self.execute(id).await?;
            return Ok(ExecutionOutcome::Completed(id));
        }
        match self.next_child(1).await? {
            Some(child) => {
                let id = child.child.id;
                self.run_child(child, None).await?;
                Ok(ExecutionOutcome::Completed(id))
            }
            None => Ok(ExecutionOutcome::EmptyQueue),
        }
    }

    /// On PostgreSQL: claims the oldest queued experiment (single submissions first) with [`Backend::claim_batch`]
    /// under a lease kept by a heartbeat, runs it here, and commits its result fenced by the claim's attempt; a
    /// study child's study is finalised if that was its last open child. What tests drain the queue with; the
    /// worker processes are `foftsim worker`.
    async fn try_execute_claim(&self) -> Result<ExecutionOutcome, StoreError> {
        let inner = &self.inner;
        let store = &inner.store;
        let Some(claim) = store.claim_batch(&worker_name(), 1, CLAIM_LEASE, db::now()).await?.into_iter().next() else {
            return Ok(ExecutionOutcome::EmptyQueue);
        };
        let id = claim.id;
        let child = store.study_child(id).await?;
        let entry = inner.registry.entry(id);
        // The heartbeat: a lost claim (cancelled elsewhere, rescued) stops the run like a cancel.
        let beat = {
            let (store, claim, entry) = (store.clone(), claim.clone(), Arc::clone(&entry));
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(CLAIM_LEASE / 4).await;
                    if let Ok(false) = store.heartbeat(&claim, &worker_name(), CLAIM_LEASE).await {
                        entry.request_cancel();
                        return;
                    }
                }
            })
        };
        let info = child.map(|(_, keep_trajectory)| ChildInfo { keep_trajectory });
        let (done, elapsed) = self.simulate_as(Some(claim.clone()), id, &entry, claim.spec.clone(), info).await;
        beat.abort();
        self.record_run_time(elapsed);
        let now = db::now();
        let stored = match done {
            Done::Succeeded { metrics_json, trajectory, buckets } => {
                store.finish_succeeded(&claim, &metrics_json, trajectory.as_ref(), buckets.as_deref(), now).await
            }
            Done::Failed { message, sim_time } => store.finish_failed(&claim, &message, sim_time, now).await,
            Done::Stopped { sim_time } => store.set_cancel_time(id, sim_time).await.map(|()| false),
            Done::Interrupted => Ok(false),
        };
        // The row says how it ended (a cancel or a rescue may have won); a row back in the queue is forgotten here.
        let status = match stored {
            Ok(_) => store.status(id).await.map(|s| s.filter(|s| s.is_final())),
            Err(e) => Err(e),
        };
        self.settle(id, status);
        if let Some((study, _)) = child {
            self.finalize_logged(study).await;
        }
        Ok(ExecutionOutcome::Completed(id))
    }

    /// Children to claim per transaction: enough for about [`CLAIM_SPAN`] of runs at the mean run time (one while
    /// that is unknown or longer), at most [`CLAIM_MAX`].
    fn claim_size(&self) -> u32 {
        let avg = self.inner.avg_run_micros.load(Ordering::Relaxed);
        if avg == 0 {
            return 1;
        }
        let k = (CLAIM_SPAN.as_micros() as u64) / avg;
        k.clamp(1, u64::from(CLAIM_MAX)) as u32
    }

    /// The next study child to run: the oldest one claimed and not started, or else the first of `k` claimed now
    /// in one transaction (the others are held for the next workers). `None` when none is queued or at shutdown.
    async fn next_child(&self, k: u32) -> Result<Option<Held>, StoreError> {
        if self.inner.stopping.is_cancelled() || self.inner.store.sqlite().is_none() {
            return Ok(None);
        }
        if let Some(h) = lock(&self.inner.held).pop_front() {
            return Ok(Some(h));
        }
        let mut claimed = self.claim_batch(k).await?.into_iter();
        let first = claimed.next();
        let mut more = false;
        {
            let mut held = lock(&self.inner.held);
            for h in claimed {
                held.push_back(h);
                more = true;
            }
        }
        if more {
            self.study_work();
        }
        Ok(first)
    }

    /// Claims up to `k` queued children and registers them. A cancel that commits between the claim and the
    /// registration (it finds no entry to flag) is recorded in `claiming` and applied here.
    async fn claim_batch(&self, k: u32) -> Result<Vec<Held>, StoreError> {
        lock(&self.inner.claiming).in_flight += 1;
        let claimed = match self.inner.local() {
            Ok(store) => store.claim_children(k, db::now()).await,
            Err(e) => Err(e),
        };
        let held: Vec<Held> = claimed
            .as_ref()
            .map(|cs| cs.iter().map(|c| Held { child: c.clone(), entry: self.inner.registry.entry(c.id) }).collect())
            .unwrap_or_default();
        let mut claiming = lock(&self.inner.claiming);
        for h in &held {
            if claiming.cancelled.contains(&h.child.id) {
                h.entry.request_cancel();
            }
        }
        claiming.in_flight -= 1;
        if claiming.in_flight == 0 {
            claiming.cancelled.clear();
        }
        claimed.map(|_| held)
    }

    /// Finalises a study if its last child is final, logging a failure (retried at the next child or restart).
    pub(crate) async fn finalize_logged(&self, study: Uuid) {
        if let Err(e) = self.finalize_if_done(study).await {
            tracing::warn!(study_id = %study, error = %e, "finalising the study failed; retried at the next child or restart");
        }
    }

    /// Runs a claimed study child and hands its result to the commit task (`commits`), or commits it here and
    /// finalises its study (`None`). A child cancelled while it was held is dropped without running.
    #[tracing::instrument(skip_all, fields(experiment_id = %held.child.id))]
    async fn run_child(&self, held: Held, commits: Option<&Commits>) -> Result<(), StoreError> {
        let Held { child, entry } = held;
        let (id, study_id) = (child.id, child.study_id);
        let inner = &self.inner;
        if entry.cancel_requested() {
            inner.registry.finish(id, Status::Cancelled);
            self.finalize_logged(study_id).await;
            return Ok(());
        }
        let info = ChildInfo { keep_trajectory: child.keep_trajectory };
        let store = inner.local()?;
        let (done, elapsed) = self.simulate(id, &entry, child.spec, Some(info)).await;
        self.record_run_time(elapsed);
        let outcome = match done {
            Done::Succeeded { metrics_json, trajectory, buckets } => {
                ChildOutcome::Succeeded { metrics_json, trajectory, buckets }
            }
            Done::Failed { message, sim_time } => ChildOutcome::Failed { message, sim_time },
            Done::Stopped { sim_time } => {
                tracing::info!(sim_time, "experiment cancelled");
                let res = self
                    .retry("record the cancel time", None, &inner.abort, move || store.set_cancel_time(id, sim_time))
                    .await;
                inner.registry.finish(id, Status::Cancelled);
                self.finalize_logged(study_id).await;
                return res;
            }
            Done::Interrupted => {
                tracing::info!("experiment interrupted by shutdown; back in the queue");
                inner.registry.forget(id);
                return store.requeue(id).await.map(|_| ());
            }
        };
        let finished = FinishedChild { id, study_id, outcome };
        match commits {
            Some(commits) => {
                tracing::debug!(elapsed_ms = elapsed.as_millis() as u64, "run ended; result handed to the commit task");
                if let Err(tokio::sync::mpsc::error::SendError(f)) = commits.send(finished).await {
                    self.commit_children(vec![f], false).await;
                }
            }
            None => self.commit_children(vec![finished], false).await,
        }
        Ok(())
    }

    /// The commit task: takes finished children's results and commits them together, a batch gathering what
    /// arrives within [`COMMIT_DELAY`] of its first result (at most [`COMMIT_MAX`] children or
    /// [`COMMIT_MAX_BYTES`]). Ends once every worker has ended and every result is committed.
    async fn commit_loop(self, mut results: tokio::sync::mpsc::Receiver<FinishedChild>) {
        while let Some(first) = results.recv().await {
            let deadline = tokio::time::Instant::now() + COMMIT_DELAY;
            let mut bytes = first.bytes();
            let mut batch = vec![first];
            while batch.len() < COMMIT_MAX && bytes < COMMIT_MAX_BYTES {
                match tokio::time::timeout_at(deadline, results.recv()).await {
                    Ok(Some(next)) => {
                        bytes += next.bytes();
                        batch.push(next);
                    }
                    Ok(None) | Err(_) => break,
                }
            }
            self.commit_children(batch, true).await;
        }
        tracing::debug!("commit task stopped");
    }

    /// Commits finished children in one transaction ([`Store::finish_children`]), retried like a single result
    /// (until [`RESULT_RETRY`], after which each is marked `failed` with the reason); then tells watchers and
    /// finalises the studies the commit completed (in the background when `background`).
    async fn commit_children(&self, batch: Vec<FinishedChild>, background: bool) {
        let inner = &self.inner;
        let Some(store) = inner.store.sqlite() else { return };
        let abort = &inner.abort;
        let deadline = Some(Instant::now() + RESULT_RETRY);
        let now = db::now();
        let res = self.retry("store the results", deadline, abort, || store.finish_children(&batch, now)).await;
        let mut finalize = Vec::new();
        match res {
            Ok(out) => {
                inner.batch_commits.fetch_add(1, Ordering::Relaxed);
                inner.batch_children.fetch_add(batch.len() as u64, Ordering::Relaxed);
                inner.batch_largest.fetch_max(batch.len() as u64, Ordering::Relaxed);
                for (c, applied) in batch.iter().zip(out.applied) {
                    let status = match (applied, &c.outcome) {
                        (true, ChildOutcome::Succeeded { .. }) => {
                            tracing::info!(experiment_id = %c.id, "experiment succeeded");
                            Ok(Some(Status::Succeeded))
                        }
                        (true, ChildOutcome::Failed { message, .. }) => {
                            tracing::info!(experiment_id = %c.id, %message, "experiment failed");
                            Ok(Some(Status::Failed))
                        }
                        // No longer running: cancelled between the last progress callback and the commit.
                        (false, _) => self.status_after_lost_race(c.id).await,
                    };
                    self.settle(c.id, status);
                }
                for study in out.finalizing {
                    if background {
                        let jobs = self.clone();
                        inner.workers.spawn(async move { jobs.complete_logged(study).await });
                    } else {
                        self.complete_logged(study).await;
                    }
                }
            }
            Err(e) if abort.is_cancelled() => {
                // The grace period of a shutdown is over: the rows stay `running`, and start-up recovery re-queues
                // them.
                tracing::error!(error = %e, children = batch.len(), "storing results failed at shutdown; they run again after the restart");
                for c in &batch {
                    inner.registry.forget(c.id);
                }
            }
            Err(e) => {
                let message = format!("internal error: the result could not be stored: {}", reason(&e));
                tracing::error!(error = %e, children = batch.len(), "storing results failed; marking them failed");
                for c in &batch {
                    let status = self.fail(c.id, &message, None).await;
                    self.settle(c.id, status);
                    finalize.push(c.study_id);
                }
                finalize.sort();
                finalize.dedup();
                for study in finalize {
                    self.finalize_logged(study).await;
                }
            }
        }
    }

    /// Finishes a study that a commit moved to `finalizing`, logging a failure (redone at the next start).
    async fn complete_logged(&self, study: Uuid) {
        if let Err(e) = self.complete_finalize(study).await {
            tracing::warn!(study_id = %study, error = %e, "finalising the study failed; redone at the next start");
        }
    }

    /// Tells watchers how an experiment ended (or forgets it: back in the queue, or its row is gone).
    fn settle(&self, id: Uuid, status: Result<Option<Status>, StoreError>) {
        match status {
            Ok(Some(status)) => self.inner.registry.finish(id, status),
            Ok(None) => self.inner.registry.forget(id),
            Err(e) => {
                tracing::error!(experiment_id = %id, error = %e, "the final status could not be stored; the restart re-queues it");
                self.inner.registry.forget(id);
            }
        }
    }

    /// Batched commits of study children so far (the test and the benchmark read them).
    pub fn batch_stats(&self) -> BatchStats {
        BatchStats {
            commits: self.inner.batch_commits.load(Ordering::Relaxed),
            children: self.inner.batch_children.load(Ordering::Relaxed),
            largest: self.inner.batch_largest.load(Ordering::Relaxed),
        }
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
        let store = inner.local()?;
        let entry = inner.registry.entry(id);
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
        self.run_claimed(id, entry, spec_text).await
    }

    /// Runs a claimed experiment's simulation on the blocking pool; how it ended and its wall time.
    async fn simulate(
        &self,
        id: Uuid,
        entry: &Arc<Entry>,
        spec_text: String,
        child: Option<ChildInfo>,
    ) -> (Done, Duration) {
        self.simulate_as(None, id, entry, spec_text, child).await
    }

    /// [`Jobs::simulate`], its progress written under `claim` (PostgreSQL) or by id (SQLite, `None`).
    async fn simulate_as(
        &self,
        claim: Option<crate::store::backend::Claim>,
        id: Uuid,
        entry: &Arc<Entry>,
        spec_text: String,
        child: Option<ChildInfo>,
    ) -> (Done, Duration) {
        let inner = &self.inner;
        // A cancel that won the race between claim and now is still seen: the flag is checked first thing.
        entry.publish(Live { status: Status::Running, progress: 0.0, sim_time: 0.0 });
        tracing::info!("experiment started");
        let started = Instant::now();
        let observer = JobObserver {
            id,
            entry: Arc::clone(entry),
            abort: inner.abort.clone(),
            interrupted: false,
            store: match claim {
                Some(claim) => ProgressStore::Claim(inner.store.clone(), claim),
                None => inner.store.sqlite().cloned().map_or(ProgressStore::None, ProgressStore::Sqlite),
            },
            runtime: tokio::runtime::Handle::current(),
            last_live: started,
            last_db: started,
            db_every: inner.cfg.progress_interval,
            db_write_in_flight: Arc::new(AtomicBool::new(false)),
        };
        let limits = inner.cfg.limits;
        let models = inner.models.clone();
        let keep_trajectory = child.map(|c| c.keep_trajectory);
        let done = tokio::task::spawn_blocking(move || {
            let models = crate::models::Chain(models, crate::models::Builtins);
            run_blocking(&spec_text, &limits, &models, observer, keep_trajectory)
        })
        .await
        .unwrap_or_else(|e| Done::Failed { message: format!("internal error: {e}"), sim_time: None });
        (done, started.elapsed())
    }

    /// Runs and stores a single experiment this worker has claimed (`running` on disk).
    async fn run_claimed(&self, id: Uuid, entry: Arc<Entry>, spec_text: String) -> Result<(), StoreError> {
        let inner = &self.inner;
        let store = inner.local()?;
        let (done, elapsed) = self.simulate(id, &entry, spec_text, None).await;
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
            Done::Stopped { sim_time } => {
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
        let store = self.inner.local()?;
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

    /// Waits up to `grace` for running simulations, then stops the rest and puts them back in the queue, with the
    /// study children claimed and not started.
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
        let held: Vec<Uuid> = lock(&self.inner.held).drain(..).map(|h| h.child.id).collect();
        for id in &held {
            self.inner.registry.forget(*id);
        }
        let Some(store) = self.inner.store.sqlite() else { return };
        match store.requeue_children(&held).await {
            Ok(n) if n > 0 => tracing::info!(children = n, "claimed study children put back in the queue"),
            Ok(_) => {}
            // Start-up recovery re-queues them.
            Err(e) => tracing::warn!(error = %e, "putting claimed study children back failed; the restart does it"),
        }
    }
}

/// What a worker knows of a study child it runs.
#[derive(Debug, Clone, Copy)]
struct ChildInfo {
    keep_trajectory: bool,
}

/// Runs the simulation of `spec_text` and encodes its result, on a blocking thread; the in-process jobs and the
/// worker processes both run theirs here. Never panics. A study child (`keep_trajectory = Some(keep)`) runs at full
/// output resolution (when the limits allow it) for its bucket summary; a kept trajectory is then thinned to the
/// spec's `output.every` (the core keeps rows n with n % every = 0, so the rows are the same).
pub(crate) fn run_blocking(
    spec_text: &str,
    limits: &Limits,
    models: &dyn crate::models::ModelSource,
    mut observer: impl RunObserver,
    keep_trajectory: Option<bool>,
) -> Done {
    let mut spec = match spec::parse_json(spec_text) {
        Ok(spec) => spec,
        Err(e) => {
            return Done::Failed { message: format!("the stored spec no longer parses: {e}"), sim_time: None };
        }
    };
    let every = spec.output.every.max(1);
    let steps = (spec.solver.duration / spec.solver.dt).round().max(1.0) as u64;
    let thin = keep_trajectory.is_some() && every > 1 && steps < limits.max_output_points;
    if thin {
        spec.output.every = 1;
    }
    let run =
        std::panic::catch_unwind(AssertUnwindSafe(|| runner::run_spec_with(&spec, limits, models, &mut observer)));
    match run {
        Ok(Ok(mut outcome)) => {
            let buckets =
                keep_trajectory.map(|_| crate::study::buckets::Buckets::from_columns(&outcome.columns).encode());
            if thin {
                for (_, col) in &mut outcome.columns {
                    let thinned = col.iter().step_by(every as usize).copied().collect();
                    crate::sim::run::recycle_columns([std::mem::replace(col, thinned)]);
                }
            }
            let metrics_json = match serde_json::to_string(&outcome.metrics) {
                Ok(m) => m,
                Err(e) => {
                    return Done::Failed { message: format!("internal error: metrics: {e}"), sim_time: None };
                }
            };
            let keep = keep_trajectory.unwrap_or(true);
            let encoded = keep.then(|| codec::encode_chunks(&outcome.columns, codec::CHUNK_ROWS));
            // This thread's next run writes into these columns instead of faulting new pages in (sim::run::RunBuffers).
            crate::sim::run::recycle_columns(outcome.columns.into_iter().map(|(_, c)| c));
            match encoded {
                None => Done::Succeeded { metrics_json, trajectory: None, buckets },
                Some(Ok(trajectory)) => Done::Succeeded { metrics_json, trajectory: Some(trajectory), buckets },
                Some(Err(e)) => Done::Failed { message: format!("internal error: encoding: {e}"), sim_time: None },
            }
        }
        Ok(Err(RunError::Sim(SimError::Cancelled { time }))) => {
            if observer.interrupted() {
                Done::Interrupted
            } else {
                Done::Stopped { sim_time: time }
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

/// Where a run's progress is written.
#[derive(Debug, Clone)]
enum ProgressStore {
    /// By id, on SQLite.
    Sqlite(Store),
    /// Under the claim, on PostgreSQL (where other processes read it).
    Claim(Backend, crate::store::backend::Claim),
    None,
}

/// The lease of a claim taken by [`Jobs::try_execute_job`] on PostgreSQL, renewed every quarter of it.
pub const CLAIM_LEASE: Duration = Duration::from_secs(30);

/// This process's name as a claimer: host and process id.
fn worker_name() -> String {
    let host =
        std::fs::read_to_string("/proc/sys/kernel/hostname").map_or_else(|_| "host".into(), |h| h.trim().to_owned());
    format!("{host}:{}:api", std::process::id())
}

/// The observer a worker gives the simulation: live progress, bounded-rate database progress, cancellation.
struct JobObserver {
    id: Uuid,
    entry: Arc<Entry>,
    abort: CancellationToken,
    interrupted: bool,
    store: ProgressStore,
    runtime: tokio::runtime::Handle,
    last_live: Instant,
    last_db: Instant,
    db_every: Duration,
    db_write_in_flight: Arc<AtomicBool>,
}

impl RunObserver for JobObserver {
    fn interrupted(&self) -> bool {
        self.interrupted
    }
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
        if !matches!(self.store, ProgressStore::None)
            && now.duration_since(self.last_db) >= self.db_every
            && !self.db_write_in_flight.swap(true, Ordering::AcqRel)
        {
            self.last_db = now;
            let (store, id, flag) = (self.store.clone(), self.id, Arc::clone(&self.db_write_in_flight));
            self.runtime.spawn(async move {
                let res = match &store {
                    ProgressStore::Sqlite(s) => s.set_progress(id, fraction).await,
                    ProgressStore::Claim(b, claim) => b.set_progress(claim, fraction).await.map(|_| ()),
                    ProgressStore::None => Ok(()),
                };
                if let Err(e) = res {
                    tracing::warn!(experiment_id = %id, error = %e, "progress write failed");
                }
                flag.store(false, Ordering::Release);
            });
        }
        Flow::Continue
    }
}
