//! Trajectory blobs in an object store (`--blob-store`), on the Apache Arrow project's `object_store` crate: a
//! directory (`file:///dir`, its `LocalFileSystem`) or an S3 bucket (`s3://bucket/prefix`, with the cargo feature
//! `s3`; endpoint, region and credentials from the `AWS_*` environment variables, e.g. `AWS_ENDPOINT_URL` and
//! `AWS_ALLOW_HTTP=true` for MinIO).
//!
//! A blob is one result's encoded trajectory: the zstd frames of its blocks ([`super::codec`]) end to end. Its key
//! is `trajectories/<experiment>/<attempt>.<first 16 hex digits of its SHA-256>`, so each attempt writes its own
//! key (an attempt that lost its lease can never overwrite the blob of the one that replaced it) and a retried
//! write of the same result writes the same key with the same bytes. The database row that references a blob
//! holds its key, size and SHA-256 (`migrations_pg/0002_trajectory_blobs.sql`); a read checks both.
//!
//! Writes are atomic in both stores (the local one writes a temporary file and renames it; S3 `PUT` is atomic),
//! so a reader never sees half a blob.

use std::ops::Range;
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use futures_util::StreamExt as _;
use object_store::path::Path;
use object_store::{ObjectStore, ObjectStoreExt as _};
use sha2::{Digest as _, Sha256};
use uuid::Uuid;

/// The folder of the trajectory blobs inside the store (a sweep lists only it).
pub const TRAJECTORIES: &str = "trajectories";

/// What `--blob-store` accepts, for error messages.
pub const ACCEPTED: &str = "file:///absolute/directory, or s3://bucket[/prefix] (a build with `--features s3`; \
                            endpoint and credentials from AWS_* environment variables)";

/// Why a blob store call failed.
#[derive(Debug, thiserror::Error)]
pub enum BlobError {
    /// The `--blob-store` URL is not one this build accepts.
    #[error("--blob-store {url:?}: {why}; accepted: {ACCEPTED}")]
    BadUrl { url: String, why: String },
    /// `--blob-store` given with a SQLite database.
    #[error(
        "--blob-store needs a PostgreSQL database (--database postgres://…): SQLite keeps trajectories in its \
         database file"
    )]
    NotWithSqlite,
    /// The object does not exist.
    #[error("blob {0} not found in the blob store")]
    NotFound(String),
    /// The store failed (unreachable, refused, I/O error).
    #[error("blob store error: {0}")]
    Store(object_store::Error),
}

impl From<object_store::Error> for BlobError {
    fn from(e: object_store::Error) -> Self {
        match e {
            object_store::Error::NotFound { path, .. } => Self::NotFound(path),
            other => Self::Store(other),
        }
    }
}

/// One object as listed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlobMeta {
    /// Its key (relative to the store's root and prefix).
    pub key: String,
    pub size: u64,
    pub last_modified: chrono::DateTime<chrono::Utc>,
}

/// A handle to the blob store; cheap to clone.
#[derive(Debug, Clone)]
pub struct BlobStore {
    inner: Arc<dyn ObjectStore>,
    url: Arc<str>,
}

impl BlobStore {
    /// Opens the blob store at `url`: `file:///dir` (created if missing) or `s3://bucket[/prefix]`. A URL of
    /// another form, a relative path, or `s3://` in a build without the `s3` feature is [`BlobError::BadUrl`],
    /// naming `--blob-store` and the accepted forms.
    pub fn from_url(url: &str) -> Result<Self, BlobError> {
        let bad = |why: &str| BlobError::BadUrl { url: url.to_owned(), why: why.to_owned() };
        let parsed = url::Url::parse(url).map_err(|e| bad(&format!("not a URL ({e})")))?;
        let inner: Arc<dyn ObjectStore> = match parsed.scheme() {
            "file" => {
                if parsed.host_str().is_some_and(|h| !h.is_empty() && h != "localhost") {
                    return Err(bad("a file:// URL names a local directory: file:///absolute/directory (three \
                                    slashes), not a host"));
                }
                let dir = parsed.to_file_path().map_err(|()| bad("not an absolute directory path"))?;
                std::fs::create_dir_all(&dir)
                    .map_err(|e| bad(&format!("cannot create the directory {}: {e}", dir.display())))?;
                let fs = object_store::local::LocalFileSystem::new_with_prefix(&dir)
                    .map_err(|e| bad(&format!("cannot open the directory {}: {e}", dir.display())))?
                    .with_automatic_cleanup(true);
                Arc::new(fs)
            }
            "s3" => s3(&parsed).map_err(|why| bad(&why))?,
            other => return Err(bad(&format!("unknown scheme {other}://"))),
        };
        Ok(Self { inner, url: url.into() })
    }

    /// The URL it was opened from.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The key of the trajectory blob of `experiment`'s attempt `attempt`, whose bytes hash to `sha256`.
    pub fn trajectory_key(experiment: Uuid, attempt: i64, sha256: &[u8]) -> String {
        let hex: String = sha256.iter().take(8).map(|b| format!("{b:02x}")).collect();
        format!("{TRAJECTORIES}/{experiment}/{attempt}.{hex}")
    }

    /// Writes `data` at `key` (atomically; an existing object is replaced).
    pub async fn put(&self, key: &str, data: Bytes) -> Result<(), BlobError> {
        self.inner.put(&Path::from(key), data.into()).await?;
        Ok(())
    }

    /// The whole object at `key`.
    pub async fn get(&self, key: &str) -> Result<Bytes, BlobError> {
        Ok(self.inner.get(&Path::from(key)).await?.bytes().await?)
    }

    /// Bytes `range` of the object at `key`.
    pub async fn get_range(&self, key: &str, range: Range<u64>) -> Result<Bytes, BlobError> {
        if range.is_empty() {
            return Ok(Bytes::new());
        }
        Ok(self.inner.get_range(&Path::from(key), range).await?)
    }

    /// The size and SHA-256 of the object at `key`, read as a stream (a few pieces in memory at a time).
    pub async fn size_and_sha256(&self, key: &str) -> Result<(u64, [u8; 32]), BlobError> {
        let mut stream = self.inner.get(&Path::from(key)).await?.into_stream();
        let (mut size, mut hash) = (0u64, Sha256::new());
        while let Some(piece) = stream.next().await {
            let piece = piece?;
            size += piece.len() as u64;
            hash.update(&piece);
        }
        Ok((size, hash.finalize().into()))
    }

    /// Deletes the object at `key`; one that is already gone is fine.
    pub async fn delete(&self, key: &str) -> Result<(), BlobError> {
        match self.inner.delete(&Path::from(key)).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(e.into()),
        }
    }

    /// Every object under `prefix` (a folder such as [`TRAJECTORIES`]).
    pub async fn list(&self, prefix: &str) -> Result<Vec<BlobMeta>, BlobError> {
        let prefix = Path::from(prefix);
        let mut stream = self.inner.list(Some(&prefix));
        let mut out = vec![];
        while let Some(meta) = stream.next().await {
            let meta = meta?;
            out.push(BlobMeta { key: meta.location.to_string(), size: meta.size, last_modified: meta.last_modified });
        }
        out.sort_by(|a, b| a.key.cmp(&b.key));
        Ok(out)
    }

    /// The objects under [`TRAJECTORIES`] last modified more than `older_than` ago.
    pub async fn list_trajectories_older_than(&self, older_than: Duration) -> Result<Vec<BlobMeta>, BlobError> {
        let cutoff = chrono::Utc::now() - chrono::Duration::from_std(older_than).unwrap_or(chrono::Duration::MAX);
        Ok(self.list(TRAJECTORIES).await?.into_iter().filter(|m| m.last_modified < cutoff).collect())
    }
}

/// SHA-256 of some bytes.
pub fn sha256(data: &[u8]) -> [u8; 32] {
    Sha256::digest(data).into()
}

/// `s3://bucket[/prefix]` with the `s3` feature: the bucket from the URL, everything else from `AWS_*` variables.
#[cfg(feature = "s3")]
fn s3(url: &url::Url) -> Result<Arc<dyn ObjectStore>, String> {
    let bucket = url.host_str().filter(|b| !b.is_empty()).ok_or("an s3:// URL names a bucket: s3://bucket/prefix")?;
    let store = object_store::aws::AmazonS3Builder::from_env()
        .with_bucket_name(bucket)
        .build()
        .map_err(|e| format!("cannot configure S3 from the AWS_* environment: {e}"))?;
    let prefix = url.path().trim_matches('/');
    Ok(if prefix.is_empty() {
        Arc::new(store)
    } else {
        Arc::new(object_store::prefix::PrefixStore::new(store, prefix))
    })
}

#[cfg(not(feature = "s3"))]
fn s3(_url: &url::Url) -> Result<Arc<dyn ObjectStore>, String> {
    Err("this build has no S3 support; build it with `cargo build --release --features s3`".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_urls_name_the_flag_and_the_accepted_forms() {
        for (url, why) in [
            ("blobs", "not a URL"),
            ("http://example.org/x", "unknown scheme http://"),
            ("file://host/dir", "not a host"),
            #[cfg(not(feature = "s3"))]
            ("s3://bucket/prefix", "--features s3"),
            #[cfg(feature = "s3")]
            ("s3:///prefix", "names a bucket"),
        ] {
            let err = BlobStore::from_url(url).expect_err(url).to_string();
            assert!(err.starts_with(&format!("--blob-store {url:?}: ")), "{err}");
            assert!(err.contains(why), "{url}: {err}");
            assert!(err.contains("file:///absolute/directory") && err.contains("s3://bucket"), "{err}");
        }
    }

    #[test]
    fn keys_name_the_experiment_the_attempt_and_the_hash() {
        let id = Uuid::nil();
        let key = BlobStore::trajectory_key(id, 3, &sha256(b"abc"));
        assert_eq!(key, "trajectories/00000000-0000-0000-0000-000000000000/3.ba7816bf8f01cfea");
    }

    #[tokio::test]
    async fn a_directory_store_round_trips_lists_and_deletes() {
        let dir = tempfile::tempdir().expect("temp dir");
        let root = dir.path().join("made/by/from_url");
        let url = url::Url::from_directory_path(&root).expect("absolute").to_string();
        let store = BlobStore::from_url(&url).expect("opens");
        assert!(root.is_dir(), "the directory is created");
        let data = Bytes::from((0..10_000u32).flat_map(u32::to_le_bytes).collect::<Vec<u8>>());
        let key = BlobStore::trajectory_key(Uuid::now_v7(), 1, &sha256(&data));
        store.put(&key, data.clone()).await.expect("put");
        assert_eq!(store.get(&key).await.expect("get"), data);
        assert_eq!(store.get_range(&key, 4..12).await.expect("range"), data.slice(4..12));
        assert_eq!(store.size_and_sha256(&key).await.expect("hash"), (40_000, sha256(&data)));
        let listed = store.list(TRAJECTORIES).await.expect("list");
        assert_eq!(listed.iter().map(|m| (m.key.as_str(), m.size)).collect::<Vec<_>>(), [(key.as_str(), 40_000)]);
        assert!(store.list_trajectories_older_than(Duration::from_secs(3600)).await.expect("list").is_empty());
        store.delete(&key).await.expect("delete");
        store.delete(&key).await.expect("a second delete is fine");
        assert!(matches!(store.get(&key).await, Err(BlobError::NotFound(_))));
        assert!(store.list(TRAJECTORIES).await.expect("list").is_empty());
    }
}
