//! Live state of experiments that are queued or running, in memory: progress for SSE and GET, and the cancel
//! flag that the running simulation polls.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::sync::watch;
use uuid::Uuid;

use crate::store::Status;

/// What a watcher sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Live {
    pub status: Status,
    /// Fraction of the steps done, in [0, 1].
    pub progress: f64,
    /// Simulated time reached, in s.
    pub sim_time: f64,
}

/// One experiment's live state.
#[derive(Debug)]
pub struct Entry {
    cancel: AtomicBool,
    tx: watch::Sender<Live>,
}

impl Entry {
    /// Asks the running simulation to stop.
    pub fn request_cancel(&self) {
        self.cancel.store(true, Ordering::Release);
    }

    pub fn cancel_requested(&self) -> bool {
        self.cancel.load(Ordering::Acquire)
    }

    /// Publishes a new state to every watcher.
    pub fn publish(&self, live: Live) {
        self.tx.send_replace(live);
    }

    pub fn current(&self) -> Live {
        *self.tx.borrow()
    }
}

/// Entries by experiment id, from acceptance to the final status.
#[derive(Debug, Default)]
pub struct Registry {
    entries: Mutex<HashMap<Uuid, Arc<Entry>>>,
}

impl Registry {
    fn lock(&self) -> MutexGuard<'_, HashMap<Uuid, Arc<Entry>>> {
        self.entries.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// The entry of `id`, created `queued` if absent.
    pub fn entry(&self, id: Uuid) -> Arc<Entry> {
        Arc::clone(self.lock().entry(id).or_insert_with(|| {
            let (tx, _) = watch::channel(Live { status: Status::Queued, progress: 0.0, sim_time: 0.0 });
            Arc::new(Entry { cancel: AtomicBool::new(false), tx })
        }))
    }

    pub fn get(&self, id: Uuid) -> Option<Arc<Entry>> {
        self.lock().get(&id).cloned()
    }

    /// Watches `id`, if it is queued or running.
    pub fn subscribe(&self, id: Uuid) -> Option<watch::Receiver<Live>> {
        self.lock().get(&id).map(|e| e.tx.subscribe())
    }

    /// Publishes the final status of `id` and forgets it.
    pub fn finish(&self, id: Uuid, status: Status) {
        if let Some(entry) = self.lock().remove(&id) {
            let cur = entry.current();
            entry.publish(Live { status, ..cur });
        }
    }

    /// Forgets `id` without a final status (it went back to the database queue at shutdown).
    pub fn forget(&self, id: Uuid) {
        self.lock().remove(&id);
    }
}
