//! One store interface over the two backends: [`Backend`] is the embedded SQLite [`Store`] or a shared
//! PostgreSQL [`PgStore`], chosen by the database URL. The conformance suite (`tests/pg_store.rs`) runs the same
//! tests against both.
//!
//! The queue calls are the PostgreSQL model: a claim takes a batch and returns [`Claim`]s (the row's id, spec and
//! attempt), the attempt fences completion, a lease bounds how long a claim lives without a heartbeat, and
//! [`Backend::rescue`] takes back the rows whose lease expired. On SQLite they delegate to [`Store`]'s own
//! methods (`claim`, `finish_succeeded_with`, `finish_failed`, `recover`), whose bodies are unchanged; there the
//! lease is the life of the one process that owns the file: a claim is held until the process stops, and rescue
//! is start-up recovery, which takes back every `running` row. The fence is checked before delegating, which is
//! race-free there because, in one process, a running row is only re-claimed after it has been put back by
//! recovery (at start-up) or by shutdown (which has stopped its worker first).

use std::time::Duration;

use uuid::Uuid;

use super::codec::EncodedTrajectory;
use super::experiments::{CancelOutcome, DeleteOutcome};
use super::models::{DeleteModel, InsertModel, ModelRow, NewModel};
use super::pg::{PgStore, is_postgres_url};
use super::studies::{CancelStudy, ChildRow, Counts, DeleteStudy, NewChild, StudyRow, StudyState};
use super::trajectories::{Columns, ResultRead, read_columns};
use super::{ExperimentRow, ListFilter, NewExperiment, Status, Store, StoreError};

type Time = chrono::DateTime<chrono::Utc>;

/// A claimed experiment: run `spec`, then complete with this claim (its `attempt` is the fencing token).
#[derive(Debug, Clone, PartialEq)]
pub struct Claim {
    pub id: Uuid,
    pub spec: String,
    /// The row's attempt count as this claim set it (1 for the first claim).
    pub attempt: i64,
}

/// What a rescue did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rescued {
    /// Rows put back in the queue.
    pub requeued: u64,
    /// Rows that had used up their attempts and are now `failed` (`interrupted: …`).
    pub failed: u64,
}

/// The store, on either backend.
#[derive(Debug, Clone)]
pub enum Backend {
    Sqlite(Store),
    Postgres(PgStore),
}

/// Methods that both stores implement with the same signature: the backend's own method, by dispatch.
macro_rules! delegate {
    ($($(#[$meta:meta])* fn $name:ident(&self $(, $arg:ident: $ty:ty)*) -> $ret:ty;)*) => {
        impl Backend {
            $(
                $(#[$meta])*
                pub async fn $name(&self $(, $arg: $ty)*) -> Result<$ret, StoreError> {
                    match self {
                        Self::Sqlite(s) => s.$name($($arg),*).await,
                        Self::Postgres(p) => p.$name($($arg),*).await,
                    }
                }
            )*
        }
    };
}

delegate! {
    /// Inserts a new `queued` experiment; [`StoreError::Duplicate`] if its idempotency key is taken. On
    /// PostgreSQL the same transaction notifies `foftsim_queued`, which wakes the listening workers.
    fn insert_experiment(&self, new: &NewExperiment) -> ExperimentRow;
    fn get_experiment(&self, id: Uuid) -> Option<ExperimentRow>;
    fn find_by_idempotency_key(&self, key: &str) -> Option<(ExperimentRow, Option<String>)>;
    /// Newest first, at most `filter.limit` rows, below the cursor `filter.before`.
    fn list_experiments(&self, filter: &ListFilter) -> Vec<ExperimentRow>;
    fn status(&self, id: Uuid) -> Option<Status>;
    /// Cancels a queued or running experiment (on PostgreSQL notifying `foftsim_cancel` with its id).
    fn cancel(&self, id: Uuid, now: Time) -> CancelOutcome;
    fn set_cancel_time(&self, id: Uuid, sim_time: f64) -> ();
    fn delete_experiment(&self, id: Uuid) -> DeleteOutcome;
    /// Inserts a study (`active`, no children yet).
    fn insert_study(&self, id: Uuid, name: Option<&str>, spec: &str, total: u64, now: Time) -> ();
    /// Inserts the children `from ..` of an active study and advances `expanded`; `false` if already done.
    fn insert_children(&self, study: Uuid, from: u64, children: &[NewChild], now: Time) -> bool;
    fn get_study(&self, id: Uuid) -> Option<StudyRow>;
    /// Newest first; `states` empty = all.
    fn list_studies(&self, states: &[StudyState], before: Option<Uuid>, limit: u32) -> Vec<StudyRow>;
    fn study_of(&self, experiment: Uuid) -> Option<Uuid>;
    fn study_counts(&self, id: Uuid) -> Counts;
    /// `active → finalizing` once every child is inserted and final; `true` for the one caller that wins.
    fn begin_finalize(&self, id: Uuid) -> bool;
    /// `finalizing → status` with the summary; `false` if it was no longer finalizing.
    fn finish_study(&self, id: Uuid, status: StudyState, summary_json: &str, now: Time) -> bool;
    /// Cancels an active or finalizing study and its open children; names the children that were running.
    fn cancel_study(&self, id: Uuid, now: Time) -> CancelStudy;
    /// Records the summary of a cancelled study.
    fn set_study_summary(&self, id: Uuid, summary_json: &str) -> ();
    /// Deletes a final study with its children and their results.
    fn delete_study(&self, id: Uuid) -> DeleteStudy;
    /// A study's children in (cell, variant, replicate) order, optionally of one cell and one variant.
    fn study_children(&self, id: Uuid, cell: Option<u64>, variant: Option<u32>) -> Vec<ChildRow>;
    /// The bucket summaries of the succeeded children of one cell and variant.
    fn study_buckets(&self, id: Uuid, cell: u64, variant: u32) -> Vec<Vec<u8>>;
    /// Marks representatives: their roles, and their trajectory when it was re-run.
    fn store_representative(&self, id: Uuid, roles: &str, trajectory: Option<&EncodedTrajectory>) -> ();
    fn experiment_spec(&self, id: Uuid) -> Option<String>;
    /// Studies that are not final.
    fn open_studies(&self) -> Vec<StudyRow>;
    /// `finalizing → active` (start-up: a finalisation a stop interrupted is redone).
    fn reopen_finalizing(&self) -> u64;
    /// Stores a model, or finds the one with the same text and name.
    fn insert_model(&self, new: &NewModel) -> InsertModel;
    fn get_model(&self, id: Uuid) -> Option<ModelRow>;
    /// Oldest first, after `after`, at most `limit` rows; without the URDF text.
    fn list_models(&self, after: Option<Uuid>, limit: u32) -> Vec<ModelRow>;
    /// Deletes a model no experiment or study refers to.
    fn delete_model(&self, id: Uuid) -> DeleteModel;
}

impl Backend {
    /// Opens the database at `url`: `postgres://…` or `postgresql://…` on PostgreSQL, `sqlite:…` on SQLite;
    /// migrated on the way.
    pub async fn connect(url: &str) -> Result<Self, StoreError> {
        if is_postgres_url(url) {
            Ok(Self::Postgres(PgStore::connect(url).await?))
        } else {
            Ok(Self::Sqlite(Store::connect(url).await?))
        }
    }

    /// Which backend, for messages: `sqlite` or `postgres`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Sqlite(_) => "sqlite",
            Self::Postgres(_) => "postgres",
        }
    }

    /// The SQLite store, `None` on PostgreSQL (the in-process queue of `src/jobs/` is SQLite's).
    pub fn sqlite(&self) -> Option<&Store> {
        match self {
            Self::Sqlite(s) => Some(s),
            Self::Postgres(_) => None,
        }
    }

    /// Allows `n` (at least 1) full-resolution trajectory reads at once; call before cloning.
    pub fn with_max_full_reads(self, n: usize) -> Self {
        match self {
            Self::Sqlite(s) => Self::Sqlite(s.with_max_full_reads(n)),
            Self::Postgres(p) => Self::Postgres(p.with_max_full_reads(n)),
        }
    }

    /// The turns of full-resolution trajectory reads.
    pub fn full_reads(&self) -> &std::sync::Arc<tokio::sync::Semaphore> {
        match self {
            Self::Sqlite(s) => s.full_reads(),
            Self::Postgres(p) => p.full_reads(),
        }
    }

    pub async fn close(&self) {
        match self {
            Self::Sqlite(s) => s.close().await,
            Self::Postgres(p) => p.close().await,
        }
    }

    /// Readiness; `Err` names the reason (see [`Store::readiness`] and [`PgStore::readiness`]).
    pub async fn readiness(&self) -> Result<(), String> {
        match self {
            Self::Sqlite(s) => s.readiness().await,
            Self::Postgres(p) => p.readiness().await,
        }
    }

    /// Claims up to `n` queued experiments for `worker` (single submissions before study children, oldest
    /// first), leased for `lease`; concurrent claimers get disjoint batches. Sorted by id.
    pub async fn claim_batch(
        &self,
        worker: &str,
        n: u32,
        lease: Duration,
        now: Time,
    ) -> Result<Vec<Claim>, StoreError> {
        match self {
            Self::Postgres(p) => p.claim_batch(worker, n, lease, now).await,
            Self::Sqlite(s) => {
                // The candidates, then `Store::claim` on each: its conditional update decides, so a row taken by
                // another claimer meanwhile is skipped; when all were, the next candidates are read.
                loop {
                    let ids: Vec<uuid::fmt::Hyphenated> = sqlx::query_scalar(
                        "SELECT id FROM experiments WHERE status = 'queued' ORDER BY study_id IS NOT NULL, id LIMIT ?",
                    )
                    .bind(i64::from(n))
                    .fetch_all(s.pool())
                    .await?;
                    if ids.is_empty() {
                        return Ok(Vec::new());
                    }
                    let mut claims = Vec::with_capacity(ids.len());
                    for id in ids.into_iter().map(uuid::fmt::Hyphenated::into_uuid) {
                        if let Some(spec) = s.claim(id, now).await? {
                            let attempt = s.get_experiment(id).await?.map_or(0, |r| r.attempts);
                            claims.push(Claim { id, spec, attempt });
                        }
                    }
                    if !claims.is_empty() {
                        return Ok(claims);
                    }
                }
            }
        }
    }

    /// The study of a study child and whether it keeps its trajectory; `None` for a single submission (or no row).
    pub async fn study_child(&self, id: Uuid) -> Result<Option<(Uuid, bool)>, StoreError> {
        match self {
            Self::Postgres(p) => Ok(sqlx::query_as::<_, (Uuid, bool)>(
                "SELECT study_id, keep_trajectory FROM experiments WHERE id = $1 AND study_id IS NOT NULL",
            )
            .bind(id)
            .fetch_optional(p.pool())
            .await?),
            Self::Sqlite(s) => {
                let row: Option<(uuid::fmt::Hyphenated, bool)> = sqlx::query_as(
                    "SELECT study_id, keep_trajectory FROM experiments WHERE id = ? AND study_id IS NOT NULL",
                )
                .bind(id.to_string())
                .fetch_optional(s.pool())
                .await?;
                Ok(row.map(|(study, keep)| (study.into_uuid(), keep)))
            }
        }
    }

    /// Extends the lease of `claim`; `false` if the claim is lost (cancelled, rescued, deleted): stop the run.
    pub async fn heartbeat(&self, claim: &Claim, worker: &str, lease: Duration) -> Result<bool, StoreError> {
        match self {
            Self::Postgres(p) => p.heartbeat(claim, worker, lease).await,
            Self::Sqlite(s) => held(s, claim).await,
        }
    }

    /// Records the progress of `claim`'s run; `false` if the claim is lost.
    pub async fn set_progress(&self, claim: &Claim, progress: f64) -> Result<bool, StoreError> {
        match self {
            Self::Postgres(p) => p.set_progress(claim, progress).await,
            Self::Sqlite(s) => {
                if !held(s, claim).await? {
                    return Ok(false);
                }
                s.set_progress(claim.id, progress).await?;
                Ok(true)
            }
        }
    }

    /// Takes back the running rows whose lease expired: queued again, or `failed` after `max_attempts` claims.
    /// On SQLite this is start-up recovery (every running row: the process that held it is gone).
    pub async fn rescue(&self, max_attempts: u32, now: Time) -> Result<Rescued, StoreError> {
        match self {
            Self::Postgres(p) => p.rescue(max_attempts, now).await,
            Self::Sqlite(s) => {
                let r = s.recover(max_attempts, now).await?;
                Ok(Rescued { requeued: r.requeued_running, failed: r.failed_interrupted })
            }
        }
    }

    /// Commits `claim`'s result with `succeeded`, only if the row is still running under that attempt (fenced);
    /// `false` and nothing written otherwise.
    pub async fn finish_succeeded(
        &self,
        claim: &Claim,
        metrics_json: &str,
        trajectory: Option<&EncodedTrajectory>,
        buckets: Option<&[u8]>,
        now: Time,
    ) -> Result<bool, StoreError> {
        match self {
            Self::Postgres(p) => p.finish_succeeded(claim, metrics_json, trajectory, buckets, now).await,
            Self::Sqlite(s) => Ok(held(s, claim).await?
                && s.finish_succeeded_with(claim.id, metrics_json, trajectory, buckets, now).await?),
        }
    }

    /// Marks `claim` `failed` with the reason, fenced like [`Backend::finish_succeeded`].
    pub async fn finish_failed(
        &self,
        claim: &Claim,
        message: &str,
        sim_time: Option<f64>,
        now: Time,
    ) -> Result<bool, StoreError> {
        match self {
            Self::Postgres(p) => p.finish_failed(claim, message, sim_time, now).await,
            Self::Sqlite(s) => Ok(held(s, claim).await? && s.finish_failed(claim.id, message, sim_time, now).await?),
        }
    }

    /// The stored trajectory of a succeeded experiment, decoded; `None` if none is stored.
    pub async fn trajectory_columns(&self, id: Uuid) -> Result<Option<Columns>, StoreError> {
        match self {
            Self::Postgres(p) => p.trajectory_columns(id).await,
            Self::Sqlite(s) => {
                let ResultRead::Found(stored, reader) = s.get_result(id).await? else { return Ok(None) };
                read_columns(id, stored, reader).await.map(Some)
            }
        }
    }
}

impl Backend {
    /// Opens the database at `url` as [`Backend::connect`] does, with trajectories in the blob store at
    /// `blob_store` when given (`--blob-store`; see [`super::blob::BlobStore::from_url`]). The blob store URL is
    /// checked first, so a bad one fails before any connection. A blob store with a SQLite database is
    /// [`BlobError::NotWithSqlite`](super::blob::BlobError::NotWithSqlite): SQLite keeps trajectories in its file.
    pub async fn open(url: &str, blob_store: Option<&str>) -> Result<Self, StoreError> {
        let blobs = blob_store.map(super::blob::BlobStore::from_url).transpose()?;
        if blobs.is_some() && !is_postgres_url(url) {
            return Err(super::blob::BlobError::NotWithSqlite.into());
        }
        Self::connect(url).await?.with_blob_store(blobs)
    }

    /// Puts trajectories in `blobs` from now on (PostgreSQL only; `None` keeps them in the database).
    pub fn with_blob_store(self, blobs: Option<super::blob::BlobStore>) -> Result<Self, StoreError> {
        match (self, blobs) {
            (Self::Sqlite(_), Some(_)) => Err(super::blob::BlobError::NotWithSqlite.into()),
            (Self::Postgres(p), blobs) => Ok(Self::Postgres(p.with_blob_store(blobs))),
            (s, None) => Ok(s),
        }
    }

    /// The blob store of trajectories, if any.
    pub fn blob_store(&self) -> Option<&super::blob::BlobStore> {
        match self {
            Self::Sqlite(_) => None,
            Self::Postgres(p) => p.blob_store(),
        }
    }

    /// The status of an experiment and, if it succeeded, its trajectory's shape and a reader of its blocks, from
    /// one snapshot (see [`Store::get_result`]; on PostgreSQL with a blob store, the blob is checked first).
    pub async fn get_result(&self, id: Uuid) -> Result<ResultRead, StoreError> {
        match self {
            Self::Sqlite(s) => s.get_result(id).await,
            Self::Postgres(p) => p.get_result(id).await,
        }
    }

    /// Deletes the trajectory blobs no row references, once older than `older_than` (a grace that must exceed a
    /// lease plus the commit's retries: see [`super::pg::DEFAULT_ORPHAN_GRACE`]). Nothing to do without a blob
    /// store (SQLite never has one).
    pub async fn sweep_orphan_blobs(&self, older_than: Duration) -> Result<super::pg::Swept, StoreError> {
        match self {
            Self::Sqlite(_) => Ok(super::pg::Swept::default()),
            Self::Postgres(p) => p.sweep_orphan_blobs(older_than).await,
        }
    }

    /// Runs [`Backend::sweep_orphan_blobs`] every `every` until `stop` is cancelled (first after one `every`),
    /// logging what it deleted and any failure. Any number of processes may sweep at once: a delete of a blob
    /// already deleted is fine. Returns at once without a blob store.
    pub async fn run_orphan_sweeps(self, every: Duration, grace: Duration, stop: tokio_util::sync::CancellationToken) {
        if self.blob_store().is_none() {
            return;
        }
        loop {
            tokio::select! {
                () = stop.cancelled() => return,
                () = tokio::time::sleep(every) => {}
            }
            match self.sweep_orphan_blobs(grace).await {
                Ok(swept) if swept.deleted > 0 => {
                    tracing::info!(deleted = swept.deleted, old = swept.old, "deleted orphaned trajectory blobs");
                }
                Ok(_) => {}
                Err(e) => tracing::warn!(error = %e, "the sweep of orphaned trajectory blobs failed"),
            }
        }
    }
}

/// Whether `claim` still holds its SQLite row: `running` under the claim's attempt.
async fn held(s: &Store, claim: &Claim) -> Result<bool, StoreError> {
    Ok(s.get_experiment(claim.id).await?.is_some_and(|r| r.status == Status::Running && r.attempts == claim.attempt))
}
