//! The `trajectories` table (one row per succeeded experiment: encoding, row count, column names) and
//! `trajectory_chunks` (its columns in compressed blocks of rows, see [`super::codec`]). Both are written by
//! [`Store::finish_succeeded`] in the same transaction as the status. Results stored before the chunked encoding
//! keep their one blob in `trajectories.data`.

use sqlx::{Sqlite, Transaction};
use uuid::Uuid;

use super::codec;
use super::{Status, Store, StoreError};

/// Named columns of a stored trajectory, decoded.
pub type Columns = Vec<(String, Vec<f64>)>;

/// A stored trajectory as read with its experiment: for the chunked encoding, only its shape (the blocks are read
/// one at a time with [`Store::trajectory_block`]); for the one-blob encoding, the blob too.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct StoredTrajectory {
    pub encoding: String,
    #[sqlx(try_from = "i64")]
    pub row_count: usize,
    #[sqlx(json)]
    pub column_names: Vec<String>,
    pub data: Vec<u8>,
    pub chunk_rows: Option<i64>,
}

impl StoredTrajectory {
    /// Rows per block (the chunked encoding), `None` for one blob.
    pub fn block_rows(&self) -> Option<usize> {
        self.chunk_rows.and_then(|n| usize::try_from(n).ok()).filter(|&n| n > 0)
    }

    /// Decompresses a one-blob trajectory (CPU work: call it off the async threads for big trajectories).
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
    /// It succeeded as a study child that keeps no trajectory (metrics and bucket summary only).
    NotKept,
    /// It succeeded: its trajectory's shape (and blob, if stored as one), and a reader of its blocks.
    Found(StoredTrajectory, ResultReader),
}

/// Reads the blocks of one stored trajectory inside the read transaction that found it, so every block comes from
/// the same snapshot as the status: a `DELETE` that commits meanwhile does not cut a read short. Holding it holds
/// one database connection (and keeps the WAL from being checkpointed past it); drop it when done.
#[derive(Debug)]
pub struct ResultReader {
    tx: ReaderTx,
    id: Uuid,
}

/// The read transaction a [`ResultReader`] reads its blocks in, on either backend.
#[derive(Debug)]
enum ReaderTx {
    Sqlite(Transaction<'static, Sqlite>),
    /// `REPEATABLE READ READ ONLY` on PostgreSQL: every block from the snapshot that read the status.
    Postgres(Transaction<'static, sqlx_postgres::Postgres>),
}

impl ResultReader {
    /// A reader of `id`'s blocks in a PostgreSQL snapshot (see `store::pg`).
    pub(crate) fn postgres(tx: Transaction<'static, sqlx_postgres::Postgres>, id: Uuid) -> Self {
        Self { tx: ReaderTx::Postgres(tx), id }
    }

    /// Block `chunk` of column `col` (`rows` values), decoded; `None` if it is not stored.
    pub async fn block(&mut self, col: usize, chunk: usize, rows: usize) -> Result<Option<Vec<f64>>, StoreError> {
        let (c, k) = (i64::try_from(col).unwrap_or(i64::MAX), i64::try_from(chunk).unwrap_or(i64::MAX));
        let data: Option<Vec<u8>> = match &mut self.tx {
            ReaderTx::Sqlite(tx) => {
                sqlx::query_scalar(
                    "SELECT data FROM trajectory_chunks WHERE experiment_id = ? AND col = ? AND chunk = ?",
                )
                .bind(self.id.to_string())
                .bind(c)
                .bind(k)
                .fetch_optional(&mut **tx)
                .await?
            }
            ReaderTx::Postgres(tx) => {
                sqlx::query_scalar(
                    "SELECT data FROM trajectory_chunks WHERE experiment_id = $1 AND col = $2 AND chunk = $3",
                )
                .bind(self.id)
                .bind(i32::try_from(c).unwrap_or(i32::MAX))
                .bind(i32::try_from(k).unwrap_or(i32::MAX))
                .fetch_optional(&mut **tx)
                .await?
            }
        };
        data.map(|d| codec::decode_chunk(&d, rows).map_err(|e| StoreError::Corrupt(e.to_string()))).transpose()
    }
}

const SELECT_TRAJECTORY: &str =
    "SELECT encoding, row_count, column_names, data, chunk_rows FROM trajectories WHERE experiment_id = ?";

impl Store {
    /// The stored trajectory of an experiment, if any.
    pub async fn get_trajectory(&self, id: Uuid) -> Result<Option<StoredTrajectory>, StoreError> {
        sqlx::query_as(SELECT_TRAJECTORY)
            .bind(id.to_string())
            .fetch_optional(self.pool())
            .await
            .map_err(|e| self.db_error(e))
    }

    /// The status of an experiment and, if it succeeded, its trajectory and a reader of its blocks, all in one
    /// read transaction: a delete that commits meanwhile makes it [`ResultRead::NotFound`] (if first) or is not
    /// seen at all, never a succeeded row without its trajectory.
    pub async fn get_result(&self, id: Uuid) -> Result<ResultRead, StoreError> {
        let mut tx = self.begin_read().await?;
        let status: Option<Status> = sqlx::query_scalar("SELECT status FROM experiments WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(|e| self.db_error(e))?;
        Ok(match status {
            None => ResultRead::NotFound,
            Some(Status::Succeeded) => {
                let stored: Option<StoredTrajectory> = sqlx::query_as(SELECT_TRAJECTORY)
                    .bind(id.to_string())
                    .fetch_optional(&mut *tx)
                    .await
                    .map_err(|e| self.db_error(e))?;
                match stored {
                    Some(stored) => ResultRead::Found(stored, ResultReader { tx: ReaderTx::Sqlite(tx), id }),
                    None => {
                        let child: Option<i64> =
                            sqlx::query_scalar("SELECT keep_trajectory FROM experiments WHERE id = ?")
                                .bind(id.to_string())
                                .fetch_optional(&mut *tx)
                                .await
                                .map_err(|e| self.db_error(e))?;
                        if child == Some(0) {
                            ResultRead::NotKept
                        } else {
                            return Err(StoreError::Corrupt(format!(
                                "experiment {id} succeeded but its trajectory is not stored"
                            )));
                        }
                    }
                }
            }
            Some(other) => ResultRead::NoResult(other),
        })
    }
}
