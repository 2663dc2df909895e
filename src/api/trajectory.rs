//! `GET /experiments/{id}/trajectory`: the stored trajectory as JSON or CSV, optionally min/max-decimated.
//!
//! Full-resolution bodies are streamed: a blocking thread reads the stored blocks of rows (see
//! [`crate::store::codec`]) one at a time, formats them and hands the body out in pieces of about 64 KiB through a
//! small channel, so a read holds a few MB whatever the length of the result (a million rows: a 296 MB JSON body).
//! The bytes are those `serde_json` and [`result::write_csv`] produce for the whole trajectory (tested). At most
//! `--max-full-reads` full-resolution reads run at once; one more waits up to [`FULL_READ_WAIT`] for a turn, then
//! gets `503` with `Retry-After`. A decimated read reads one column at a time and answers at once.
//!
//! The status, the trajectory's shape and every block are read in one read transaction (WAL snapshot), so a
//! `DELETE` racing the read is either a `404` or not seen: a body, once begun, is always whole.

use std::io::Write as _;
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use tokio::sync::mpsc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::error::{ApiError, ExperimentNotFound, Problem};
use super::experiments::not_found;
use super::extract::{ApiPath, ApiQuery};
use super::types::{MAX_POINTS_LIMIT, TrajectoryFormat, TrajectoryQuery};
use super::{AppState, decimate};
use crate::result::{self, Trajectory};
use crate::store::StoreError;
use crate::store::trajectories::{Columns, ResultRead, ResultReader, StoredTrajectory};

/// How long a full-resolution read waits for a turn before it is refused with `503`.
pub const FULL_READ_WAIT: Duration = Duration::from_secs(10);

/// Size of the pieces a streamed body is sent in.
const PIECE: usize = 64 * 1024;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(get_trajectory))
}

/// Get the trajectory of a succeeded experiment.
///
/// JSON (default): the `Trajectory` object, with `t` and per-joint arrays. CSV: a header row
/// `t,q1,q2,dq1,dq2,q_d1,q_d2,q_err1,q_err2,tau1,tau2,s1,s2,d1,d2` and one row per sample. Without `max_points`,
/// every stored sample, streamed; with it, at most `max_points` rows that keep each bucket's minimum and maximum of
/// every column (so peaks and chattering stay visible on a chart). Full-resolution reads are limited in number
/// (`--max-full-reads`): past the limit a read waits up to 10 s for a turn, then gets 503 with `Retry-After`.
#[utoipa::path(
    get,
    path = "/experiments/{id}/trajectory",
    tag = "experiments",
    operation_id = "get_trajectory",
    params(("id" = Uuid, Path, description = "Experiment id."), TrajectoryQuery),
    responses(
        (status = 200, description = "The trajectory.", content(
            (Trajectory = "application/json"),
            (String = "text/csv"),
        )),
        (status = 400, description = "The id is not a UUID or a query parameter is invalid.", body = Problem,
            content_type = "application/problem+json"),
        (status = 404, response = ExperimentNotFound),
        (status = 409, description = "The experiment has not succeeded (yet), so it has no trajectory.",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Too many full-resolution reads at once (try again after `Retry-After`), or \
            the database cannot serve now.", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds to wait before trying again."))),
    ),
)]
async fn get_trajectory(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiQuery(q): ApiQuery<TrajectoryQuery>,
) -> Result<Response, ApiError> {
    if let Some(m) = q.max_points
        && !(2..=MAX_POINTS_LIMIT).contains(&m)
    {
        return Err(ApiError::bad_request(
            "invalid-query",
            format!("max_points must be in [2, {MAX_POINTS_LIMIT}]; got {m}"),
        ));
    }
    // The status and the trajectory come from one snapshot: a DELETE racing this read makes it a 404.
    let stored = match st.store.get_result(id).await? {
        ResultRead::NotFound => return Err(not_found(id)),
        ResultRead::NoResult(status) => {
            return Err(ApiError::conflict(
                "no-trajectory",
                format!("experiment {id} is {status}; a trajectory exists once it has succeeded"),
            ));
        }
        ResultRead::NotKept => {
            return Err(ApiError::conflict(
                "trajectory-not-kept",
                format!("experiment {id} is a study child that keeps no trajectory (keep_trajectories)"),
            ));
        }
        ResultRead::Found(stored, reader) => (stored, reader),
    };
    let (stored, reader) = stored;
    let format = q.format.unwrap_or_default();
    let decimate_to = q.max_points.map(|m| m as usize).filter(|&m| stored.row_count > m);
    let content_type = match format {
        TrajectoryFormat::Json => "application/json",
        TrajectoryFormat::Csv => "text/csv; charset=utf-8",
    };
    let body = match decimate_to {
        Some(m) => {
            // Small output: built whole, off the async threads (reading and decimating a column is CPU work).
            let rt = tokio::runtime::Handle::current();
            let bytes = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
                let mut src = Source::open(reader, stored)?;
                let mut columns = Vec::with_capacity(src.names.len());
                for k in 0..src.names.len() {
                    let col = src.column(&rt, k)?;
                    let name = src.names[k].clone();
                    columns.extend(decimate::min_max(&[(name, col)], m));
                }
                let mut out = vec![];
                match format {
                    TrajectoryFormat::Json => serde_json::to_writer(&mut out, &Trajectory::from_columns(&columns))
                        .map_err(|e| ApiError::Internal(e.into()))?,
                    TrajectoryFormat::Csv => {
                        result::write_csv(&columns, &mut out).map_err(|e| ApiError::Internal(e.into()))?;
                    }
                }
                Ok(out)
            })
            .await
            .map_err(|e| ApiError::Internal(e.into()))??;
            Body::from(bytes)
        }
        None => {
            let Ok(Ok(permit)) =
                tokio::time::timeout(FULL_READ_WAIT, std::sync::Arc::clone(st.store.full_reads()).acquire_owned())
                    .await
            else {
                let mut res = ApiError::Unavailable(
                    "too many full-resolution trajectory reads at once; try again, or ask for max_points".into(),
                )
                .into_response();
                res.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(1u64));
                return Ok(res);
            };
            let (tx, rx) = mpsc::channel::<Result<Bytes, std::io::Error>>(4);
            let rt = tokio::runtime::Handle::current();
            tokio::task::spawn_blocking(move || {
                let _permit = permit;
                let mut sink = Sink { tx, buf: Vec::with_capacity(PIECE + 1024) };
                let res = Source::open(reader, stored).map_err(Stop::from).and_then(|mut src| match format {
                    TrajectoryFormat::Json => stream_json(&mut src, &rt, &mut sink),
                    TrajectoryFormat::Csv => stream_csv(&mut src, &rt, &mut sink),
                });
                match res {
                    Ok(()) => sink.finish(),
                    Err(Stop::ClientGone) => {}
                    Err(Stop::Failed(e)) => {
                        tracing::warn!(experiment_id = %id, error = %e, "trajectory stream ended early");
                        let _ = sink.tx.blocking_send(Err(std::io::Error::other(e.to_string())));
                    }
                }
            });
            Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx))
        }
    };
    let mut res = (StatusCode::OK, body).into_response();
    res.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if format == TrajectoryFormat::Csv
        && let Ok(v) = HeaderValue::from_str(&format!("inline; filename=\"{id}.csv\""))
    {
        res.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(res)
}

/// Why a streamed body ended before its end.
#[derive(Debug)]
enum Stop {
    /// The client went away: nothing to do.
    ClientGone,
    Failed(ApiError),
}

impl From<ApiError> for Stop {
    fn from(e: ApiError) -> Self {
        Self::Failed(e)
    }
}

impl From<StoreError> for Stop {
    fn from(e: StoreError) -> Self {
        Self::Failed(e.into())
    }
}

/// The values of a stored trajectory, a block of rows of one column at a time.
struct Source {
    names: Vec<String>,
    rows: usize,
    block_rows: usize,
    blocks: Blocks,
}

enum Blocks {
    /// Read from `trajectory_chunks` on demand, in the transaction that read the status.
    Stored(ResultReader),
    /// A result stored as one blob (before the chunked encoding), decoded whole.
    Decoded(Columns),
}

impl Source {
    fn open(reader: ResultReader, stored: StoredTrajectory) -> Result<Self, ApiError> {
        let (names, rows) = (stored.column_names.clone(), stored.row_count);
        Ok(match stored.block_rows() {
            Some(block_rows) => Self { names, rows, block_rows, blocks: Blocks::Stored(reader) },
            None => {
                let columns = stored.decode()?;
                Self { names, rows, block_rows: rows.max(1), blocks: Blocks::Decoded(columns) }
            }
        })
    }

    fn block_count(&self) -> usize {
        self.rows.div_ceil(self.block_rows)
    }

    /// Block `b` of column `k`.
    fn block(&mut self, rt: &tokio::runtime::Handle, k: usize, b: usize) -> Result<Vec<f64>, ApiError> {
        let lo = b * self.block_rows;
        let n = self.block_rows.min(self.rows - lo);
        match &mut self.blocks {
            Blocks::Stored(reader) => rt.block_on(reader.block(k, b, n))?.ok_or_else(|| {
                ApiError::Internal(anyhow::anyhow!("block {b} of column {k} of a stored trajectory is missing"))
            }),
            Blocks::Decoded(columns) => Ok(columns[k].1[lo..lo + n].to_vec()),
        }
    }

    /// All of column `k`.
    fn column(&mut self, rt: &tokio::runtime::Handle, k: usize) -> Result<Vec<f64>, ApiError> {
        let mut col = Vec::with_capacity(self.rows);
        for b in 0..self.block_count() {
            col.extend(self.block(rt, k, b)?);
        }
        Ok(col)
    }
}

/// The body being written: pieces of about [`PIECE`] bytes go to the client through a bounded channel, so a slow
/// client slows the writer down instead of piling the body up in memory.
struct Sink {
    tx: mpsc::Sender<Result<Bytes, std::io::Error>>,
    buf: Vec<u8>,
}

impl Sink {
    fn maybe_send(&mut self) -> Result<(), Stop> {
        if self.buf.len() >= PIECE {
            self.send()?;
        }
        Ok(())
    }

    fn send(&mut self) -> Result<(), Stop> {
        let piece = Bytes::from(std::mem::replace(&mut self.buf, Vec::with_capacity(PIECE + 1024)));
        self.tx.blocking_send(Ok(piece)).map_err(|_| Stop::ClientGone)
    }

    fn finish(mut self) {
        if !self.buf.is_empty() {
            let _ = self.send();
        }
    }
}

/// The fields of the JSON `Trajectory` in serialisation order, each with its columns: `t` one column, the others
/// one per joint, as [`Trajectory::from_columns`] groups them (by name prefix and joint number).
fn json_layout(names: &[String]) -> Vec<(&'static str, bool, Vec<usize>)> {
    let t = names.iter().position(|n| n == "t").into_iter().collect();
    let mut fields = vec![("t", false, t)];
    for (key, prefix) in
        [("q", "q"), ("dq", "dq"), ("q_d", "q_d"), ("q_err", "q_err"), ("tau", "tau"), ("s", "s"), ("disturbance", "d")]
    {
        let mut joints: Vec<(usize, usize)> = names
            .iter()
            .enumerate()
            .filter_map(|(k, name)| Some((name.strip_prefix(prefix)?.parse::<usize>().ok()?, k)))
            .collect();
        joints.sort_by_key(|(joint, _)| *joint);
        fields.push((key, true, joints.into_iter().map(|(_, k)| k).collect()));
    }
    fields
}

/// Streams what `serde_json::to_vec(&Trajectory::from_columns(columns))` would produce, a column at a time.
fn stream_json(src: &mut Source, rt: &tokio::runtime::Handle, sink: &mut Sink) -> Result<(), Stop> {
    sink.buf.push(b'{');
    let layout = json_layout(&src.names);
    for (i, (key, nested, cols)) in layout.into_iter().enumerate() {
        if i > 0 {
            sink.buf.push(b',');
        }
        let _ = write!(sink.buf, "\"{key}\":");
        if nested {
            sink.buf.push(b'[');
        }
        for (j, &k) in cols.iter().enumerate() {
            if j > 0 {
                sink.buf.push(b',');
            }
            sink.buf.push(b'[');
            let mut first = true;
            for b in 0..src.block_count() {
                for v in src.block(rt, k, b)? {
                    if !first {
                        sink.buf.push(b',');
                    }
                    first = false;
                    // serde_json's own formatting of an f64 (shortest round trip; null for a non-finite value).
                    serde_json::to_writer(&mut sink.buf, &v).map_err(|e| Stop::Failed(ApiError::Internal(e.into())))?;
                }
                sink.maybe_send()?;
            }
            sink.buf.push(b']');
        }
        if !nested && cols.is_empty() {
            sink.buf.extend_from_slice(b"[]");
        }
        if nested {
            sink.buf.push(b']');
        }
    }
    sink.buf.push(b'}');
    Ok(())
}

/// Streams what [`result::write_csv`] would write, a block of rows at a time.
fn stream_csv(src: &mut Source, rt: &tokio::runtime::Handle, sink: &mut Sink) -> Result<(), Stop> {
    let _ = writeln!(sink.buf, "{}", src.names.join(","));
    for b in 0..src.block_count() {
        let block: Vec<Vec<f64>> = (0..src.names.len()).map(|k| src.block(rt, k, b)).collect::<Result<_, _>>()?;
        let n = block.first().map_or(0, Vec::len);
        for r in 0..n {
            for (k, col) in block.iter().enumerate() {
                if k > 0 {
                    sink.buf.push(b',');
                }
                let _ = write!(sink.buf, "{}", col[r]);
            }
            sink.buf.push(b'\n');
            sink.maybe_send()?;
        }
    }
    Ok(())
}
