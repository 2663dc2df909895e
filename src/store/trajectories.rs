//! The `trajectories` table: the columns of a succeeded experiment as one compressed blob (see [`super::codec`]).
//! Rows are written by [`Store::finish_succeeded`] in the same transaction as the status.

use sqlx::Row;
use uuid::Uuid;

use super::codec;
use super::{Store, StoreError};

/// Named columns of a stored trajectory, decoded.
pub type Columns = Vec<(String, Vec<f64>)>;

/// A stored trajectory, still encoded.
#[derive(Debug, Clone)]
pub struct StoredTrajectory {
    pub encoding: String,
    pub row_count: usize,
    pub column_names: Vec<String>,
    pub data: Vec<u8>,
}

impl StoredTrajectory {
    /// Decompresses the columns (CPU work: call it off the async threads for big trajectories).
    pub fn decode(self) -> Result<Columns, StoreError> {
        codec::decode(&self.encoding, self.row_count, self.column_names, &self.data)
            .map_err(|e| StoreError::Corrupt(e.to_string()))
    }
}

impl Store {
    /// The stored trajectory of an experiment, if any.
    pub async fn get_trajectory(&self, id: Uuid) -> Result<Option<StoredTrajectory>, StoreError> {
        let row =
            sqlx::query("SELECT encoding, row_count, column_names, data FROM trajectories WHERE experiment_id = ?")
                .bind(id.to_string())
                .fetch_optional(self.pool())
                .await?;
        let Some(row) = row else { return Ok(None) };
        let names: String = row.try_get("column_names")?;
        let rows: i64 = row.try_get("row_count")?;
        Ok(Some(StoredTrajectory {
            encoding: row.try_get("encoding")?,
            row_count: usize::try_from(rows).map_err(|e| StoreError::Corrupt(e.to_string()))?,
            column_names: serde_json::from_str(&names).map_err(|e| StoreError::Corrupt(e.to_string()))?,
            data: row.try_get("data")?,
        }))
    }
}
