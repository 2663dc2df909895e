//! The embedded database: SQLite through sqlx, in WAL mode, migrated on start (`migrations/`).
//!
//! One module per table: [`experiments`] (status, spec, metrics, errors) and [`trajectories`] (compressed binary
//! columns, see [`codec`]). The SQL is kept portable (no SQLite-only functions; `RETURNING`, `ON CONFLICT` and
//! `IS NULL` work in PostgreSQL too) so that a PostgreSQL pool can be added behind the same functions later.
//!
//! Every write is an explicit transaction whose `COMMIT` is checked: in autocommit, an `INSERT … RETURNING` hands
//! back its row before the commit, and a commit that fails (`SQLITE_FULL` on a full disk) would go unnoticed.
//! Writers take the write lock up front (`BEGIN IMMEDIATE`), so two writers never deadlock on a lock upgrade;
//! WAL keeps readers going while a writer commits.
//!
//! The file is created (and migrated) only at start-up: connections opened later never create it, and every write
//! first checks that the path still names the file opened at start-up (device and inode), so a deleted or
//! replaced database is reported ([`StoreError::Vanished`]) instead of being written to unseen or recreated empty.

pub mod backend;
pub mod blob;
pub mod codec;
pub mod experiments;
pub mod models;
pub mod pg;
pub mod studies;
pub mod trajectories;

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::{Arc, LazyLock};
use std::time::Duration;

use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{SqlSafeStr as _, Sqlite, SqlitePool, Transaction};

pub use experiments::{ExperimentRow, ListFilter, NewExperiment, Status};

/// Why a store call failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Db(#[from] sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("unsupported database URL {0:?}: use sqlite://PATH or postgres://…")]
    UnsupportedUrl(String),
    #[error("stored data is corrupt: {0}")]
    Corrupt(String),
    /// A unique key (the idempotency key) is already taken.
    #[error("duplicate key")]
    Duplicate,
    /// A call this backend does not serve (the SQLite in-process queue's calls, on PostgreSQL).
    #[error("not supported on this database: {0}")]
    Unsupported(&'static str),
    /// The database file opened at start-up is no longer at its path (deleted, moved or replaced).
    #[error("{0}")]
    Vanished(String),
    /// The blob store failed (`--blob-store`).
    #[error(transparent)]
    Blob(#[from] blob::BlobError),
    /// A stored result does not match what its row recorded (its blob is missing, or of another size or hash).
    #[error("the stored trajectory of experiment {experiment} is damaged: {why}")]
    DamagedResult { experiment: uuid::Uuid, why: String },
}

/// SQLite's primary result codes (the low byte of an extended code) that mean the database cannot serve now.
const SQLITE_BUSY: i64 = 5;
const SQLITE_LOCKED: i64 = 6;
const SQLITE_READONLY: i64 = 8;
const SQLITE_IOERR: i64 = 10;
const SQLITE_FULL: i64 = 13;
const SQLITE_CANTOPEN: i64 = 14;

impl StoreError {
    /// Why the database cannot serve at the moment, when that is what went wrong (a full disk, an I/O error, a
    /// read-only, missing or replaced file, a lock held too long): the request may succeed later, so it is a `503`
    /// and not a bug. `None` for every other error.
    pub fn unavailable(&self) -> Option<String> {
        match self {
            Self::Vanished(why) => Some(why.clone()),
            Self::Blob(blob::BlobError::Store(e)) => Some(format!("the blob store cannot serve now: {e}")),
            Self::Db(sqlx::Error::PoolTimedOut) => Some("the database is busy: no connection was free in time".into()),
            Self::Db(sqlx::Error::Io(e)) => Some(format!("the database is unreachable: {e}")),
            Self::Db(sqlx::Error::Database(db)) if pg::is_postgres_error(db.as_ref()) => pg::unavailable(db.as_ref()),
            Self::Db(sqlx::Error::Database(db)) => {
                let code = db.code().and_then(|c| c.parse::<i64>().ok())? & 0xff;
                let why = match code {
                    SQLITE_FULL => "the disk holding the database is full",
                    SQLITE_IOERR => "the database file could not be read or written (I/O error)",
                    SQLITE_READONLY => "the database is read-only",
                    SQLITE_CANTOPEN => "the database file cannot be opened",
                    SQLITE_BUSY | SQLITE_LOCKED => "the database is locked by another writer",
                    _ => return None,
                };
                Some(format!("{why}: {}", db.message()))
            }
            _ => None,
        }
    }

    /// Whether this is a full disk (`SQLITE_FULL`).
    pub fn is_disk_full(&self) -> bool {
        matches!(self, Self::Db(sqlx::Error::Database(db))
            if db.code().and_then(|c| c.parse::<i64>().ok()).is_some_and(|c| c & 0xff == SQLITE_FULL))
    }
}

/// The database file as opened at start-up.
#[derive(Debug)]
struct DbFile {
    path: PathBuf,
    dev: u64,
    ino: u64,
}

/// Readiness fails when the file system of the database has less free space than this: SQLite needs room for its
/// write-ahead log and checkpoints (a result of a default run is about 1.6 MB, so a bigger one may still not fit:
/// then the worker retries and, at worst, marks it failed with the reason).
pub const MIN_FREE_BYTES: u64 = 1024 * 1024;

/// Stores an enum as its strum text (`IntoStaticStr` to write, `EnumString` to read), for any database whose `str`
/// is a column type. Written out instead of `#[derive(sqlx::Type)]`: that derive emits its SQLite impl only when
/// sqlx's proc-macro crate is built with a SQLite driver, which compiled a second bundled SQLite into every cold
/// build (see Cargo.toml). The table's `CHECK` constraint lists the same spellings.
macro_rules! text_column {
    ($t:ty) => {
        impl<DB: sqlx::Database> sqlx::Type<DB> for $t
        where
            str: sqlx::Type<DB>,
        {
            fn type_info() -> DB::TypeInfo {
                <str as sqlx::Type<DB>>::type_info()
            }

            fn compatible(ty: &DB::TypeInfo) -> bool {
                <str as sqlx::Type<DB>>::compatible(ty)
            }
        }

        impl<'q, DB: sqlx::Database> sqlx::Encode<'q, DB> for $t
        where
            &'static str: sqlx::Encode<'q, DB>,
        {
            fn encode_by_ref(
                &self,
                buf: &mut <DB as sqlx::Database>::ArgumentBuffer,
            ) -> Result<sqlx::encode::IsNull, sqlx::error::BoxDynError> {
                <&'static str as sqlx::Encode<'q, DB>>::encode(self.into(), buf)
            }
        }

        impl<'r, DB: sqlx::Database> sqlx::Decode<'r, DB> for $t
        where
            &'r str: sqlx::Decode<'r, DB>,
        {
            fn decode(value: <DB as sqlx::Database>::ValueRef<'r>) -> Result<Self, sqlx::error::BoxDynError> {
                Ok(<&'r str as sqlx::Decode<'r, DB>>::decode(value)?.parse()?)
            }
        }
    };
}
pub(crate) use text_column;

/// A handle to the database; cheap to clone.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    /// `None` for an in-memory database.
    file: Option<Arc<DbFile>>,
    /// Turns for full-resolution trajectory reads, which each hold a connection and a blocking thread while they
    /// stream (see [`Store::with_max_full_reads`]).
    full_reads: Arc<tokio::sync::Semaphore>,
    /// Write transactions begun (and autocommit writes), for the benchmarks' transactions per child.
    writes: Arc<std::sync::atomic::AtomicU64>,
}

/// Full-resolution trajectory reads at once, unless configured (`--max-full-reads`).
pub const DEFAULT_MAX_FULL_READS: u16 = 4;

/// The migrations in `migrations/`, embedded in the binary: each file's version (its number), description (the rest
/// of its name) and SQL, exactly as `sqlx::migrate!` would embed them — the checksum sqlx records for an applied
/// migration is that of the SQL text, so databases migrated by an earlier build open unchanged. Written out rather
/// than by the `migrate!` macro, which needs sqlx's `macros` feature and, with it, a second build of SQLite;
/// a test compares this list with the directory, so a new file cannot be forgotten.
pub static MIGRATOR: LazyLock<Migrator> = LazyLock::new(|| embedded_migrator(MIGRATIONS));

/// The migrator of embedded (version, description, SQL) files, as `migrate!` builds it: a file that starts with
/// `-- no-transaction` runs outside a transaction. Serves SQLite's `MIGRATIONS` and PostgreSQL's.
pub(crate) fn embedded_migrator(files: &[(i64, &'static str, &'static str)]) -> Migrator {
    Migrator::with_migrations(
        files
            .iter()
            .map(|&(version, description, sql)| {
                let no_tx = sql.starts_with("-- no-transaction");
                Migration::new(version, description.into(), MigrationType::Simple, sql.into_sql_str(), no_tx)
            })
            .collect(),
    )
}

/// (version, description, SQL) of every file in `migrations/`, in order.
const MIGRATIONS: &[(i64, &str, &str)] = &[
    (1, "experiments", include_str!("../../migrations/0001_experiments.sql")),
    (2, "readiness probe", include_str!("../../migrations/0002_readiness_probe.sql")),
    (3, "trajectory chunks", include_str!("../../migrations/0003_trajectory_chunks.sql")),
    (4, "studies", include_str!("../../migrations/0004_studies.sql")),
    (5, "models", include_str!("../../migrations/0005_models.sql")),
];

impl Store {
    /// Opens (creating if missing) and migrates the database at `url`. Connections opened later (the pool opens
    /// them on demand) never create the file.
    pub async fn connect(url: &str) -> Result<Self, StoreError> {
        if !url.starts_with("sqlite:") {
            return Err(StoreError::UnsupportedUrl(url.to_owned()));
        }
        let memory = url.contains(":memory:") || url.contains("mode=memory");
        let options = SqliteConnectOptions::from_str(url)?
            .create_if_missing(true)
            .journal_mode(if memory { SqliteJournalMode::Memory } else { SqliteJournalMode::Wal })
            // NORMAL in WAL mode: a commit survives a crash of the process (kill -9); only a power loss may lose
            // the last commits.
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        // An in-memory database lives in one connection; a file serves several readers at once.
        // Full-resolution trajectory reads hold a connection while they stream (at most 8 of them, `--max-full-reads`),
        // and leave at least 4 for everything else.
        let max = if memory { 1 } else { 12 };
        let pool = SqlitePoolOptions::new()
            .max_connections(max)
            .min_connections(if memory { 1 } else { 0 })
            .idle_timeout(if memory { None } else { Some(Duration::from_secs(600)) })
            .max_lifetime(if memory { None } else { Some(Duration::from_secs(3600)) })
            .connect_with(options.clone())
            .await?;
        MIGRATOR.run(&pool).await?;
        let file = if memory {
            None
        } else {
            let path = options.get_filename().to_path_buf();
            let meta = std::fs::metadata(&path).map_err(sqlx::Error::Io)?;
            pool.set_connect_options(options.create_if_missing(false));
            Some(Arc::new(DbFile { path, dev: meta.dev(), ino: meta.ino() }))
        };
        Ok(Self {
            pool,
            file,
            full_reads: Arc::new(tokio::sync::Semaphore::new(usize::from(DEFAULT_MAX_FULL_READS))),
            writes: Arc::default(),
        })
    }

    /// Allows `n` (at least 1) full-resolution trajectory reads at once; call before cloning the store.
    pub fn with_max_full_reads(mut self, n: usize) -> Self {
        self.full_reads = Arc::new(tokio::sync::Semaphore::new(n.max(1)));
        self
    }

    /// The turns of full-resolution trajectory reads.
    pub fn full_reads(&self) -> &Arc<tokio::sync::Semaphore> {
        &self.full_reads
    }

    /// The database file, `None` in memory.
    pub fn path(&self) -> Option<&Path> {
        self.file.as_deref().map(|f| f.path.as_path())
    }

    /// Checks that the path still names the file opened at start-up.
    pub fn check_file(&self) -> Result<(), StoreError> {
        let Some(f) = self.file.as_deref() else {
            return Ok(());
        };
        match std::fs::metadata(&f.path) {
            Ok(m) if m.dev() == f.dev && m.ino() == f.ino => Ok(()),
            Ok(_) => Err(StoreError::Vanished(format!(
                "the database file {} was replaced by another file since start-up; restart the service",
                f.path.display()
            ))),
            Err(e) => Err(StoreError::Vanished(format!(
                "the database file {} is gone since start-up ({e}); restart the service",
                f.path.display()
            ))),
        }
    }

    /// A database error, or [`StoreError::Vanished`] when the file is gone (then a missing table is why).
    fn db_error(&self, e: sqlx::Error) -> StoreError {
        match self.check_file() {
            Err(vanished) => vanished,
            Ok(()) => e.into(),
        }
    }

    /// Readiness: the file opened at start-up is still there, its schema is migrated to this build's version, a
    /// write transaction can start and write (it is rolled back: nothing is stored), and the file system has at
    /// least [`MIN_FREE_BYTES`] free. `Err` names the first check that failed.
    pub async fn readiness(&self) -> Result<(), String> {
        let unready = |e: StoreError| e.unavailable().unwrap_or_else(|| e.to_string());
        self.check_file().map_err(unready)?;
        let want = MIGRATOR.iter().map(|m| m.version).max().unwrap_or(0);
        let have: Option<i64> = sqlx::query_scalar("SELECT MAX(version) FROM _sqlx_migrations WHERE success")
            .fetch_one(&self.pool)
            .await
            .map_err(|e| unready(self.db_error(e)))?;
        if have != Some(want) {
            return Err(format!(
                "the database schema is at migration {}, this build needs {want}",
                have.map_or_else(|| "none".to_owned(), |v| v.to_string())
            ));
        }
        let mut tx = self.begin_write().await.map_err(unready)?;
        sqlx::query(
            "INSERT INTO readiness_probe (id, checked_at) VALUES (1, ?) \
                     ON CONFLICT (id) DO UPDATE SET checked_at = excluded.checked_at",
        )
        .bind(fmt_time(now()))
        .execute(&mut *tx)
        .await
        .map_err(|e| unready(e.into()))?;
        tx.rollback().await.map_err(|e| unready(e.into()))?;
        if let Some(f) = self.file.as_deref() {
            let dir = f.path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let fs =
                rustix::fs::statvfs(dir).map_err(|e| format!("cannot query free space of {}: {e}", dir.display()))?;
            let free = fs.f_bavail.saturating_mul(fs.f_frsize);
            if free < MIN_FREE_BYTES {
                return Err(format!(
                    "the disk holding the database has {free} bytes free, less than the {MIN_FREE_BYTES} needed"
                ));
            }
        }
        Ok(())
    }

    /// The underlying pool (tests use it to stage crash states).
    pub fn pool(&self) -> &SqlitePool {
        &self.pool
    }

    /// Closes every connection (after a final checkpoint of the WAL).
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Write transactions begun so far by this store and its clones (each autocommit write counts as one).
    pub fn write_transactions(&self) -> u64 {
        self.writes.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// A write transaction that holds the write lock from its start, on the file opened at start-up.
    async fn begin_write(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        self.check_file()?;
        self.writes.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.pool.begin_with("BEGIN IMMEDIATE").await.map_err(|e| self.db_error(e))
    }

    /// A read transaction: every query in it sees the same snapshot (WAL), so a row and its trajectory are read
    /// consistently even while a delete commits.
    async fn begin_read(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        self.pool.begin().await.map_err(|e| self.db_error(e))
    }
}

/// The current time as stored: RFC 3339 UTC with milliseconds.
pub fn now() -> chrono::DateTime<chrono::Utc> {
    let now = chrono::Utc::now();
    // Truncate to what is stored so that the value returned on submit equals the one read back later.
    chrono::DateTime::from_timestamp_millis(now.timestamp_millis()).unwrap_or(now)
}

fn fmt_time(t: chrono::DateTime<chrono::Utc>) -> String {
    t.to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// `MIGRATIONS` is the directory, file for file: version and description from the name, as `migrate!` derives
    /// them (`0003_trajectory_chunks.sql` → 3, "trajectory chunks"), and the same bytes.
    #[test]
    fn embedded_migrations_are_the_migrations_directory() {
        assert_embedded_migrations_are_the_directory("migrations", MIGRATIONS, &MIGRATOR);
    }

    /// `migrations` lists every `.sql` file of the repository's `dir`, in order, with the same bytes, and `migrator`
    /// records for each the checksum sqlx compares on every start: SHA-384 of the SQL text, as `migrate!` computed
    /// it, so a database migrated by an earlier build still opens.
    pub(crate) fn assert_embedded_migrations_are_the_directory(
        dir: &str,
        migrations: &[(i64, &str, &str)],
        migrator: &Migrator,
    ) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
        let mut files: Vec<(i64, String, String)> = std::fs::read_dir(&path)
            .unwrap_or_else(|e| panic!("read {dir}/: {e}"))
            .map(|entry| {
                let name = entry.expect("directory entry").file_name().into_string().expect("UTF-8 file name");
                let stem = name.strip_suffix(".sql").unwrap_or_else(|| panic!("{name}: not a .sql file"));
                let (version, description) = stem.split_once('_').unwrap_or_else(|| panic!("{name}: no `_`"));
                let sql = std::fs::read_to_string(path.join(&name)).expect("read a migration");
                (version.parse().expect("numeric version"), description.replace('_', " "), sql)
            })
            .collect();
        files.sort();
        let embedded: Vec<(i64, String, String)> =
            migrations.iter().map(|&(v, d, sql)| (v, d.to_owned(), sql.to_owned())).collect();
        assert_eq!(embedded, files, "the embedded list must name every file of {dir}/, in order");
        use sha2::Digest as _;
        assert_eq!(migrator.iter().count(), files.len());
        for (m, (version, _, sql)) in migrator.iter().zip(&files) {
            assert_eq!(m.version, *version);
            assert_eq!(&*m.checksum, &sha2::Sha384::digest(sql.as_bytes())[..], "checksum of migration {version}");
        }
    }
}
