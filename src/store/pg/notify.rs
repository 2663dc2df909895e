//! Wake-ups across processes by PostgreSQL's `LISTEN`/`NOTIFY`: `foftsim_queued` (empty payload) when runs were
//! queued, sent in the inserting transaction so that it is delivered at its commit; `foftsim_cancel` (payload:
//! the experiment's id) when one was cancelled. Notifications are only hints: one sent while a listener was
//! disconnected is lost, so a listener reports every reconnection ([`Wake::Reconnected`]) and its user then polls
//! the table, as it also does every so often (the polling fallback).

use sqlx_postgres::PgListener;
use uuid::Uuid;

use super::PgStore;
use crate::store::StoreError;

/// The channel of "runs were queued".
pub const QUEUED: &str = "foftsim_queued";
/// The channel of "this experiment was cancelled" (payload: its id).
pub const CANCEL: &str = "foftsim_cancel";

/// What a [`Listener`] heard.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Runs were queued: claim.
    Queued,
    /// This experiment was cancelled: stop its run if it is here.
    Cancel(Uuid),
    /// The listening connection was (re)established: notifications may have been missed, poll the table.
    Reconnected,
}

/// A connection listening on [`QUEUED`] and [`CANCEL`]; reconnects on the next [`Listener::recv`] after a loss.
#[derive(Debug)]
pub struct Listener {
    store: PgStore,
    inner: Option<PgListener>,
}

impl PgStore {
    /// A listener on [`QUEUED`] and [`CANCEL`]. It connects on its first [`Listener::recv`] (which then answers
    /// [`Wake::Reconnected`]), so that a database down at start-up is retried like any other outage.
    pub fn listener(&self) -> Listener {
        Listener { store: self.clone(), inner: None }
    }

    /// Sends `foftsim_queued` (outside any transaction: delivered at once). Inserting code sends it in its own
    /// transaction instead (`SELECT pg_notify('foftsim_queued', '')`), delivered at its commit.
    pub async fn notify_queued(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT pg_notify($1, '')").bind(QUEUED).execute(&self.pool).await?;
        Ok(())
    }

    /// Sends `foftsim_cancel` with `id`.
    pub async fn notify_cancel(&self, id: Uuid) -> Result<(), StoreError> {
        sqlx::query("SELECT pg_notify($1, $2)").bind(CANCEL).bind(id.to_string()).execute(&self.pool).await?;
        Ok(())
    }
}

impl Listener {
    /// The next wake-up. `Err` when the database cannot be reached: call again after a pause (it reconnects).
    pub async fn recv(&mut self) -> Result<Wake, StoreError> {
        let Some(listener) = self.inner.as_mut() else {
            let mut listener = PgListener::connect_with(&self.store.pool).await?;
            // A closing pool ends the wait with an error rather than waiting for this connection.
            listener.eager_reconnect(false);
            listener.listen_all([QUEUED, CANCEL]).await?;
            self.inner = Some(listener);
            return Ok(Wake::Reconnected);
        };
        loop {
            match listener.try_recv().await {
                Ok(Some(n)) if n.channel() == CANCEL => match n.payload().parse() {
                    Ok(id) => return Ok(Wake::Cancel(id)),
                    Err(_) => tracing::warn!(payload = n.payload(), "a cancel notification without an id; ignored"),
                },
                Ok(Some(_)) => return Ok(Wake::Queued),
                // Lost: the next call reconnects (and says so).
                Ok(None) => {
                    self.inner = None;
                    let lost =
                        std::io::Error::new(std::io::ErrorKind::ConnectionAborted, "the listening connection was lost");
                    return Err(StoreError::Db(sqlx::Error::Io(lost)));
                }
                Err(e) => {
                    self.inner = None;
                    return Err(e.into());
                }
            }
        }
    }
}
