//! `GET /experiments/{id}/trajectory`: the stored trajectory as JSON or CSV, optionally min/max-decimated.

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::error::{ApiError, ExperimentNotFound, Problem};
use super::experiments::not_found;
use super::extract::{ApiPath, ApiQuery};
use super::types::{MAX_POINTS_LIMIT, TrajectoryFormat, TrajectoryQuery};
use super::{AppState, decimate};
use crate::result::{self, Trajectory};
use crate::store::trajectories::ResultRead;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(get_trajectory))
}

/// Get the trajectory of a succeeded experiment.
///
/// JSON (default): the `Trajectory` object, with `t` and per-joint arrays. CSV: a header row
/// `t,q1,q2,dq1,dq2,q_d1,q_d2,q_err1,q_err2,tau1,tau2,s1,s2,d1,d2` and one row per sample. Without `max_points`,
/// every stored sample; with it, at most `max_points` rows that keep each bucket's minimum and maximum of every
/// column (so peaks and chattering stay visible on a chart).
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
        ResultRead::Found(stored) => stored,
    };
    let format = q.format.unwrap_or_default();
    let max_points = q.max_points.map(|m| m as usize);
    // Decompressing, decimating and formatting megabytes is CPU work: keep it off the async threads.
    let body = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
        let columns = stored.decode()?;
        let columns = match max_points {
            Some(m) => decimate::min_max(&columns, m),
            None => columns,
        };
        match format {
            TrajectoryFormat::Json => {
                serde_json::to_vec(&Trajectory::from_columns(&columns)).map_err(|e| ApiError::Internal(e.into()))
            }
            TrajectoryFormat::Csv => {
                let mut out = Vec::with_capacity(columns.len() * columns.first().map_or(0, |c| c.1.len()) * 20);
                result::write_csv(&columns, &mut out).map_err(|e| ApiError::Internal(e.into()))?;
                Ok(out)
            }
        }
    })
    .await
    .map_err(|e| ApiError::Internal(e.into()))??;
    let content_type = match format {
        TrajectoryFormat::Json => "application/json",
        TrajectoryFormat::Csv => "text/csv; charset=utf-8",
    };
    let mut res = (StatusCode::OK, Body::from(body)).into_response();
    res.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if format == TrajectoryFormat::Csv
        && let Ok(v) = HeaderValue::from_str(&format!("inline; filename=\"{id}.csv\""))
    {
        res.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(res)
}
