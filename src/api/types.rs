//! Wire types of the experiments API (Serialize + ToSchema). The spec and result shapes come from
//! [`crate::spec`] and [`crate::result`]; these wrap them with status, timestamps and links.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use utoipa::{IntoParams, ToSchema};
use uuid::Uuid;

use crate::api::error::ApiError;
use crate::store::{ExperimentRow, Status, StoreError};

/// The page size of a list, `limit`: absent means `default`, allowed 1 to `max`. Each list's query type publishes
/// both in its schema from the same constant (`#[param(maximum = …, default = …)]`) that its handler checks with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PageSize {
    pub default: u32,
    pub max: u32,
}

impl PageSize {
    /// The page size of `limit`, or a 400 problem that names `limit` and its range.
    pub fn resolve(self, limit: Option<u32>) -> Result<u32, ApiError> {
        let limit = limit.unwrap_or(self.default);
        if (1..=self.max).contains(&limit) {
            Ok(limit)
        } else {
            Err(ApiError::bad_request("invalid-query", format!("limit must be in [1, {}]; got {limit}", self.max)))
        }
    }
}

/// Ends a page read with one row more than `limit`: when that extra row came, drops it and answers the cursor of the
/// page's last item (the lists continue after it), else `None`, the last page.
pub fn close_page<T>(items: &mut Vec<T>, limit: u32, cursor_of: impl Fn(&T) -> String) -> Option<String> {
    let limit = limit as usize;
    if items.len() > limit {
        items.truncate(limit);
        items.last().map(cursor_of)
    } else {
        None
    }
}

/// Page size of `GET /experiments`, `GET /models` and `GET /studies`.
pub const LIST_PAGE: PageSize = PageSize { default: 20, max: 100 };
/// Page size of `GET /studies/{id}/runs`.
pub const RUNS_PAGE: PageSize = PageSize { default: 100, max: 100_000 };

// For utoipa's `default = …`, which calls a function (it takes no constant there, nor one in `maximum`, where the
// attributes carry literals that tests/integration/defaults.rs checks against these constants).
pub(crate) fn list_page_default() -> u32 {
    LIST_PAGE.default
}
pub(crate) fn runs_page_default() -> u32 {
    RUNS_PAGE.default
}

/// An experiment: its spec, where it is in its life, and its result once finished.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Experiment {
    /// Identifier (UUIDv7: ids sort by creation time).
    pub id: Uuid,
    /// The spec's `name`, if it has one.
    #[schema(required = true)]
    pub name: Option<String>,
    pub status: Status,
    /// Fraction of the time steps done, in [0, 1]; 1 once succeeded.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub progress: f64,
    /// The normalised spec: the submitted spec with every default filled in.
    #[schema(value_type = crate::spec::ExperimentSpec)]
    pub spec: Box<RawValue>,
    /// The metrics, once `succeeded`; otherwise null.
    #[schema(value_type = Option<crate::result::Metrics>, required = true)]
    pub metrics: Option<Box<RawValue>>,
    /// Why it has no result, once `failed` or `cancelled`; otherwise null.
    #[schema(required = true)]
    pub error: Option<ExperimentError>,
    /// When it was accepted (RFC 3339, UTC).
    pub created_at: DateTime<Utc>,
    /// When a worker started it; null while queued.
    #[schema(required = true)]
    pub started_at: Option<DateTime<Utc>>,
    /// When it reached its final status; null before.
    #[schema(required = true)]
    pub finished_at: Option<DateTime<Utc>>,
    pub links: Links,
}

/// Why an experiment has no result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExperimentError {
    /// What happened, e.g. `q became non-finite at t = 3.2 s`, `cancelled by request`, or `interrupted: …`.
    pub message: String,
    /// The simulated time in s at which the run stopped, when known.
    #[schema(required = true)]
    pub sim_time: Option<f64>,
}

/// Related resources, as paths relative to the service root.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Links {
    /// This experiment: `GET`, `DELETE`.
    #[serde(rename = "self")]
    pub self_: String,
    /// Its trajectory: `GET` (JSON or CSV, optionally decimated).
    pub trajectory: String,
    /// Its Server-Sent Events stream: `GET`.
    pub events: String,
    /// Cancels it: `POST`.
    pub cancel: String,
}

impl Links {
    pub fn for_id(id: Uuid) -> Self {
        Self {
            self_: format!("/experiments/{id}"),
            trajectory: format!("/experiments/{id}/trajectory"),
            events: format!("/experiments/{id}/events"),
            cancel: format!("/experiments/{id}/cancel"),
        }
    }
}

impl TryFrom<ExperimentRow> for Experiment {
    type Error = StoreError;

    fn try_from(row: ExperimentRow) -> Result<Self, Self::Error> {
        let raw = |s: String| RawValue::from_string(s).map_err(|e| StoreError::Corrupt(e.to_string()));
        let error = match row.status {
            Status::Failed | Status::Cancelled => Some(ExperimentError {
                message: row.error_message.unwrap_or_else(|| row.status.to_string()),
                sim_time: row.error_sim_time,
            }),
            _ => None,
        };
        Ok(Self {
            id: row.id,
            name: row.name,
            status: row.status,
            progress: row.progress.clamp(0.0, 1.0),
            spec: raw(row.spec)?,
            metrics: row.metrics.map(raw).transpose()?,
            error,
            created_at: row.created_at,
            started_at: row.started_at,
            finished_at: row.finished_at,
            links: Links::for_id(row.id),
        })
    }
}

/// A page of experiments, newest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ExperimentList {
    pub items: Vec<Experiment>,
    /// Pass as `cursor` to get the next page; null on the last page.
    #[schema(required = true)]
    pub next_cursor: Option<String>,
}

/// Data of an SSE `progress` event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ProgressEvent {
    pub id: Uuid,
    pub status: Status,
    /// Fraction of the time steps done, in [0, 1].
    pub progress: f64,
}

// The names are those of the spec's `controller.type`, as stored in the `controller` column.
/// Controller types, for filtering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, strum::IntoStaticStr)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum ControllerType {
    Foftntsm,
    Ftsmc,
}

/// Query of `GET /experiments`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Only experiments with this status.
    pub status: Option<Status>,
    /// Only experiments with this controller type.
    pub controller: Option<ControllerType>,
    /// Only the children of this study.
    pub study: Option<Uuid>,
    /// Page size.
    #[param(minimum = 1, maximum = 100, default = list_page_default)]
    pub limit: Option<u32>,
    /// The `next_cursor` of the previous page.
    pub cursor: Option<Uuid>,
}

/// Output format of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryFormat {
    /// The `Trajectory` object: `t` and per-joint arrays.
    #[default]
    Json,
    /// CSV with the header row `t,q1,q2,dq1,dq2,q_d1,q_d2,q_err1,q_err2,tau1,tau2,s1,s2,d1,d2`.
    Csv,
}

/// Query of `GET /experiments/{id}/trajectory`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrajectoryQuery {
    /// At most this many rows (≥ 2). The rows are split into `max_points / 2` buckets of consecutive samples and
    /// each bucket keeps, for every column, its minimum and its maximum in time order, so peaks and chattering
    /// stay visible. Default: every row (full resolution), as with any value not less than the number of rows.
    #[param(minimum = 2, maximum = 10_000_000)]
    pub max_points: Option<u32>,
    /// `json` (default) or `csv`.
    pub format: Option<TrajectoryFormat>,
}

/// Body of `/healthz` and `/readyz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Health {
    /// `ok`.
    pub status: String,
    /// Experiments waiting for a worker.
    pub queued: usize,
    /// Capacity of the queue.
    pub queue_capacity: usize,
}

/// Largest `max_points` accepted.
pub const MAX_POINTS_LIMIT: u32 = 10_000_000;

/// Headers of `POST /experiments`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Header)]
pub struct SubmitHeaders {
    /// Optional key that makes retries safe: a repeated submission with the same key and the same spec returns
    /// the first experiment (status 200) instead of creating another. 1 to 255 visible ASCII characters.
    #[serde(rename = "Idempotency-Key")]
    #[param(nullable = false, min_length = 1, max_length = 255, pattern = "^[!-~]{1,255}$")]
    pub idempotency_key: Option<String>,
}

/// Names of the events of `GET /experiments/{id}/events`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventName {
    /// Sent while queued or running; `data` is a `ProgressEvent`.
    Progress,
    /// Sent once at the end; `data` is the final `Experiment`.
    Status,
}

/// One Server-Sent Event as it appears on the stream (`event:` and `data:` lines).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = ServerSentEvent)]
pub struct ServerSentEventDoc {
    pub event: EventName,
    /// One line of JSON: a `ProgressEvent` for `progress`, an `Experiment` for `status`.
    #[schema(content_media_type = "application/json")]
    pub data: String,
}
