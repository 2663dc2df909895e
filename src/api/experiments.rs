//! `POST /experiments`, `GET /experiments`, `GET|DELETE /experiments/{id}`, `POST /experiments/{id}/cancel`.

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::AppState;
use super::error::{ApiError, ExperimentNotFound, InvalidId, Problem, Unauthorized};
use super::extract::{ApiPath, ApiQuery, JsonBody};
use super::types::{Experiment, ExperimentList, LIST_PAGE, ListQuery, SubmitHeaders, close_page};
use crate::spec::ExperimentSpec;
use crate::store::experiments::{CancelOutcome, DeleteOutcome};
use crate::store::{self as db, ListFilter, NewExperiment, Status, StoreError};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(submit_experiment, list_experiments))
        .routes(routes!(get_experiment, delete_experiment))
        .routes(routes!(cancel_experiment))
}

/// The name of the idempotency header.
pub const IDEMPOTENCY_KEY: &str = "idempotency-key";

pub(crate) fn not_found(id: Uuid) -> ApiError {
    ApiError::NotFound(format!("no experiment with id {id}"))
}

/// Loads an experiment, with live progress if it is running.
pub(crate) async fn load(st: &AppState, id: Uuid) -> Result<Experiment, ApiError> {
    let row = st.store.get_experiment(id).await?.ok_or_else(|| not_found(id))?;
    let mut exp = Experiment::try_from(row)?;
    if exp.status == Status::Running
        && let Some(live) = st.jobs.live(id)
        && live.status == Status::Running
    {
        exp.progress = exp.progress.max(live.progress);
    }
    Ok(exp)
}

fn with_location(status: StatusCode, exp: Experiment) -> Response {
    let location = HeaderValue::from_str(&exp.links.self_).ok();
    let mut res = (status, Json(exp)).into_response();
    if let Some(loc) = location {
        res.headers_mut().insert(header::LOCATION, loc);
    }
    res
}

fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(value) = headers.get(IDEMPOTENCY_KEY) else {
        return Ok(None);
    };
    let key = value
        .to_str()
        .ok()
        .filter(|k| !k.is_empty() && k.len() <= 255 && k.bytes().all(|b| b.is_ascii_graphic()))
        .ok_or_else(|| {
            ApiError::bad_request(
                "invalid-idempotency-key",
                "Idempotency-Key must be 1 to 255 visible ASCII characters",
            )
        })?;
    Ok(Some(key.to_owned()))
}

/// Submit an experiment.
///
/// The body is an experiment spec; every field is optional and defaults to the paper, so `{}` is the paper's
/// Scenario 1 with FoFtNTSM. The experiment is validated, stored and queued; a worker runs it. Poll
/// `GET /experiments/{id}` or follow `GET /experiments/{id}/events` to see it finish.
///
/// With an `Idempotency-Key`, a repeated submission with the same key and the same spec (compared after
/// defaults are filled in) returns the experiment of the first one with status 200 instead of creating another.
#[utoipa::path(
    post,
    path = "/experiments",
    tag = "experiments",
    operation_id = "submit_experiment",
    params(SubmitHeaders),
    request_body(
        content = ExperimentSpec,
        content_type = "application/json",
        description = "The experiment spec. `{}` is the paper's Scenario 1 with FoFtNTSM.",
        examples(
            ("scenario1_foftntsm" = (summary = "Paper Scenario 1, FoFtNTSM (all defaults)", value = json!({}))),
            ("scenario1_ftsmc" = (summary = "Paper Scenario 1, the FTSMC comparator",
                value = json!({"name": "Scenario 1 FTSMC", "controller": {"type": "ftsmc"}}))),
            ("scenario2_foftntsm" = (summary = "Paper Scenario 2: measurement noise",
                value = json!({"name": "Scenario 2 FoFtNTSM",
                    "noise": {"position_std": [0.001, 0.001], "velocity_std": [0.01, 0.01], "seed": 1}}))),
            ("short" = (summary = "A 2 s run at coarser output", value = json!({"name": "short",
                "solver": {"duration": 2.0}, "metrics": {"transient_time": 1.0}, "output": {"every": 10}}))),
        ),
    ),
    responses(
        (status = 202, description = "Accepted and queued.", body = Experiment,
            headers(("Location" = String, description = "Path of the new experiment."))),
        (status = 200, description = "A repeat of an earlier submission with the same Idempotency-Key and spec.",
            body = Experiment, headers(("Location" = String, description = "Path of the experiment."))),
        (status = 400, description = "Malformed JSON or a bad Idempotency-Key.", body = Problem,
            content_type = "application/problem+json"),
        (status = 401, response = Unauthorized),
        (status = 413, description = "The body is larger than the limit (default 1 MiB).", body = Problem,
            content_type = "application/problem+json"),
        (status = 415, description = "The body is not `application/json`.", body = Problem,
            content_type = "application/problem+json"),
        (status = 422, description = "The spec is invalid: `errors` lists every invalid field with its JSON pointer \
            and the allowed range; or the Idempotency-Key was used with a different spec.", body = Problem,
            content_type = "application/problem+json"),
        (status = 503, description = "The queue is full (`Retry-After` says when to try again), the service is \
            stopping, or the database cannot store the experiment now (full disk, I/O error, file gone or \
            replaced). Nothing was accepted: a `202` means the row is committed.",
            body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds to wait before trying again."))),
    ),
    security(("bearer" = [])),
)]
async fn submit_experiment(
    State(st): State<AppState>,
    headers: HeaderMap,
    JsonBody(body): JsonBody,
) -> Result<Response, ApiError> {
    let key = idempotency_key(&headers)?;
    let spec = super::schema::parse_spec_off_thread(body, *st.jobs.limits(), st.jobs.models().clone()).await?;
    let normalised = serde_json::to_string(&spec).map_err(|e| ApiError::Internal(e.into()))?;
    let hash = key.as_ref().map(|_| hex(&Sha256::digest(normalised.as_bytes())));

    if let Some(key) = &key
        && let Some(found) = replay(&st, key, hash.as_deref()).await?
    {
        return Ok(found);
    }
    let Some(permit) = st.jobs.try_reserve() else {
        return Err(ApiError::QueueFull { retry_after_secs: st.jobs.retry_after_secs() });
    };
    let new = NewExperiment {
        id: Uuid::now_v7(),
        name: spec.name.clone(),
        controller: spec.controller.type_name().to_owned(),
        spec: normalised,
        idempotency_key: key.clone(),
        request_hash: hash.clone(),
        created_at: db::now(),
    };
    match st.store.insert_experiment(&new).await {
        Ok(row) => {
            st.jobs.enqueue(permit, row.id);
            tracing::info!(experiment_id = %row.id, controller = %row.controller, "experiment accepted");
            Ok(with_location(StatusCode::ACCEPTED, Experiment::try_from(row)?))
        }
        // Another request with the same key won the race: answer as a replay of it.
        Err(StoreError::Duplicate) => {
            drop(permit);
            let key = key.unwrap_or_default();
            replay(&st, &key, hash.as_deref())
                .await?
                .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("idempotency key {key:?} is taken but not found")))
        }
        // Rolled back: nothing is stored, and the reserved place is given back.
        Err(e) => {
            drop(permit);
            Err(match e.unavailable() {
                Some(why) => {
                    tracing::warn!(error = %e, "submission refused: the database cannot store it");
                    // Not "nothing was stored": an error at COMMIT (a connection lost then) can hide a commit that
                    // happened, so the message points to the retry that is safe either way.
                    ApiError::Unavailable(format!(
                        "{why}; the submission is most likely not stored (an error at its commit can hide one that \
                         was): retry with the same Idempotency-Key, which cannot store it twice"
                    ))
                }
                None => e.into(),
            })
        }
    }
}

async fn replay(st: &AppState, key: &str, hash: Option<&str>) -> Result<Option<Response>, ApiError> {
    let Some((row, stored_hash)) = st.store.find_by_idempotency_key(key).await? else {
        return Ok(None);
    };
    if stored_hash.as_deref() != hash {
        return Err(ApiError::IdempotencyKeyReused);
    }
    let exp = load(st, row.id).await?;
    Ok(Some(with_location(StatusCode::OK, exp)))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// List experiments, newest first.
///
/// Filter by `status`, `controller` and `study` (the children of a study); page with `limit` and the `next_cursor` of the previous page.
#[utoipa::path(
    get,
    path = "/experiments",
    tag = "experiments",
    operation_id = "list_experiments",
    params(ListQuery),
    responses(
        (status = 200, description = "A page of experiments.", body = ExperimentList),
        (status = 400, description = "A query parameter is invalid.", body = Problem,
            content_type = "application/problem+json"),
    ),
)]
async fn list_experiments(
    State(st): State<AppState>,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> Result<Json<ExperimentList>, ApiError> {
    let limit = LIST_PAGE.resolve(q.limit)?;
    let before = q.cursor;
    let filter = ListFilter {
        status: q.status,
        controller: q.controller.map(|c| <&str>::from(c).to_owned()),
        study: q.study,
        before,
        limit: limit + 1,
    };
    let mut rows = st.store.list_experiments(&filter).await?;
    let next_cursor = close_page(&mut rows, limit, |r| r.id.to_string());
    let items = rows
        .into_iter()
        .map(|row| {
            let id = row.id;
            let mut exp = Experiment::try_from(row)?;
            if exp.status == Status::Running
                && let Some(live) = st.jobs.live(id)
            {
                exp.progress = exp.progress.max(live.progress);
            }
            Ok(exp)
        })
        .collect::<Result<Vec<_>, StoreError>>()?;
    Ok(Json(ExperimentList { items, next_cursor }))
}

/// Get an experiment: status, progress, normalised spec, metrics once succeeded, error once failed.
#[utoipa::path(
    get,
    path = "/experiments/{id}",
    tag = "experiments",
    operation_id = "get_experiment",
    params(("id" = Uuid, Path, description = "Experiment id.")),
    responses(
        (status = 200, description = "The experiment.", body = Experiment),
        (status = 400, response = InvalidId),
        (status = 404, response = ExperimentNotFound),
    ),
)]
async fn get_experiment(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<Json<Experiment>, ApiError> {
    Ok(Json(load(&st, id).await?))
}

/// Cancel a queued or running experiment.
///
/// It becomes `cancelled` at once; a running simulation stops within 100 ms. Answers the experiment as it is
/// after the cancel. Cancelling a finished experiment is a conflict (409).
#[utoipa::path(
    post,
    path = "/experiments/{id}/cancel",
    tag = "experiments",
    operation_id = "cancel_experiment",
    params(("id" = Uuid, Path, description = "Experiment id.")),
    responses(
        (status = 200, description = "Cancelled.", body = Experiment),
        (status = 400, response = InvalidId),
        (status = 401, response = Unauthorized),
        (status = 404, response = ExperimentNotFound),
        (status = 409, description = "The experiment has already finished.", body = Problem,
            content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn cancel_experiment(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Json<Experiment>, ApiError> {
    match st.store.cancel(id, db::now()).await? {
        CancelOutcome::Cancelled { was } => {
            st.jobs.cancelled(id);
            tracing::info!(experiment_id = %id, %was, "experiment cancelled by request");
            // A study child cancelled before it ran may have been its study's last open child.
            if let Some(study) = st.store.study_of(id).await? {
                st.jobs.finalize_logged(study).await;
            }
            Ok(Json(load(&st, id).await?))
        }
        CancelOutcome::AlreadyFinal(status) => {
            Err(ApiError::conflict("already-finished", format!("experiment {id} has already finished: {status}")))
        }
        CancelOutcome::NotFound => Err(not_found(id)),
    }
}

/// Delete a finished experiment and its results.
#[utoipa::path(
    delete,
    path = "/experiments/{id}",
    tag = "experiments",
    operation_id = "delete_experiment",
    params(("id" = Uuid, Path, description = "Experiment id.")),
    responses(
        (status = 204, description = "Deleted with its metrics and trajectory."),
        (status = 400, response = InvalidId),
        (status = 401, response = Unauthorized),
        (status = 404, response = ExperimentNotFound),
        (status = 409, description = "The experiment is still queued or running: cancel it first.", body = Problem,
            content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn delete_experiment(State(st): State<AppState>, ApiPath(id): ApiPath<Uuid>) -> Result<StatusCode, ApiError> {
    match st.store.delete_experiment(id).await? {
        DeleteOutcome::Deleted => Ok(StatusCode::NO_CONTENT),
        DeleteOutcome::NotFinal(status) => Err(ApiError::conflict(
            "not-finished",
            format!("experiment {id} is {status}; cancel it before deleting it"),
        )),
        DeleteOutcome::NotFound => Err(not_found(id)),
    }
}
