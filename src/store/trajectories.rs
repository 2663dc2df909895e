//! The `trajectories` table: the columns of a succeeded experiment as one compressed blob (see [`super::codec`]).
//! Rows are written by [`Store::finish_succeeded`] in the same transaction as the status.

use uuid::Uuid;

use super::codec;
use super::{Status, Store, StoreError};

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

/// What a read of an experiment's result found.
#[derive(Debug)]
pub enum ResultRead {
    /// No experiment has this id (never had, or deleted).
    NotFound,
    /// The experiment exists but has not succeeded.
    NoResult(Status),
    /// It succeeded; its trajectory.
    Found(StoredTrajectory),
}

impl Store {
    /// The stored trajectory of an experiment, if any.
    pub async fn get_trajectory(&self, id: Uuid) -> Result<Option<StoredTrajectory>, StoreError> {
        sqlx::query_as("SELECT encoding, row_count, column_names, data FROM trajectories WHERE experiment_id = ?")
            .bind(id.to_string())
            .fetch_optional(self.pool())
            .await
            .map_err(|e| self.db_error(e))
    }

    /// The status of an experiment and, if it succeeded, its trajectory, read in one transaction: a delete that
    /// commits meanwhile makes it [`ResultRead::NotFound`], never a succeeded row without its trajectory.
    pub async fn get_result(&self, id: Uuid) -> Result<ResultRead, StoreError> {
        let mut tx = self.begin_read().await?;
        let status: Option<Status> = sqlx::query_scalar("SELECT status FROM experiments WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(|e| self.db_error(e))?;
        let read = match status {
            None => ResultRead::NotFound,
            Some(Status::Succeeded) => {
                let stored: Option<StoredTrajectory> = sqlx::query_as(
                    "SELECT encoding, row_count, column_names, data FROM trajectories WHERE experiment_id = ?",
                )
                .bind(id.to_string())
                .fetch_optional(&mut *tx)
                .await
                .map_err(|e| self.db_error(e))?;
                let stored = stored.ok_or_else(|| {
                    StoreError::Corrupt(format!("experiment {id} succeeded but its trajectory is not stored"))
                })?;
                ResultRead::Found(stored)
            }
            Some(other) => ResultRead::NoResult(other),
        };
        tx.commit().await?;
        Ok(read)
    }
}
