//! Command line and environment configuration (clap derive with `env` fallbacks).
//!
//! `foftsim` with no subcommand, or `foftsim serve`, runs the HTTP service; `foftsim simulate` runs one spec
//! from a file or standard input and prints the result (see [`crate::cli`]).

use std::net::SocketAddr;
use std::time::Duration;

use clap::builder::RangedU64ValueParser;
use clap::{Args, FromArgMatches, Parser, Subcommand};

use crate::spec::Limits;

/// Top-level command line.
#[derive(Debug, Parser)]
#[command(name = "foftsim", version, about, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Options of `serve`, accepted without the subcommand too.
    #[command(flatten)]
    pub serve: ServeArgs,
}

impl Cli {
    /// The command to run; no subcommand means `serve`.
    pub fn into_command(self) -> Command {
        self.command.unwrap_or(Command::Serve(self.serve))
    }
}

/// Subcommands.
// One value per process: the size of `ServeArgs` does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP service (the default).
    Serve(ServeArgs),
    /// Run one experiment spec and print its result.
    Simulate(SimulateCmd),
    /// Print a URDF model's rigid-body dynamics at one state (τ, M, C q̇ + G, G, and q̈ for a given τ) as JSON.
    Dynamics(DynamicsCmd),
    /// Run a study (without the service) and print its summary as JSON.
    Study(StudyCmd),
    /// Run a stateless worker on a PostgreSQL database: claim queued runs, simulate, store the results.
    Worker(crate::worker::config::WorkerArgs),
}

/// `foftsim dynamics MODEL --q Q [--dq DQ] [--ddq DDQ] [--tau TAU] [--gravity G]`: the arguments
/// [`crate::dynamics::dynamics`] takes. Vectors are comma-separated, one value per actuated joint in the model's
/// order (URDF order for a serial chain); a leading minus sign is fine (`--q -0.5,1`).
#[derive(Debug, Clone, Args)]
pub struct DynamicsCmd {
    /// A URDF file, or a built-in model: ur5, panda, double_pendulum, paper_arm (a file of that name wins).
    pub model: String,
    /// Joint positions q (rad or m).
    #[arg(long, allow_hyphen_values = true)]
    pub q: String,
    /// Joint velocities q̇ (default zeros).
    #[arg(long, allow_hyphen_values = true)]
    pub dq: Option<String>,
    /// Joint accelerations q̈ for τ = RNEA(q, q̇, q̈) (default zeros).
    #[arg(long, allow_hyphen_values = true)]
    pub ddq: Option<String>,
    /// Joint torques/forces τ: adds `ddq`, the forward dynamics q̈ = M⁻¹(τ − C q̇ − G).
    #[arg(long, allow_hyphen_values = true)]
    pub tau: Option<String>,
    /// Gravity in the world frame, x,y,z in m/s² (URDF convention: z up).
    #[arg(long, allow_hyphen_values = true, default_value = "0,0,-9.81")]
    pub gravity: String,
}

/// `foftsim study SPEC.json|- [--workers N]`: the arguments [`crate::cli::study`] takes.
#[derive(Debug, Clone, Args)]
pub struct StudyCmd {
    /// Path of a JSON study spec, or `-` for standard input.
    pub spec: String,
    /// Simulations run at once, 1 to 1024; default: the number of cores.
    #[arg(long, value_parser = RangedU64ValueParser::<usize>::new().range(1..=1024))]
    pub workers: Option<usize>,
    /// Most runs (cells × variants × replicates) in the study.
    #[arg(long, default_value_t = crate::study::DEFAULT_MAX_RUNS)]
    pub max_study_runs: u64,
}

/// `foftsim simulate SPEC.json|- [--format json|csv]`: the arguments [`crate::cli::simulate`] takes.
#[derive(Debug, Clone, Args)]
pub struct SimulateCmd {
    /// Path of a JSON experiment spec, or `-` for standard input.
    pub spec: String,
    /// Output format: `json` (spec, metrics, trajectory) or `csv` (the trajectory columns).
    #[arg(long, default_value = "json", value_parser = ["json", "csv"])]
    pub format: String,
}

/// Options of the HTTP service. Every option has an environment variable fallback.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Address to listen on. Port 0 picks a free port (it is logged).
    #[arg(long, env = "FOFTSIM_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Database URL: `sqlite://PATH` (or `sqlite::memory:`; the file is created and migrated on start) or
    /// `postgres://…` (shared by any number of API and worker processes; migrated by whichever starts first).
    #[arg(long, env = "FOFTSIM_DATABASE", default_value = "sqlite://foftsim.db")]
    pub database: String,
    /// Object store for trajectory blobs, with a PostgreSQL database: `file:///absolute/dir` or
    /// `s3://bucket/prefix` (a build with `--features s3`; endpoint and credentials from AWS_* variables).
    /// Default: trajectories stay in the database (a SQLite database always keeps them).
    #[arg(long, env = "FOFTSIM_BLOB_STORE")]
    pub blob_store: Option<String>,
    /// Number of simulation workers (blocking threads), 0 to 1024; 0 (PostgreSQL only) runs the API alone, leaving
    /// the runs to `foftsim worker` processes. Default: the number of cores.
    #[arg(long, env = "FOFTSIM_WORKERS", value_parser = RangedU64ValueParser::<usize>::new().range(0..=1024))]
    pub workers: Option<usize>,
    /// Most experiments waiting in the queue, 1 to 1 000 000; a submission beyond it gets 503 with Retry-After.
    #[arg(long, env = "FOFTSIM_QUEUE_CAPACITY", default_value_t = 1024,
        value_parser = RangedU64ValueParser::<usize>::new().range(1..=1_000_000))]
    pub queue_capacity: usize,
    /// The limits of a run, its progress writes, its attempts and the shutdown grace: the same flags as
    /// `foftsim worker`'s.
    #[command(flatten)]
    pub run: RunArgs,
    /// Largest request body in bytes, 1024 to 1 GiB; larger bodies get 413.
    #[arg(long, env = "FOFTSIM_BODY_LIMIT", default_value_t = 1024 * 1024,
        value_parser = RangedU64ValueParser::<usize>::new().range(1024..=1 << 30))]
    pub body_limit: usize,
    /// Bearer token required by every mutating route (POST, DELETE). Reads stay open. Unset: no token needed.
    #[arg(long, env = "FOFTSIM_API_TOKEN", hide_env_values = true)]
    pub api_token: Option<String>,
    /// Host names (or IP addresses) that requests may name in `Host`, comma-separated; `*` for any. Default: the
    /// loopback names and the bound address (any IP address when bound to 0.0.0.0 or [::]), so that a web page
    /// whose DNS name was pointed at this machine cannot reach the service (DNS rebinding).
    #[arg(long, env = "FOFTSIM_ALLOWED_HOSTS", value_delimiter = ',')]
    pub allowed_hosts: Vec<String>,
    /// Origin allowed by CORS (repeat or comma-separate for several; `*` for any). Unset: CORS off.
    #[arg(long, env = "FOFTSIM_CORS_ORIGIN", value_delimiter = ',')]
    pub cors_origin: Vec<String>,
    /// Most runs (cells × variants × replicates) in one study, 1 to 10 000 000; a larger study is refused (422).
    #[arg(long, env = "FOFTSIM_MAX_STUDY_RUNS", default_value_t = crate::study::DEFAULT_MAX_RUNS,
        value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub max_study_runs: u64,
    /// Full-resolution trajectory reads (`GET /experiments/{id}/trajectory` without `max_points`) streamed at
    /// once (1 to 8: each holds one of the 12 database connections while it streams); one more waits up to 10 s for
    /// a turn, then gets 503 with `Retry-After`. Each takes a few MB.
    #[arg(long, env = "FOFTSIM_MAX_FULL_READS", default_value_t = crate::store::DEFAULT_MAX_FULL_READS,
        value_parser = clap::value_parser!(u16).range(1..=8))]
    pub max_full_reads: u16,
    /// Seconds a client has to send a request's head (line and headers), counted from the opening of the
    /// connection or from its first byte after a response; in (0, 3600]. Closes silent and slow-header clients.
    #[arg(long, env = "FOFTSIM_HEADER_TIMEOUT", default_value_t = 10.0, value_parser = seconds(0.0, true, 3600.0))]
    pub header_timeout: f64,
    /// Seconds a client has to send a request body once its head is read; in (0, 3600]. Beyond it: 408.
    #[arg(long, env = "FOFTSIM_BODY_TIMEOUT", default_value_t = 30.0, value_parser = seconds(0.0, true, 3600.0))]
    pub body_timeout: f64,
    /// Seconds a kept-alive connection may wait for its next request before it is closed; in (0, 3600].
    #[arg(long, env = "FOFTSIM_IDLE_TIMEOUT", default_value_t = 60.0, value_parser = seconds(0.0, true, 3600.0))]
    pub idle_timeout: f64,
    /// Most connections served at once, 1 to 100 000; further clients wait in the listen backlog until one
    /// closes.
    #[arg(long, env = "FOFTSIM_MAX_CONNECTIONS", default_value_t = 512,
        value_parser = RangedU64ValueParser::<usize>::new().range(1..=100_000))]
    pub max_connections: usize,
    /// Folder of the static dashboard served at `/`. Default: the dashboard built into the binary (the
    /// repository's `web/` when it was built).
    #[arg(long, env = "FOFTSIM_WEB_DIR")]
    pub web_dir: Option<std::path::PathBuf>,
}

/// The options `foftsim serve` and `foftsim worker` share, flattened into both, so that their flag names,
/// environment fallbacks, defaults and ranges are written once: what one run may cost, how often its progress is
/// written, how often an interrupted run is retried, and the shutdown grace. (`--database` and `--blob-store` are
/// not here: `serve` defaults to a SQLite file where `worker` requires a PostgreSQL URL, and `worker` checks the
/// blob store's form while parsing.)
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Most time steps (duration / dt) in one experiment, 1 to 10⁹.
    #[arg(long, env = "FOFTSIM_MAX_STEPS", default_value_t = Limits::default().max_steps,
        value_parser = clap::value_parser!(u64).range(1..=1_000_000_000))]
    pub max_steps: u64,
    /// Most time steps of an experiment with `fractional_method: exact` (its cost grows with the square), 1 to
    /// 10⁷.
    #[arg(long, env = "FOFTSIM_MAX_EXACT_STEPS", default_value_t = Limits::default().max_exact_steps,
        value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub max_exact_steps: u64,
    /// Most trajectory rows kept by one experiment, 2 to 10⁸.
    #[arg(long, env = "FOFTSIM_MAX_OUTPUT_POINTS", default_value_t = Limits::default().max_output_points,
        value_parser = clap::value_parser!(u64).range(2..=100_000_000))]
    pub max_output_points: u64,
    /// Seconds that running experiments may take to finish after SIGINT/SIGTERM before they are put back in
    /// the queue (for the next start, or for another worker); 0 to 86400.
    #[arg(long, env = "FOFTSIM_SHUTDOWN_GRACE", default_value_t = 10.0, value_parser = seconds(0.0, false, 86_400.0))]
    pub shutdown_grace: f64,
    /// Milliseconds between progress writes to the database for one running experiment, 10 to 3 600 000 (with
    /// SQLite, live progress for SSE and GET is updated more often, in memory).
    #[arg(long, env = "FOFTSIM_PROGRESS_INTERVAL_MS", default_value_t = 500,
        value_parser = clap::value_parser!(u64).range(10..=3_600_000))]
    pub progress_interval_ms: u64,
    /// How often an experiment that was interrupted (by a crash, or on PostgreSQL by the expiry of its lease) is
    /// run again before it is marked `failed` with reason `interrupted`, 1 to 100.
    #[arg(long, env = "FOFTSIM_MAX_ATTEMPTS", default_value_t = 3,
        value_parser = RangedU64ValueParser::<u32>::new().range(1..=100))]
    pub max_attempts: u32,
}

impl RunArgs {
    /// The limits of one run.
    pub fn limits(&self) -> Limits {
        Limits {
            max_steps: self.max_steps,
            max_exact_steps: self.max_exact_steps,
            max_output_points: self.max_output_points,
        }
    }

    /// `--shutdown-grace`.
    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_secs_f64(self.shutdown_grace.max(0.0))
    }

    /// `--progress-interval-ms`.
    pub fn progress_interval(&self) -> Duration {
        Duration::from_millis(self.progress_interval_ms.max(10))
    }

    /// `--max-attempts`.
    pub fn max_attempts(&self) -> u32 {
        self.max_attempts.max(1)
    }
}

impl ServeArgs {
    /// The options of `foftsim serve` given no flags, as the `default_value` attributes above say, and without
    /// reading the environment: a `FOFTSIM_*` variable of whoever runs the tests must not change the defaults.
    pub fn defaults() -> Self {
        let matches = defaults_command()
            .try_get_matches_from(["foftsim"])
            .expect("every option of `serve` has a default or is optional");
        Self::from_arg_matches(&matches).expect("the matches come from the same arguments")
    }
}

/// The `serve` options with their environment fallbacks removed.
fn defaults_command() -> clap::Command {
    ServeArgs::augment_args(clap::Command::new("foftsim")).mut_args(|arg| arg.env(None::<&str>))
}

/// A parser of a number of seconds in `[lo, hi]` (`(lo, hi]` when `lo_open`): finite, so that `inf`, `nan` or
/// `1e20` are refused with the flag's name and range instead of panicking when turned into a `Duration`.
fn seconds(lo: f64, lo_open: bool, hi: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text| {
        let range = format!("{}{lo}, {hi}]", if lo_open { "(" } else { "[" });
        let v: f64 = text.trim().parse().map_err(|_| format!("`{text}` is not a number of seconds in {range}"))?;
        let above = if lo_open { v > lo } else { v >= lo };
        if v.is_finite() && above && v <= hi {
            Ok(v)
        } else {
            Err(format!("must be a number of seconds in {range}, got {text}"))
        }
    }
}

/// The resolved configuration of the service.
#[derive(Debug, Clone)]
pub struct Config {
    pub bind: SocketAddr,
    pub database: String,
    /// `--blob-store`: where trajectory blobs go (PostgreSQL only); `None`: in the database.
    pub blob_store: Option<String>,
    pub workers: usize,
    pub queue_capacity: usize,
    pub limits: Limits,
    pub body_limit: usize,
    pub api_token: Option<String>,
    pub cors_origins: Vec<String>,
    /// `--allowed-hosts`; empty: the default (see [`ServeArgs::allowed_hosts`]).
    pub allowed_hosts: Vec<String>,
    pub shutdown_grace: Duration,
    pub progress_interval: Duration,
    pub max_attempts: u32,
    /// Most runs per study.
    pub max_study_runs: u64,
    /// Full-resolution trajectory reads at once.
    pub max_full_reads: usize,
    /// Time allowed for a request head; see [`ServeArgs::header_timeout`].
    pub header_timeout: Duration,
    /// Time allowed for a request body once its head is read.
    pub body_timeout: Duration,
    /// Time a kept-alive connection may wait for its next request.
    pub idle_timeout: Duration,
    /// Most connections served at once.
    pub max_connections: usize,
    /// Folder served at `/` (the dashboard); `None`: the dashboard built into the binary.
    pub web_dir: Option<std::path::PathBuf>,
}

/// `foftsim serve` with no flags and no environment: every default is written once, on [`ServeArgs`]. Tests and
/// benches change what they need with `Config { …, ..Config::default() }`.
impl Default for Config {
    fn default() -> Self {
        Self::from(ServeArgs::defaults())
    }
}

impl ServeArgs {
    /// The rules between flags that clap does not check: `--workers 0` needs a database other processes share.
    /// On SQLite only this process can run its queue, so with no workers nothing submitted would ever run.
    pub fn check(&self) -> Result<(), String> {
        if self.workers == Some(0) && !crate::store::pg::is_postgres_url(&self.database) {
            return Err(format!(
                "--workers 0 runs the API alone, which needs a shared database (--database postgres://…) whose \
                 runs `foftsim worker` processes take; on {} nothing would ever run: give 1 to 1024",
                self.database
            ));
        }
        Ok(())
    }
}

/// The number of cores, or 1 when it cannot be told.
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl From<ServeArgs> for Config {
    fn from(a: ServeArgs) -> Self {
        Self {
            bind: a.bind,
            database: a.database,
            blob_store: a.blob_store.filter(|u| !u.is_empty()),
            workers: a.workers.unwrap_or_else(default_workers),
            queue_capacity: a.queue_capacity.max(1),
            limits: a.run.limits(),
            body_limit: a.body_limit,
            api_token: a.api_token.filter(|t| !t.is_empty()),
            cors_origins: a.cors_origin.into_iter().map(|o| o.trim().to_owned()).filter(|o| !o.is_empty()).collect(),
            allowed_hosts: a.allowed_hosts.into_iter().map(|h| h.trim().to_owned()).filter(|h| !h.is_empty()).collect(),
            shutdown_grace: a.run.shutdown_grace(),
            progress_interval: a.run.progress_interval(),
            max_attempts: a.run.max_attempts(),
            max_study_runs: a.max_study_runs,
            max_full_reads: usize::from(a.max_full_reads.max(1)),
            header_timeout: Duration::from_secs_f64(a.header_timeout),
            body_timeout: Duration::from_secs_f64(a.body_timeout),
            idle_timeout: Duration::from_secs_f64(a.idle_timeout),
            max_connections: a.max_connections.max(1),
            web_dir: a.web_dir,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_subcommand_means_serve_with_defaults() {
        let cli = Cli::try_parse_from(["foftsim"]).expect("parses");
        let Command::Serve(args) = cli.into_command() else { panic!("expected serve") };
        let cfg = Config::from(args);
        assert_eq!(cfg.bind.to_string(), "127.0.0.1:8080");
        assert_eq!(cfg.database, "sqlite://foftsim.db");
        assert_eq!(cfg.body_limit, 1024 * 1024);
        assert!(cfg.api_token.is_none());
    }

    #[test]
    fn the_default_config_is_what_serve_without_flags_gets() {
        let cfg = Config::default();
        assert_eq!(cfg.bind.to_string(), "127.0.0.1:8080");
        assert_eq!(cfg.database, "sqlite://foftsim.db");
        assert_eq!(cfg.workers, default_workers());
        assert_eq!(cfg.queue_capacity, 1024);
        assert_eq!(cfg.body_limit, 1024 * 1024);
        assert_eq!(cfg.shutdown_grace, Duration::from_secs(10));
        assert_eq!(cfg.progress_interval, Duration::from_millis(500));
        assert_eq!(cfg.max_attempts, 3);
        assert_eq!(cfg.limits.max_steps, Limits::default().max_steps);
        assert!(cfg.api_token.is_none() && cfg.cors_origins.is_empty());
        assert_eq!(cfg.web_dir, None, "the built-in dashboard");
    }

    #[test]
    fn the_defaults_do_not_read_the_environment() {
        // Checked on the command rather than by setting variables, which would race with the other tests.
        let cmd = defaults_command();
        let with_env: Vec<_> = cmd.get_arguments().filter(|a| a.get_env().is_some()).map(|a| a.get_id()).collect();
        assert!(with_env.is_empty(), "{with_env:?}");
        assert!(ServeArgs::augment_args(clap::Command::new("foftsim")).get_arguments().all(|a| a.get_env().is_some()));
    }

    #[test]
    fn flags_work_without_the_serve_subcommand() {
        let cli = Cli::try_parse_from(["foftsim", "--bind", "127.0.0.1:0", "--workers", "3"]).expect("parses");
        let Command::Serve(args) = cli.into_command() else { panic!("expected serve") };
        assert_eq!(args.workers, Some(3));
        assert_eq!(args.bind.port(), 0);
    }

    #[test]
    fn workers_0_is_the_api_alone_on_postgres_and_refused_on_sqlite() {
        let serve = |extra: &[&str]| {
            let args = [&["foftsim", "serve"][..], extra].concat();
            let Command::Serve(a) = Cli::try_parse_from(args).expect("parses").into_command() else { panic!() };
            a
        };
        let pg = serve(&["--workers", "0", "--database", "postgres://u@/db?host=/tmp"]);
        assert_eq!(pg.check(), Ok(()));
        assert_eq!(Config::from(pg).workers, 0);
        let e = serve(&["--workers", "0"]).check().expect_err("SQLite cannot run the API alone");
        assert!(e.contains("--workers 0") && e.contains("postgres://") && e.contains("1 to 1024"), "{e}");
        assert_eq!(serve(&["--workers", "1"]).check(), Ok(()));
        assert_eq!(serve(&[]).check(), Ok(()), "the default stays valid");
        assert!(Cli::try_parse_from(["foftsim", "--workers", "1025"]).is_err());
    }

    /// `serve` and `worker` read the shared flags alike: the same arguments (or none) give the same limits,
    /// grace, progress interval and attempts, and each shared flag has the same environment variable, default and
    /// help in both commands (so a copy that drifts from the other fails here).
    #[test]
    fn serve_and_worker_share_the_run_flags() {
        let serve = |extra: &[&str]| {
            let args = [&["foftsim", "serve"][..], extra].concat();
            let Command::Serve(a) = Cli::try_parse_from(args).expect("serve parses").into_command() else { panic!() };
            Config::from(a)
        };
        let worker = |extra: &[&str]| {
            let args = [&["foftsim", "worker", "--database", "postgres:///x?host=/tmp"][..], extra].concat();
            let Command::Worker(w) = Cli::try_parse_from(args).expect("worker parses").into_command() else { panic!() };
            w.options().expect("valid worker options")
        };
        let flags = [
            "--max-steps",
            "12345",
            "--max-exact-steps",
            "2345",
            "--max-output-points",
            "3456",
            "--shutdown-grace",
            "2.5",
            "--progress-interval-ms",
            "77",
            "--max-attempts",
            "5",
        ];
        for args in [&flags[..], &[]] {
            let (s, w) = (serve(args), worker(args));
            assert_eq!(
                (s.limits, s.shutdown_grace, s.progress_interval, s.max_attempts),
                (w.limits, w.shutdown_grace, w.progress_interval, w.max_attempts),
                "{args:?}"
            );
        }
        let given = serve(&flags);
        assert_eq!(
            (given.limits.max_steps, given.limits.max_exact_steps, given.limits.max_output_points),
            (12345, 2345, 3456)
        );
        assert_eq!(
            (given.shutdown_grace, given.progress_interval, given.max_attempts),
            (Duration::from_millis(2500), Duration::from_millis(77), 5)
        );
        assert_ne!(given.limits, Config::default().limits, "the flags are read, not the defaults");

        use clap::CommandFactory as _;
        let cli = Cli::command();
        let sub = |name: &str| cli.find_subcommand(name).expect("subcommand").clone();
        let (serve_cmd, worker_cmd) = (sub("serve"), sub("worker"));
        let shared = RunArgs::augment_args(clap::Command::new("run"));
        for arg in shared.get_arguments() {
            let describe = |cmd: &clap::Command| {
                let a = cmd.get_arguments().find(|a| a.get_id() == arg.get_id()).expect("the shared flag");
                let env = a.get_env().map(|e| e.to_string_lossy().into_owned());
                let defaults: Vec<_> =
                    a.get_default_values().iter().map(|d| d.to_string_lossy().into_owned()).collect();
                (a.get_long().map(str::to_owned), env, defaults, a.get_help().map(ToString::to_string))
            };
            assert_eq!(describe(&serve_cmd), describe(&worker_cmd), "{}", arg.get_id());
            assert!(describe(&serve_cmd).1.is_some(), "{} has an environment fallback", arg.get_id());
        }
        assert_eq!(shared.get_arguments().count(), 6);
    }

    #[test]
    fn simulate_takes_a_path_and_a_format() {
        let cli = Cli::try_parse_from(["foftsim", "simulate", "-", "--format", "csv"]).expect("parses");
        let Command::Simulate(cmd) = cli.into_command() else { panic!("expected simulate") };
        assert_eq!(cmd.spec, "-");
        assert_eq!(cmd.format, "csv");
        assert!(Cli::try_parse_from(["foftsim", "simulate", "x.json", "--format", "xml"]).is_err());
    }
}
