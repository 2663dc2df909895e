//! README's flag table against the clap definitions of `foftsim serve`, which are what the binary parses.
//!
//! For every row of the table (`| flag | env | default |`): each flag exists, its environment variable is the
//! one the row names, and its default is the one the row states. For every option clap knows: it has an
//! environment fallback ("Every flag has an environment fallback") and a row in the table — a new flag fails
//! here until README documents it, with a message that says so. Finally the fallback itself: with each
//! variable set, `foftsim` parses to the same configuration as with the flag, and not to the default one.
//!
//! This binary has this one test, so setting process environment variables cannot race with another test.

use clap::{CommandFactory, Parser};
use foftsim::config::{Cli, Command, Config};

struct Row {
    flags: Vec<String>,
    env: String,
    default: String,
}

fn readme_rows() -> Vec<Row> {
    let readme = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"));
    let start = readme.find("| flag | env | default |").expect("README has the flag table");
    readme[start..]
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|line| {
            let cells: Vec<&str> = line.trim_matches('|').split(" | ").map(str::trim).collect();
            assert_eq!(cells.len(), 3, "a row of three cells: {line}");
            let flags = cells[0].split(", ").map(|f| f.trim_matches('`').to_owned()).collect();
            Row { flags, env: cells[1].trim_matches('`').to_owned(), default: cells[2].to_owned() }
        })
        .collect()
}

/// The leading figure of a default cell as clap writes it: "2 000 000" → 2000000, "1 MiB" → 1048576, "10 s" → 10,
/// "`127.0.0.1:8080` (…)" → 127.0.0.1:8080; "none", "number of cores" → no default.
fn defaults_in(cell: &str, n: usize) -> Vec<Option<String>> {
    let first = |s: &str| s.split(['(', ';']).next().unwrap_or_default().trim().to_owned();
    if cell.starts_with("none") || cell.starts_with("number of cores") {
        return vec![None; n];
    }
    if let Some(rest) = cell.strip_prefix('`') {
        return vec![Some(rest.split('`').next().unwrap_or_default().to_owned())];
    }
    if cell.starts_with("the repository's `web/`") {
        return vec![Some(concat!(env!("CARGO_MANIFEST_DIR"), "/web").to_owned())];
    }
    // Numbers with spaces as thousands separators, then a unit or words.
    let parts: Vec<String> = first(cell).split(", ").map(str::to_owned).collect();
    parts
        .iter()
        .map(|p| {
            let digits: String = p.chars().take_while(|c| c.is_ascii_digit() || *c == ' ' || *c == '.').collect();
            let unit = p[digits.len()..].split_whitespace().next().unwrap_or_default();
            let number: String = digits.chars().filter(|c| !c.is_whitespace()).collect();
            Some(match unit {
                "MiB" => (number.parse::<f64>().expect("a number") * 1024.0 * 1024.0).to_string(),
                _ => number,
            })
        })
        .collect()
}

/// A valid value other than the default per flag, for the fallback check (a flag missing here is only checked for
/// its variable's name and its default).
const SAMPLES: &[(&str, &str)] = &[
    ("bind", "127.0.0.1:9"),
    ("database", "sqlite://elsewhere.db"),
    ("blob-store", "file:///tmp/elsewhere-blobs"),
    ("workers", "3"),
    ("queue-capacity", "17"),
    ("max-steps", "12345"),
    ("max-exact-steps", "2345"),
    ("max-output-points", "3456"),
    ("body-limit", "4567"),
    ("api-token", "secret"),
    ("cors-origin", "http://a.example,http://b.example"),
    ("shutdown-grace", "2.5"),
    ("progress-interval-ms", "77"),
    ("max-attempts", "5"),
    ("max-study-runs", "777"),
    ("web-dir", "/tmp/elsewhere"),
    ("max-full-reads", "3"),
    ("header-timeout", "2.5"),
    ("body-timeout", "3.5"),
    ("idle-timeout", "4.5"),
    ("max-connections", "99"),
    ("allowed-hosts", "example.org"),
];

fn config(args: &[&str]) -> String {
    let cli = Cli::try_parse_from(args).unwrap_or_else(|e| panic!("{args:?}: {e}"));
    let Command::Serve(serve) = cli.into_command() else { panic!("serve") };
    format!("{:?}", Config::from(serve))
}

#[test]
fn readme_flag_table_matches_the_clap_definitions_and_the_fallbacks_work() {
    let cmd = Cli::command();
    let args: Vec<&clap::Arg> =
        cmd.get_arguments().filter(|a| a.get_long().is_some_and(|l| l != "help" && l != "version")).collect();
    let rows = readme_rows();
    let mut documented = vec![];
    for row in &rows {
        let defaults = defaults_in(&row.default, row.flags.len());
        for (k, flag) in row.flags.iter().enumerate() {
            let long = flag.trim_start_matches("--");
            let arg = args
                .iter()
                .find(|a| a.get_long() == Some(long))
                .unwrap_or_else(|| panic!("README's flag table has {flag}, which `foftsim serve` does not accept"));
            let env = arg.get_env().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
            let want_env = if row.env.ends_with('…') {
                assert!(env.starts_with(row.env.trim_end_matches('…')), "{flag}: env {env} against {}", row.env);
                env.clone()
            } else {
                row.env.clone()
            };
            assert_eq!(env, want_env, "{flag}: README names {}, clap reads {env}", row.env);
            let clap_default = arg.get_default_values().first().map(|d| d.to_string_lossy().into_owned());
            let readme_default = defaults.get(k).cloned().flatten();
            let same = match (&clap_default, &readme_default) {
                (Some(c), Some(r)) => {
                    c == r || c.parse::<f64>().ok().zip(r.parse::<f64>().ok()).is_some_and(|(a, b)| a == b)
                }
                (None, None) => true,
                _ => false,
            };
            assert!(
                same,
                "{flag}: README's default `{}` is {readme_default:?}, clap's is {clap_default:?}",
                row.default
            );
            documented.push(long.to_owned());
        }
    }
    for arg in &args {
        let long = arg.get_long().unwrap_or_default();
        assert!(
            arg.get_env().is_some(),
            "--{long} has no environment fallback, although README says every flag has one"
        );
        assert!(
            documented.iter().any(|d| d == long),
            "--{long} is not in README's flag table (Service section): add a row `| --{long} | {} | default |`",
            arg.get_env().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default()
        );
    }

    // The fallbacks. Only this test runs in this process, so the variables are set and removed without a race.
    let default = config(&["foftsim"]);
    for (long, value) in SAMPLES {
        let Some(arg) = args.iter().find(|a| a.get_long() == Some(long)) else { continue };
        let env = arg.get_env().expect("env").to_string_lossy().into_owned();
        let flag = format!("--{long}");
        let by_flag = config(&["foftsim", &flag, value]);
        // SAFETY: this test binary runs a single test, on one thread: nothing reads the environment concurrently.
        unsafe { std::env::set_var(&env, value) };
        let by_env = config(&["foftsim"]);
        let by_env_serve = config(&["foftsim", "serve"]);
        unsafe { std::env::remove_var(&env) };
        assert_ne!(by_flag, default, "{flag} {value} changes nothing");
        assert_eq!(by_env, by_flag, "{env}={value} is not the same as {flag} {value}");
        assert_eq!(by_env_serve, by_flag, "{env}={value} with `serve`");
    }
}
