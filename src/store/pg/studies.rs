//! Studies on PostgreSQL: the `studies` table and the study columns of `experiments`, as in
//! `src/store/studies.rs`. Children are claimed by [`PgStore::claim_batch`] with everything else (single
//! submissions first), so there is no separate child claim here.

use uuid::Uuid;

use super::PgStore;
use crate::store::studies::{CancelStudy, Counts, DeleteStudy, NewChild, StudyRow, StudyState};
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
        tx.commit().await?;
        Ok(true)
    }

    pub async fn get_study(&self, id: Uuid) -> Result<Option<StudyRow>, StoreError> {
        let row: Option<PgStudyRow> = sqlx::query_as(
            "SELECT id, name, status, spec, total, expanded, summary, created_at, finished_at FROM studies \
             WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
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
}
