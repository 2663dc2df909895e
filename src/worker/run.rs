//! One claimed run on a blocking thread: parse the stored spec, simulate with an observer that stops on the
//! claim's stop flag or the end of the shutdown grace and writes throttled progress, encode the result.
//!
//! The same steps as the in-process jobs' `run_blocking` (src/jobs/mod.rs), over a claim instead of a job entry.

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio_util::sync::CancellationToken;

use crate::runner::{self, RunError};
use crate::sim::{Flow, Observer, SimError};
use crate::spec::{self, Limits};
use crate::store::backend::Claim;
use crate::store::codec::{self, EncodedTrajectory};
use crate::store::pg::PgStore;

/// How a run ended.
pub(crate) enum Done {
    Succeeded {
        metrics_json: String,
        trajectory: Option<EncodedTrajectory>,
        buckets: Option<Vec<u8>>,
    },
    Failed {
        message: String,
        sim_time: Option<f64>,
    },
    /// Stopped because the claim was lost (cancelled, rescued, re-claimed).
    Stopped {
        sim_time: f64,
    },
    /// Stopped by the end of the shutdown grace: goes back to the queue.
    Interrupted,
}

/// The observer of a worker's run.
pub(crate) struct RunObserver {
    pub claim: Claim,
    pub store: PgStore,
    /// Set when the claim is lost (a cancel, a rescue): the run stops at its next callback (≤ 10 ms).
    pub stop: Arc<AtomicBool>,
    /// Cancelled when the shutdown grace is over.
    pub abort: CancellationToken,
    pub interrupted: bool,
    pub runtime: tokio::runtime::Handle,
    pub last_db: Instant,
    pub db_every: Duration,
    pub db_write_in_flight: Arc<AtomicBool>,
    /// Counts the progress writes (database round trips).
    pub writes: Arc<std::sync::atomic::AtomicU64>,
}

impl Observer for RunObserver {
    fn progress(&mut self, fraction: f64, _sim_time: f64) -> Flow {
        if self.stop.load(Ordering::Acquire) {
            return Flow::Stop;
        }
        if self.abort.is_cancelled() {
            self.interrupted = true;
            return Flow::Stop;
        }
        let now = Instant::now();
        // At most one progress write in flight per run, and at most one per interval (as the in-process jobs).
        if now.duration_since(self.last_db) >= self.db_every && !self.db_write_in_flight.swap(true, Ordering::AcqRel) {
            self.last_db = now;
            let (store, claim, flag) = (self.store.clone(), self.claim.clone(), Arc::clone(&self.db_write_in_flight));
            let stop = Arc::clone(&self.stop);
            self.writes.fetch_add(1, Ordering::Relaxed);
            self.runtime.spawn(async move {
                match store.set_progress(&claim, fraction).await {
                    // The row is no longer ours: stop now rather than at the next lease check.
                    Ok(false) => stop.store(true, Ordering::Release),
                    Ok(true) => {}
                    Err(e) => tracing::debug!(experiment_id = %claim.id, error = %e, "progress write failed"),
                }
                flag.store(false, Ordering::Release);
            });
        }
        Flow::Continue
    }
}

/// Runs `spec_text` and encodes its result. Never panics. A study child (`child = Some(keep_trajectory)`) runs at
/// full output resolution for its bucket summary, and a kept trajectory is then thinned to the spec's
/// `output.every`, as the in-process jobs do.
pub(crate) fn run_blocking(
    spec_text: &str,
    limits: &Limits,
    models: &dyn crate::models::ModelSource,
    mut observer: RunObserver,
    child: Option<bool>,
) -> Done {
    let mut spec = match spec::parse_json(spec_text) {
        Ok(spec) => spec,
        Err(e) => return Done::Failed { message: format!("the stored spec no longer parses: {e}"), sim_time: None },
    };
    let every = spec.output.every.max(1);
    let steps = (spec.solver.duration / spec.solver.dt).round().max(1.0) as u64;
    let thin = child.is_some() && every > 1 && steps < limits.max_output_points;
    if thin {
        spec.output.every = 1;
    }
    let run = std::panic::catch_unwind(AssertUnwindSafe(|| {
        // The registry of the shared database (uploaded models, cached per process), then the built-ins.
        runner::run_spec_with(&spec, limits, models, &mut observer)
    }));
    match run {
        Ok(Ok(mut outcome)) => {
            let buckets = child.map(|_| crate::study::buckets::Buckets::from_columns(&outcome.columns).encode());
            if thin {
                for (_, col) in &mut outcome.columns {
                    let thinned = col.iter().step_by(every as usize).copied().collect();
                    crate::sim::run::recycle_columns([std::mem::replace(col, thinned)]);
                }
            }
            let metrics_json = match serde_json::to_string(&outcome.metrics) {
                Ok(m) => m,
                Err(e) => return Done::Failed { message: format!("internal error: metrics: {e}"), sim_time: None },
            };
            let keep = child.unwrap_or(true);
            let encoded = keep.then(|| codec::encode_chunks(&outcome.columns, codec::CHUNK_ROWS));
            crate::sim::run::recycle_columns(outcome.columns.into_iter().map(|(_, c)| c));
            match encoded {
                None => Done::Succeeded { metrics_json, trajectory: None, buckets },
                Some(Ok(trajectory)) => Done::Succeeded { metrics_json, trajectory: Some(trajectory), buckets },
                Some(Err(e)) => Done::Failed { message: format!("internal error: encoding: {e}"), sim_time: None },
            }
        }
        Ok(Err(RunError::Sim(SimError::Cancelled { time }))) => {
            if observer.interrupted {
                Done::Interrupted
            } else {
                Done::Stopped { sim_time: time }
            }
        }
        Ok(Err(RunError::Sim(e))) => Done::Failed { message: e.to_string(), sim_time: Some(e.time()) },
        Ok(Err(e @ RunError::Invalid(_))) => Done::Failed { message: e.to_string(), sim_time: None },
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            tracing::error!(panic = %what, "simulation panicked");
            Done::Failed { message: "internal error: the simulation panicked".into(), sim_time: None }
        }
    }
}
