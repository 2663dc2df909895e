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
mod models;
pub mod notify;
mod studies;
mod trajectories;

pub use trajectories::{BlobRef, DEFAULT_ORPHAN_GRACE, Swept, WHOLE_BLOB_MAX};

pub use experiments::ClaimedRun;

use std::str::FromStr;
use std::sync::LazyLock;
use std::time::Duration;

use sqlx::Transaction;
use sqlx::migrate::Migrator;
use sqlx_postgres::{PgConnectOptions, PgPool, PgPoolOptions, Postgres};

use super::StoreError;

/// The migrations of `migrations_pg/`, embedded as `store::MIGRATOR` embeds `migrations/` (the same checksum:
/// SHA-384 of the SQL text; a test keeps the list equal to the directory).
pub static MIGRATOR: LazyLock<Migrator> = LazyLock::new(|| super::embedded_migrator(MIGRATIONS));

/// (version, description, SQL) of every file in `migrations_pg/`, in order.
const MIGRATIONS: &[(i64, &str, &str)] = &[
    (1, "schema", include_str!("../../../migrations_pg/0001_schema.sql")),
    (2, "trajectory blobs", include_str!("../../../migrations_pg/0002_trajectory_blobs.sql")),
    (4, "models", include_str!("../../../migrations_pg/0004_models.sql")),
];

/// A handle to a PostgreSQL database; cheap to clone.
#[derive(Debug, Clone)]
pub struct PgStore {
    pool: PgPool,
    /// What the pool connects with: readiness opens one connection of its own to tell why the pool cannot (shared:
    /// the options are a few hundred bytes, and `Backend` is passed by value).
    options: std::sync::Arc<PgConnectOptions>,
    /// Turns for full-resolution trajectory reads (`--max-full-reads`), as on SQLite.
    full_reads: std::sync::Arc<tokio::sync::Semaphore>,
    /// Where trajectory blobs go (`--blob-store`); `None`: in the database.
    blobs: Option<super::blob::BlobStore>,
}

/// How long readiness waits for the database to answer.
pub const READY_TIMEOUT: Duration = Duration::from_secs(2);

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
        let mut options = PgConnectOptions::from_str(url)?;
        // `foftsim` unless the URL names one (`?application_name=…`: a worker's name, seen in pg_stat_activity).
        if options.get_application_name().is_none() {
            options = options.application_name("foftsim");
        }
        let pool = PgPoolOptions::new()
            .max_connections(max_connections.max(1))
            .min_connections(0)
            .acquire_timeout(Duration::from_secs(10))
            .idle_timeout(Some(Duration::from_secs(600)))
            .connect_with(options.clone())
            .await?;
        MIGRATOR.run(&pool).await?;
        let full_reads =
            std::sync::Arc::new(tokio::sync::Semaphore::new(usize::from(crate::store::DEFAULT_MAX_FULL_READS)));
        Ok(Self { pool, options: std::sync::Arc::new(options), full_reads, blobs: None })
    }

    /// The underlying pool (tests use it to stage states).
    pub fn pool(&self) -> &PgPool {
        &self.pool
    }

    /// Closes every connection.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Allows `n` (at least 1) full-resolution trajectory reads at once; call before cloning the store.
    pub fn with_max_full_reads(mut self, n: usize) -> Self {
        self.full_reads = std::sync::Arc::new(tokio::sync::Semaphore::new(n.max(1)));
        self
    }

    /// The turns of full-resolution trajectory reads.
    pub fn full_reads(&self) -> &std::sync::Arc<tokio::sync::Semaphore> {
        &self.full_reads
    }

    /// Readiness: the database answers within [`READY_TIMEOUT`], accepts writes (not a read-only standby), and
    /// its schema is migrated to this build's version. `Err` says why not: the connection's failure (refused,
    /// unreachable), or the server's SQLSTATE with its meaning, or the schema version.
    pub async fn readiness(&self) -> Result<(), String> {
        let want = MIGRATOR.iter().map(|m| m.version).max().unwrap_or(0);
        let probe = async {
            let mut conn = self.pool.acquire().await?;
            let have: Option<i64> = sqlx::query_scalar("SELECT MAX(version) FROM _sqlx_migrations WHERE success")
                .fetch_one(&mut *conn)
                .await?;
            let read_only: String = sqlx::query_scalar("SHOW transaction_read_only").fetch_one(&mut *conn).await?;
            Ok::<_, sqlx::Error>((have, read_only == "on"))
        };
        let (have, read_only) = match tokio::time::timeout(READY_TIMEOUT, probe).await {
            Ok(Ok(found)) => found,
            Ok(Err(sqlx::Error::PoolTimedOut)) | Err(_) => return Err(self.why_no_connection().await),
            Ok(Err(e)) => return Err(describe(&e)),
        };
        if read_only {
            return Err("the database is read-only (a standby, or default_transaction_read_only is on)".into());
        }
        if have != Some(want) {
            return Err(format!(
                "the database schema is at migration {}, this build needs {want}",
                have.map_or_else(|| "none".to_owned(), |v| v.to_string())
            ));
        }
        Ok(())
    }

    /// Why the pool gives no connection: one connection opened here, its error described.
    async fn why_no_connection(&self) -> String {
        use sqlx::ConnectOptions as _;
        match tokio::time::timeout(READY_TIMEOUT, self.options.connect()).await {
            Err(_) => format!("the database did not answer within {} s", READY_TIMEOUT.as_secs()),
            Ok(Err(e)) => describe(&e),
            Ok(Ok(conn)) => {
                drop(conn);
                format!("the database did not answer within {} s (no free connection)", READY_TIMEOUT.as_secs())
            }
        }
    }

    async fn begin(&self) -> Result<Transaction<'static, Postgres>, StoreError> {
        Ok(self.pool.begin().await?)
    }
}

/// What an error from PostgreSQL means for a client, in words: the connection's failure, or the SQLSTATE with
/// its name.
pub fn describe(e: &sqlx::Error) -> String {
    match e {
        sqlx::Error::Io(io) => format!("the database is unreachable: {io}"),
        sqlx::Error::Tls(t) => format!("the database is unreachable (TLS): {t}"),
        sqlx::Error::PoolTimedOut => "the database is busy: no connection was free in time".into(),
        sqlx::Error::PoolClosed => "the database pool is closed (the service is stopping)".into(),
        sqlx::Error::Database(db) => {
            let code = db.code().unwrap_or_default();
            format!("the database answered SQLSTATE {code} ({}): {}", sqlstate_meaning(&code), db.message())
        }
        other => format!("the database failed: {other}"),
    }
}

/// The name of a SQLSTATE (PostgreSQL's Appendix A) for the codes a service meets when its database is not
/// serving, else its class.
pub fn sqlstate_meaning(code: &str) -> &'static str {
    match code {
        "57P01" => "admin_shutdown: the server is shutting down",
        "57P02" => "crash_shutdown: the server crashed",
        "57P03" => "cannot_connect_now: the server is starting up or shutting down",
        "53300" => "too_many_connections",
        "53100" => "disk_full",
        "53200" => "out_of_memory",
        "28P01" => "invalid_password",
        "28000" => "invalid_authorization_specification",
        "3D000" => "invalid_catalog_name: no such database",
        "42P01" => "undefined_table: the schema is not migrated",
        "42501" => "insufficient_privilege",
        "25006" => "read_only_sql_transaction: the database is read-only",
        "40001" => "serialization_failure",
        "40P01" => "deadlock_detected",
        _ => match code.get(..2) {
            Some("08") => "connection_exception",
            Some("53") => "insufficient_resources",
            Some("57") => "operator_intervention",
            Some("58") => "system_error",
            Some("XX") => "internal_error",
            _ => "see PostgreSQL's error codes",
        },
    }
}

/// Whether a PostgreSQL error means the database cannot serve now (the request may succeed later: a 503), as
/// [`StoreError::unavailable`] asks; `None` for every other error (a bug, a constraint).
pub(crate) fn unavailable(db: &dyn sqlx::error::DatabaseError) -> Option<String> {
    let code = db.code().unwrap_or_default();
    let serving = matches!(code.get(..2), Some("08" | "53" | "57" | "58")) || code == "25006" || code == "28P01";
    serving.then(|| format!("the database answered SQLSTATE {code} ({}): {}", sqlstate_meaning(&code), db.message()))
}

/// Whether a database error came from PostgreSQL (its SQLSTATE is text, not SQLite's numeric code).
pub(crate) fn is_postgres_error(db: &dyn sqlx::error::DatabaseError) -> bool {
    db.try_downcast_ref::<sqlx_postgres::PgDatabaseError>().is_some()
}

/// Whether `url` names a PostgreSQL database.
pub fn is_postgres_url(url: &str) -> bool {
    url.starts_with("postgres://") || url.starts_with("postgresql://")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `MIGRATIONS` is `migrations_pg/`, file for file, with the checksums sqlx records (as for SQLite's list).
    #[test]
    fn embedded_migrations_are_the_migrations_pg_directory() {
        crate::store::tests::assert_embedded_migrations_are_the_directory("migrations_pg", MIGRATIONS, &MIGRATOR);
    }

    #[test]
    fn only_postgres_urls_are_postgres() {
        assert!(is_postgres_url("postgres://u@/db?host=/tmp/x"));
        assert!(is_postgres_url("postgresql://localhost/db"));
        assert!(!is_postgres_url("sqlite://foftsim.db"));
        assert!(!is_postgres_url("mysql://x"));
    }
}
