//! `GET /healthz` (the process answers) and `GET /readyz` (the database answers too).

use axum::Json;
use axum::extract::State;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::error::{ApiError, Problem};
use super::types::Health;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(healthz)).routes(routes!(readyz))
}

fn health(st: &AppState) -> Health {
    Health { status: "ok".into(), queued: st.jobs.queue_len(), queue_capacity: st.jobs.queue_capacity() }
}

/// Liveness: the process answers.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "health",
    operation_id = "healthz",
    responses((status = 200, description = "Alive.", body = Health)),
)]
async fn healthz(State(st): State<AppState>) -> Json<Health> {
    Json(health(&st))
}

/// Readiness: the database is reachable.
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "health",
    operation_id = "readyz",
    responses(
        (status = 200, description = "Ready.", body = Health),
        (status = 503, description = "The database does not answer.", body = Problem,
            content_type = "application/problem+json"),
    ),
)]
async fn readyz(State(st): State<AppState>) -> Result<Json<Health>, ApiError> {
    st.store.ping().await.map_err(|e| {
        tracing::warn!(error = %e, "database not reachable");
        ApiError::Unavailable("the database does not answer".into())
    })?;
    Ok(Json(health(&st)))
}
