//! Trajectories on PostgreSQL: in the database (`trajectories` + `trajectory_chunks`, as on SQLite), or, with a
//! blob store (`--blob-store`, [`crate::store::blob`]), as one object per result with its key, size, SHA-256 and
//! block lengths in the `trajectories` row (`migrations_pg/0002_trajectory_blobs.sql`).
//!
//! The order of a write with a blob store: the blob first (under a key of the claim's attempt), then the fenced
//! commit of the row that references it; so a committed row never names a blob that was not written. A blob
//! without a row is an orphan, and is removed by whoever knows it is one:
//! - the writer, at once, when the fence refuses its commit (its lease was lost) — unless a row references that key
//!   (a retried commit whose first try did commit);
//! - the deleter of an experiment or a study, after its delete commits;
//! - [`PgStore::sweep_orphan_blobs`], for every other case (a writer that died between its put and its commit, a
//!   delete whose blob delete failed): it lists the blobs older than a grace period and deletes those no row
//!   references. The grace must exceed the longest time between a put and its commit (the lease plus the commit's
//!   retries), so a write in flight is never swept.
//!
//! A read checks the blob's size and SHA-256 against the row before it hands out anything, so a damaged or missing
//! blob is an error naming the experiment ([`StoreError::DamagedResult`]), never wrong numbers.

use std::time::Duration;

use bytes::Bytes;
use uuid::Uuid;

use super::PgStore;
use crate::store::backend::Claim;
use crate::store::blob::{self, BlobError, BlobStore};
use crate::store::codec::{self, EncodedTrajectory};
use crate::store::trajectories::{BlobReader, Columns, ResultRead, ResultReader, StoredTrajectory, read_columns};
use crate::store::{Status, StoreError};

/// Blobs up to this size are read whole to be checked and then served from memory; larger ones are checked as a
/// stream and then read a block at a time, so a read holds a few MB whatever the length of the result.
pub const WHOLE_BLOB_MAX: u64 = 16 * 1024 * 1024;

/// How long a blob must be unreferenced before a sweep deletes it, unless a caller says otherwise: far longer than
/// a lease and the commit's retries.
pub const DEFAULT_ORPHAN_GRACE: Duration = Duration::from_secs(3600);

/// A blob written for a result, before the commit that references it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlobRef {
    pub key: String,
    pub size: i64,
    pub sha256: [u8; 32],
    /// Byte length of each block, in the order of [`EncodedTrajectory::chunks`] (one entry for a one-blob
    /// encoding).
    pub chunk_sizes: Vec<i64>,
}

/// What a sweep found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Swept {
    /// Blobs older than the grace period.
    pub old: u64,
    /// Of those, the ones no row referenced, now deleted.
    pub deleted: u64,
}

fn big(n: usize) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

impl PgStore {
    /// Stores trajectories in `blobs` from now on (`None`: in the database). Rows written either way stay readable
    /// (a row names where its trajectory is), provided the process that reads a blob row has the blob store.
    pub fn with_blob_store(mut self, blobs: Option<BlobStore>) -> Self {
        self.blobs = blobs;
        self
    }

    /// The blob store, if trajectories go to one.
    pub fn blob_store(&self) -> Option<&BlobStore> {
        self.blobs.as_ref()
    }

    /// Writes the blob of `claim`'s result, when there is a blob store (`None` otherwise): the first half of
    /// [`PgStore::finish_succeeded`], before its fenced commit.
    pub(super) async fn put_blob(
        &self,
        claim: &Claim,
        trajectory: &EncodedTrajectory,
    ) -> Result<Option<BlobRef>, StoreError> {
        let Some(store) = &self.blobs else { return Ok(None) };
        let (bytes, chunk_sizes) = if trajectory.chunk_rows.is_none() {
            (trajectory.data.clone(), vec![big(trajectory.data.len())])
        } else {
            let mut bytes = Vec::with_capacity(trajectory.chunks.iter().map(Vec::len).sum());
            for chunk in &trajectory.chunks {
                bytes.extend_from_slice(chunk);
            }
            (bytes, trajectory.chunks.iter().map(|c| big(c.len())).collect())
        };
        let sha256 = blob::sha256(&bytes);
        let key = BlobStore::trajectory_key(claim.id, claim.attempt, &sha256);
        let size = big(bytes.len());
        store.put(&key, Bytes::from(bytes)).await?;
        Ok(Some(BlobRef { key, size, sha256, chunk_sizes }))
    }

    /// After the fence refused the commit of a result whose blob was written: deletes that blob at once, unless a
    /// row references its key (an earlier try of the same commit that did commit, its answer lost). Failures are
    /// logged and left to the sweep.
    pub(super) async fn discard_blob(&self, blob: &BlobRef) {
        let Some(store) = &self.blobs else { return };
        match referenced(&self.pool, std::slice::from_ref(&blob.key)).await {
            Ok(refs) if refs.is_empty() => {
                if let Err(e) = store.delete(&blob.key).await {
                    tracing::warn!(key = %blob.key, error = %e, "could not delete the blob of a lost lease; the sweep will");
                }
            }
            Ok(_) => {}
            Err(e) => {
                tracing::warn!(key = %blob.key, error = %e, "could not check a blob of a lost lease; the sweep will")
            }
        }
    }

    /// Deletes the blobs of rows whose delete has committed. Failures are logged and left to the sweep.
    pub(super) async fn delete_blobs(&self, keys: &[String]) {
        let Some(store) = &self.blobs else {
            if !keys.is_empty() {
                tracing::warn!(
                    blobs = keys.len(),
                    "deleted rows named blobs, but this process has no blob store; the sweep of a process with one will delete them"
                );
            }
            return;
        };
        for key in keys {
            if let Err(e) = store.delete(key).await {
                tracing::warn!(key = %key, error = %e, "could not delete the blob of a deleted experiment; the sweep will");
            }
        }
    }

    /// Deletes the trajectory blobs that no row references and that are older than `older_than` (so a blob
    /// written for a commit still in flight is left alone). Without a blob store, nothing to do.
    pub async fn sweep_orphan_blobs(&self, older_than: Duration) -> Result<Swept, StoreError> {
        let Some(store) = &self.blobs else { return Ok(Swept::default()) };
        let old = store.list_trajectories_older_than(older_than).await?;
        let mut swept = Swept { old: old.len() as u64, deleted: 0 };
        for batch in old.chunks(1000) {
            let keys: Vec<String> = batch.iter().map(|m| m.key.clone()).collect();
            let refs = referenced(&self.pool, &keys).await?;
            for key in keys.iter().filter(|k| !refs.contains(k)) {
                store.delete(key).await?;
                swept.deleted += 1;
            }
        }
        Ok(swept)
    }

    /// The status of an experiment and, if it succeeded, its trajectory's shape and a reader of its blocks. The
    /// row and its trajectory row come from one snapshot (a repeatable-read transaction, kept by the reader of
    /// blocks stored in the database). A blob is checked (size, SHA-256) before this returns.
    pub async fn get_result(&self, id: Uuid) -> Result<ResultRead, StoreError> {
        #[derive(sqlx::FromRow)]
        struct Row {
            encoding: String,
            row_count: i64,
            column_names: String,
            data: Vec<u8>,
            chunk_rows: Option<i64>,
            blob_key: Option<String>,
            blob_size: Option<i64>,
            blob_sha256: Option<Vec<u8>>,
            blob_chunk_sizes: Option<Vec<i64>>,
        }
        let mut tx = self.pool.begin_with("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY").await?;
        let found: Option<(Status, bool)> =
            sqlx::query_as("SELECT status, keep_trajectory FROM experiments WHERE id = $1")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        let keep = match found {
            None => return Ok(ResultRead::NotFound),
            Some((Status::Succeeded, keep)) => keep,
            Some((other, _)) => return Ok(ResultRead::NoResult(other)),
        };
        let row: Option<Row> = sqlx::query_as(
            "SELECT encoding, row_count, column_names, data, chunk_rows, blob_key, blob_size, blob_sha256, \
             blob_chunk_sizes FROM trajectories WHERE experiment_id = $1",
        )
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            return if keep {
                Err(StoreError::Corrupt(format!("experiment {id} succeeded but its trajectory is not stored")))
            } else {
                Ok(ResultRead::NotKept)
            };
        };
        let damaged = |why: String| StoreError::DamagedResult { experiment: id, why };
        let mut stored = StoredTrajectory {
            encoding: row.encoding,
            row_count: usize::try_from(row.row_count).map_err(|e| damaged(e.to_string()))?,
            column_names: serde_json::from_str(&row.column_names).map_err(|e| damaged(e.to_string()))?,
            data: row.data,
            chunk_rows: row.chunk_rows,
        };
        let Some(key) = row.blob_key else { return Ok(ResultRead::Found(stored, ResultReader::postgres(tx, id))) };
        // The row is read; the blob is immutable under its key, so the connection is not held while it is read.
        tx.commit().await?;
        let (size, sha256, chunk_sizes) = match (row.blob_size, row.blob_sha256, row.blob_chunk_sizes) {
            (Some(size), Some(sha), Some(sizes)) => (u64::try_from(size).unwrap_or(u64::MAX), sha, sizes),
            _ => return Err(damaged(format!("its row names the blob {key} without its size and hash"))),
        };
        let store = self.blobs.as_ref().ok_or_else(|| {
            damaged(format!("it is stored in a blob store ({key}), and this process was started without --blob-store"))
        })?;
        let gone = |e: BlobError| match e {
            BlobError::NotFound(_) => damaged(format!("its blob {key} is missing from the blob store")),
            other => other.into(),
        };
        let check = |got_size: u64, got_sha: &[u8]| {
            if got_size != size {
                Err(damaged(format!("its blob {key} has {got_size} bytes, the database recorded {size}")))
            } else if got_sha != sha256.as_slice() {
                Err(damaged(format!("the SHA-256 of its blob {key} is not the one the database recorded")))
            } else {
                Ok(())
            }
        };
        let whole = if size <= WHOLE_BLOB_MAX {
            let bytes = store.get(&key).await.map_err(gone)?;
            check(bytes.len() as u64, &blob::sha256(&bytes))?;
            Some(bytes)
        } else {
            let (got_size, got_sha) = store.size_and_sha256(&key).await.map_err(gone)?;
            check(got_size, &got_sha)?;
            None
        };
        let mut offsets = Vec::with_capacity(chunk_sizes.len() + 1);
        offsets.push(0u64);
        for &n in &chunk_sizes {
            let n = u64::try_from(n).map_err(|e| damaged(e.to_string()))?;
            offsets.push(offsets.last().copied().unwrap_or(0) + n);
        }
        if offsets.last() != Some(&size) {
            return Err(damaged(format!("the block lengths of its blob {key} do not add up to its size")));
        }
        let per_column = match stored.block_rows() {
            Some(rows) => codec::chunk_count(stored.row_count, rows),
            None => {
                // One blob of the one-blob encoding: its bytes are the trajectory's `data`.
                stored.data = whole.as_ref().map(|b| b.to_vec()).unwrap_or_default();
                if stored.data.len() as u64 != size {
                    stored.data = store.get(&key).await.map_err(gone)?.to_vec();
                    check(stored.data.len() as u64, &blob::sha256(&stored.data))?;
                }
                1
            }
        };
        if stored.block_rows().is_some() && chunk_sizes.len() != stored.column_names.len() * per_column {
            return Err(damaged(format!(
                "its blob {key} has {} blocks, {} columns of {per_column} expected",
                chunk_sizes.len(),
                stored.column_names.len()
            )));
        }
        let reader = BlobReader { store: store.clone(), experiment: id, key, offsets, per_column, whole };
        Ok(ResultRead::Found(stored, ResultReader::blob(reader)))
    }

    /// The stored trajectory of a succeeded experiment, decoded; `None` if it has none (not succeeded, not kept,
    /// no such experiment).
    pub async fn trajectory_columns(&self, id: Uuid) -> Result<Option<Columns>, StoreError> {
        match self.get_result(id).await? {
            ResultRead::Found(stored, reader) => read_columns(id, stored, reader).await.map(Some),
            _ => Ok(None),
        }
    }
}

/// Which of `keys` a `trajectories` row references.
async fn referenced(pool: &sqlx_postgres::PgPool, keys: &[String]) -> Result<Vec<String>, StoreError> {
    Ok(sqlx::query_scalar("SELECT blob_key FROM trajectories WHERE blob_key = ANY($1)")
        .bind(keys)
        .fetch_all(pool)
        .await?)
}

/// The blob keys of an experiment's trajectory (read in the transaction that deletes it).
pub(super) async fn blob_keys_of_experiment(
    tx: &mut sqlx::Transaction<'static, sqlx_postgres::Postgres>,
    id: Uuid,
) -> Result<Vec<String>, StoreError> {
    Ok(sqlx::query_scalar("SELECT blob_key FROM trajectories WHERE experiment_id = $1 AND blob_key IS NOT NULL")
        .bind(id)
        .fetch_all(&mut **tx)
        .await?)
}

/// The blob keys of the trajectories of a study's children (read in the transaction that deletes it).
pub(super) async fn blob_keys_of_study(
    tx: &mut sqlx::Transaction<'static, sqlx_postgres::Postgres>,
    study: Uuid,
) -> Result<Vec<String>, StoreError> {
    Ok(sqlx::query_scalar(
        "SELECT t.blob_key FROM trajectories t JOIN experiments e ON e.id = t.experiment_id \
         WHERE e.study_id = $1 AND t.blob_key IS NOT NULL",
    )
    .bind(study)
    .fetch_all(&mut **tx)
    .await?)
}

/// The values of a result's `trajectories` row and of its `trajectory_chunks` rows, as the inserts bind them
/// ([`insert_trajectory`], and the one-statement fenced commit of a worker).
pub(super) struct Shape<'a> {
    pub encoding: &'a str,
    pub row_count: i64,
    /// JSON array of the column names.
    pub column_names: String,
    pub raw_bytes: i64,
    /// The one-blob encoding's bytes in the database; empty with a blob store.
    pub data: &'a [u8],
    pub chunk_rows: Option<i64>,
    /// The blocks for `trajectory_chunks`: none with a blob store (they are in the blob).
    pub chunks: Chunks<'a>,
}

/// `trajectory_chunks` rows as the arrays that `UNNEST` takes: column, block, bytes.
#[derive(Default)]
pub(super) struct Chunks<'a> {
    pub cols: Vec<i32>,
    pub chunks: Vec<i32>,
    pub data: &'a [Vec<u8>],
}

impl<'a> Shape<'a> {
    /// The rows of `trajectory`, its blocks in the database unless `blob` names the blob that holds them.
    pub fn of(trajectory: &'a EncodedTrajectory, blob: Option<&BlobRef>) -> Result<Self, StoreError> {
        let empty: &[u8] = &[];
        let chunks = match (trajectory.chunk_rows, blob) {
            (Some(chunk_rows), None) => {
                let per_column = codec::chunk_count(trajectory.row_count, chunk_rows).max(1);
                let index = |k: usize| i32::try_from(k).unwrap_or(i32::MAX);
                Chunks {
                    cols: (0..trajectory.chunks.len()).map(|k| index(k / per_column)).collect(),
                    chunks: (0..trajectory.chunks.len()).map(|k| index(k % per_column)).collect(),
                    data: &trajectory.chunks,
                }
            }
            _ => Chunks::default(),
        };
        Ok(Self {
            encoding: &trajectory.encoding,
            row_count: big(trajectory.row_count),
            column_names: serde_json::to_string(&trajectory.column_names)
                .map_err(|e| StoreError::Corrupt(e.to_string()))?,
            raw_bytes: big(trajectory.raw_bytes),
            data: if blob.is_some() { empty } else { trajectory.data.as_slice() },
            chunk_rows: trajectory.chunk_rows.map(big),
            chunks,
        })
    }
}

/// Inserts a result's trajectory in `tx`: its shape row, and its blocks either as rows of `trajectory_chunks` or,
/// when `blob` names the blob already written, only as that blob's key, size, hash and block lengths.
pub(super) async fn insert_trajectory(
    tx: &mut sqlx::Transaction<'static, sqlx_postgres::Postgres>,
    id: Uuid,
    trajectory: &EncodedTrajectory,
    blob: Option<&BlobRef>,
) -> Result<(), StoreError> {
    let shape = Shape::of(trajectory, blob)?;
    sqlx::query(
        "INSERT INTO trajectories (experiment_id, encoding, row_count, column_names, raw_bytes, data, chunk_rows, \
         blob_key, blob_size, blob_sha256, blob_chunk_sizes) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11)",
    )
    .bind(id)
    .bind(shape.encoding)
    .bind(shape.row_count)
    .bind(&shape.column_names)
    .bind(shape.raw_bytes)
    .bind(shape.data)
    .bind(shape.chunk_rows)
    .bind(blob.map(|b| b.key.as_str()))
    .bind(blob.map(|b| b.size))
    .bind(blob.map(|b| b.sha256.as_slice()))
    .bind(blob.map(|b| b.chunk_sizes.as_slice()))
    .execute(&mut **tx)
    .await?;
    if !shape.chunks.data.is_empty() {
        // One statement for all the blocks (arrays unnested), not one round trip per block.
        sqlx::query(
            "INSERT INTO trajectory_chunks (experiment_id, col, chunk, data) \
             SELECT $1, * FROM UNNEST($2::integer[], $3::integer[], $4::bytea[])",
        )
        .bind(id)
        .bind(&shape.chunks.cols)
        .bind(&shape.chunks.chunks)
        .bind(shape.chunks.data)
        .execute(&mut **tx)
        .await?;
    }
    Ok(())
}
