//! `GET /healthz` (the process answers) and `GET /readyz` (the database can serve: see [`Store::readiness`]).
//!
//! [`Store::readiness`]: crate::store::Store::readiness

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

/// Readiness: the database can store work.
///
/// 503 (a problem naming the reason) when the database file opened at start-up was deleted or replaced, its
/// schema is not this build's, a write transaction cannot start or write, or its disk has less than 1 MiB free.
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "health",
    operation_id = "readyz",
    responses(
        (status = 200, description = "Ready.", body = Health),
        (status = 503, description = "The database cannot store work: gone or replaced, wrong schema, not \
            writable, or its disk is (nearly) full; `detail` says which.", body = Problem,
            content_type = "application/problem+json"),
    ),
)]
async fn readyz(State(st): State<AppState>) -> Result<Json<Health>, ApiError> {
    st.store.readiness().await.map_err(|why| {
        tracing::warn!(reason = %why, "not ready");
        ApiError::Unavailable(format!("not ready: {why}"))
    })?;
    Ok(Json(health(&st)))
}
