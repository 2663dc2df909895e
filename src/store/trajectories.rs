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
/// one database connection (and keeps the WAL from being checkpointed past it); drop it when done. On PostgreSQL
/// with a blob store, it reads the blocks from the blob instead (see [`BlobReader`]).
#[derive(Debug)]
pub struct ResultReader {
    inner: Reader,
}

#[derive(Debug)]
enum Reader {
    Sqlite { tx: Transaction<'static, Sqlite>, id: Uuid },
    Postgres { tx: Transaction<'static, sqlx_postgres::Postgres>, id: Uuid },
    Blob(Box<BlobReader>),
}

impl ResultReader {
    /// A reader of the blocks in PostgreSQL's `trajectory_chunks`, in the read transaction that found the row.
    pub(crate) fn postgres(tx: Transaction<'static, sqlx_postgres::Postgres>, id: Uuid) -> Self {
        Self { inner: Reader::Postgres { tx, id } }
    }

    /// A reader of the blocks of a blob.
    pub(crate) fn blob(reader: BlobReader) -> Self {
        Self { inner: Reader::Blob(Box::new(reader)) }
    }

    /// Block `chunk` of column `col` (`rows` values), decoded; `None` if it is not stored.
    pub async fn block(&mut self, col: usize, chunk: usize, rows: usize) -> Result<Option<Vec<f64>>, StoreError> {
        let big = |n: usize| i64::try_from(n).unwrap_or(i64::MAX);
        let data: Option<Vec<u8>> = match &mut self.inner {
            Reader::Sqlite { tx, id } => {
                sqlx::query_scalar(
                    "SELECT data FROM trajectory_chunks WHERE experiment_id = ? AND col = ? AND chunk = ?",
                )
                .bind(id.to_string())
                .bind(big(col))
                .bind(big(chunk))
                .fetch_optional(&mut **tx)
                .await?
            }
            Reader::Postgres { tx, id } => {
                let small = |n: usize| i32::try_from(n).unwrap_or(i32::MAX);
                sqlx::query_scalar(
                    "SELECT data FROM trajectory_chunks WHERE experiment_id = $1 AND col = $2 AND chunk = $3",
                )
                .bind(*id)
                .bind(small(col))
                .bind(small(chunk))
                .fetch_optional(&mut **tx)
                .await?
            }
            Reader::Blob(blob) => return blob.block(col, chunk, rows).await.map(Some),
        };
        data.map(|d| codec::decode_chunk(&d, rows).map_err(|e| StoreError::Corrupt(e.to_string()))).transpose()
    }
}

/// Every column of a found trajectory, block by block (on either database, or from its blob).
pub(crate) async fn read_columns(
    id: Uuid,
    stored: StoredTrajectory,
    mut reader: ResultReader,
) -> Result<Columns, StoreError> {
    let Some(block_rows) = stored.block_rows() else { return stored.decode() };
    let rows = stored.row_count;
    let mut columns: Columns = Vec::with_capacity(stored.column_names.len());
    for (col, name) in stored.column_names.iter().enumerate() {
        let mut values = Vec::with_capacity(rows);
        for chunk in 0..codec::chunk_count(rows, block_rows) {
            let n = block_rows.min(rows - chunk * block_rows);
            let block = reader.block(col, chunk, n).await?.ok_or_else(|| {
                StoreError::Corrupt(format!("trajectory of {id}: block {chunk} of column {col} missing"))
            })?;
            values.extend(block);
        }
        columns.push((name.clone(), values));
    }
    Ok(columns)
}

/// The blocks of a trajectory stored as one blob (`--blob-store`): a block is a byte range of the blob, found by
/// the block lengths its row recorded. The blob's size and SHA-256 were checked against the row before this reader
/// was made; a small blob is held in memory from that check, a large one is read a block at a time.
#[derive(Debug)]
pub struct BlobReader {
    pub(crate) store: super::blob::BlobStore,
    pub(crate) experiment: Uuid,
    pub(crate) key: String,
    /// Byte offsets of the blocks: block `i` is `offsets[i]..offsets[i + 1]`.
    pub(crate) offsets: Vec<u64>,
    /// Blocks per column.
    pub(crate) per_column: usize,
    /// The whole blob, when it was small enough to keep from the check.
    pub(crate) whole: Option<bytes::Bytes>,
}

impl BlobReader {
    async fn block(&mut self, col: usize, chunk: usize, rows: usize) -> Result<Vec<f64>, StoreError> {
        let damaged = |why: String| StoreError::DamagedResult { experiment: self.experiment, why };
        let i = col * self.per_column + chunk;
        let (Some(&lo), Some(&hi)) = (self.offsets.get(i), self.offsets.get(i + 1)) else {
            return Err(damaged(format!("block {chunk} of column {col} is not in its blob")));
        };
        let data = match &self.whole {
            Some(whole) => whole.slice(lo as usize..hi as usize),
            None => self.store.get_range(&self.key, lo..hi).await.map_err(|e| match e {
                super::blob::BlobError::NotFound(_) => damaged(format!("its blob {} is gone", self.key)),
                other => other.into(),
            })?,
        };
        if data.len() as u64 != hi - lo {
            return Err(damaged(format!(
                "block {chunk} of column {col}: {} bytes read, {} expected",
                data.len(),
                hi - lo
            )));
        }
        codec::decode_chunk(&data, rows).map_err(|e| damaged(format!("block {chunk} of column {col}: {e}")))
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
                    Some(stored) => ResultRead::Found(stored, ResultReader { inner: Reader::Sqlite { tx, id } }),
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
