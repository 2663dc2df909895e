//! The `studies` table and the study columns of `experiments` (see `migrations/0004_studies.sql`).
//!
//! A study's children are inserted in batches, one transaction per batch that also advances `studies.expanded`,
//! so a restart resumes the expansion where it stopped. Workers take queued children straight from the database,
//! several at a time ([`Store::claim_children`]: one conditional update of the oldest queued children), so the
//! in-memory queue, bounded for single submissions, never holds or refuses a study's 10⁵ children; their results
//! are committed several at a time too ([`Store::finish_children`]), with the `active → finalizing` step of each
//! study whose last child that was, in the same transaction.
//!
//! The batch methods take and return plain vectors and each is one transaction of conditional updates (no
//! SQLite-only SQL), so another backend implements them as they are (PostgreSQL: the claim's subquery with
//! `FOR UPDATE SKIP LOCKED`).

use uuid::Uuid;
use uuid::fmt::Hyphenated;

use super::codec::EncodedTrajectory;
use super::experiments::{fail_in, insert_trajectory, requeue_in, succeed_in};
use super::{Status, Store, StoreError, fmt_time};

/// Where a study is in its life, as stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, strum::Display, strum::IntoStaticStr, strum::EnumString)]
#[strum(serialize_all = "snake_case")]
pub enum StudyState {
    /// Children queued or running (or still being inserted).
    Active,
    /// Every child is final; representatives and the summary are being computed.
    Finalizing,
    Succeeded,
    Failed,
    Cancelled,
}

// The column is the strum text (see `text_column!`).
super::text_column!(StudyState);

impl StudyState {
    pub fn is_final(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Cancelled)
    }
}

/// One row of `studies`.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct StudyRow {
    #[sqlx(try_from = "Hyphenated")]
    pub id: Uuid,
    pub name: Option<String>,
    pub status: StudyState,
    pub spec: String,
    pub total: i64,
    pub expanded: i64,
    pub summary: Option<String>,
    pub created_at: chrono::DateTime<chrono::Utc>,
    pub finished_at: Option<chrono::DateTime<chrono::Utc>>,
}

const STUDY_COLUMNS: &str = "id, name, status, spec, total, expanded, summary, created_at, finished_at";

/// Children per status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub queued: u64,
    pub running: u64,
    pub succeeded: u64,
    pub failed: u64,
    pub cancelled: u64,
}

impl Counts {
    pub fn finished(&self) -> u64 {
        self.succeeded + self.failed + self.cancelled
    }
    pub fn open(&self) -> u64 {
        self.queued + self.running
    }
}

/// A child to insert.
#[derive(Debug, Clone)]
pub struct NewChild {
    pub id: Uuid,
    pub name: Option<String>,
    pub controller: String,
    pub spec: String,
    pub cell: u64,
    pub variant: u32,
    pub replicate: u64,
    pub keep_trajectory: bool,
}

/// A child a worker has claimed (`running` on disk).
#[derive(Debug, Clone)]
pub struct ClaimedChild {
    pub id: Uuid,
    pub study_id: Uuid,
    pub spec: String,
    pub keep_trajectory: bool,
}

/// How a child's run ended, to commit with [`Store::finish_children`].
#[derive(Debug, Clone)]
pub enum ChildOutcome {
    Succeeded {
        metrics_json: String,
        /// Kept only when the study asks for it.
        trajectory: Option<EncodedTrajectory>,
        buckets: Option<Vec<u8>>,
    },
    Failed {
        message: String,
        sim_time: Option<f64>,
    },
}

/// A finished child, to commit.
#[derive(Debug, Clone)]
pub struct FinishedChild {
    pub id: Uuid,
    pub study_id: Uuid,
    pub outcome: ChildOutcome,
}

impl FinishedChild {
    /// About how many bytes its commit writes (to bound a batch).
    pub fn bytes(&self) -> usize {
        match &self.outcome {
            ChildOutcome::Succeeded { metrics_json, trajectory, buckets } => {
                metrics_json.len()
                    + buckets.as_ref().map_or(0, Vec::len)
                    + trajectory.as_ref().map_or(0, |t| t.data.len() + t.chunks.iter().map(Vec::len).sum::<usize>())
            }
            ChildOutcome::Failed { message, .. } => message.len(),
        }
    }
}

/// What [`Store::finish_children`] committed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FinishedBatch {
    /// Per child, in the order given: whether it was still `running` and now is final (`false`: a cancel won, or
    /// the row is gone; nothing was written for it).
    pub applied: Vec<bool>,
    /// The studies that this commit moved `active → finalizing` (their last open child was in it): the caller
    /// finalises them.
    pub finalizing: Vec<Uuid>,
}

/// One child as the runs table and the summary read it.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ChildRow {
    #[sqlx(try_from = "Hyphenated")]
    pub id: Uuid,
    pub cell: i64,
    pub variant: i64,
    pub replicate: i64,
    pub status: Status,
    pub metrics: Option<String>,
    pub roles: Option<String>,
    pub has_trajectory: bool,
}

/// The outcome of a study cancel.
#[derive(Debug, Clone, PartialEq)]
pub enum CancelStudy {
    /// Cancelled; carries the children that were running (their simulations are to be stopped).
    Cancelled {
        running: Vec<Uuid>,
    },
    AlreadyFinal(StudyState),
    NotFound,
}

/// The outcome of a study delete.
#[derive(Debug, Clone, PartialEq)]
pub enum DeleteStudy {
    Deleted,
    NotFinal(StudyState),
    NotFound,
}

fn i(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

impl Store {
    /// Inserts a study (`active`, no children yet) and commits it.
    pub async fn insert_study(
        &self,
        id: Uuid,
        name: Option<&str>,
        spec: &str,
        total: u64,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<(), StoreError> {
        let mut tx = self.begin_write().await?;
        sqlx::query(
            "INSERT INTO studies (id, name, status, spec, total, expanded, created_at) VALUES (?, ?, 'active', ?, ?, 0, ?)",
        )
        .bind(id.to_string())
        .bind(name)
        .bind(spec)
        .bind(i(total))
        .bind(fmt_time(now))
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Inserts the children `from .. from + children.len()` of an active study and advances `expanded`, in one
    /// transaction. `false` (nothing written) when the study is gone, no longer active, or already expanded past
    /// `from`.
    pub async fn insert_children(
        &self,
        study: Uuid,
        from: u64,
        children: &[NewChild],
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        let moved = sqlx::query("UPDATE studies SET expanded = ? WHERE id = ? AND expanded = ? AND status = 'active'")
            .bind(i(from + children.len() as u64))
            .bind(study.to_string())
            .bind(i(from))
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if moved == 0 {
            tx.rollback().await?;
            return Ok(false);
        }
        let created = fmt_time(now);
        let study_id = study.to_string();
        for c in children {
            sqlx::query(
                "INSERT INTO experiments (id, name, controller, status, progress, spec, attempts, created_at, \
                 study_id, study_cell, study_variant, study_replicate, keep_trajectory) \
                 VALUES (?, ?, ?, 'queued', 0, ?, 0, ?, ?, ?, ?, ?, ?)",
            )
            .bind(c.id.to_string())
            .bind(&c.name)
            .bind(&c.controller)
            .bind(&c.spec)
            .bind(&created)
            .bind(&study_id)
            .bind(i(c.cell))
            .bind(i64::from(c.variant))
            .bind(i(c.replicate))
            .bind(c.keep_trajectory)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    /// Claims the oldest queued study child (`queued → running`), committed before it returns.
    pub async fn claim_next_child(
        &self,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<Option<ClaimedChild>, StoreError> {
        Ok(self.claim_children(1, now).await?.into_iter().next())
    }

    /// Claims the `limit` oldest queued study children (`queued → running`, one start counted each) in one
    /// transaction, committed before it returns; oldest first, fewer (or none) when fewer are queued.
    pub async fn claim_children(
        &self,
        limit: u32,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<Vec<ClaimedChild>, StoreError> {
        let mut tx = self.begin_write().await?;
        let rows: Vec<(Hyphenated, Hyphenated, String, bool)> = sqlx::query_as(
            "UPDATE experiments SET status = 'running', progress = 0, started_at = ?, attempts = attempts + 1 \
             WHERE id IN (SELECT id FROM experiments WHERE status = 'queued' AND study_id IS NOT NULL \
             ORDER BY id LIMIT ?) AND status = 'queued' RETURNING id, study_id, spec, keep_trajectory",
        )
        .bind(fmt_time(now))
        .bind(i64::from(limit.max(1)))
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        let mut claimed: Vec<ClaimedChild> = rows
            .into_iter()
            .map(|(id, study, spec, keep)| ClaimedChild {
                id: id.into_uuid(),
                study_id: study.into_uuid(),
                spec,
                keep_trajectory: keep,
            })
            .collect();
        // `RETURNING` promises no order; ids are UUIDv7, so this is the order of insertion.
        claimed.sort_by_key(|c| c.id);
        Ok(claimed)
    }

    /// Commits the results of running children in one transaction: each is a conditional update (`running →
    /// succeeded | failed`, with its metrics, buckets and kept trajectory), then every study that has no open
    /// child left moves `active → finalizing` in the same transaction. See [`FinishedBatch`].
    pub async fn finish_children(
        &self,
        children: &[FinishedChild],
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<FinishedBatch, StoreError> {
        let mut tx = self.begin_write().await?;
        let mut applied = Vec::with_capacity(children.len());
        for c in children {
            let done = match &c.outcome {
                ChildOutcome::Succeeded { metrics_json, trajectory, buckets } => {
                    succeed_in(&mut tx, c.id, metrics_json, trajectory.as_ref(), buckets.as_deref(), now).await?
                }
                ChildOutcome::Failed { message, sim_time } => fail_in(&mut tx, c.id, message, *sim_time, now).await?,
            };
            applied.push(done);
        }
        let mut studies: Vec<Uuid> =
            children.iter().zip(&applied).filter(|(_, done)| **done).map(|(c, _)| c.study_id).collect();
        studies.sort();
        studies.dedup();
        let mut finalizing = Vec::new();
        for study in studies {
            if begin_finalize_in(&mut tx, study).await? {
                finalizing.push(study);
            }
        }
        tx.commit().await?;
        Ok(FinishedBatch { applied, finalizing })
    }

    /// Puts claimed children that never started back to `queued` (their start not counted), in one transaction;
    /// how many were still `running`.
    pub async fn requeue_children(&self, ids: &[Uuid]) -> Result<u64, StoreError> {
        if ids.is_empty() {
            return Ok(0);
        }
        let mut tx = self.begin_write().await?;
        let mut n = 0;
        for id in ids {
            n += u64::from(requeue_in(&mut tx, *id).await?);
        }
        tx.commit().await?;
        Ok(n)
    }

    /// The study an experiment belongs to, if any.
    pub async fn study_of(&self, experiment: Uuid) -> Result<Option<Uuid>, StoreError> {
        let s: Option<Option<Hyphenated>> = sqlx::query_scalar("SELECT study_id FROM experiments WHERE id = ?")
            .bind(experiment.to_string())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))?;
        Ok(s.flatten().map(Hyphenated::into_uuid))
    }

    pub async fn get_study(&self, id: Uuid) -> Result<Option<StudyRow>, StoreError> {
        let sql = format!("SELECT {STUDY_COLUMNS} FROM studies WHERE id = ?");
        sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// Newest first; `states` empty = all.
    pub async fn list_studies(
        &self,
        states: &[StudyState],
        before: Option<Uuid>,
        limit: u32,
    ) -> Result<Vec<StudyRow>, StoreError> {
        let names: Vec<String> = states.iter().map(|s| format!("'{s}'")).collect();
        let filter = if names.is_empty() { String::new() } else { format!("AND status IN ({})", names.join(", ")) };
        let sql = format!(
            "SELECT {STUDY_COLUMNS} FROM studies WHERE (? IS NULL OR id < ?) {filter} ORDER BY id DESC LIMIT ?"
        );
        let before = before.map(|u| u.to_string());
        sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(&before)
            .bind(&before)
            .bind(i64::from(limit))
            .fetch_all(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// Children per status (one scan of the `(study_id, status)` index).
    pub async fn study_counts(&self, id: Uuid) -> Result<Counts, StoreError> {
        let rows: Vec<(Status, i64)> =
            sqlx::query_as("SELECT status, COUNT(*) FROM experiments WHERE study_id = ? GROUP BY status")
                .bind(id.to_string())
                .fetch_all(&self.pool)
                .await
                .map_err(|e| self.db_error(e))?;
        let mut c = Counts::default();
        for (status, n) in rows {
            let n = u64::try_from(n).unwrap_or(0);
            match status {
                Status::Queued => c.queued = n,
                Status::Running => c.running = n,
                Status::Succeeded => c.succeeded = n,
                Status::Failed => c.failed = n,
                Status::Cancelled => c.cancelled = n,
            }
        }
        Ok(c)
    }

    /// `active → finalizing` once every child is inserted and final; `true` for the one caller that wins.
    pub async fn begin_finalize(&self, id: Uuid) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        let done = begin_finalize_in(&mut tx, id).await?;
        tx.commit().await?;
        Ok(done)
    }

    /// `finalizing → status` with the summary. `false` if it was no longer finalizing (cancelled, deleted).
    pub async fn finish_study(
        &self,
        id: Uuid,
        status: StudyState,
        summary_json: &str,
        now: chrono::DateTime<chrono::Utc>,
    ) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        let n = sqlx::query(
            "UPDATE studies SET status = ?, summary = ?, finished_at = ? WHERE id = ? AND status = 'finalizing'",
        )
        .bind(status)
        .bind(summary_json)
        .bind(fmt_time(now))
        .bind(id.to_string())
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(n == 1)
    }

    /// Cancels an active or finalizing study and its queued and running children, in one transaction.
    pub async fn cancel_study(&self, id: Uuid, now: chrono::DateTime<chrono::Utc>) -> Result<CancelStudy, StoreError> {
        let mut tx = self.begin_write().await?;
        let status = study_status(&mut tx, id).await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(CancelStudy::NotFound);
        };
        if status.is_final() {
            tx.rollback().await?;
            return Ok(CancelStudy::AlreadyFinal(status));
        }
        let running: Vec<Hyphenated> =
            sqlx::query_scalar("SELECT id FROM experiments WHERE study_id = ? AND status = 'running'")
                .bind(id.to_string())
                .fetch_all(&mut *tx)
                .await?;
        let t = fmt_time(now);
        sqlx::query(
            "UPDATE experiments SET status = 'cancelled', error_message = 'cancelled by request', finished_at = ? \
             WHERE study_id = ? AND status IN ('queued', 'running')",
        )
        .bind(&t)
        .bind(id.to_string())
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE studies SET status = 'cancelled', finished_at = ? WHERE id = ?")
            .bind(&t)
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(CancelStudy::Cancelled { running: running.into_iter().map(Hyphenated::into_uuid).collect() })
    }

    /// Records the summary of a cancelled study (computed after the cancel from what had finished).
    pub async fn set_study_summary(&self, id: Uuid, summary_json: &str) -> Result<(), StoreError> {
        let mut tx = self.begin_write().await?;
        sqlx::query("UPDATE studies SET summary = ? WHERE id = ? AND status = 'cancelled'")
            .bind(summary_json)
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Deletes a final study with its children and their results.
    pub async fn delete_study(&self, id: Uuid) -> Result<DeleteStudy, StoreError> {
        let mut tx = self.begin_write().await?;
        let status = study_status(&mut tx, id).await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(DeleteStudy::NotFound);
        };
        if !status.is_final() {
            tx.rollback().await?;
            return Ok(DeleteStudy::NotFinal(status));
        }
        let sid = id.to_string();
        let children = "(SELECT id FROM experiments WHERE study_id = ?)";
        for table in ["trajectory_chunks", "trajectories"] {
            let sql = format!("DELETE FROM {table} WHERE experiment_id IN {children}");
            sqlx::query(sqlx::AssertSqlSafe(sql)).bind(&sid).execute(&mut *tx).await?;
        }
        sqlx::query("DELETE FROM experiments WHERE study_id = ?").bind(&sid).execute(&mut *tx).await?;
        sqlx::query("DELETE FROM studies WHERE id = ?").bind(&sid).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(DeleteStudy::Deleted)
    }

    /// A study's children in (cell, variant, replicate) order, optionally of one cell and one variant.
    pub async fn study_children(
        &self,
        id: Uuid,
        cell: Option<u64>,
        variant: Option<u32>,
    ) -> Result<Vec<ChildRow>, StoreError> {
        sqlx::query_as(
            "SELECT e.id AS id, e.study_cell AS cell, e.study_variant AS variant, e.study_replicate AS replicate, \
             e.status AS status, e.metrics AS metrics, e.study_roles AS roles, \
             EXISTS (SELECT 1 FROM trajectories t WHERE t.experiment_id = e.id) AS has_trajectory \
             FROM experiments e WHERE e.study_id = ? AND (? IS NULL OR e.study_cell = ?) \
             AND (? IS NULL OR e.study_variant = ?) ORDER BY e.study_cell, e.study_variant, e.study_replicate",
        )
        .bind(id.to_string())
        .bind(cell.map(i))
        .bind(cell.map(i))
        .bind(variant.map(i64::from))
        .bind(variant.map(i64::from))
        .fetch_all(&self.pool)
        .await
        .map_err(|e| self.db_error(e))
    }

    /// The bucket summaries of the succeeded children of one cell and variant.
    pub async fn study_buckets(&self, id: Uuid, cell: u64, variant: u32) -> Result<Vec<Vec<u8>>, StoreError> {
        sqlx::query_scalar(
            "SELECT buckets FROM experiments WHERE study_id = ? AND study_cell = ? AND study_variant = ? \
             AND status = 'succeeded' AND buckets IS NOT NULL ORDER BY study_replicate",
        )
        .bind(id.to_string())
        .bind(i(cell))
        .bind(i64::from(variant))
        .fetch_all(&self.pool)
        .await
        .map_err(|e| self.db_error(e))
    }

    /// Marks representatives: their roles, and their trajectory when it was re-run (`None`: already stored).
    pub async fn store_representative(
        &self,
        id: Uuid,
        roles: &str,
        trajectory: Option<&EncodedTrajectory>,
    ) -> Result<(), StoreError> {
        let mut tx = self.begin_write().await?;
        let has: bool = sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM trajectories WHERE experiment_id = ?)")
            .bind(id.to_string())
            .fetch_one(&mut *tx)
            .await?;
        if let (false, Some(t)) = (has, trajectory) {
            insert_trajectory(&mut tx, id, t).await?;
        }
        sqlx::query("UPDATE experiments SET study_roles = ?, keep_trajectory = 1 WHERE id = ?")
            .bind(roles)
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// The spec of an experiment.
    pub async fn experiment_spec(&self, id: Uuid) -> Result<Option<String>, StoreError> {
        sqlx::query_scalar("SELECT spec FROM experiments WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// Studies that are not final (to resume at start-up).
    pub async fn open_studies(&self) -> Result<Vec<StudyRow>, StoreError> {
        let sql = format!("SELECT {STUDY_COLUMNS} FROM studies WHERE status IN ('active', 'finalizing') ORDER BY id");
        sqlx::query_as(sqlx::AssertSqlSafe(sql)).fetch_all(&self.pool).await.map_err(|e| self.db_error(e))
    }

    /// `finalizing → active` (start-up: a finalisation the stop interrupted is redone).
    pub async fn reopen_finalizing(&self) -> Result<u64, StoreError> {
        let mut tx = self.begin_write().await?;
        let n = sqlx::query("UPDATE studies SET status = 'active' WHERE status = 'finalizing'")
            .execute(&mut *tx)
            .await?
            .rows_affected();
        tx.commit().await?;
        Ok(n)
    }

    /// Bytes stored per child without trajectory (spec, metrics, buckets), for the benchmark.
    pub async fn child_bytes(&self, id: Uuid) -> Result<(Option<f64>, Option<f64>, Option<f64>), StoreError> {
        sqlx::query_as(
            "SELECT CAST(AVG(LENGTH(spec)) AS REAL), CAST(AVG(LENGTH(metrics)) AS REAL), CAST(AVG(LENGTH(buckets)) AS REAL) FROM experiments WHERE study_id = ? \
             AND status = 'succeeded'",
        )
        .bind(id.to_string())
        .fetch_one(&self.pool)
        .await
        .map_err(|e| self.db_error(e))
    }
}

/// A study's status inside a write transaction (`None`: no such study), read before a conditional change.
async fn study_status(
    tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>,
    id: Uuid,
) -> Result<Option<StudyState>, StoreError> {
    Ok(sqlx::query_scalar("SELECT status FROM studies WHERE id = ?")
        .bind(id.to_string())
        .fetch_optional(&mut **tx)
        .await?)
}

/// In `tx`: `active → finalizing` once every child is inserted and final; `true` if this update made it.
async fn begin_finalize_in(tx: &mut sqlx::Transaction<'static, sqlx::Sqlite>, id: Uuid) -> Result<bool, StoreError> {
    let n = sqlx::query(
        "UPDATE studies SET status = 'finalizing' WHERE id = ? AND status = 'active' AND expanded = total \
         AND NOT EXISTS (SELECT 1 FROM experiments WHERE study_id = studies.id AND status IN ('queued', 'running'))",
    )
    .bind(id.to_string())
    .execute(&mut **tx)
    .await?
    .rows_affected();
    Ok(n == 1)
}
