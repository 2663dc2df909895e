//! Studies on PostgreSQL: the `studies` table and the study columns of `experiments`, as in
//! `src/store/studies.rs`. Children are claimed by [`PgStore::claim_batch`] with everything else (single
//! submissions first), so there is no separate child claim here.

use uuid::Uuid;

use super::PgStore;
use crate::store::codec::EncodedTrajectory;
use crate::store::studies::{CancelStudy, ChildRow, Counts, DeleteStudy, NewChild, StudyRow, StudyState};
use crate::store::{Status, StoreError};

type Time = chrono::DateTime<chrono::Utc>;

fn i(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

/// A `studies` row as PostgreSQL types it.
#[derive(sqlx::FromRow)]
struct PgStudyRow {
    id: Uuid,
    name: Option<String>,
    status: StudyState,
    spec: String,
    total: i64,
    expanded: i64,
    summary: Option<String>,
    created_at: Time,
    finished_at: Option<Time>,
}

impl From<PgStudyRow> for StudyRow {
    fn from(r: PgStudyRow) -> Self {
        Self {
            id: r.id,
            name: r.name,
            status: r.status,
            spec: r.spec,
            total: r.total,
            expanded: r.expanded,
            summary: r.summary,
            created_at: r.created_at,
            finished_at: r.finished_at,
        }
    }
}

const STUDY_COLUMNS: &str = "id, name, status, spec, total, expanded, summary, created_at, finished_at";

/// A child as PostgreSQL types it (UUID id).
#[derive(sqlx::FromRow)]
struct PgChildRow {
    id: Uuid,
    cell: i64,
    variant: i64,
    replicate: i64,
    status: Status,
    metrics: Option<String>,
    roles: Option<String>,
    has_trajectory: bool,
}

impl From<PgChildRow> for ChildRow {
    fn from(r: PgChildRow) -> Self {
        let PgChildRow { id, cell, variant, replicate, status, metrics, roles, has_trajectory } = r;
        Self { id, cell, variant, replicate, status, metrics, roles, has_trajectory }
    }
}

impl PgStore {
    /// Inserts a study (`active`, no children yet) and commits it.
    pub async fn insert_study(
        &self,
        id: Uuid,
        name: Option<&str>,
        spec: &str,
        total: u64,
        now: Time,
    ) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO studies (id, name, status, spec, total, expanded, created_at) \
             VALUES ($1, $2, 'active', $3, $4, 0, $5)",
        )
        .bind(id)
        .bind(name)
        .bind(spec)
        .bind(i(total))
        .bind(now)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Inserts the children `from .. from + children.len()` of an active study and advances `expanded`, in one
    /// transaction (one statement for the batch). `false`, nothing written, when the study is gone, no longer
    /// active, or already expanded past `from` (another process resumed it first).
    pub async fn insert_children(
        &self,
        study: Uuid,
        from: u64,
        children: &[NewChild],
        now: Time,
    ) -> Result<bool, StoreError> {
        let mut tx = self.begin().await?;
        let moved =
            sqlx::query("UPDATE studies SET expanded = $1 WHERE id = $2 AND expanded = $3 AND status = 'active'")
                .bind(i(from + children.len() as u64))
                .bind(study)
                .bind(i(from))
                .execute(&mut *tx)
                .await?
                .rows_affected();
        if moved == 0 {
            tx.rollback().await?;
            return Ok(false);
        }
        let ids: Vec<Uuid> = children.iter().map(|c| c.id).collect();
        let names: Vec<Option<String>> = children.iter().map(|c| c.name.clone()).collect();
        let controllers: Vec<String> = children.iter().map(|c| c.controller.clone()).collect();
        let specs: Vec<String> = children.iter().map(|c| c.spec.clone()).collect();
        let cells: Vec<i64> = children.iter().map(|c| i(c.cell)).collect();
        let variants: Vec<i32> = children.iter().map(|c| i32::try_from(c.variant).unwrap_or(i32::MAX)).collect();
        let replicates: Vec<i64> = children.iter().map(|c| i(c.replicate)).collect();
        let keep: Vec<bool> = children.iter().map(|c| c.keep_trajectory).collect();
        sqlx::query(
            "INSERT INTO experiments (id, name, controller, status, progress, spec, attempts, created_at, study_id, \
             study_cell, study_variant, study_replicate, keep_trajectory) \
             SELECT c.id, c.name, c.controller, 'queued', 0, c.spec, 0, $1, $2, c.cell, c.variant, c.replicate, c.keep \
             FROM UNNEST($3::uuid[], $4::text[], $5::text[], $6::text[], $7::bigint[], $8::integer[], $9::bigint[], \
                         $10::boolean[]) AS c (id, name, controller, spec, cell, variant, replicate, keep)",
        )
        .bind(now)
        .bind(study)
        .bind(&ids)
        .bind(&names)
        .bind(&controllers)
        .bind(&specs)
        .bind(&cells)
        .bind(&variants)
        .bind(&replicates)
        .bind(&keep)
        .execute(&mut *tx)
        .await?;
        // Wakes the listening workers once the children are committed (NOTIFY is delivered at commit).
        sqlx::query("SELECT pg_notify('foftsim_queued', '')").execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(true)
    }

    pub async fn get_study(&self, id: Uuid) -> Result<Option<StudyRow>, StoreError> {
        let sql = format!("SELECT {STUDY_COLUMNS} FROM studies WHERE id = $1");
        let row: Option<PgStudyRow> =
            sqlx::query_as(sqlx::AssertSqlSafe(sql)).bind(id).fetch_optional(&self.pool).await?;
        Ok(row.map(Into::into))
    }

    /// The study an experiment belongs to, if any.
    pub async fn study_of(&self, experiment: Uuid) -> Result<Option<Uuid>, StoreError> {
        let s: Option<Option<Uuid>> = sqlx::query_scalar("SELECT study_id FROM experiments WHERE id = $1")
            .bind(experiment)
            .fetch_optional(&self.pool)
            .await?;
        Ok(s.flatten())
    }

    /// Children per status.
    pub async fn study_counts(&self, id: Uuid) -> Result<Counts, StoreError> {
        let rows: Vec<(Status, i64)> =
            sqlx::query_as("SELECT status, COUNT(*) FROM experiments WHERE study_id = $1 GROUP BY status")
                .bind(id)
                .fetch_all(&self.pool)
                .await?;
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

    /// Cancels an active or finalizing study and its queued and running children, in one transaction (the
    /// study's row locked first, so two cancels or a cancel and a finalisation serialise).
    pub async fn cancel_study(&self, id: Uuid, now: Time) -> Result<CancelStudy, StoreError> {
        let mut tx = self.begin().await?;
        let status: Option<StudyState> = sqlx::query_scalar("SELECT status FROM studies WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(CancelStudy::NotFound);
        };
        if status.is_final() {
            tx.rollback().await?;
            return Ok(CancelStudy::AlreadyFinal(status));
        }
        let mut running: Vec<Uuid> = sqlx::query_scalar(
            "WITH open AS (SELECT id, status FROM experiments WHERE study_id = $2 AND status IN ('queued', 'running') \
                           FOR UPDATE), \
                  done AS (UPDATE experiments e SET status = 'cancelled', error_message = 'cancelled by request', \
                           finished_at = $1, lease_expires_at = NULL FROM open WHERE e.id = open.id \
                           RETURNING e.id, open.status AS was) \
             SELECT id FROM done WHERE was = 'running'",
        )
        .bind(now)
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        sqlx::query("UPDATE studies SET status = 'cancelled', finished_at = $1 WHERE id = $2")
            .bind(now)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        // The workers holding the running children hear it at commit.
        sqlx::query("SELECT pg_notify('foftsim_cancel', c::text) FROM UNNEST($1::uuid[]) AS c")
            .bind(&running)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        running.sort();
        Ok(CancelStudy::Cancelled { running })
    }

    /// Deletes a final study with its children and their results (by the foreign keys' cascade).
    pub async fn delete_study(&self, id: Uuid) -> Result<DeleteStudy, StoreError> {
        let mut tx = self.begin().await?;
        let status: Option<StudyState> = sqlx::query_scalar("SELECT status FROM studies WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(status) = status else {
            tx.rollback().await?;
            return Ok(DeleteStudy::NotFound);
        };
        if !status.is_final() {
            tx.rollback().await?;
            return Ok(DeleteStudy::NotFinal(status));
        }
        let blobs = super::trajectories::blob_keys_of_study(&mut tx, id).await?;
        sqlx::query("DELETE FROM studies WHERE id = $1").bind(id).execute(&mut *tx).await?;
        tx.commit().await?;
        self.delete_blobs(&blobs).await;
        Ok(DeleteStudy::Deleted)
    }

    /// Newest first; `states` empty = all.
    pub async fn list_studies(
        &self,
        states: &[StudyState],
        before: Option<Uuid>,
        limit: u32,
    ) -> Result<Vec<StudyRow>, StoreError> {
        let states: Vec<&'static str> = states.iter().map(|s| <&'static str>::from(*s)).collect();
        let sql = format!(
            "SELECT {STUDY_COLUMNS} FROM studies WHERE ($1::uuid IS NULL OR id < $1) \
             AND (cardinality($2::text[]) = 0 OR status = ANY($2)) ORDER BY id DESC LIMIT $3"
        );
        let rows: Vec<PgStudyRow> = sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(before)
            .bind(&states)
            .bind(i64::from(limit))
            .fetch_all(&self.pool)
            .await?;
        Ok(rows.into_iter().map(Into::into).collect())
    }

    /// `active → finalizing` once every child is inserted and final; `true` for the one caller that wins (any
    /// number of processes may try at once: the conditional update lets one through).
    pub async fn begin_finalize(&self, id: Uuid) -> Result<bool, StoreError> {
        let n = sqlx::query(
            "UPDATE studies SET status = 'finalizing' WHERE id = $1 AND status = 'active' AND expanded = total \
             AND NOT EXISTS (SELECT 1 FROM experiments WHERE study_id = studies.id AND status IN ('queued', 'running'))",
        )
        .bind(id)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    /// `finalizing → status` with the summary. `false` if it was no longer finalizing (cancelled, deleted).
    pub async fn finish_study(
        &self,
        id: Uuid,
        status: StudyState,
        summary_json: &str,
        now: Time,
    ) -> Result<bool, StoreError> {
        let n = sqlx::query(
            "UPDATE studies SET status = $1, summary = $2, finished_at = $3 WHERE id = $4 AND status = 'finalizing'",
        )
        .bind(status)
        .bind(summary_json)
        .bind(now)
        .bind(id)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    /// Records the summary of a cancelled study.
    pub async fn set_study_summary(&self, id: Uuid, summary_json: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE studies SET summary = $1 WHERE id = $2 AND status = 'cancelled'")
            .bind(summary_json)
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// A study's children in (cell, variant, replicate) order, optionally of one cell and one variant.
    pub async fn study_children(
        &self,
        id: Uuid,
        cell: Option<u64>,
        variant: Option<u32>,
    ) -> Result<Vec<ChildRow>, StoreError> {
        let rows: Vec<PgChildRow> = sqlx::query_as(
            "SELECT e.id AS id, e.study_cell AS cell, e.study_variant::bigint AS variant, \
             e.study_replicate AS replicate, e.status AS status, e.metrics AS metrics, e.study_roles AS roles, \
             EXISTS (SELECT 1 FROM trajectories t WHERE t.experiment_id = e.id) AS has_trajectory \
             FROM experiments e WHERE e.study_id = $1 AND ($2::bigint IS NULL OR e.study_cell = $2) \
             AND ($3::integer IS NULL OR e.study_variant = $3) \
             ORDER BY e.study_cell, e.study_variant, e.study_replicate",
        )
        .bind(id)
        .bind(cell.map(i))
        .bind(variant.map(|v| i32::try_from(v).unwrap_or(i32::MAX)))
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.into_iter().map(Into::into).collect())
    }

    /// The bucket summaries of the succeeded children of one cell and variant.
    pub async fn study_buckets(&self, id: Uuid, cell: u64, variant: u32) -> Result<Vec<Vec<u8>>, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT buckets FROM experiments WHERE study_id = $1 AND study_cell = $2 AND study_variant = $3 \
             AND status = 'succeeded' AND buckets IS NOT NULL ORDER BY study_replicate",
        )
        .bind(id)
        .bind(i(cell))
        .bind(i32::try_from(variant).unwrap_or(i32::MAX))
        .fetch_all(&self.pool)
        .await?)
    }

    /// Marks representatives: their roles, and their trajectory when it was re-run (`None`: already stored).
    pub async fn store_representative(
        &self,
        id: Uuid,
        roles: &str,
        trajectory: Option<&EncodedTrajectory>,
    ) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        // The row locked first: two processes finalising cannot both insert the trajectory.
        let has: Option<bool> = sqlx::query_scalar(
            "SELECT EXISTS (SELECT 1 FROM trajectories WHERE experiment_id = e.id) FROM experiments e \
             WHERE e.id = $1 FOR UPDATE",
        )
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(has) = has else {
            tx.rollback().await?;
            return Ok(());
        };
        if let (false, Some(t)) = (has, trajectory) {
            // A representative's re-run keeps its trajectory in the database even with a blob store: a handful per
            // study, written by the finalising API process (which has no lease to fence a blob write with).
            super::trajectories::insert_trajectory(&mut tx, id, t, None).await?;
        }
        sqlx::query("UPDATE experiments SET study_roles = $1, keep_trajectory = TRUE WHERE id = $2")
            .bind(roles)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// The spec of an experiment.
    pub async fn experiment_spec(&self, id: Uuid) -> Result<Option<String>, StoreError> {
        Ok(sqlx::query_scalar("SELECT spec FROM experiments WHERE id = $1").bind(id).fetch_optional(&self.pool).await?)
    }

    /// Studies that are not final.
    pub async fn open_studies(&self) -> Result<Vec<StudyRow>, StoreError> {
        let sql = format!("SELECT {STUDY_COLUMNS} FROM studies WHERE status IN ('active', 'finalizing') ORDER BY id");
        let rows: Vec<PgStudyRow> = sqlx::query_as(sqlx::AssertSqlSafe(sql)).fetch_all(&self.pool).await?;
        Ok(rows.into_iter().map(Into::into).collect())
    }

    /// `finalizing → active` (start-up: a finalisation a stop interrupted is redone). With several API processes,
    /// one starting while another finalises makes that study finalise twice; both compute the same summary from
    /// the same rows, and `finish_study` lets the first through.
    pub async fn reopen_finalizing(&self) -> Result<u64, StoreError> {
        Ok(sqlx::query("UPDATE studies SET status = 'active' WHERE status = 'finalizing'")
            .execute(&self.pool)
            .await?
            .rows_affected())
    }
}
