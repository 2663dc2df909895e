//! `foftsim simulate SPEC.json|- [--format json|csv]`: run one spec and print the result to stdout.

use std::io::{IsTerminal, Read, Write};
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::config::SimulateCmd;
use crate::result::{Metrics, SimulationResult, Trajectory, write_csv};
use crate::runner::{RunError, run_spec};
use crate::sim::run::{Flow, Observer};
use crate::spec::{self, Limits, SpecError};

/// Runs the command; returns the process exit code (0 success, 2 invalid spec, 1 simulation failure).
/// Standard output closed early (`foftsim simulate … | head`) is a normal end, as for `cat`: exit code 0 and no
/// message.
pub fn simulate(args: &SimulateCmd) -> anyhow::Result<i32> {
    match run(args) {
        Err(e) if is_broken_pipe(&e) => Ok(0),
        other => other,
    }
}

/// Whether an error comes from writing to a closed pipe.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|cause| {
        cause.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            || cause
                .downcast_ref::<serde_json::Error>()
                .is_some_and(|j| j.io_error_kind() == Some(std::io::ErrorKind::BrokenPipe))
    })
}

/// Progress on standard error when it is a terminal: a percentage rewritten in place at most every 200 ms,
/// erased at the end.
struct Progress {
    shown: bool,
    last: Instant,
}

impl Observer for Progress {
    fn progress(&mut self, fraction: f64, sim_time: f64) -> Flow {
        if self.last.elapsed() >= Duration::from_millis(200) {
            self.last = Instant::now();
            self.shown = true;
            eprint!("\r{:5.1} %  t = {sim_time:.3} s ", fraction * 100.0);
        }
        Flow::Continue
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if self.shown {
            eprint!("\r\x1b[2K");
        }
    }
}

fn run(args: &SimulateCmd) -> anyhow::Result<i32> {
    let text = if args.spec == "-" {
        let mut s = Vec::new();
        std::io::stdin().read_to_end(&mut s).context("reading the spec from standard input")?;
        s
    } else {
        std::fs::read(&args.spec).with_context(|| format!("reading the spec file {}", args.spec))?
    };
    if args.format != "json" && args.format != "csv" {
        eprintln!("--format must be `json` or `csv`, got `{}`", args.format);
        return Ok(2);
    }
    // An empty input is the empty spec, the paper's Scenario 1.
    let text = if text.trim_ascii().is_empty() { b"{}".to_vec() } else { text };
    // The same parse and check as `POST /experiments`, so both accept the same documents.
    let parsed = match spec::parse_checked(&text, &Limits::default()) {
        Ok(s) => s,
        Err(SpecError::NotJson(e)) => {
            eprintln!("invalid spec: the input is {e}");
            return Ok(2);
        }
        Err(SpecError::Invalid(errors)) => {
            eprintln!("invalid spec ({} problem{}):", errors.len(), if errors.len() == 1 { "" } else { "s" });
            for e in errors {
                eprintln!("  {e}");
            }
            return Ok(2);
        }
    };
    let mut progress = Progress { shown: false, last: Instant::now() };
    let mut quiet = crate::sim::run::NoObserver;
    let observer: &mut dyn Observer = if std::io::stderr().is_terminal() { &mut progress } else { &mut quiet };
    let outcome = run_spec(&parsed, &Limits::default(), observer);
    drop(progress);
    let outcome = match outcome {
        Ok(o) => o,
        Err(RunError::Invalid(errors)) => {
            eprintln!("invalid spec ({} problem{}):", errors.len(), if errors.len() == 1 { "" } else { "s" });
            for e in errors {
                eprintln!("  {e}");
            }
            return Ok(2);
        }
        Err(RunError::Sim(e)) => {
            eprintln!("simulation failed: {e}");
            return Ok(1);
        }
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    if args.format == "csv" {
        write_csv(&outcome.columns, &mut out)?;
    } else {
        let result = SimulationResult {
            spec: parsed,
            metrics: Metrics::clone(&outcome.metrics),
            trajectory: Trajectory::from_columns(&outcome.columns),
        };
        serde_json::to_writer(&mut out, &result)?;
        writeln!(out)?;
    }
    out.flush()?;
    Ok(0)
}
