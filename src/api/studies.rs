//! `/studies`: submit, list, follow, cancel and delete studies; their runs (JSON or CSV), summary and bands.

use std::convert::Infallible;
use std::time::Duration;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use strum::VariantArray;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::AppState;
use super::error::{ApiError, InvalidId, Problem, StudyNotFound, Unauthorized};
use super::extract::{ApiPath, ApiQuery, JsonBody};
use super::types::{LIST_PAGE, RUNS_PAGE};
use crate::jobs::studies::plan_of;
use crate::result::Metrics;
use crate::store::Status;
use crate::store::studies::{CancelStudy, DeleteStudy, StudyRow, StudyState};
use crate::study::buckets::{Buckets, Signal};
use crate::study::summary::{self, Bands, StatusCounts, StudySummary};
use crate::study::{MetricName, Plan, StudySpec};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(submit_study, list_studies))
        .routes(routes!(get_study, delete_study))
        .routes(routes!(cancel_study))
        .routes(routes!(study_runs))
        .routes(routes!(study_summary))
        .routes(routes!(study_bands))
        .routes(routes!(study_events))
}

/// Where a study is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, strum::Display)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum StudyStatus {
    /// No child has started yet.
    Queued,
    /// Children are running (or the representatives and summary are being computed).
    Running,
    /// Every child is final and at least one succeeded (failed children are counted).
    Succeeded,
    /// Every child is final and none succeeded.
    Failed,
    /// Cancelled by request.
    Cancelled,
}

/// Related resources of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StudyLinks {
    #[serde(rename = "self")]
    pub self_: String,
    pub runs: String,
    pub summary: String,
    pub bands: String,
    pub events: String,
    pub cancel: String,
    /// Its children in the experiments list.
    pub experiments: String,
}

/// A study: its spec, its children's progress, and its summary once finished.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Study {
    pub id: Uuid,
    #[schema(required = true)]
    pub name: Option<String>,
    pub status: StudyStatus,
    /// The study spec with defaults filled in and `base` normalised.
    #[schema(value_type = StudySpec)]
    pub spec: Box<RawValue>,
    /// Children: cells × variants × replicates.
    pub total: u64,
    pub cells: u64,
    pub variants: Vec<String>,
    pub replicates: u64,
    pub counts: StatusCounts,
    /// Finished children / total, in [0, 1].
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub progress: f64,
    pub created_at: DateTime<Utc>,
    #[schema(required = true)]
    pub finished_at: Option<DateTime<Utc>>,
    /// The summary, in `GET /studies/{id}` once finished; null otherwise and in the list.
    #[schema(value_type = Option<StudySummary>, required = true)]
    pub summary: Option<Box<RawValue>>,
    pub links: StudyLinks,
}

/// A page of studies, newest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct StudyList {
    pub items: Vec<Study>,
    #[schema(required = true)]
    pub next_cursor: Option<String>,
}

/// Query of `GET /studies`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct StudyListQuery {
    pub status: Option<StudyStatus>,
    /// Page size.
    #[param(minimum = 1, maximum = 100, default = super::types::list_page_default)]
    pub limit: Option<u32>,
    pub cursor: Option<Uuid>,
}

/// One child in the runs table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StudyRun {
    pub experiment_id: Uuid,
    pub cell: u64,
    pub variant: String,
    pub replicate: u64,
    /// The replicate seed, when the study writes one.
    #[schema(required = true)]
    pub seed: Option<u64>,
    /// Axis pointer → value of its cell.
    #[schema(value_type = Object)]
    pub axes: serde_json::Map<String, serde_json::Value>,
    pub status: Status,
    #[schema(required = true)]
    pub metrics: Option<Metrics>,
    pub has_trajectory: bool,
    /// `best`, `median`, `worst`, `nominal` (keep_trajectories = representatives).
    pub representative: Vec<String>,
}

/// A page of runs.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct StudyRunList {
    pub items: Vec<StudyRun>,
    #[schema(required = true)]
    pub next_cursor: Option<String>,
}

/// Output format of the runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunsFormat {
    #[default]
    Json,
    /// `experiment_id,cell,variant,replicate,seed,status,<axis pointers>,<metric><joint>…`.
    Csv,
}

/// Query of `GET /studies/{id}/runs`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RunsQuery {
    /// Only this cell. Default: every cell.
    #[param(value_type = Option<u64>, minimum = 0, maximum = 4_294_967_295_u64)]
    pub cell: Option<u32>,
    /// Only this variant (by name).
    pub variant: Option<String>,
    /// Only children with this status.
    pub status: Option<Status>,
    /// `index` (default: cell, variant, replicate) or `<metric><joint>` (e.g. `settling_time1`), `-` first for
    /// descending; runs without the value last.
    pub sort: Option<String>,
    /// Page size.
    #[param(minimum = 1, maximum = 100_000, default = super::types::runs_page_default)]
    pub limit: Option<u32>,
    /// The `next_cursor` of the previous page.
    pub cursor: Option<String>,
    pub format: Option<RunsFormat>,
}

/// Query of `GET /studies/{id}/bands`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct BandsQuery {
    /// Cell index.
    #[param(value_type = Option<u64>, minimum = 0, maximum = 4_294_967_295_u64, default = 0)]
    pub cell: Option<u32>,
    /// Variant name. Default: the first.
    pub variant: Option<String>,
    /// `abs_q_err` (default) or `tau`.
    pub signal: Option<Signal>,
}

/// Data of a study's SSE `progress` event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StudyProgressEvent {
    pub id: Uuid,
    pub status: StudyStatus,
    pub total: u64,
    pub counts: StatusCounts,
    pub progress: f64,
}

fn not_found(id: Uuid) -> ApiError {
    ApiError::NotFound(format!("no study with id {id}"))
}

fn status_of(row: &StudyRow, counts: &StatusCounts) -> StudyStatus {
    match row.status {
        StudyState::Succeeded => StudyStatus::Succeeded,
        StudyState::Failed => StudyStatus::Failed,
        StudyState::Cancelled => StudyStatus::Cancelled,
        StudyState::Finalizing => StudyStatus::Running,
        StudyState::Active => {
            if counts.running + counts.succeeded + counts.failed + counts.cancelled > 0 {
                StudyStatus::Running
            } else {
                StudyStatus::Queued
            }
        }
    }
}

/// The few facts of the stored spec the wire type shows.
#[derive(Deserialize)]
struct SpecHead {
    variants: Vec<NameOnly>,
    replicates: ReplicatesHead,
}
#[derive(Deserialize)]
struct NameOnly {
    name: String,
}
#[derive(Deserialize)]
struct ReplicatesHead {
    count: u64,
}

async fn to_study(st: &AppState, row: StudyRow, with_summary: bool) -> Result<Study, ApiError> {
    let counts: StatusCounts = st.store.study_counts(row.id).await?.into();
    let head: SpecHead = serde_json::from_str(&row.spec).map_err(|e| ApiError::Internal(e.into()))?;
    let variants: Vec<String> = head.variants.into_iter().map(|v| v.name).collect();
    let total = u64::try_from(row.total).unwrap_or(0);
    let per_cell = (variants.len() as u64 * head.replicates.count).max(1);
    let finished = counts.succeeded + counts.failed + counts.cancelled;
    let id = row.id;
    let summary = if with_summary && row.status.is_final() { row.summary.clone() } else { None };
    Ok(Study {
        id,
        name: row.name.clone(),
        status: status_of(&row, &counts),
        spec: RawValue::from_string(row.spec.clone()).map_err(|e| ApiError::Internal(e.into()))?,
        total,
        cells: total / per_cell,
        variants,
        replicates: head.replicates.count,
        counts,
        progress: if total == 0 { 1.0 } else { (finished as f64 / total as f64).clamp(0.0, 1.0) },
        created_at: row.created_at,
        finished_at: row.finished_at,
        summary: summary.map(RawValue::from_string).transpose().map_err(|e| ApiError::Internal(e.into()))?,
        links: StudyLinks {
            self_: format!("/studies/{id}"),
            runs: format!("/studies/{id}/runs"),
            summary: format!("/studies/{id}/summary"),
            bands: format!("/studies/{id}/bands"),
            events: format!("/studies/{id}/events"),
            cancel: format!("/studies/{id}/cancel"),
            experiments: format!("/experiments?study={id}"),
        },
    })
}

async fn load(st: &AppState, id: Uuid, with_summary: bool) -> Result<Study, ApiError> {
    let row = st.store.get_study(id).await?.ok_or_else(|| not_found(id))?;
    to_study(st, row, with_summary).await
}

/// Parses and checks a study body: 400 for malformed JSON, 422 naming the study field or the child and its field.
fn check_study(
    body: &[u8],
    limits: &crate::spec::Limits,
    max_runs: u64,
    models: std::sync::Arc<dyn crate::models::ModelSource>,
) -> Result<Plan, ApiError> {
    let spec = crate::study::parse(body).map_err(|e| match e {
        crate::study::ParseError::NotJson(j) => ApiError::bad_request("malformed-json", format!("the body is {j}")),
        crate::study::ParseError::Invalid(errors) => ApiError::InvalidStudy(errors),
    })?;
    let plan = Plan::with_models(spec, limits, max_runs, models).map_err(ApiError::InvalidStudy)?;
    plan.check_children().map_err(ApiError::InvalidStudy)?;
    Ok(plan)
}

/// Submit a study.
///
/// A base experiment spec varied along `axes` (a `grid` of values, or `random` / `latin_hypercube` samples of
/// distributions), compared across `variants` (paired: the same cells and replicate seeds), repeated over
/// `replicates` seeds. Every child is checked as `POST /experiments` checks a spec; a 422 names the study field
/// (`/axes/1/pointer`) or the child and its field (`cell 7, variant ftsmc: /controller/k1 must be in …`). The
/// children are stored and run by the same workers as experiments; follow `GET /studies/{id}/events`.
#[utoipa::path(
    post,
    path = "/studies",
    tag = "studies",
    operation_id = "submit_study",
    request_body(content = StudySpec, content_type = "application/json",
        description = "The study spec."),
    responses(
        (status = 202, description = "Accepted: the study and its first children are stored.", body = Study,
            headers(("Location" = String, description = "Path of the new study."))),
        (status = 400, description = "The body is not JSON.", body = Problem, content_type = "application/problem+json"),
        (status = 401, response = Unauthorized),
        (status = 413, description = "The body is larger than the limit.", body = Problem,
            content_type = "application/problem+json"),
        (status = 415, description = "The body is not application/json.", body = Problem,
            content_type = "application/problem+json"),
        (status = 422, description = "The study is invalid: `errors` names each study field or child field.",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database cannot store it now, or the service is stopping.",
            body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn submit_study(State(st): State<AppState>, JsonBody(body): JsonBody) -> Result<Response, ApiError> {
    if st.jobs.stopping().is_cancelled() {
        return Err(ApiError::Unavailable("the service is stopping".into()));
    }
    let limits = *st.jobs.limits();
    let max_runs = st.jobs.max_study_runs();
    let models = st.jobs.model_source();
    let plan = tokio::task::spawn_blocking(move || check_study(&body, &limits, max_runs, models))
        .await
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("the study check panicked: {e}")))??;
    let id = st.jobs.submit_study(plan).await?;
    tracing::info!(study_id = %id, "study accepted");
    let study = load(&st, id, false).await?;
    let location = HeaderValue::from_str(&study.links.self_).ok();
    let mut res = (StatusCode::ACCEPTED, Json(study)).into_response();
    if let Some(loc) = location {
        res.headers_mut().insert(header::LOCATION, loc);
    }
    Ok(res)
}

/// List studies, newest first.
#[utoipa::path(
    get,
    path = "/studies",
    tag = "studies",
    operation_id = "list_studies",
    params(StudyListQuery),
    responses(
        (status = 200, description = "A page of studies.", body = StudyList),
        (status = 400, description = "A query parameter is invalid.", body = Problem,
            content_type = "application/problem+json"),
    ),
)]
async fn list_studies(
    State(st): State<AppState>,
    ApiQuery(q): ApiQuery<StudyListQuery>,
) -> Result<Json<StudyList>, ApiError> {
    let limit = LIST_PAGE.resolve(q.limit)?;
    let states: &[StudyState] = match q.status {
        None => &[],
        Some(StudyStatus::Queued | StudyStatus::Running) => &[StudyState::Active, StudyState::Finalizing],
        Some(StudyStatus::Succeeded) => &[StudyState::Succeeded],
        Some(StudyStatus::Failed) => &[StudyState::Failed],
        Some(StudyStatus::Cancelled) => &[StudyState::Cancelled],
    };
    // Queued and running share a stored state, so rows are filtered by the derived status after reading, in reads
    // of a page and one row. A page ends at the row that fills it; it has a next page when rows are left after that
    // row, in this read or (when the read came back full) beyond it.
    let batch = limit + 1;
    let mut items = Vec::with_capacity(limit as usize);
    let mut before = q.cursor;
    loop {
        let rows = st.store.list_studies(states, before, batch).await?;
        let read_all = rows.len() < batch as usize;
        let mut rows = rows.into_iter();
        for row in rows.by_ref() {
            before = Some(row.id);
            let s = to_study(&st, row, false).await?;
            if q.status.is_none_or(|want| want == s.status) {
                items.push(s);
                if items.len() == limit as usize {
                    break;
                }
            }
        }
        let rest = !rows.as_slice().is_empty() || !read_all;
        if items.len() == limit as usize || !rest {
            let next_cursor = rest.then(|| before.map(|b| b.to_string())).flatten();
            return Ok(Json(StudyList { items, next_cursor }));
        }
    }
}

/// Get a study: definition, status, counts per status, progress, and the summary once finished.
#[utoipa::path(
    get,
    path = "/studies/{id}",
    tag = "studies",
    operation_id = "get_study",
    params(("id" = Uuid, Path, description = "Study id.")),
    responses(
        (status = 200, description = "The study.", body = Study),
        (status = 400, response = InvalidId),
        (status = 404, response = StudyNotFound),
    ),
)]
async fn get_study(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<Json<Study>, ApiError> {
    Ok(Json(load(&st, id, true).await?))
}

/// Cancel a study: its queued children are cancelled and its running ones stop (within 100 ms).
#[utoipa::path(
    post,
    path = "/studies/{id}/cancel",
    tag = "studies",
    operation_id = "cancel_study",
    params(("id" = Uuid, Path, description = "Study id.")),
    responses(
        (status = 200, description = "Cancelled.", body = Study),
        (status = 400, response = InvalidId),
        (status = 401, response = Unauthorized),
        (status = 404, response = StudyNotFound),
        (status = 409, description = "The study has already finished.", body = Problem,
            content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn cancel_study(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<Json<Study>, ApiError> {
    match st.store.cancel_study(id, crate::store::now()).await? {
        CancelStudy::Cancelled { running } => {
            for child in running {
                st.jobs.cancelled(child);
            }
            // The summary of what had finished.
            if let Some(row) = st.store.get_study(id).await? {
                let plan = plan_of(&row, st.jobs.limits(), st.jobs.model_source()).await?;
                let s = st.jobs.summary(&row, &plan).await?;
                let json = serde_json::to_string(&s).map_err(|e| ApiError::Internal(e.into()))?;
                st.store.set_study_summary(id, &json).await?;
            }
            tracing::info!(study_id = %id, "study cancelled by request");
            Ok(Json(load(&st, id, true).await?))
        }
        CancelStudy::AlreadyFinal(s) => {
            Err(ApiError::conflict("already-finished", format!("study {id} has already finished: {s}")))
        }
        CancelStudy::NotFound => Err(not_found(id)),
    }
}

/// Delete a finished study with its children and their results.
#[utoipa::path(
    delete,
    path = "/studies/{id}",
    tag = "studies",
    operation_id = "delete_study",
    params(("id" = Uuid, Path, description = "Study id.")),
    responses(
        (status = 204, description = "Deleted with its children."),
        (status = 400, response = InvalidId),
        (status = 401, response = Unauthorized),
        (status = 404, response = StudyNotFound),
        (status = 409, description = "The study is still running: cancel it first.", body = Problem,
            content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn delete_study(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<StatusCode, ApiError> {
    match st.store.delete_study(id).await? {
        DeleteStudy::Deleted => Ok(StatusCode::NO_CONTENT),
        DeleteStudy::NotFinal(_) => {
            Err(ApiError::conflict("not-finished", format!("study {id} is running; cancel it before deleting it")))
        }
        DeleteStudy::NotFound => Err(not_found(id)),
    }
}

async fn plan_for(st: &AppState, id: Uuid) -> Result<(StudyRow, Plan), ApiError> {
    let row = st.store.get_study(id).await?.ok_or_else(|| not_found(id))?;
    let plan = plan_of(&row, st.jobs.limits(), st.jobs.model_source()).await?;
    Ok((row, plan))
}

fn variant_index(plan: &Plan, name: &str) -> Result<u32, ApiError> {
    plan.spec.variants.iter().position(|v| v.name == name).map(|i| i as u32).ok_or_else(|| {
        ApiError::bad_request(
            "invalid-query",
            format!("variant must be one of {}; got `{name}`", plan.variant_names().join(", ")),
        )
    })
}

/// Parses `sort`: `(metric, joint index, descending)`, or `None` for index order.
fn parse_sort(sort: Option<&str>) -> Result<Option<(MetricName, usize, bool)>, ApiError> {
    let Some(s) = sort.filter(|s| *s != "index") else { return Ok(None) };
    let (desc, s) = s.strip_prefix('-').map_or((false, s), |rest| (true, rest));
    let bad = || {
        ApiError::bad_request(
            "invalid-query",
            format!("sort must be `index` or `<metric><joint>` (e.g. `settling_time1`, `-iae2`); got `{s}`"),
        )
    };
    let digits = s.len() - s.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (name, joint) = s.split_at(s.len() - digits);
    let metric: MetricName = name.parse().map_err(|_| bad())?;
    let joint: usize = joint.parse().map_err(|_| bad())?;
    if !(1..=crate::spec::DOF).contains(&joint) {
        return Err(bad());
    }
    Ok(Some((metric, joint - 1, desc)))
}

/// The runs of a study: axis values and metrics per child, as JSON pages or CSV (the same rows and order).
#[utoipa::path(
    get,
    path = "/studies/{id}/runs",
    tag = "studies",
    operation_id = "study_runs",
    params(("id" = Uuid, Path, description = "Study id."), RunsQuery),
    responses(
        (status = 200, description = "A page of runs (JSON), or the same rows as CSV.", content(
            (StudyRunList = "application/json"),
            (String = "text/csv"),
        )),
        (status = 400, description = "A query parameter is invalid.", body = Problem,
            content_type = "application/problem+json"),
        (status = 404, response = StudyNotFound),
    ),
)]
async fn study_runs(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiQuery(q): ApiQuery<RunsQuery>,
) -> Result<Response, ApiError> {
    let (_, plan) = plan_for(&st, id).await?;
    let variant = q.variant.as_deref().map(|v| variant_index(&plan, v)).transpose()?;
    let sort = parse_sort(q.sort.as_deref())?;
    let limit = RUNS_PAGE.resolve(q.limit)?;
    let offset: usize = match &q.cursor {
        None => 0,
        Some(c) => {
            c.parse().map_err(|_| ApiError::bad_request("invalid-query", "cursor is not one this service gave"))?
        }
    };
    let rows = st.store.study_children(id, q.cell.map(u64::from), variant).await?;
    let names = plan.variant_names();
    let axes: Vec<String> = plan.spec.axes.iter().map(|a| a.pointer.clone()).collect();
    let mut runs: Vec<StudyRun> = Vec::with_capacity(rows.len());
    for r in rows.into_iter().filter(|r| q.status.is_none_or(|s| s == r.status)) {
        let metrics = r
            .metrics
            .as_deref()
            .map(serde_json::from_str::<Metrics>)
            .transpose()
            .map_err(|e| ApiError::Internal(e.into()))?;
        let cell = u64::try_from(r.cell).unwrap_or(0);
        let replicate = u64::try_from(r.replicate).unwrap_or(0);
        let seed = plan.seed_of(replicate);
        runs.push(StudyRun {
            experiment_id: r.id,
            cell,
            variant: names.get(usize::try_from(r.variant).unwrap_or(0)).cloned().unwrap_or_default(),
            replicate,
            seed,
            axes: axes.iter().cloned().zip(plan.cells.get(cell as usize).cloned().unwrap_or_default()).collect(),
            status: r.status,
            metrics,
            has_trajectory: r.has_trajectory,
            representative: r.roles.map(|s| s.split(',').map(str::to_owned).collect()).unwrap_or_default(),
        });
    }
    if let Some((metric, joint, desc)) = sort {
        let key = |r: &StudyRun| r.metrics.as_ref().and_then(|m| metric.values(m).get(joint).copied().flatten());
        runs.sort_by(|a, b| match (key(a), key(b)) {
            (Some(x), Some(y)) => {
                if desc {
                    y.total_cmp(&x)
                } else {
                    x.total_cmp(&y)
                }
            }
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (None, None) => std::cmp::Ordering::Equal,
        });
    }
    let end = (offset + limit as usize).min(runs.len());
    let next_cursor = (end < runs.len()).then(|| end.to_string());
    let page: Vec<StudyRun> = runs.into_iter().skip(offset).take(limit as usize).collect();
    if q.format == Some(RunsFormat::Csv) {
        let csv = runs_csv(&axes, &page);
        let mut res = (StatusCode::OK, csv).into_response();
        res.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/csv; charset=utf-8"));
        return Ok(res);
    }
    Ok(Json(StudyRunList { items: page, next_cursor }).into_response())
}

/// The CSV of runs: one header row, then one row per run; empty fields for nulls.
pub fn runs_csv(axes: &[String], runs: &[StudyRun]) -> String {
    let quote =
        |s: &str| if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() };
    let mut head: Vec<String> =
        ["experiment_id", "cell", "variant", "replicate", "seed", "status"].map(String::from).to_vec();
    head.extend(axes.iter().map(|a| quote(a)));
    for m in MetricName::VARIANTS {
        for j in 1..=crate::spec::DOF {
            head.push(format!("{m}{j}"));
        }
    }
    let mut out = head.join(",");
    out.push('\n');
    for r in runs {
        let mut row = vec![
            r.experiment_id.to_string(),
            r.cell.to_string(),
            quote(&r.variant),
            r.replicate.to_string(),
            r.seed.map(|s| s.to_string()).unwrap_or_default(),
            r.status.to_string(),
        ];
        for a in axes {
            row.push(r.axes.get(a).map(|v| quote(&v.to_string())).unwrap_or_default());
        }
        for m in MetricName::VARIANTS {
            let vals = r.metrics.as_ref().map(|x| m.values(x)).unwrap_or_default();
            for j in 0..crate::spec::DOF {
                row.push(vals.get(j).copied().flatten().map(|v| format!("{v}")).unwrap_or_default());
            }
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// The summary of a study: per cell × variant × metric × joint, the settled fractions and the paired comparisons.
/// Partial (`complete: false`) while it runs; stored once it has finished.
#[utoipa::path(
    get,
    path = "/studies/{id}/summary",
    tag = "studies",
    operation_id = "study_summary",
    params(("id" = Uuid, Path, description = "Study id.")),
    responses(
        (status = 200, description = "The summary.", body = StudySummary),
        (status = 400, response = InvalidId),
        (status = 404, response = StudyNotFound),
    ),
)]
async fn study_summary(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<Response, ApiError> {
    let (row, plan) = plan_for(&st, id).await?;
    if row.status.is_final()
        && let Some(s) = row.summary
    {
        let mut res = (StatusCode::OK, s).into_response();
        res.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
        return Ok(res);
    }
    Ok(Json(st.jobs.summary(&row, &plan).await?).into_response())
}

/// Percentile bands (p5, p25, p50, p75, p95 over the succeeded runs) per time bucket of |q̄ⱼ| or τⱼ, for one cell
/// and variant. A run's bucket value is the mean of the signal over the bucket (≤ 400 buckets).
#[utoipa::path(
    get,
    path = "/studies/{id}/bands",
    tag = "studies",
    operation_id = "study_bands",
    params(("id" = Uuid, Path, description = "Study id."), BandsQuery),
    responses(
        (status = 200, description = "The bands.", body = Bands),
        (status = 400, description = "A query parameter is invalid.", body = Problem,
            content_type = "application/problem+json"),
        (status = 404, response = StudyNotFound),
    ),
)]
async fn study_bands(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiQuery(q): ApiQuery<BandsQuery>,
) -> Result<Json<Bands>, ApiError> {
    let (_, plan) = plan_for(&st, id).await?;
    let cell = u64::from(q.cell.unwrap_or(0));
    if cell >= plan.cells.len() as u64 {
        return Err(ApiError::bad_request(
            "invalid-query",
            format!("cell must be in [0, {}]; got {cell}", plan.cells.len() - 1),
        ));
    }
    let names = plan.variant_names();
    let variant = match &q.variant {
        Some(v) => variant_index(&plan, v)?,
        None => 0,
    };
    let signal = q.signal.unwrap_or_default();
    let blobs = st.store.study_buckets(id, cell, variant).await?;
    let name = names[variant as usize].clone();
    let bands = tokio::task::spawn_blocking(move || {
        let runs: Vec<Buckets> = blobs.iter().filter_map(|b| Buckets::decode(b).ok()).collect();
        summary::bands(cell, &name, signal, &runs)
    })
    .await
    .map_err(|e| ApiError::Internal(e.into()))?;
    Ok(Json(bands))
}

type EventStream = Sse<axum::response::sse::KeepAliveStream<ReceiverStream<Result<Event, Infallible>>>>;

/// Follow a study with Server-Sent Events: `event: progress` (data `StudyProgressEvent`) at once and then on
/// change (at most every 250 ms), then one `event: status` whose data is the final `Study` (with its summary).
#[utoipa::path(
    get,
    path = "/studies/{id}/events",
    tag = "studies",
    operation_id = "study_events",
    params(("id" = Uuid, Path, description = "Study id.")),
    responses(
        (status = 200, description = "An event stream: `progress` events (data: StudyProgressEvent), then one \
            `status` event (data: Study). The schema describes one event.", content_type = "text/event-stream",
            body = crate::api::types::ServerSentEventDoc),
        (status = 400, response = InvalidId),
        (status = 404, response = StudyNotFound),
    ),
)]
async fn study_events(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<EventStream, ApiError> {
    let first = load(&st, id, true).await?;
    let (tx, rx) = mpsc::channel(8);
    tokio::spawn(async move {
        let stopping = st.jobs.stopping();
        let mut study = first;
        let mut last: Option<StudyProgressEvent> = None;
        loop {
            let finished =
                matches!(study.status, StudyStatus::Succeeded | StudyStatus::Failed | StudyStatus::Cancelled);
            if finished {
                if let Ok(data) = serde_json::to_string(&study) {
                    let _ = tx.send(Ok(Event::default().event("status").data(data))).await;
                }
                return;
            }
            let ev = StudyProgressEvent {
                id,
                status: study.status,
                total: study.total,
                counts: study.counts,
                progress: study.progress,
            };
            if last.as_ref() != Some(&ev) {
                let Ok(data) = serde_json::to_string(&ev) else { return };
                if tx.send(Ok(Event::default().event("progress").data(data))).await.is_err() {
                    return;
                }
                last = Some(ev);
            }
            tokio::select! {
                () = stopping.cancelled() => return,
                () = tx.closed() => return,
                () = tokio::time::sleep(Duration::from_millis(250)) => {}
            }
            study = match load(&st, id, true).await {
                Ok(s) => s,
                Err(_) => return,
            };
        }
    });
    Ok(Sse::new(ReceiverStream::new(rx)).keep_alive(KeepAlive::default()))
}
