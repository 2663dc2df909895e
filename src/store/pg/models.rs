//! The `models` table on PostgreSQL (`migrations_pg/0004_models.sql`), as `src/store/models.rs` on SQLite: the
//! same text and name is one row, and a model is deleted only while no stored spec names it.

use uuid::Uuid;

use super::PgStore;
use crate::store::StoreError;
use crate::store::models::{DeleteModel, InsertModel, ModelRow, NewModel, content_hash};

type Time = chrono::DateTime<chrono::Utc>;

/// A `models` row as PostgreSQL types it (UUID id).
#[derive(sqlx::FromRow)]
struct PgModelRow {
    id: Uuid,
    name: String,
    urdf: String,
    sha256: String,
    summary: String,
    created_at: Time,
}

impl From<PgModelRow> for ModelRow {
    fn from(r: PgModelRow) -> Self {
        Self { id: r.id, name: r.name, urdf: r.urdf, sha256: r.sha256, summary: r.summary, created_at: r.created_at }
    }
}

const COLUMNS: &str = "id, name, urdf, sha256, summary, created_at";

impl PgStore {
    /// Stores a model, or finds the one with the same text and name. Committed on `Ok`. Two processes uploading
    /// the same model at once: the unique index lets one insert, and the other then finds its row.
    pub async fn insert_model(&self, new: &NewModel) -> Result<InsertModel, StoreError> {
        let hash = content_hash(&new.urdf);
        let sql = format!(
            "INSERT INTO models (id, name, urdf, sha256, summary, created_at) VALUES ($1, $2, $3, $4, $5, $6) \
             ON CONFLICT (sha256, name) DO NOTHING RETURNING {COLUMNS}"
        );
        let mut tx = self.begin().await?;
        let created: Option<PgModelRow> = sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(new.id)
            .bind(&new.name)
            .bind(&new.urdf)
            .bind(&hash)
            .bind(&new.summary)
            .bind(new.created_at)
            .fetch_optional(&mut *tx)
            .await?;
        tx.commit().await?;
        if let Some(row) = created {
            return Ok(InsertModel::Created(row.into()));
        }
        let sql = format!("SELECT {COLUMNS} FROM models WHERE sha256 = $1 AND name = $2");
        let row: PgModelRow =
            sqlx::query_as(sqlx::AssertSqlSafe(sql)).bind(&hash).bind(&new.name).fetch_one(&self.pool).await?;
        Ok(InsertModel::Existing(row.into()))
    }

    /// One model by id.
    pub async fn get_model(&self, id: Uuid) -> Result<Option<ModelRow>, StoreError> {
        let sql = format!("SELECT {COLUMNS} FROM models WHERE id = $1");
        let row: Option<PgModelRow> =
            sqlx::query_as(sqlx::AssertSqlSafe(sql)).bind(id).fetch_optional(&self.pool).await?;
        Ok(row.map(Into::into))
    }

    /// Oldest first (UUIDv7 ids), after `after`, at most `limit` rows; without the URDF text (`urdf` empty).
    pub async fn list_models(&self, after: Option<Uuid>, limit: u32) -> Result<Vec<ModelRow>, StoreError> {
        let rows: Vec<PgModelRow> = sqlx::query_as(
            "SELECT id, name, '' AS urdf, sha256, summary, created_at FROM models \
             WHERE ($1::uuid IS NULL OR id > $1) ORDER BY id LIMIT $2",
        )
        .bind(after)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.into_iter().map(Into::into).collect())
    }

    /// Deletes a model no experiment or study refers to (its id anywhere in a stored spec, as on SQLite). The
    /// model's row is locked first, and the submissions that name it check the registry before they insert, so a
    /// reference committed meanwhile is seen (READ COMMITTED: each count reads the latest commits).
    pub async fn delete_model(&self, id: Uuid) -> Result<DeleteModel, StoreError> {
        let mut tx = self.begin().await?;
        let found: Option<i32> = sqlx::query_scalar("SELECT 1 FROM models WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        if found.is_none() {
            tx.rollback().await?;
            return Ok(DeleteModel::NotFound);
        }
        // One round trip for both counts (a reference is the id anywhere in a stored spec, as on SQLite).
        let (experiments, studies): (i64, i64) = sqlx::query_as(
            "SELECT (SELECT COUNT(*) FROM experiments WHERE spec LIKE $1), \
                    (SELECT COUNT(*) FROM studies WHERE spec LIKE $1)",
        )
        .bind(format!("%{id}%"))
        .fetch_one(&mut *tx)
        .await?;
        if let Some(in_use) = DeleteModel::in_use(experiments, studies) {
            tx.rollback().await?;
            return Ok(in_use);
        }
        sqlx::query("DELETE FROM models WHERE id = $1").bind(id).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(DeleteModel::Deleted)
    }
}
