//! The `trajectories` table: the columns of a succeeded experiment as one compressed blob (see [`super::codec`]).
//! Rows are written by [`Store::finish_succeeded`] in the same transaction as the status.

use uuid::Uuid;

use super::codec;
use super::{Store, StoreError};

/// Named columns of a stored trajectory, decoded.
pub type Columns = Vec<(String, Vec<f64>)>;

/// A stored trajectory, still encoded. `column_names` is stored as a JSON array of text.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct StoredTrajectory {
    pub encoding: String,
    #[sqlx(try_from = "i64")]
    pub row_count: usize,
    #[sqlx(json)]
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
        Ok(sqlx::query_as("SELECT encoding, row_count, column_names, data FROM trajectories WHERE experiment_id = ?")
            .bind(id.to_string())
            .fetch_optional(self.pool())
            .await?)
    }
}
