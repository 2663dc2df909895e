//! `GET /experiments/{id}/events`: Server-Sent Events of one experiment.
//!
//! `event: progress` with data `{id, status, progress}` while it is queued or running (at most every 50 ms, only
//! when something changed), then one `event: status` whose data is the final `Experiment`, then the stream ends.
//! An experiment already finished gets its `status` event at once. If the service shuts down first, the stream
//! ends without a `status` event; the client reconnects later.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::AppState;
use super::error::{ApiError, ExperimentNotFound, InvalidId};
use super::experiments::load;
use super::extract::ApiPath;
use super::types::{Experiment, ProgressEvent, ServerSentEventDoc};
use crate::jobs::Live;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(experiment_events))
}

/// How often the stream re-reads the database when it has no live channel (or hears nothing).
const POLL: Duration = Duration::from_millis(500);

/// How often it re-reads the row on PostgreSQL, where the run's progress is written by a worker in another process
/// (there is no live channel): a change is seen within this.
pub const POLL_SHARED: Duration = Duration::from_millis(100);

type EventStream = Sse<axum::response::sse::KeepAliveStream<ReceiverStream<Result<Event, Infallible>>>>;

/// Follow an experiment with Server-Sent Events.
///
/// While it is queued or running: `event: progress`, data `{"id", "status", "progress"}`. Then one
/// `event: status` whose data is the final `Experiment` (status `succeeded`, `failed` or `cancelled`), and the
/// stream ends. For an experiment that has already finished, the `status` event comes at once.
#[utoipa::path(
    get,
    path = "/experiments/{id}/events",
    tag = "experiments",
    operation_id = "experiment_events",
    params(("id" = Uuid, Path, description = "Experiment id.")),
    responses(
        (status = 200, description = "An event stream: `progress` events (data: ProgressEvent), then one `status` \
            event (data: Experiment). The schema describes one event.", content_type = "text/event-stream",
            body = ServerSentEventDoc),
        (status = 400, response = InvalidId),
        (status = 404, response = ExperimentNotFound),
    ),
)]
async fn experiment_events(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<EventStream, ApiError> {
    // Subscribe before reading, so that no change between the read and the subscription is missed.
    let live = st.jobs.subscribe(id);
    let first = load(&st, id).await?;
    let (tx, rx) = mpsc::channel(8);
    tokio::spawn(pump(st, id, first, live, tx));
    Ok(Sse::new(ReceiverStream::new(rx)).keep_alive(KeepAlive::default()))
}

fn progress_event(p: &ProgressEvent) -> Event {
    Event::default().event("progress").json_data(p).unwrap_or_else(|_| Event::default().event("progress"))
}

fn status_event(exp: &Experiment) -> Event {
    Event::default().event("status").json_data(exp).unwrap_or_else(|_| Event::default().event("status"))
}

enum Wake {
    Stop,
    Changed(bool),
    Tick,
}

async fn pump(
    st: AppState,
    id: Uuid,
    first: Experiment,
    mut live: Option<watch::Receiver<Live>>,
    tx: mpsc::Sender<Result<Event, Infallible>>,
) {
    if first.status.is_final() {
        let _ = tx.send(Ok(status_event(&first))).await;
        return;
    }
    let stopping = st.jobs.stopping();
    let poll = if st.jobs.queues_in_memory() { POLL } else { POLL_SHARED };
    let mut last = ProgressEvent { id, status: first.status, progress: first.progress };
    if tx.send(Ok(progress_event(&last))).await.is_err() {
        return;
    }
    loop {
        let wake = {
            let changed = async {
                match live.as_mut() {
                    Some(rx) => rx.changed().await.is_ok(),
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                () = stopping.cancelled() => Wake::Stop,
                () = tx.closed() => Wake::Stop,
                ok = changed => Wake::Changed(ok),
                () = tokio::time::sleep(poll) => Wake::Tick,
            }
        };
        match wake {
            Wake::Stop => return,
            // The live channel closed: the experiment left memory (finished, or back in the queue at shutdown).
            Wake::Changed(false) => live = None,
            Wake::Changed(true) | Wake::Tick => {}
        }
        let current = live.as_mut().map(|rx| *rx.borrow_and_update());
        let final_now = match current {
            Some(l) if !l.status.is_final() => {
                let next = ProgressEvent { id, status: l.status, progress: l.progress };
                if next != last {
                    last = next;
                    if tx.send(Ok(progress_event(&last))).await.is_err() {
                        return;
                    }
                }
                continue;
            }
            // Final per the live channel, or no live channel: the database decides.
            _ => match load(&st, id).await {
                Ok(exp) => exp,
                // Deleted meanwhile, or the database failed: end the stream.
                Err(_) => return,
            },
        };
        if final_now.status.is_final() {
            let _ = tx.send(Ok(status_event(&final_now))).await;
            return;
        }
        if live.is_none() {
            // The experiment is known to the database but not (yet) live here: resubscribe, report changes.
            live = st.jobs.subscribe(id);
            let next = ProgressEvent { id, status: final_now.status, progress: final_now.progress };
            if next != last {
                last = next;
                if tx.send(Ok(progress_event(&last))).await.is_err() {
                    return;
                }
            }
        }
    }
}
