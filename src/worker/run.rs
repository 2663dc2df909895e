//! The observer of one claimed run: it stops the run on the claim's stop flag or at the end of the shutdown grace
//! and writes throttled progress under the claim. The run itself is the in-process jobs' `run_blocking`
//! (src/jobs/mod.rs), given this observer: its `Done::Stopped` is a lost claim here.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio_util::sync::CancellationToken;

use crate::sim::{Flow, Observer};
use crate::store::backend::Claim;
use crate::store::pg::PgStore;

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

impl crate::jobs::RunObserver for RunObserver {
    fn interrupted(&self) -> bool {
        self.interrupted
    }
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
