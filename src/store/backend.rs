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
use super::pg::{PgStore, is_postgres_url};
use super::studies::{CancelStudy, Counts, DeleteStudy, NewChild, StudyRow};
use super::trajectories::{Columns, ResultRead};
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

    pub async fn close(&self) {
        match self {
            Self::Sqlite(s) => s.close().await,
            Self::Postgres(p) => p.close().await,
        }
    }

    pub async fn readiness(&self) -> Result<(), String> {
        match self {
            Self::Sqlite(s) => s.readiness().await,
            Self::Postgres(p) => p.readiness().await,
        }
    }

    /// Inserts a new `queued` experiment; [`StoreError::Duplicate`] if its idempotency key is taken.
    pub async fn insert_experiment(&self, new: &NewExperiment) -> Result<ExperimentRow, StoreError> {
        match self {
            Self::Sqlite(s) => s.insert_experiment(new).await,
            Self::Postgres(p) => p.insert_experiment(new).await,
        }
    }

    pub async fn get_experiment(&self, id: Uuid) -> Result<Option<ExperimentRow>, StoreError> {
        match self {
            Self::Sqlite(s) => s.get_experiment(id).await,
            Self::Postgres(p) => p.get_experiment(id).await,
        }
    }

    pub async fn find_by_idempotency_key(
        &self,
        key: &str,
    ) -> Result<Option<(ExperimentRow, Option<String>)>, StoreError> {
        match self {
            Self::Sqlite(s) => s.find_by_idempotency_key(key).await,
            Self::Postgres(p) => p.find_by_idempotency_key(key).await,
        }
    }

    /// Newest first, at most `filter.limit` rows, below the cursor `filter.before`.
    pub async fn list_experiments(&self, filter: &ListFilter) -> Result<Vec<ExperimentRow>, StoreError> {
        match self {
            Self::Sqlite(s) => s.list_experiments(filter).await,
            Self::Postgres(p) => p.list_experiments(filter).await,
        }
    }

    pub async fn status(&self, id: Uuid) -> Result<Option<Status>, StoreError> {
        match self {
            Self::Sqlite(s) => s.status(id).await,
            Self::Postgres(p) => p.status(id).await,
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

    pub async fn cancel(&self, id: Uuid, now: Time) -> Result<CancelOutcome, StoreError> {
        match self {
            Self::Sqlite(s) => s.cancel(id, now).await,
            Self::Postgres(p) => p.cancel(id, now).await,
        }
    }

    pub async fn set_cancel_time(&self, id: Uuid, sim_time: f64) -> Result<(), StoreError> {
        match self {
            Self::Sqlite(s) => s.set_cancel_time(id, sim_time).await,
            Self::Postgres(p) => p.set_cancel_time(id, sim_time).await,
        }
    }

    pub async fn delete_experiment(&self, id: Uuid) -> Result<DeleteOutcome, StoreError> {
        match self {
            Self::Sqlite(s) => s.delete_experiment(id).await,
            Self::Postgres(p) => p.delete_experiment(id).await,
        }
    }

    /// The stored trajectory of a succeeded experiment, decoded; `None` if none is stored.
    pub async fn trajectory_columns(&self, id: Uuid) -> Result<Option<Columns>, StoreError> {
        match self {
            Self::Postgres(p) => p.trajectory_columns(id).await,
            Self::Sqlite(s) => {
                let ResultRead::Found(stored, mut reader) = s.get_result(id).await? else { return Ok(None) };
                let Some(block_rows) = stored.block_rows() else { return stored.decode().map(Some) };
                let rows = stored.row_count;
                let mut columns: Columns = Vec::with_capacity(stored.column_names.len());
                for (col, name) in stored.column_names.iter().enumerate() {
                    let mut values = Vec::with_capacity(rows);
                    for chunk in 0..super::codec::chunk_count(rows, block_rows) {
                        let n = block_rows.min(rows - chunk * block_rows);
                        let block = reader.block(col, chunk, n).await?.ok_or_else(|| {
                            StoreError::Corrupt(format!("trajectory of {id}: block {chunk} of column {col} missing"))
                        })?;
                        values.extend(block);
                    }
                    columns.push((name.clone(), values));
                }
                Ok(Some(columns))
            }
        }
    }

    /// Inserts a study (`active`, no children yet).
    pub async fn insert_study(
        &self,
        id: Uuid,
        name: Option<&str>,
        spec: &str,
        total: u64,
        now: Time,
    ) -> Result<(), StoreError> {
        match self {
            Self::Sqlite(s) => s.insert_study(id, name, spec, total, now).await,
            Self::Postgres(p) => p.insert_study(id, name, spec, total, now).await,
        }
    }

    /// Inserts the children `from ..` of an active study and advances `expanded`; `false` if already done.
    pub async fn insert_children(
        &self,
        study: Uuid,
        from: u64,
        children: &[NewChild],
        now: Time,
    ) -> Result<bool, StoreError> {
        match self {
            Self::Sqlite(s) => s.insert_children(study, from, children, now).await,
            Self::Postgres(p) => p.insert_children(study, from, children, now).await,
        }
    }

    pub async fn get_study(&self, id: Uuid) -> Result<Option<StudyRow>, StoreError> {
        match self {
            Self::Sqlite(s) => s.get_study(id).await,
            Self::Postgres(p) => p.get_study(id).await,
        }
    }

    pub async fn study_of(&self, experiment: Uuid) -> Result<Option<Uuid>, StoreError> {
        match self {
            Self::Sqlite(s) => s.study_of(experiment).await,
            Self::Postgres(p) => p.study_of(experiment).await,
        }
    }

    pub async fn study_counts(&self, id: Uuid) -> Result<Counts, StoreError> {
        match self {
            Self::Sqlite(s) => s.study_counts(id).await,
            Self::Postgres(p) => p.study_counts(id).await,
        }
    }

    /// Cancels an active or finalizing study and its open children; names the children that were running.
    pub async fn cancel_study(&self, id: Uuid, now: Time) -> Result<CancelStudy, StoreError> {
        match self {
            Self::Sqlite(s) => s.cancel_study(id, now).await,
            Self::Postgres(p) => p.cancel_study(id, now).await,
        }
    }

    /// Deletes a final study with its children and their results.
    pub async fn delete_study(&self, id: Uuid) -> Result<DeleteStudy, StoreError> {
        match self {
            Self::Sqlite(s) => s.delete_study(id).await,
            Self::Postgres(p) => p.delete_study(id).await,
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
