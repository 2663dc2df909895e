//! `foftsim simulate SPEC.json|- [--format json|csv]`: run one spec and print the result to stdout; `foftsim
//! study SPEC.json`: run a study without the service and print its summary.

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
    // A spec's `model` may be a built-in name or a URDF file path.
    let parsed = match spec::parse_checked_with(&text, &Limits::default(), &crate::models::FilesOrBuiltins) {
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
    let outcome = crate::runner::run_spec_with(&parsed, &Limits::default(), &crate::models::FilesOrBuiltins, observer);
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

/// `foftsim study SPEC.json|- [--workers N]`: checks the study, runs its children on `workers` threads (no
/// service, no database), and prints the summary JSON; a progress line on standard error when it is a terminal.
/// Exit code 0 success, 2 invalid study.
pub fn study(args: &crate::config::StudyCmd) -> anyhow::Result<i32> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicU64, Ordering};

    use crate::study::summary::{self, CellInfo, RunMetrics, StatusCounts, StudySummary};
    use crate::study::{ParseError, Plan};

    let text = if args.spec == "-" {
        let mut s = Vec::new();
        std::io::stdin().read_to_end(&mut s).context("reading the study from standard input")?;
        s
    } else {
        std::fs::read(&args.spec).with_context(|| format!("reading the study file {}", args.spec))?
    };
    let limits = Limits::default();
    let checked = crate::study::parse(&text)
        .map_err(|e| match e {
            ParseError::NotJson(j) => vec![spec::FieldError { pointer: String::new(), message: j.to_string() }],
            ParseError::Invalid(errors) => errors,
        })
        .and_then(|s| Plan::new(s, &limits, args.max_study_runs))
        .and_then(|p| p.check_children().map(|()| p));
    let plan = match checked {
        Ok(p) => p,
        Err(errors) => {
            for e in errors {
                eprintln!("{e}");
            }
            return Ok(2);
        }
    };
    let workers = args.workers.unwrap_or_else(crate::config::default_workers).max(1);
    let next = AtomicU64::new(0);
    let done = AtomicU64::new(0);
    let results: Mutex<Vec<RunMetrics>> = Mutex::new(Vec::new());
    let counts = Mutex::new(StatusCounts::default());
    let tty = std::io::stderr().is_terminal();
    let total = plan.total;
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                let mut cache = std::collections::HashMap::new();
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= total {
                        break;
                    }
                    let outcome = plan.checked_child(k, &mut cache).ok().and_then(|c| {
                        run_spec(&c.spec, &limits, &mut crate::sim::run::NoObserver).ok().map(|o| (c, o))
                    });
                    let mut cs = counts.lock().unwrap_or_else(|p| p.into_inner());
                    match outcome {
                        Some((c, o)) => {
                            cs.succeeded += 1;
                            results.lock().unwrap_or_else(|p| p.into_inner()).push(RunMetrics {
                                cell: c.key.cell,
                                variant: c.key.variant,
                                replicate: c.key.replicate,
                                metrics: o.metrics,
                            });
                        }
                        None => cs.failed += 1,
                    }
                    drop(cs);
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    if tty && (n == total || n.is_multiple_of(10)) {
                        eprint!("\r{n} / {total} runs ({:.1} %) ", 100.0 * n as f64 / total as f64);
                    }
                }
            });
        }
    });
    if tty {
        eprint!("\r\x1b[2K");
    }
    let runs = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let variants = plan.variant_names();
    let (metrics, settled, comparisons) =
        summary::aggregate(&variants, plan.cells.len() as u64, plan.spec.replicates.count, spec::DOF, &runs);
    let axes: Vec<String> = plan.spec.axes.iter().map(|a| a.pointer.clone()).collect();
    let out = StudySummary {
        study_id: uuid::Uuid::nil(),
        complete: true,
        total,
        counts: counts.into_inner().unwrap_or_else(|p| p.into_inner()),
        cells: plan
            .cells
            .iter()
            .enumerate()
            .map(|(i, v)| CellInfo { index: i as u64, axes: axes.iter().cloned().zip(v.iter().cloned()).collect() })
            .collect(),
        variants,
        metrics,
        settled,
        comparisons,
    };
    let stdout = std::io::stdout();
    let mut lock = stdout.lock();
    match serde_json::to_writer_pretty(&mut lock, &out).map_err(anyhow::Error::from).and_then(|()| {
        writeln!(lock)?;
        Ok(())
    }) {
        Err(e) if is_broken_pipe(&e) => Ok(0),
        Err(e) => Err(e),
        Ok(()) => Ok(0),
    }
}
