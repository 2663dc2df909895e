//! `foftsim simulate SPEC.json|- [--format json|csv]`: run one spec and print the result to stdout.

use std::io::{Read, Write};

use anyhow::Context;

use crate::config::SimulateCmd;
use crate::result::{Metrics, SimulationResult, Trajectory, write_csv};
use crate::runner::{RunError, run_spec};
use crate::sim::run::NoObserver;
use crate::spec::{self, Limits, SpecError};

/// Runs the command; returns the process exit code (0 success, 2 invalid spec, 1 simulation failure).
pub fn simulate(args: &SimulateCmd) -> anyhow::Result<i32> {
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
    let outcome = match run_spec(&parsed, &Limits::default(), &mut NoObserver) {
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
