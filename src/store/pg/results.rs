//! Reading a result on PostgreSQL: the status and the trajectory's shape in one `REPEATABLE READ` snapshot, and
//! the blocks read later in that same snapshot ([`ResultReader`]), as on SQLite: a `DELETE` that commits meanwhile
//! makes the read a 404 (if first) or is not seen, never a succeeded row without its trajectory.

use uuid::Uuid;

use super::PgStore;
use crate::store::trajectories::{ResultRead, ResultReader, StoredTrajectory};
use crate::store::{Status, StoreError};

/// The shape row as PostgreSQL types it (`column_names` is JSON text, not a JSON column).
#[derive(sqlx::FromRow)]
struct PgShape {
    encoding: String,
    row_count: i64,
    column_names: String,
    data: Vec<u8>,
    chunk_rows: Option<i64>,
}

impl TryFrom<PgShape> for StoredTrajectory {
    type Error = StoreError;

    fn try_from(s: PgShape) -> Result<Self, StoreError> {
        let corrupt = |e: String| StoreError::Corrupt(format!("stored trajectory: {e}"));
        Ok(Self {
            encoding: s.encoding,
            row_count: usize::try_from(s.row_count).map_err(|e| corrupt(e.to_string()))?,
            column_names: serde_json::from_str(&s.column_names).map_err(|e| corrupt(e.to_string()))?,
            data: s.data,
            chunk_rows: s.chunk_rows,
        })
    }
}

impl PgStore {
    /// The status of an experiment and, if it succeeded, its trajectory's shape and a reader of its blocks, in one
    /// read-only snapshot (the reader holds it, and a connection, until dropped).
    pub async fn get_result(&self, id: Uuid) -> Result<ResultRead, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY").await?;
        let row: Option<(Status, bool)> =
            sqlx::query_as("SELECT status, keep_trajectory FROM experiments WHERE id = $1")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        Ok(match row {
            None => ResultRead::NotFound,
            Some((Status::Succeeded, keep)) => {
                let shape: Option<PgShape> = sqlx::query_as(
                    "SELECT encoding, row_count, column_names, data, chunk_rows FROM trajectories \
                     WHERE experiment_id = $1",
                )
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
                match shape {
                    Some(shape) => ResultRead::Found(shape.try_into()?, ResultReader::postgres(tx, id)),
                    None if !keep => ResultRead::NotKept,
                    None => {
                        return Err(StoreError::Corrupt(format!(
                            "experiment {id} succeeded but its trajectory is not stored"
                        )));
                    }
                }
            }
            Some((other, _)) => ResultRead::NoResult(other),
        })
    }
}
