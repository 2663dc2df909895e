//! The PostgreSQL store: the same rows as the SQLite one (`src/store/`), shared by any number of API and worker
//! processes. The queue lives in `experiments` itself: a claim takes a batch of `queued` rows with
//! `FOR UPDATE SKIP LOCKED` (two claimers never wait for or take the same row), counts the attempt, and stamps the
//! worker and a lease expiry; a worker extends its lease by a heartbeat; rows whose lease expired are rescued
//! (queued again, or `failed` after the last attempt); and completion is fenced by the attempt, so a worker that
//! lost its lease can never write a result over the one of the attempt that replaced it.
//!
//! Leases are measured on the database's clock (`now()`), so workers on machines whose clocks disagree still agree
//! on which lease has expired. Timestamps shown to users (`started_at`, `finished_at`) are the callers', as with
//! SQLite.
//!
//! Migrations (`migrations_pg/`, embedded by [`MIGRATIONS`]) run at connect under sqlx's advisory lock
//! (`pg_advisory_lock` on a key of the database's name), so whichever process starts first migrates and the others
//! wait for it, then find nothing to do.

mod experiments;
mod studies;
mod trajectories;

pub use trajectories::{BlobRef, DEFAULT_ORPHAN_GRACE, Swept, WHOLE_BLOB_MAX};

use std::str::FromStr;
use std::sync::LazyLock;
use std::time::Duration;

use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{SqlSafeStr as _, Transaction};
use sqlx_postgres::{PgConnectOptions, PgPool, PgPoolOptions, Postgres};

use super::StoreError;

/// The migrations of `migrations_pg/`, embedded as `store::MIGRATOR` embeds `migrations/` (the same checksum:
/// SHA-384 of the SQL text; a test keeps the list equal to the directory).
pub static MIGRATOR: LazyLock<Migrator> = LazyLock::new(|| {
    Migrator::with_migrations(
        MIGRATIONS
            .iter()
            .map(|&(version, description, sql)| {
                let no_tx = sql.starts_with("-- no-transaction");
                Migration::new(version, description.into(), MigrationType::Simple, sql.into_sql_str(), no_tx)
            })
            .collect(),
    )
});

/// (version, description, SQL) of every file in `migrations_pg/`, in order.
const MIGRATIONS: &[(i64, &str, &str)] = &[
    (1, "schema", include_str!("../../../migrations_pg/0001_schema.sql")),
    (2, "trajectory blobs", include_str!("../../../migrations_pg/0002_trajectory_blobs.sql")),
];

/// A handle to a PostgreSQL database; cheap to clone.
#[derive(Debug, Clone)]
pub struct PgStore {
    pool: PgPool,
    /// Where trajectory blobs go (`--blob-store`); `None`: in the database.
    blobs: Option<super::blob::BlobStore>,
}

/// Connections per process unless configured: the API's reads and the workers' claims, heartbeats and commits.
pub const DEFAULT_MAX_CONNECTIONS: u32 = 12;

impl PgStore {
    /// Connects to the database at `url` (`postgres://…`, `postgresql://…`) and migrates it, under the advisory
    /// lock, so that concurrent first starts migrate once.
    pub async fn connect(url: &str) -> Result<Self, StoreError> {
        Self::connect_with(url, DEFAULT_MAX_CONNECTIONS).await
    }

    /// [`PgStore::connect`] with at most `max_connections` connections (at least 1).
    pub async fn connect_with(url: &str, max_connections: u32) -> Result<Self, StoreError> {
        if !is_postgres_url(url) {
            return Err(StoreError::UnsupportedUrl(url.to_owned()));
        }
        let options = PgConnectOptions::from_str(url)?.application_name("foftsim");
        let pool = PgPoolOptions::new()
            .max_connections(max_connections.max(1))
            .min_connections(0)
            .acquire_timeout(Duration::from_secs(10))
            .idle_timeout(Some(Duration::from_secs(600)))
            .connect_with(options)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(Self { pool, blobs: None })
    }

    /// The underlying pool (tests use it to stage states).
    pub fn pool(&self) -> &PgPool {
        &self.pool
    }

    /// Closes every connection.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Readiness: the database answers and its schema is migrated to this build's version. `Err` says why not.
    pub async fn readiness(&self) -> Result<(), String> {
        let want = MIGRATOR.iter().map(|m| m.version).max().unwrap_or(0);
        let have: Option<i64> = sqlx::query_scalar("SELECT MAX(version) FROM _sqlx_migrations WHERE success")
            .fetch_one(&self.pool)
            .await
            .map_err(|e| format!("the database is unreachable: {e}"))?;
        if have != Some(want) {
            return Err(format!(
                "the database schema is at migration {}, this build needs {want}",
                have.map_or_else(|| "none".to_owned(), |v| v.to_string())
            ));
        }
        Ok(())
    }

    async fn begin(&self) -> Result<Transaction<'static, Postgres>, StoreError> {
        Ok(self.pool.begin().await?)
    }
}

/// Whether `url` names a PostgreSQL database.
pub fn is_postgres_url(url: &str) -> bool {
    url.starts_with("postgres://") || url.starts_with("postgresql://")
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// `MIGRATIONS` is `migrations_pg/`, file for file, with the checksums sqlx records (as for SQLite's list).
    #[test]
    fn embedded_migrations_are_the_migrations_pg_directory() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("migrations_pg");
        let mut files: Vec<(i64, String, String)> = std::fs::read_dir(&dir)
            .expect("read migrations_pg/")
            .map(|entry| {
                let name = entry.expect("directory entry").file_name().into_string().expect("UTF-8 file name");
                let stem = name.strip_suffix(".sql").unwrap_or_else(|| panic!("{name}: not a .sql file"));
                let (version, description) = stem.split_once('_').unwrap_or_else(|| panic!("{name}: no `_`"));
                let sql = std::fs::read_to_string(dir.join(&name)).expect("read a migration");
                (version.parse().expect("numeric version"), description.replace('_', " "), sql)
            })
            .collect();
        files.sort();
        let embedded: Vec<(i64, String, String)> =
            MIGRATIONS.iter().map(|&(v, d, sql)| (v, d.to_owned(), sql.to_owned())).collect();
        assert_eq!(embedded, files, "store::pg::MIGRATIONS must list every file of migrations_pg/, in order");
        use sha2::Digest as _;
        for (m, (version, _, sql)) in MIGRATOR.iter().zip(&files) {
            assert_eq!(m.version, *version);
            assert_eq!(&*m.checksum, &sha2::Sha384::digest(sql.as_bytes())[..], "checksum of migration {version}");
        }
    }

    #[test]
    fn only_postgres_urls_are_postgres() {
        assert!(is_postgres_url("postgres://u@/db?host=/tmp/x"));
        assert!(is_postgres_url("postgresql://localhost/db"));
        assert!(!is_postgres_url("sqlite://foftsim.db"));
        assert!(!is_postgres_url("mysql://x"));
    }
}
