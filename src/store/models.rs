//! The `models` table: uploaded URDF models (see `migrations/0005_models.sql`). Built-in models are compiled in
//! (`foftsim_urdf::BUILTIN`) and never stored.
//!
//! A row keeps the URDF text as uploaded, its SHA-256, the name, the derived summary (JSON text, written by the
//! caller) and the creation time. The same URDF text uploaded again under the same name is the same model:
//! [`Store::insert_model`] returns the row already stored ([`InsertModel::Existing`]), so repeating an upload
//! creates nothing and its id stays stable. A model is deleted only while no experiment (in any status: a finished
//! result names its model, and must stay reproducible) and no study refers to it.

use uuid::Uuid;
use uuid::fmt::Hyphenated;

use super::{Store, StoreError, fmt_time};

/// One row of `models`.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ModelRow {
    #[sqlx(try_from = "Hyphenated")]
    pub id: Uuid,
    pub name: String,
    pub urdf: String,
    pub sha256: String,
    pub summary: String,
    pub created_at: chrono::DateTime<chrono::Utc>,
}

/// A model to insert.
#[derive(Debug, Clone)]
pub struct NewModel {
    pub id: Uuid,
    pub name: String,
    pub urdf: String,
    pub summary: String,
    pub created_at: chrono::DateTime<chrono::Utc>,
}

/// What [`Store::insert_model`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum InsertModel {
    /// A new row, committed.
    Created(ModelRow),
    /// The same URDF text with the same name was stored before: that row, nothing written.
    Existing(ModelRow),
}

/// What [`Store::delete_model`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeleteModel {
    Deleted,
    NotFound,
    /// Experiments (`experiments`, any status) or studies (`studies`) refer to the model.
    InUse {
        experiments: u64,
        studies: u64,
    },
}

impl DeleteModel {
    /// [`DeleteModel::InUse`] when either count of referring rows is positive (both backends count alike).
    pub(crate) fn in_use(experiments: i64, studies: i64) -> Option<Self> {
        let n = |v: i64| u64::try_from(v).unwrap_or(0);
        (experiments > 0 || studies > 0).then(|| Self::InUse { experiments: n(experiments), studies: n(studies) })
    }
}

const COLUMNS: &str = "id, name, urdf, sha256, summary, created_at";

/// The hex SHA-256 of a URDF text, as stored in `models.sha256`.
pub fn content_hash(urdf: &str) -> String {
    use sha2::Digest as _;
    sha2::Sha256::digest(urdf.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

impl Store {
    /// Stores a model, or finds the one with the same text and name (see the module docs). Committed on `Ok`.
    pub async fn insert_model(&self, new: &NewModel) -> Result<InsertModel, StoreError> {
        let hash = content_hash(&new.urdf);
        let mut tx = self.begin_write().await?;
        let sql = format!("SELECT {COLUMNS} FROM models WHERE sha256 = ? AND name = ?");
        let existing: Option<ModelRow> =
            sqlx::query_as(sqlx::AssertSqlSafe(sql)).bind(&hash).bind(&new.name).fetch_optional(&mut *tx).await?;
        if let Some(row) = existing {
            tx.rollback().await?;
            return Ok(InsertModel::Existing(row));
        }
        let sql = format!(
            "INSERT INTO models (id, name, urdf, sha256, summary, created_at) VALUES (?, ?, ?, ?, ?, ?) \
             RETURNING {COLUMNS}"
        );
        let row: ModelRow = sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(new.id.to_string())
            .bind(&new.name)
            .bind(&new.urdf)
            .bind(&hash)
            .bind(&new.summary)
            .bind(fmt_time(new.created_at))
            .fetch_one(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(InsertModel::Created(row))
    }

    /// One model by id.
    pub async fn get_model(&self, id: Uuid) -> Result<Option<ModelRow>, StoreError> {
        let sql = format!("SELECT {COLUMNS} FROM models WHERE id = ?");
        sqlx::query_as(sqlx::AssertSqlSafe(sql))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await
            .map_err(|e| self.db_error(e))
    }

    /// Oldest first (ids are UUIDv7), after `after`, at most `limit` rows; without the URDF text (`urdf` empty).
    pub async fn list_models(&self, after: Option<Uuid>, limit: u32) -> Result<Vec<ModelRow>, StoreError> {
        let after = after.map(|u| u.to_string());
        sqlx::query_as(
            "SELECT id, name, '' AS urdf, sha256, summary, created_at FROM models \
             WHERE (? IS NULL OR id > ?) ORDER BY id LIMIT ?",
        )
        .bind(&after)
        .bind(&after)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await
        .map_err(|e| self.db_error(e))
    }

    /// Deletes a model no experiment or study refers to, in one write transaction (so an experiment inserted
    /// meanwhile is seen). A reference is the model's id anywhere in a stored spec: the id is a UUID, which no
    /// other spec field holds, so the text search finds exactly the specs that name it (`model`, a study's base or
    /// one of its axis values) with portable SQL.
    pub async fn delete_model(&self, id: Uuid) -> Result<DeleteModel, StoreError> {
        let id_text = id.to_string();
        let mut tx = self.begin_write().await?;
        let found: Option<i64> =
            sqlx::query_scalar("SELECT 1 FROM models WHERE id = ?").bind(&id_text).fetch_optional(&mut *tx).await?;
        if found.is_none() {
            tx.rollback().await?;
            return Ok(DeleteModel::NotFound);
        }
        let pattern = format!("%{id_text}%");
        let experiments: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM experiments WHERE spec LIKE ?")
            .bind(&pattern)
            .fetch_one(&mut *tx)
            .await?;
        let studies: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM studies WHERE spec LIKE ?")
            .bind(&pattern)
            .fetch_one(&mut *tx)
            .await?;
        if let Some(in_use) = DeleteModel::in_use(experiments, studies) {
            tx.rollback().await?;
            return Ok(in_use);
        }
        sqlx::query("DELETE FROM models WHERE id = ?").bind(&id_text).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(DeleteModel::Deleted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn store() -> Store {
        Store::connect("sqlite::memory:").await.expect("in-memory store")
    }

    fn new_model(name: &str, urdf: &str) -> NewModel {
        NewModel {
            id: Uuid::now_v7(),
            name: name.into(),
            urdf: urdf.into(),
            summary: "{}".into(),
            created_at: super::super::now(),
        }
    }

    #[tokio::test]
    async fn same_text_and_name_is_the_same_model() {
        let s = store().await;
        let InsertModel::Created(a) = s.insert_model(&new_model("arm", "<robot/>")).await.expect("insert") else {
            panic!("first insert must create");
        };
        assert_eq!(a.sha256, content_hash("<robot/>"));
        assert_eq!(a.sha256.len(), 64);
        let again = s.insert_model(&new_model("arm", "<robot/>")).await.expect("insert");
        assert_eq!(again, InsertModel::Existing(a.clone()));
        let other = s.insert_model(&new_model("arm2", "<robot/>")).await.expect("insert");
        assert!(matches!(other, InsertModel::Created(ref b) if b.id != a.id));
        let list = s.list_models(None, 10).await.expect("list");
        assert_eq!(list.len(), 2);
        assert_eq!(list[0].id, a.id);
        assert!(list[0].urdf.is_empty(), "the list leaves the text out");
        assert_eq!(s.list_models(Some(a.id), 10).await.expect("list").len(), 1);
        assert_eq!(s.get_model(a.id).await.expect("get").map(|r| r.urdf), Some("<robot/>".into()));
    }

    #[tokio::test]
    async fn delete_refuses_while_a_spec_names_the_model() {
        let s = store().await;
        let InsertModel::Created(m) = s.insert_model(&new_model("arm", "<robot/>")).await.expect("insert") else {
            panic!("first insert must create");
        };
        let e = super::super::NewExperiment {
            id: Uuid::now_v7(),
            name: None,
            controller: "foftntsm".into(),
            spec: format!(r#"{{"model":"{}"}}"#, m.id),
            idempotency_key: None,
            request_hash: None,
            created_at: super::super::now(),
        };
        s.insert_experiment(&e).await.expect("insert experiment");
        assert_eq!(s.delete_model(m.id).await.expect("delete"), DeleteModel::InUse { experiments: 1, studies: 0 });
        assert!(s.get_model(m.id).await.expect("get").is_some());
        // Finished or not, the experiment keeps the model; once the experiment is gone, the model can go.
        sqlx::query("DELETE FROM experiments WHERE id = ?")
            .bind(e.id.to_string())
            .execute(s.pool())
            .await
            .expect("delete");
        assert_eq!(s.delete_model(m.id).await.expect("delete"), DeleteModel::Deleted);
        assert_eq!(s.delete_model(m.id).await.expect("delete"), DeleteModel::NotFound);
    }
}
