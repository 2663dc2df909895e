//! The `experiments` table: one row per submitted experiment, from `queued` to a final status.
//!
//! Status changes are conditional updates (`… WHERE status = 'running'`), so that a cancel and a worker that
//! finishes at the same moment cannot both win: whichever commits first decides, and the other sees zero rows.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;
use uuid::fmt::Hyphenated;

use super::codec::EncodedTrajectory;
use super::{Store, StoreError, fmt_time};

// One spelling, snake_case, derived for every form: the JSON (serde), the text of messages and the database column
// (strum; the column is checked by the table's `CHECK` constraint). The doc comment is the schema's description.
/// Where an experiment is in its life.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    Serialize,
    Deserialize,
    ToSchema,
    strum::Display,
    strum::IntoStaticStr,
    strum::EnumString,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum Status {
    /// Accepted and waiting for a worker.
    Queued,
    /// A worker is simulating it.
    Running,
    /// Finished; metrics and trajectory are available.
    Succeeded,
    /// Finished without a result; `error` says why and at which simulated time.
    Failed,
    /// Stopped by a cancel request.
    Cancelled,
}

// The column is the strum text (see `text_column!`).
super::text_column!(Status);

impl Status {
    /// Whether the experiment will not change any more.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Cancelled)
    }
}

/// One row of `experiments`, as read. Ids are stored as hyphenated text and timestamps as RFC 3339 text, which
/// sqlx decodes into `Uuid` (through `Hyphenated`) and `DateTime<Utc>`.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ExperimentRow {
    #[sqlx(try_from = "Hyphenated")]
    pub id: Uuid,
    pub name: Option<String>,
    pub controller: String,
    pub status: Status,
    pub progress: f64,
    /// The normalised spec as JSON text.
    pub spec: String,
    /// Metrics as JSON text, once succeeded.
    pub metrics: Option<String>,
    pub error_message: Option<String>,
    pub error_sim_time: Option<f64>,
    pub attempts: i64,
    pub created_at: chrono::DateTime<chrono::Utc>,
    pub started_at: Option<chrono::DateTime<chrono::Utc>>,
    pub finished_at: Option<chrono::DateTime<chrono::Utc>>,
}

/// What a submission inserts.
#[derive(Debug, Clone)]
pub struct NewExperiment {
    pub id: Uuid,
    pub name: Option<String>,
    pub controller: String,
    pub spec: String,
    pub idempotency_key: Option<String>,
    pub request_hash: Option<String>,
    pub created_at: chrono::DateTime<chrono::Utc>,
}

/// Filters of the list.
#[derive(Debug, Clone, Default)]
pub struct ListFilter {
    pub status: Option<Status>,
    pub controller: Option<String>,
    /// Only the children of this study.
    pub study: Option<Uuid>,
    /// Only ids below this one (the cursor of the previous page).
    pub before: Option<Uuid>,
    pub limit: u32,
}

/// The outcome of a cancel request.
#[derive(Debug, Clone, PartialEq)]
pub enum CancelOutcome {
    /// The experiment was queued or running and now is cancelled; carries its status before.
    Cancelled {
        was: Status,
    },
    /// It had already finished with this status.
    AlreadyFinal(Status),
    NotFound,
}

/// The outcome of a delete request.
#[derive(Debug, Clone, PartialEq)]
pub enum DeleteOutcome {
    Deleted,
    /// It is still queued or running.
    NotFinal(Status),
    NotFound,
}

/// What start-up recovery did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recovery {
    /// Experiments to run, oldest first: those `queued`, and those found `running` (interrupted) and put back.
    /// Study children are not listed: workers take them from the database ([`Store::claim_next_child`]).
    pub queued: Vec<Uuid>,
    /// How many of them had been found `running`.
    pub requeued_running: u64,
    /// Experiments found `running` that had used up their attempts and are now `failed` (`interrupted`).
    pub failed_interrupted: u64,
}

const COLUMNS: &str = "id, name, controller, status, progress, spec, metrics, error_message, error_sim_time, \
                       attempts, created_at, started_at, finished_at";

/// A row read together with the hash of the request that created it (idempotent replays compare it).
#[derive(sqlx::FromRow)]
struct RowWithHash {
    #[sqlx(flatten)]
    row: ExperimentRow,
    request_hash: Option<String>,
}

fn is_unique_violation(err: &sqlx::Error) -> bool {
    matches!(err, sqlx::Error::Database(db) if db.is_unique_violation())
}

impl Store {
    /// Inserts a new `queued` experiment and commits it: `Ok` means the row is durable. [`StoreError::Duplicate`]
    /// if its idempotency key is taken; on any error nothing is stored.
    pub async fn insert_experiment(&self, new: &NewExperiment) -> Result<ExperimentRow, StoreError> {
        let sql = format!(
            "INSERT INTO experiments (id, name, controller, status, progress, spec, idempotency_key, request_hash, \
             attempts, created_at) VALUES (?, ?, ?, 'queued', 0, ?, ?, ?, 0, ?) RETURNING {COLUMNS}"
        );
        let mut tx = self.begin_write().await?;
        let res = sqlx::query_as::<_, ExperimentRow>(sqlx::AssertSqlSafe(sql))
            .bind(new.id.to_string())
            .bind(&new.name)
            .bind(&new.controller)
            .bind(&new.spec)
            .bind(&new.idempotency_key)
            .bind(&new.request_hash)
            .bind(fmt_time(new.created_at))
            .fetch_one(&mut *tx)
            .await;
        let row = match res {
            Ok(row) => row,
            Err(e) if is_unique_violation(&e) => return Err(StoreError::Duplicate),
            Err(e) => return Err(e.into()),
        };
        tx.commit().await?;
        Ok(row)
    }

    /// One experiment by id.
    pub async fn get_experiment(&self, id: Uuid) -> Result<Option<ExperimentRow>, StoreError> {
        let sql = format!("SELECT {COLUMNS} FROM experiments WHERE id = ?");
        sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// The experiment submitted with this idempotency key, with the hash of its request.
    pub async fn find_by_idempotency_key(
        &self,
        key: &str,
    ) -> Result<Option<(ExperimentRow, Option<String>)>, StoreError> {
        let sql = format!("SELECT {COLUMNS}, request_hash FROM experiments WHERE idempotency_key = ?");
        let found: Option<RowWithHash> = sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(key)
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))?;
        Ok(found.map(|f| (f.row, f.request_hash)))
    }

    /// Newest first, at most `filter.limit` rows.
    pub async fn list_experiments(&self, filter: &ListFilter) -> Result<Vec<ExperimentRow>, StoreError> {
        let sql = format!(
            "SELECT {COLUMNS} FROM experiments \
             WHERE (? IS NULL OR status = ?) AND (? IS NULL OR controller = ?) AND (? IS NULL OR study_id = ?) \
             AND (? IS NULL OR id < ?) \
             ORDER BY id DESC LIMIT ?"
        );
        let before = filter.before.map(|u| u.to_string());
        let study = filter.study.map(|u| u.to_string());
        sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(filter.status)
            .bind(filter.status)
            .bind(&filter.controller)
            .bind(&filter.controller)
            .bind(&study)
            .bind(&study)
            .bind(&before)
            .bind(&before)
            .bind(i64::from(filter.limit))
            .fetch_all(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// Moves a `queued` experiment to `running` and returns its spec, or `None` if it is no longer queued
    /// (cancelled or deleted meanwhile). Committed before it returns: `Some` means the row is `running` on disk.
    pub async fn claim(&self, id: Uuid, now: chrono::DateTime<chrono::Utc>) -> Result<Option<String>, StoreError> {
        let mut tx = self.begin_write().await?;
        let spec: Option<String> = sqlx::query_scalar(
            "UPDATE experiments SET status = 'running', progress = 0, started_at = ?, attempts = attempts + 1 \
             WHERE id = ? AND status = 'queued' RETURNING spec",
        )
        .bind(fmt_time(now))
        .bind(id.to_string())
        .fetch_optional(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(spec)
    }

    /// The status of an experiment, `None` if there is no such row.
    pub async fn status(&self, id: Uuid) -> Result<Option<Status>, StoreError> {
        sqlx::query_scalar("SELECT status FROM experiments WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// Records the progress of a running experiment.
    pub async fn set_progress(&self, id: Uuid, progress: f64) -> Result<(), StoreError> {
        self.check_file()?;
        self.writes.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        sqlx::query("UPDATE experiments SET progress = ? WHERE id = ? AND status = 'running'")
            .bind(progress.clamp(0.0, 1.0))
            .bind(id.to_string())
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Stores the result of a running experiment and marks it `succeeded`, in one transaction, so a crash
    /// leaves either no trace of the result or all of it. `false` if it was no longer running (cancelled).
    pub async fn finish_succeeded(
        &self,
        id: Uuid,
        metrics_json: &str,
        trajectory: &EncodedTrajectory,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<bool, StoreError> {
        self.finish_succeeded_with(id, metrics_json, Some(trajectory), None, now).await
    }

    /// [`Store::finish_succeeded`] with the trajectory optional and a study child's bucket summary.
    pub async fn finish_succeeded_with(
        &self,
        id: Uuid,
        metrics_json: &str,
        trajectory: Option<&EncodedTrajectory>,
        buckets: Option<&[u8]>,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        if !succeed_in(&mut tx, id, metrics_json, trajectory, buckets, now).await? {
            tx.rollback().await?;
            return Ok(false);
        }
        tx.commit().await?;
        Ok(true)
    }

    /// Marks a running experiment `failed`. `false` if it was no longer running.
    pub async fn finish_failed(
        &self,
        id: Uuid,
        message: &str,
        sim_time: Option<f64>,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        let done = fail_in(&mut tx, id, message, sim_time, now).await?;
        tx.commit().await?;
        Ok(done)
    }

    /// Cancels a queued or running experiment.
    pub async fn cancel(&self, id: Uuid, now: chrono::DateTime<chrono::Utc>) -> Result<CancelOutcome, StoreError> {
        let mut tx = self.begin_write().await?;
        let status: Option<Status> = sqlx::query_scalar("SELECT status FROM experiments WHERE id = ?")
            .bind(id.to_string())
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
             finished_at = ? WHERE id = ?",
        )
        .bind(fmt_time(now))
        .bind(id.to_string())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(CancelOutcome::Cancelled { was: status })
    }

    /// Records the simulated time at which a cancelled run actually stopped.
    pub async fn set_cancel_time(&self, id: Uuid, sim_time: f64) -> Result<(), StoreError> {
        let mut tx = self.begin_write().await?;
        sqlx::query("UPDATE experiments SET error_sim_time = ? WHERE id = ? AND status = 'cancelled'")
            .bind(Some(sim_time).filter(|t| t.is_finite()))
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Puts a running experiment back in the queue (shutdown past the grace period). The attempt is not
    /// counted: it was not the experiment's fault.
    pub async fn requeue(&self, id: Uuid) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        let done = requeue_in(&mut tx, id).await?;
        tx.commit().await?;
        Ok(done)
    }

    /// Start-up recovery after a stop of any kind: every experiment found `running` was interrupted. It is put
    /// back in the queue, unless it has been started `max_attempts` times already (it may be what crashes the
    /// process), in which case it becomes `failed` with the message `interrupted …`. Returns what to queue.
    pub async fn recover(&self, max_attempts: u32, now: chrono::DateTime<chrono::Utc>) -> Result<Recovery, StoreError> {
        let mut tx = self.begin_write().await?;
        let failed = sqlx::query(
            "UPDATE experiments SET status = 'failed', finished_at = ?, error_sim_time = NULL, \
             error_message = 'interrupted: the service stopped while this experiment was running, ' || \
             CAST(attempts AS TEXT) || ' times' WHERE status = 'running' AND attempts >= ?",
        )
        .bind(fmt_time(now))
        .bind(i64::from(max_attempts))
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let requeued = sqlx::query(
            "UPDATE experiments SET status = 'queued', progress = 0, started_at = NULL WHERE status = 'running'",
        )
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let ids: Vec<Hyphenated> =
            sqlx::query_scalar("SELECT id FROM experiments WHERE status = 'queued' AND study_id IS NULL ORDER BY id")
                .fetch_all(&mut *tx)
                .await?;
        tx.commit().await?;
        let queued = ids.into_iter().map(Hyphenated::into_uuid).collect();
        Ok(Recovery { queued, requeued_running: requeued, failed_interrupted: failed })
    }

    /// Deletes a finished experiment and its trajectory.
    pub async fn delete_experiment(&self, id: Uuid) -> Result<DeleteOutcome, StoreError> {
        let mut tx = self.begin_write().await?;
        let status: Option<Status> = sqlx::query_scalar("SELECT status FROM experiments WHERE id = ?")
            .bind(id.to_string())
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
        sqlx::query("DELETE FROM trajectory_chunks WHERE experiment_id = ?")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM trajectories WHERE experiment_id = ?").bind(id.to_string()).execute(&mut *tx).await?;
        sqlx::query("DELETE FROM experiments WHERE id = ?").bind(id.to_string()).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(DeleteOutcome::Deleted)
    }
}

/// In `tx`: stores the result of a running experiment and marks it `succeeded`; `false` (nothing written) if it
/// was no longer running.
pub(super) async fn succeed_in(
    tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>,
    id: Uuid,
    metrics_json: &str,
    trajectory: Option<&EncodedTrajectory>,
    buckets: Option<&[u8]>,
    now: chrono::DateTime<chrono::Utc>,
) -> Result<bool, StoreError> {
    let done = sqlx::query(
        "UPDATE experiments SET status = 'succeeded', progress = 1, metrics = ?, finished_at = ?, \
         error_message = NULL, error_sim_time = NULL, buckets = ? WHERE id = ? AND status = 'running'",
    )
    .bind(metrics_json)
    .bind(fmt_time(now))
    .bind(buckets)
    .bind(id.to_string())
    .execute(&mut **tx)
    .await?
    .rows_affected();
    if done == 0 {
        return Ok(false);
    }
    if let Some(trajectory) = trajectory {
        insert_trajectory(tx, id, trajectory).await?;
    }
    Ok(true)
}

/// In `tx`: marks a running experiment `failed`; `false` if it was no longer running.
pub(super) async fn fail_in(
    tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>,
    id: Uuid,
    message: &str,
    sim_time: Option<f64>,
    now: chrono::DateTime<chrono::Utc>,
) -> Result<bool, StoreError> {
    let done = sqlx::query(
        "UPDATE experiments SET status = 'failed', error_message = ?, error_sim_time = ?, finished_at = ? \
         WHERE id = ? AND status = 'running'",
    )
    .bind(message)
    .bind(sim_time.filter(|t| t.is_finite()))
    .bind(fmt_time(now))
    .bind(id.to_string())
    .execute(&mut **tx)
    .await?
    .rows_affected();
    Ok(done == 1)
}

/// In `tx`: puts a running experiment back to `queued` without counting the attempt; `false` if it was not running.
pub(super) async fn requeue_in(
    tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>,
    id: Uuid,
) -> Result<bool, StoreError> {
    let done = sqlx::query(
        "UPDATE experiments SET status = 'queued', progress = 0, started_at = NULL, \
         attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END WHERE id = ? AND status = 'running'",
    )
    .bind(id.to_string())
    .execute(&mut **tx)
    .await?
    .rows_affected();
    Ok(done == 1)
}

/// Inserts a result's trajectory (its shape row and its blocks) in `tx`.
pub(super) async fn insert_trajectory(
    tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>,
    id: Uuid,
    trajectory: &EncodedTrajectory,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO trajectories (experiment_id, encoding, row_count, column_names, raw_bytes, data, \
             chunk_rows) VALUES (?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(id.to_string())
    .bind(&trajectory.encoding)
    .bind(i64::try_from(trajectory.row_count).unwrap_or(i64::MAX))
    .bind(sqlx::types::Json(&trajectory.column_names))
    .bind(i64::try_from(trajectory.raw_bytes).unwrap_or(i64::MAX))
    .bind(&trajectory.data)
    .bind(trajectory.chunk_rows.map(|n| i64::try_from(n).unwrap_or(i64::MAX)))
    .execute(&mut **tx)
    .await?;
    if let Some(chunk_rows) = trajectory.chunk_rows {
        let per_column = super::codec::chunk_count(trajectory.row_count, chunk_rows).max(1);
        for (k, block) in trajectory.chunks.iter().enumerate() {
            sqlx::query("INSERT INTO trajectory_chunks (experiment_id, col, chunk, data) VALUES (?, ?, ?, ?)")
                .bind(id.to_string())
                .bind(i64::try_from(k / per_column).unwrap_or(i64::MAX))
                .bind(i64::try_from(k % per_column).unwrap_or(i64::MAX))
                .bind(block)
                .execute(&mut **tx)
                .await?;
        }
    }
    Ok(())
}
