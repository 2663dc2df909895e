//! A throwaway PostgreSQL cluster for tests: `initdb` and `pg_ctl` (Debian's `postgresql-15`, or whatever
//! `FOFTSIM_PG_BIN` or the newest `/usr/lib/postgresql/*/bin` holds) in a fresh temporary directory, listening on a
//! Unix socket in that directory only (`listen_addresses = ''`: no TCP port at all), without fsync (a test cluster
//! need not survive a power loss). Run as the `postgres` user when the tests run as root (as CI does: PostgreSQL
//! refuses to run as root), as the current user otherwise.
//!
//! A cluster is stopped and its directory removed when its [`Cluster`] is dropped (also while a test panics), and,
//! whatever happens to the test process (`kill -9`, an abort), by a watchdog started with it: a detached shell that
//! waits for the test process to end, then stops the server and removes the directory. [`shared`] is one cluster
//! per test binary (each test takes its own database in it, [`Cluster::fresh_database`]); the watchdog is what stops
//! that one, since statics are never dropped.
//!
//! Without PostgreSQL the tests that need it are skipped with a message, except under `CI=true`, where they fail:
//! `scripts/test` installs `postgresql-15` on a fresh machine.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU32, Ordering};

/// A running throwaway cluster.
#[derive(Debug)]
pub struct Cluster {
    /// The temporary directory: `data/` (the cluster), the server's log, and the socket.
    dir: Option<tempfile::TempDir>,
    bin: PathBuf,
    /// `Some((uid, gid))` of `postgres` when the test process is root.
    owner: Option<(u32, u32)>,
    databases: AtomicU32,
}

/// The binaries' directory: `FOFTSIM_PG_BIN`, else the newest `/usr/lib/postgresql/<major>/bin` with `initdb`, else
/// the directory of an `initdb` on `PATH`.
fn find_bin() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("FOFTSIM_PG_BIN") {
        return Some(PathBuf::from(dir));
    }
    let mut versions: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let major = e.file_name().to_str()?.parse().ok()?;
            let bin = e.path().join("bin");
            bin.join("initdb").is_file().then_some((major, bin))
        })
        .collect();
    versions.sort();
    if let Some((_, bin)) = versions.pop() {
        return Some(bin);
    }
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .find(|d| d.join("initdb").is_file())
}

/// uid and gid of the `postgres` user, from /etc/passwd.
fn postgres_user() -> Option<(u32, u32)> {
    let passwd = std::fs::read_to_string("/etc/passwd").ok()?;
    passwd.lines().find_map(|line| {
        let f: Vec<&str> = line.split(':').collect();
        (f.len() > 3 && f[0] == "postgres").then(|| Some((f[2].parse().ok()?, f[3].parse().ok()?)))?
    })
}

/// Whether the effective user is root (the second `Uid:` field of /proc/self/status).
fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find_map(|l| l.strip_prefix("Uid:").map(|u| u.split_whitespace().nth(1) == Some("0"))))
        .unwrap_or(false)
}

/// Whether a missing PostgreSQL fails the test (under CI=true) rather than skipping it.
pub fn required() -> bool {
    std::env::var("CI").as_deref() == Ok("true")
}

impl Cluster {
    /// Creates and starts a new cluster. `Err` says what is missing or what failed.
    pub fn start() -> Result<Self, String> {
        let bin = find_bin().ok_or(
            "PostgreSQL is not installed (no initdb in FOFTSIM_PG_BIN, /usr/lib/postgresql/*/bin or PATH); \
             `apt-get install postgresql-15`, or run scripts/test, which installs it",
        )?;
        let owner = if is_root() {
            Some(postgres_user().ok_or("running as root and there is no `postgres` user to run PostgreSQL as")?)
        } else {
            None
        };
        // Under /tmp when root: the `postgres` user must be able to reach it (TMPDIR may be under /root).
        let parent = if owner.is_some() { PathBuf::from("/tmp") } else { std::env::temp_dir() };
        let dir = tempfile::Builder::new()
            .prefix("foftsim-pg-")
            .tempdir_in(&parent)
            .map_err(|e| format!("cannot create a temporary directory in {}: {e}", parent.display()))?;
        if let Some((uid, gid)) = owner {
            std::os::unix::fs::chown(dir.path(), Some(uid), Some(gid))
                .map_err(|e| format!("cannot hand {} to postgres: {e}", dir.path().display()))?;
        }
        let cluster = Self { dir: Some(dir), bin, owner, databases: AtomicU32::new(0) };
        cluster.watchdog()?;
        let data = cluster.data();
        cluster.run(
            "initdb",
            &["-D", path_str(&data), "-U", "postgres", "-A", "trust", "-E", "UTF8", "--no-locale", "--no-sync"],
        )?;
        let socket = cluster.socket_dir().to_str().ok_or("non-UTF-8 temporary directory")?.to_owned();
        let conf = format!(
            "\n# foftsim test cluster\nlisten_addresses = ''\nunix_socket_directories = '{socket}'\nfsync = off\n\
             synchronous_commit = off\nfull_page_writes = off\nmax_connections = 200\n"
        );
        use std::io::Write as _;
        std::fs::OpenOptions::new()
            .append(true)
            .open(data.join("postgresql.conf"))
            .and_then(|mut f| f.write_all(conf.as_bytes()))
            .map_err(|e| format!("cannot write postgresql.conf: {e}"))?;
        cluster.pg_ctl_start()?;
        Ok(cluster)
    }

    fn data(&self) -> PathBuf {
        self.socket_dir().join("data")
    }

    /// The directory of the server's Unix socket (the temporary directory).
    pub fn socket_dir(&self) -> &Path {
        self.dir.as_ref().map_or(Path::new("/nonexistent"), |d| d.path())
    }

    /// Runs one of the cluster's binaries as the cluster's owner; `Err` carries its output.
    fn run(&self, program: &str, args: &[&str]) -> Result<(), String> {
        let exe = self.bin.join(program);
        let mut cmd = match self.owner {
            Some(_) => {
                let mut c = Command::new("runuser");
                c.args(["-u", "postgres", "--"]).arg(&exe);
                c
            }
            None => Command::new(&exe),
        };
        let out =
            cmd.args(args).stdin(Stdio::null()).output().map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{program} {args:?} failed ({}): {}{}",
                out.status,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    }

    fn pg_ctl_start(&self) -> Result<(), String> {
        let log = self.socket_dir().join("server.log");
        self.run("pg_ctl", &["-D", path_str(&self.data()), "-l", path_str(&log), "-w", "-t", "60", "start"])
            .map_err(|e| format!("{e}\nserver log:\n{}", std::fs::read_to_string(&log).unwrap_or_default()))
    }

    /// Stops the server at once (`-m immediate`, as a crash would) and starts it again.
    pub fn restart(&self) -> Result<(), String> {
        self.stop_immediately()?;
        self.start_again()
    }

    /// The first half of [`Cluster::restart`]: `pg_ctl stop -m immediate` (the server dies as in a crash; its
    /// socket is removed, so clients are refused at once). A test observes the outage, then calls
    /// [`Cluster::start_again`].
    pub fn stop_immediately(&self) -> Result<(), String> {
        self.run("pg_ctl", &["-D", path_str(&self.data()), "-m", "immediate", "-w", "stop"])
    }

    /// The second half of [`Cluster::restart`]: `pg_ctl start`, waiting until the server accepts connections
    /// (after its crash recovery).
    pub fn start_again(&self) -> Result<(), String> {
        self.pg_ctl_start()
    }

    /// The pid of the postmaster (first line of `postmaster.pid`), while it runs.
    pub fn server_pid(&self) -> Option<i32> {
        std::fs::read_to_string(self.data().join("postmaster.pid")).ok()?.lines().next()?.trim().parse().ok()
    }

    /// Starts the watchdog: a shell in its own process group, deaf to the terminal's signals, that waits for this
    /// process to end and then stops the server and removes the directory (a no-op if `Drop` already did).
    fn watchdog(&self) -> Result<(), String> {
        let pg_ctl = self.bin.join("pg_ctl");
        let as_owner = if self.owner.is_some() { "runuser -u postgres -- " } else { "" };
        let script = format!(
            "trap '' INT HUP TERM QUIT; while kill -0 {pid} 2>/dev/null; do sleep 0.2; done; \
             if [ -f '{data}/postmaster.pid' ]; then {as_owner}'{pg_ctl}' -D '{data}' -m immediate -w stop \
             >/dev/null 2>&1; fi; rm -rf '{dir}'",
            pid = std::process::id(),
            data = self.data().display(),
            pg_ctl = pg_ctl.display(),
            dir = self.socket_dir().display(),
        );
        use std::os::unix::process::CommandExt as _;
        Command::new("/bin/sh")
            .args(["-c", &script])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .map(drop)
            .map_err(|e| format!("cannot start the cluster's watchdog: {e}"))
    }

    /// The URL of `database` on this cluster, through the Unix socket.
    pub fn url(&self, database: &str) -> String {
        format!("postgres:///{database}?host={}&user=postgres", self.socket_dir().display())
    }

    /// Creates a new, empty database and returns its URL.
    pub async fn fresh_database(&self) -> String {
        use sqlx::Connection as _;
        let n = self.databases.fetch_add(1, Ordering::Relaxed);
        let name = format!("t{}_{n}", std::process::id());
        let mut admin =
            sqlx_postgres::PgConnection::connect(&self.url("postgres")).await.expect("connect to the test cluster");
        sqlx::raw_sql(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
            .execute(&mut admin)
            .await
            .expect("create a test database");
        admin.close().await.ok();
        self.url(&name)
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if self.data().join("postmaster.pid").exists() {
            let _ = self.run("pg_ctl", &["-D", path_str(&self.data()), "-m", "immediate", "-w", "stop"]);
        }
        if let Some(dir) = self.dir.take() {
            let _ = dir.close();
        }
    }
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// Starts a cluster of the test's own (restart tests), or `None` (the test is skipped, with a message) when
/// PostgreSQL is missing outside CI. Panics under CI=true or when PostgreSQL is installed but does not start.
pub fn own() -> Option<Cluster> {
    match Cluster::start() {
        Ok(c) => Some(c),
        Err(why) if find_bin().is_none() && !required() => {
            eprintln!("skipped: {why}");
            None
        }
        Err(why) => panic!("the throwaway PostgreSQL cluster did not start: {why}"),
    }
}

/// The cluster shared by the tests of this binary, started by the first that asks; `None` as in [`own`].
pub fn shared() -> Option<&'static Cluster> {
    static SHARED: OnceLock<Option<Cluster>> = OnceLock::new();
    SHARED.get_or_init(own).as_ref()
}

/// Starts `foftsim serve --bind 127.0.0.1:0` with `args` (database, workers, blob store), logging at `error` except
/// its start-up line: the process, and the address it logs once it serves (`serving addr=…`). Every other line of
/// its standard error is echoed, prefixed with `label`.
pub fn spawn_serve(args: &[&str], label: &'static str) -> (std::process::Child, std::sync::mpsc::Receiver<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_foftsim"))
        .args(["serve", "--bind", "127.0.0.1:0"])
        .args(args)
        .env("RUST_LOG", "error,foftsim::startup=info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start foftsim serve");
    let stderr = child.stderr.take().expect("piped");
    let (tx, addr) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead as _;
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            match line.split_whitespace().find_map(|w| w.strip_prefix("addr=")) {
                Some(a) if line.contains("serving") => drop(tx.send(a.to_owned())),
                _ => eprintln!("{label}: {line}"),
            }
        }
    });
    (child, addr)
}
