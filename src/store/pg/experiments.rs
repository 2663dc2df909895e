//! The `experiments` table on PostgreSQL: submission, reads, the queue (batched claims, leases, heartbeats,
//! rescue), fenced completion, cancel and delete. Every status change is a conditional update, as on SQLite.

use std::time::Duration;

use uuid::Uuid;

use super::{PgStore, trajectories};
use crate::store::backend::{Claim, Rescued};
use crate::store::codec::EncodedTrajectory;
use crate::store::experiments::{CancelOutcome, DeleteOutcome};
use crate::store::{ExperimentRow, ListFilter, NewExperiment, Status, StoreError};

type Time = chrono::DateTime<chrono::Utc>;

/// An `experiments` row as PostgreSQL types it (UUID, INTEGER, TIMESTAMPTZ).
#[derive(sqlx::FromRow)]
struct PgRow {
    id: Uuid,
    name: Option<String>,
    controller: String,
    status: Status,
    progress: f64,
    spec: String,
    metrics: Option<String>,
    error_message: Option<String>,
    error_sim_time: Option<f64>,
    attempts: i32,
    created_at: Time,
    started_at: Option<Time>,
    finished_at: Option<Time>,
}

impl From<PgRow> for ExperimentRow {
    fn from(r: PgRow) -> Self {
        Self {
            id: r.id,
            name: r.name,
            controller: r.controller,
            status: r.status,
            progress: r.progress,
            spec: r.spec,
            metrics: r.metrics,
            error_message: r.error_message,
            error_sim_time: r.error_sim_time,
            attempts: i64::from(r.attempts),
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
        }
    }
}

const COLUMNS: &str = "id, name, controller, status, progress, spec, metrics, error_message, error_sim_time, \
                       attempts, created_at, started_at, finished_at";

/// A lease length as seconds for `make_interval`.
fn secs(lease: Duration) -> f64 {
    lease.as_secs_f64()
}

fn is_unique_violation(err: &sqlx::Error) -> bool {
    matches!(err, sqlx::Error::Database(db) if db.is_unique_violation())
}

fn attempt_i32(attempt: i64) -> i32 {
    i32::try_from(attempt).unwrap_or(i32::MAX)
}

impl PgStore {
    /// Inserts a new `queued` experiment and commits it. [`StoreError::Duplicate`] if its idempotency key is taken.
    pub async fn insert_experiment(&self, new: &NewExperiment) -> Result<ExperimentRow, StoreError> {
        let sql = format!(
            "INSERT INTO experiments (id, name, controller, status, progress, spec, idempotency_key, request_hash, \
             attempts, created_at) VALUES ($1, $2, $3, 'queued', 0, $4, $5, $6, 0, $7) RETURNING {COLUMNS}"
        );
        let mut tx = self.begin().await?;
        let res = sqlx::query_as::<_, PgRow>(sqlx::AssertSqlSafe(sql))
            .bind(new.id)
            .bind(&new.name)
            .bind(&new.controller)
            .bind(&new.spec)
            .bind(&new.idempotency_key)
            .bind(&new.request_hash)
            .bind(new.created_at)
            .fetch_one(&mut *tx)
            .await;
        let row = match res {
            Ok(row) => row,
            Err(e) if is_unique_violation(&e) => return Err(StoreError::Duplicate),
            Err(e) => return Err(e.into()),
        };
        // Wakes the listening workers (helper `pgworker`'s src/store/pg/notify.rs) once the row is committed.
        sqlx::query("SELECT pg_notify('foftsim_queued', '')").execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(row.into())
    }

    /// One experiment by id.
    pub async fn get_experiment(&self, id: Uuid) -> Result<Option<ExperimentRow>, StoreError> {
        let sql = format!("SELECT {COLUMNS} FROM experiments WHERE id = $1");
        let row: Option<PgRow> = sqlx::query_as(sqlx::AssertSqlSafe(sql)).bind(id).fetch_optional(&self.pool).await?;
        Ok(row.map(Into::into))
    }

    /// The experiment submitted with this idempotency key, with the hash of its request.
    pub async fn find_by_idempotency_key(
        &self,
        key: &str,
    ) -> Result<Option<(ExperimentRow, Option<String>)>, StoreError> {
        #[derive(sqlx::FromRow)]
        struct WithHash {
            #[sqlx(flatten)]
            row: PgRow,
            request_hash: Option<String>,
        }
        let sql = format!("SELECT {COLUMNS}, request_hash FROM experiments WHERE idempotency_key = $1");
        let found: Option<WithHash> =
            sqlx::query_as(sqlx::AssertSqlSafe(sql)).bind(key).fetch_optional(&self.pool).await?;
        Ok(found.map(|f| (f.row.into(), f.request_hash)))
    }

    /// Newest first, at most `filter.limit` rows, below the cursor `filter.before`.
    pub async fn list_experiments(&self, filter: &ListFilter) -> Result<Vec<ExperimentRow>, StoreError> {
        let sql = format!(
            "SELECT {COLUMNS} FROM experiments \
             WHERE ($1::text IS NULL OR status = $1) AND ($2::text IS NULL OR controller = $2) \
             AND ($3::uuid IS NULL OR study_id = $3) AND ($4::uuid IS NULL OR id < $4) \
             ORDER BY id DESC LIMIT $5"
        );
        let rows: Vec<PgRow> = sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(filter.status)
            .bind(&filter.controller)
            .bind(filter.study)
            .bind(filter.before)
            .bind(i64::from(filter.limit))
            .fetch_all(&self.pool)
            .await?;
        Ok(rows.into_iter().map(Into::into).collect())
    }

    /// The status of an experiment, `None` if there is no such row.
    pub async fn status(&self, id: Uuid) -> Result<Option<Status>, StoreError> {
        Ok(sqlx::query_scalar("SELECT status FROM experiments WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?)
    }

    /// Claims up to `n` queued experiments for `worker`, single submissions before study children, oldest first:
    /// each becomes `running`, its attempt is counted, and it is leased to `worker` until `lease` from now (the
    /// database's clock). Rows another claimer has locked are skipped, not waited for, so concurrent claimers get
    /// disjoint batches. Committed before it returns; sorted by id.
    pub async fn claim_batch(
        &self,
        worker: &str,
        n: u32,
        lease: Duration,
        now: Time,
    ) -> Result<Vec<Claim>, StoreError> {
        #[derive(sqlx::FromRow)]
        struct Claimed {
            id: Uuid,
            spec: String,
            attempts: i32,
        }
        let mut tx = self.begin().await?;
        let mut claimed: Vec<Claimed> = sqlx::query_as(
            "WITH next AS (SELECT id FROM experiments WHERE status = 'queued' \
                           ORDER BY (study_id IS NOT NULL), id LIMIT $1 FOR UPDATE SKIP LOCKED) \
             UPDATE experiments e SET status = 'running', progress = 0, started_at = $2, attempts = e.attempts + 1, \
                    worker = $3, lease_expires_at = now() + make_interval(secs => $4) \
             FROM next WHERE e.id = next.id RETURNING e.id, e.spec, e.attempts",
        )
        .bind(i64::from(n))
        .bind(now)
        .bind(worker)
        .bind(secs(lease))
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        claimed.sort_by_key(|c| c.id);
        Ok(claimed.into_iter().map(|c| Claim { id: c.id, spec: c.spec, attempt: i64::from(c.attempts) }).collect())
    }

    /// Extends the lease of `claim` held by `worker` to `lease` from now. `false` if the claim is lost (the row was
    /// cancelled, rescued, re-claimed or deleted): the worker should stop, since its result would not be stored.
    pub async fn heartbeat(&self, claim: &Claim, worker: &str, lease: Duration) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE experiments SET lease_expires_at = now() + make_interval(secs => $1) \
             WHERE id = $2 AND status = 'running' AND attempts = $3 AND worker = $4",
        )
        .bind(secs(lease))
        .bind(claim.id)
        .bind(attempt_i32(claim.attempt))
        .bind(worker)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(done == 1)
    }

    /// Rescues every running experiment whose lease has expired: back to `queued`, or `failed` (`interrupted: …`)
    /// once it has been claimed `max_attempts` times. One statement (so a rescuer that stalls holds no lock between
    /// round trips), safe to run from any number of processes at once: rows another transaction has locked (a
    /// commit or a cancel in progress, or a rescuer's) are skipped, not waited for, and left to the next rescue if
    /// still expired then, so a process stalled inside a transaction never blocks the rescue of everyone else's.
    pub async fn rescue(&self, max_attempts: u32, now: Time) -> Result<Rescued, StoreError> {
        let (failed, requeued): (i64, i64) = sqlx::query_as(
            "WITH expired AS (SELECT id FROM experiments WHERE status = 'running' AND lease_expires_at < now() \
                              FOR UPDATE SKIP LOCKED), \
             failed AS (UPDATE experiments e SET status = 'failed', finished_at = $1, error_sim_time = NULL, \
                        lease_expires_at = NULL, \
                        error_message = 'interrupted: the lease of worker ' || COALESCE(e.worker, '?') || \
                        ' expired while this experiment was running, ' || e.attempts || ' times' \
                        FROM expired x WHERE e.id = x.id AND e.status = 'running' \
                        AND e.lease_expires_at < now() AND e.attempts >= $2 RETURNING 1), \
             requeued AS (UPDATE experiments e SET status = 'queued', progress = 0, started_at = NULL, worker = NULL, \
                          lease_expires_at = NULL \
                          FROM expired x WHERE e.id = x.id AND e.status = 'running' \
                          AND e.lease_expires_at < now() AND e.attempts < $2 RETURNING 1) \
             SELECT (SELECT count(*) FROM failed), (SELECT count(*) FROM requeued)",
        )
        .bind(now)
        .bind(i64::from(max_attempts))
        .fetch_one(&self.pool)
        .await?;
        let n = |v: i64| u64::try_from(v).unwrap_or(0);
        Ok(Rescued { requeued: n(requeued), failed: n(failed) })
    }

    /// Records the progress of a running experiment under `claim`.
    pub async fn set_progress(&self, claim: &Claim, progress: f64) -> Result<bool, StoreError> {
        let done =
            sqlx::query("UPDATE experiments SET progress = $1 WHERE id = $2 AND status = 'running' AND attempts = $3")
                .bind(progress.clamp(0.0, 1.0))
                .bind(claim.id)
                .bind(attempt_i32(claim.attempt))
                .execute(&self.pool)
                .await?
                .rows_affected();
        Ok(done == 1)
    }

    /// Stores the result of `claim` and marks it `succeeded`, in one transaction, only if the row is still
    /// `running` under the claim's attempt (fenced): `false`, and nothing written, otherwise. With a blob store,
    /// the trajectory's blob is written first and the commit records its key, size and hash; a refused commit
    /// deletes that blob again (see [`super::trajectories`]).
    pub async fn finish_succeeded(
        &self,
        claim: &Claim,
        metrics_json: &str,
        trajectory: Option<&EncodedTrajectory>,
        buckets: Option<&[u8]>,
        now: Time,
    ) -> Result<bool, StoreError> {
        let blob = match trajectory {
            Some(t) => self.put_blob(claim, t).await?,
            None => None,
        };
        let committed = self.commit_succeeded(claim, metrics_json, trajectory, blob.as_ref(), buckets, now).await;
        if let (Some(blob), Ok(false)) = (&blob, &committed) {
            self.discard_blob(blob).await;
        }
        committed
    }

    /// The fenced commit of [`PgStore::finish_succeeded`]: one statement (the row's update, and only if it
    /// matched, the trajectory's row and blocks), so it is one round trip and a worker that stalls (a pause, a
    /// partition) is never caught inside a transaction holding the row's lock, which would block the rescue of
    /// its lease and every commit or cancel of that row until its connection died.
    async fn commit_succeeded(
        &self,
        claim: &Claim,
        metrics_json: &str,
        trajectory: Option<&EncodedTrajectory>,
        blob: Option<&trajectories::BlobRef>,
        buckets: Option<&[u8]>,
        now: Time,
    ) -> Result<bool, StoreError> {
        let shape = trajectory.map(|t| trajectories::Shape::of(t, blob)).transpose()?;
        let no_chunks = trajectories::Chunks::default();
        let chunks = shape.as_ref().map_or(&no_chunks, |s| &s.chunks);
        let done: i64 = sqlx::query_scalar(
            "WITH done AS (UPDATE experiments SET status = 'succeeded', progress = 1, metrics = $1, finished_at = $2, \
                           error_message = NULL, error_sim_time = NULL, buckets = $3, lease_expires_at = NULL \
                           WHERE id = $4 AND status = 'running' AND attempts = $5 RETURNING id), \
             shape AS (INSERT INTO trajectories (experiment_id, encoding, row_count, column_names, raw_bytes, data, \
                       chunk_rows, blob_key, blob_size, blob_sha256, blob_chunk_sizes) \
                       SELECT id, $6::text, $7::bigint, $8::text, $9::bigint, $10::bytea, $11::bigint, $12::text, \
                       $13::bigint, $14::bytea, $15::bigint[] FROM done WHERE $16::boolean), \
             blocks AS (INSERT INTO trajectory_chunks (experiment_id, col, chunk, data) \
                        SELECT done.id, c.col, c.chunk, c.data FROM done, \
                        UNNEST($17::integer[], $18::integer[], $19::bytea[]) AS c(col, chunk, data)) \
             SELECT count(*) FROM done",
        )
        .bind(metrics_json)
        .bind(now)
        .bind(buckets)
        .bind(claim.id)
        .bind(attempt_i32(claim.attempt))
        .bind(shape.as_ref().map(|s| s.encoding))
        .bind(shape.as_ref().map(|s| s.row_count))
        .bind(shape.as_ref().map(|s| s.column_names.as_str()))
        .bind(shape.as_ref().map(|s| s.raw_bytes))
        .bind(shape.as_ref().map(|s| s.data))
        .bind(shape.as_ref().and_then(|s| s.chunk_rows))
        .bind(blob.map(|b| b.key.as_str()))
        .bind(blob.map(|b| b.size))
        .bind(blob.map(|b| b.sha256.as_slice()))
        .bind(blob.map(|b| b.chunk_sizes.as_slice()))
        .bind(shape.is_some())
        .bind(&chunks.cols)
        .bind(&chunks.chunks)
        .bind(chunks.data)
        .fetch_one(&self.pool)
        .await?;
        Ok(done == 1)
    }

    /// Marks `claim` `failed`, fenced like [`PgStore::finish_succeeded`].
    pub async fn finish_failed(
        &self,
        claim: &Claim,
        message: &str,
        sim_time: Option<f64>,
        now: Time,
    ) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE experiments SET status = 'failed', error_message = $1, error_sim_time = $2, finished_at = $3, \
             lease_expires_at = NULL WHERE id = $4 AND status = 'running' AND attempts = $5",
        )
        .bind(message)
        .bind(sim_time.filter(|t| t.is_finite()))
        .bind(now)
        .bind(claim.id)
        .bind(attempt_i32(claim.attempt))
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(done == 1)
    }

    /// Cancels a queued or running experiment (the row is locked while its status is read, so a finishing
    /// worker and the cancel cannot both win).
    pub async fn cancel(&self, id: Uuid, now: Time) -> Result<CancelOutcome, StoreError> {
        let mut tx = self.begin().await?;
        let status: Option<Status> = sqlx::query_scalar("SELECT status FROM experiments WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(CancelOutcome::NotFound);
        };
        if status.is_final() {
            tx.rollback().await?;
            return Ok(CancelOutcome::AlreadyFinal(status));
        }
        sqlx::query(
            "UPDATE experiments SET status = 'cancelled', error_message = 'cancelled by request', \
             finished_at = $1, lease_expires_at = NULL WHERE id = $2",
        )
        .bind(now)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        // The worker holding a running row hears it at commit and stops the run.
        sqlx::query("SELECT pg_notify('foftsim_cancel', $1)").bind(id.to_string()).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(CancelOutcome::Cancelled { was: status })
    }

    /// Records the simulated time at which a cancelled run actually stopped.
    pub async fn set_cancel_time(&self, id: Uuid, sim_time: f64) -> Result<(), StoreError> {
        sqlx::query("UPDATE experiments SET error_sim_time = $1 WHERE id = $2 AND status = 'cancelled'")
            .bind(Some(sim_time).filter(|t| t.is_finite()))
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Deletes a finished experiment and its trajectory (by the foreign keys' cascade).
    pub async fn delete_experiment(&self, id: Uuid) -> Result<DeleteOutcome, StoreError> {
        let mut tx = self.begin().await?;
        let status: Option<Status> = sqlx::query_scalar("SELECT status FROM experiments WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(DeleteOutcome::NotFound);
        };
        if !status.is_final() {
            tx.rollback().await?;
            return Ok(DeleteOutcome::NotFinal(status));
        }
        let blobs = trajectories::blob_keys_of_experiment(&mut tx, id).await?;
        sqlx::query("DELETE FROM experiments WHERE id = $1").bind(id).execute(&mut *tx).await?;
        tx.commit().await?;
        self.delete_blobs(&blobs).await;
        Ok(DeleteOutcome::Deleted)
    }
}

/// A claim as a worker process takes it ([`PgStore::claim_runs`]): the [`Claim`] and what a study child needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimedRun {
    pub claim: Claim,
    /// The study of a study child.
    pub study: Option<Uuid>,
    /// Whether the result keeps its trajectory (study children may not).
    pub keep_trajectory: bool,
}

/// `(ids, attempts)` of `claims` as the arrays that `UNNEST` takes.
fn claim_arrays<'a>(claims: impl IntoIterator<Item = &'a Claim>) -> (Vec<Uuid>, Vec<i32>) {
    claims.into_iter().map(|c| (c.id, attempt_i32(c.attempt))).unzip()
}

impl PgStore {
    /// [`PgStore::claim_batch`] with each row's study and whether it keeps its trajectory: one statement, one
    /// round trip.
    pub async fn claim_runs(
        &self,
        worker: &str,
        n: u32,
        lease: Duration,
        now: Time,
    ) -> Result<Vec<ClaimedRun>, StoreError> {
        #[derive(sqlx::FromRow)]
        struct Claimed {
            id: Uuid,
            spec: String,
            attempts: i32,
            study_id: Option<Uuid>,
            keep_trajectory: bool,
        }
        // A single statement is its own transaction: no BEGIN/COMMIT round trips.
        let mut claimed: Vec<Claimed> = sqlx::query_as(
            "WITH next AS (SELECT id FROM experiments WHERE status = 'queued' \
                           ORDER BY (study_id IS NOT NULL), id LIMIT $1 FOR UPDATE SKIP LOCKED) \
             UPDATE experiments e SET status = 'running', progress = 0, started_at = $2, attempts = e.attempts + 1, \
                    worker = $3, lease_expires_at = now() + make_interval(secs => $4) \
             FROM next WHERE e.id = next.id RETURNING e.id, e.spec, e.attempts, e.study_id, e.keep_trajectory",
        )
        .bind(i64::from(n))
        .bind(now)
        .bind(worker)
        .bind(secs(lease))
        .fetch_all(&self.pool)
        .await?;
        claimed.sort_by_key(|c| c.id);
        Ok(claimed
            .into_iter()
            .map(|c| ClaimedRun {
                claim: Claim { id: c.id, spec: c.spec, attempt: i64::from(c.attempts) },
                study: c.study_id,
                keep_trajectory: c.keep_trajectory,
            })
            .collect())
    }

    /// [`PgStore::heartbeat`] of many claims in one statement: extends the lease of each that `worker` still
    /// holds and returns their ids; a claim missing from the answer is lost (cancelled, rescued, re-claimed or
    /// deleted).
    pub async fn heartbeat_many(
        &self,
        claims: &[Claim],
        worker: &str,
        lease: Duration,
    ) -> Result<Vec<Uuid>, StoreError> {
        if claims.is_empty() {
            return Ok(Vec::new());
        }
        let (ids, attempts) = claim_arrays(claims);
        Ok(sqlx::query_scalar(
            "UPDATE experiments e SET lease_expires_at = now() + make_interval(secs => $1) \
             FROM UNNEST($2::uuid[], $3::integer[]) AS c(id, attempt) \
             WHERE e.id = c.id AND e.status = 'running' AND e.attempts = c.attempt AND e.worker = $4 \
             RETURNING e.id",
        )
        .bind(secs(lease))
        .bind(&ids)
        .bind(&attempts)
        .bind(worker)
        .fetch_all(&self.pool)
        .await?)
    }

    /// The ids of `claims` that are still `running` under their attempt (a read: no lease is extended). A
    /// worker polls it so that a cancel written by any process stops the run even without a notification.
    pub async fn held(&self, claims: &[Claim]) -> Result<Vec<Uuid>, StoreError> {
        if claims.is_empty() {
            return Ok(Vec::new());
        }
        let (ids, attempts) = claim_arrays(claims);
        Ok(sqlx::query_scalar(
            "SELECT e.id FROM experiments e JOIN UNNEST($1::uuid[], $2::integer[]) AS c(id, attempt) \
             ON e.id = c.id WHERE e.status = 'running' AND e.attempts = c.attempt",
        )
        .bind(&ids)
        .bind(&attempts)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Puts claims of `worker` back in the queue (fenced: only rows still `running` under the claim's attempt and
    /// held by `worker`). `uncount`: the runs never started (claimed ahead and not run), so their attempt is
    /// given back; otherwise (a run stopped by shutdown) the attempt stays counted. Returns how many went back.
    ///
    /// Giving the attempt back is safe for the fence: the releasing worker drops the claim and never commits it,
    /// and the next claim of the row counts the same attempt number again for a run that is its own.
    pub async fn release(&self, claims: &[Claim], worker: &str, uncount: bool) -> Result<u64, StoreError> {
        if claims.is_empty() {
            return Ok(0);
        }
        let (ids, attempts) = claim_arrays(claims);
        Ok(sqlx::query(
            "UPDATE experiments e SET status = 'queued', progress = 0, started_at = NULL, worker = NULL, \
             lease_expires_at = NULL, attempts = e.attempts - CASE WHEN $3 THEN 1 ELSE 0 END \
             FROM UNNEST($1::uuid[], $2::integer[]) AS c(id, attempt) \
             WHERE e.id = c.id AND e.status = 'running' AND e.attempts = c.attempt AND e.worker = $4",
        )
        .bind(&ids)
        .bind(&attempts)
        .bind(uncount)
        .bind(worker)
        .execute(&self.pool)
        .await?
        .rows_affected())
    }
}
