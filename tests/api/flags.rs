//! Every numeric flag is range-checked with a message naming the flag and the range: the binary refuses to start
//! rather than panicking or starting a service that never runs anything.

use clap::Parser;
use foftsim::config::Cli;

fn refusal(args: &[&str]) -> String {
    let mut argv = vec!["foftsim"];
    argv.extend_from_slice(args);
    match Cli::try_parse_from(argv) {
        Ok(cli) => panic!("{args:?} accepted: {cli:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn out_of_range_flags_are_refused_naming_the_flag_and_the_range() {
    let cases: &[(&[&str], &str, &str)] = &[
        (&["--shutdown-grace", "inf"], "--shutdown-grace", "[0, 86400]"),
        (&["--shutdown-grace", "1e20"], "--shutdown-grace", "[0, 86400]"),
        (&["--shutdown-grace", "NaN"], "--shutdown-grace", "[0, 86400]"),
        (&["--shutdown-grace=-1"], "--shutdown-grace", "[0, 86400]"),
        (&["--workers", "1025"], "--workers", "0..=1024"),
        (&["--queue-capacity", "0"], "--queue-capacity", "1..=1000000"),
        (&["--max-steps", "0"], "--max-steps", "1..=1000000000"),
        (&["--max-exact-steps", "0"], "--max-exact-steps", "1..=10000000"),
        (&["--max-output-points", "1"], "--max-output-points", "2..=100000000"),
        (&["--body-limit", "10"], "--body-limit", "1024..=1073741824"),
        (&["--progress-interval-ms", "0"], "--progress-interval-ms", "10..=3600000"),
        (&["--max-attempts", "0"], "--max-attempts", "1..=100"),
        (&["--header-timeout", "0"], "--header-timeout", "(0, 3600]"),
        (&["--body-timeout", "inf"], "--body-timeout", "(0, 3600]"),
        (&["--idle-timeout", "5000"], "--idle-timeout", "(0, 3600]"),
        (&["--max-connections", "0"], "--max-connections", "1..=100000"),
        (&["serve", "--workers", "1025"], "--workers", "0..=1024"),
    ];
    for (args, flag, range) in cases {
        let msg = refusal(args);
        assert!(msg.contains(flag) && msg.contains(range), "{args:?}: {msg}");
    }
    for ok in [
        &["--shutdown-grace", "0"][..],
        &["--shutdown-grace", "86400"],
        &["--workers", "1"],
        &["--header-timeout", "0.5"],
        &["--max-connections", "1"],
    ] {
        let mut argv = vec!["foftsim"];
        argv.extend_from_slice(ok);
        assert!(Cli::try_parse_from(argv).is_ok(), "{ok:?} refused");
    }
}

#[test]
fn the_binary_refuses_bad_flags_and_bad_environment_values_without_a_panic() {
    let run = |args: &[&str], env: &[(&str, &str)]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_foftsim"))
            .args(args)
            .args(["--bind", "127.0.0.1:0", "--database", "sqlite::memory:"])
            .envs(env.iter().copied())
            .env("RUST_BACKTRACE", "1")
            .output()
            .expect("runs");
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, err) = run(&["--shutdown-grace", "inf"], &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--shutdown-grace") && err.contains("[0, 86400], got inf"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let (code, err) = run(&[], &[("FOFTSIM_WORKERS", "0")]);
    assert_eq!(code, Some(2), "{err}");
    // 0 is the API alone, which only a shared (PostgreSQL) database allows: on SQLite nothing would ever run.
    assert!(err.contains("--workers 0") && err.contains("postgres://") && err.contains("1 to 1024"), "{err}");
    let (code, err) = run(&[], &[("FOFTSIM_WORKERS", "1025")]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--workers") && err.contains("1025 is not in 0..=1024"), "{err}");
}
