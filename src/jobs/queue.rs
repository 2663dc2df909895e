//! The bounded in-memory queue of experiment ids waiting for a worker.
//!
//! The database is the source of truth (status `queued`); this queue only orders the work. Capacity is checked
//! when a submission reserves a place ([`Queue::try_reserve`]), before anything is written, so a full queue
//! answers 503 and never drops what it already accepted. Recovery on start-up pushes past the capacity: those
//! experiments were accepted before.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::sync::Notify;
use uuid::Uuid;

#[derive(Debug, Default)]
struct State {
    items: VecDeque<Uuid>,
    /// Places promised to submissions that are still writing to the database.
    reserved: usize,
}

/// A FIFO of experiment ids with a capacity.
#[derive(Debug)]
pub struct Queue {
    state: Mutex<State>,
    notify: Notify,
    capacity: usize,
}

/// A reserved place in the queue. Dropping it without [`Permit::push`] gives the place back.
#[derive(Debug)]
pub struct Permit {
    queue: Arc<Queue>,
    used: bool,
}

impl Queue {
    pub fn new(capacity: usize) -> Arc<Self> {
        Arc::new(Self { state: Mutex::default(), notify: Notify::new(), capacity })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding this lock cannot leave the state inconsistent (every change is one call).
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Reserves a place, or `None` when the queue is full.
    pub fn try_reserve(self: &Arc<Self>) -> Option<Permit> {
        let mut st = self.lock();
        if st.items.len() + st.reserved >= self.capacity {
            return None;
        }
        st.reserved += 1;
        Some(Permit { queue: Arc::clone(self), used: false })
    }

    /// Pushes without checking the capacity (recovery of already accepted work).
    pub fn push_unchecked(&self, id: Uuid) {
        self.lock().items.push_back(id);
        self.notify.notify_one();
    }

    /// Takes the oldest id, if any.
    pub fn pop(&self) -> Option<Uuid> {
        self.lock().items.pop_front()
    }

    /// Waits for an id.
    pub async fn pop_wait(&self) -> Uuid {
        loop {
            let notified = self.notify.notified();
            if let Some(id) = self.pop() {
                // Pass the wake-up on in case more items are waiting and other workers sleep.
                if !self.lock().items.is_empty() {
                    self.notify.notify_one();
                }
                return id;
            }
            notified.await;
        }
    }

    /// Removes an id (a queued experiment was cancelled). `true` if it was there.
    pub fn remove(&self, id: Uuid) -> bool {
        let mut st = self.lock();
        let before = st.items.len();
        st.items.retain(|x| *x != id);
        st.items.len() != before
    }

    /// Number of ids waiting.
    pub fn len(&self) -> usize {
        self.lock().items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

impl Permit {
    /// Uses the reserved place for `id`.
    pub fn push(mut self, id: Uuid) {
        self.used = true;
        let mut st = self.queue.lock();
        st.reserved -= 1;
        st.items.push_back(id);
        drop(st);
        self.queue.notify.notify_one();
    }
}

impl Drop for Permit {
    fn drop(&mut self) {
        if !self.used {
            self.queue.lock().reserved -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capacity_counts_reservations_and_items() {
        let q = Queue::new(2);
        let a = q.try_reserve().expect("room");
        let b = q.try_reserve().expect("room");
        assert!(q.try_reserve().is_none(), "two reserved of two");
        drop(b);
        let b = q.try_reserve().expect("a dropped permit gives its place back");
        a.push(Uuid::from_u128(1));
        b.push(Uuid::from_u128(2));
        assert!(q.try_reserve().is_none());
        assert_eq!(q.pop(), Some(Uuid::from_u128(1)), "first in, first out");
        assert!(q.try_reserve().is_some());
    }

    #[test]
    fn recovery_may_exceed_capacity_and_remove_works() {
        let q = Queue::new(1);
        for i in 0..3 {
            q.push_unchecked(Uuid::from_u128(i));
        }
        assert_eq!(q.len(), 3);
        assert!(q.try_reserve().is_none());
        assert!(q.remove(Uuid::from_u128(1)));
        assert!(!q.remove(Uuid::from_u128(1)));
        assert_eq!(q.pop(), Some(Uuid::from_u128(0)));
        assert_eq!(q.pop(), Some(Uuid::from_u128(2)));
        assert_eq!(q.pop(), None);
    }
}
