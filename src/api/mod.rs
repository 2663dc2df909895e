//! The HTTP API: handlers, wire types, errors as RFC 9457 problem documents, and the OpenAPI document.
//!
//! Each module returns an `OpenApiRouter` of its routes; [`openapi_router`] merges them, so the document and the
//! routes cannot drift apart. `GET /openapi.json` serves the document and `/docs` a Swagger UI (vendored, works
//! offline). The committed `openapi/openapi.json` is checked against [`openapi`] by a test.

pub mod auth;
pub mod decimate;
pub mod defence;
mod doc;
pub mod error;
pub mod events;
pub mod experiments;
pub mod extract;
pub mod health;
pub mod models;
pub mod poses;
pub mod schema;
pub mod studies;
pub mod trajectory;
pub mod types;
mod web;

use std::sync::Arc;
use std::time::Duration;

use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderName, HeaderValue, Method, Request, header};
use axum::{Extension, Router};
use tower_http::LatencyUnit;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

use crate::jobs::Jobs;
use crate::store::backend::Backend;
use error::ApiError;
use extract::{BodyLimit, BodyTimeout};

/// What every handler can reach.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The store, SQLite or PostgreSQL (`--database`).
    pub store: Backend,
    pub jobs: Jobs,
    pub settings: Arc<Settings>,
}

/// Settings of the HTTP layer.
#[derive(Debug, Clone, Default)]
pub struct Settings {
    /// Bearer token of mutating routes; `None`: open.
    pub api_token: Option<String>,
    /// Largest request body in bytes.
    pub body_limit: usize,
    /// Time allowed for reading a request body (408 beyond); `None`: no limit.
    pub body_timeout: Option<Duration>,
    /// Origins allowed by CORS; empty: CORS off. `*`: any.
    pub cors_origins: Vec<String>,
    /// Folder of the static dashboard served at `/`; `None`: the copy built into the binary.
    pub web_dir: Option<std::path::PathBuf>,
    /// The names a request's `Host` may carry.
    pub allowed_hosts: Arc<defence::AllowedHosts>,
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "foftsim",
        description = "Run, store and compare simulations of fractional-order fixed-time sliding-mode controllers \
            (FoFtNTSM, and an FTSMC comparator) on the paper's 2-DOF robot arm.\n\n\
            Submit an experiment spec (`{}` is the paper's Scenario 1), follow its progress, read its metrics and \
            trajectory. Errors are RFC 9457 problem documents (`application/problem+json`).\n\n\
            When the service is started with an API token, every POST and DELETE needs \
            `Authorization: Bearer <token>`; reads stay open.",
        license(name = "MIT OR Apache-2.0", identifier = "MIT OR Apache-2.0"),
    ),
    tags(
        (name = "experiments", description = "Submit, list, follow, cancel and delete experiments; read results."),
        (name = "studies", description = "Parameter sweeps and Monte Carlo studies: paired variants, replicate \
            seeds, summaries with confidence intervals, paired comparisons and percentile bands."),
        (name = "models", description = "The model registry: built-in robot models and uploaded URDFs, with \
            their joints, limits and masses."),
        (name = "health", description = "Liveness and readiness."),
    ),
    components(
        schemas(types::ControllerType, types::TrajectoryFormat, types::ProgressEvent, studies::StudyProgressEvent, studies::RunsFormat),
        responses(error::InvalidId, error::Unauthorized, error::ExperimentNotFound, error::StudyNotFound, error::ModelNotFound),
    ),
    modifiers(&BearerAuth),
)]
struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some("The token given to the service with --api-token (FOFTSIM_API_TOKEN)."))
                    .build(),
            ),
        );
    }
}

/// Every documented route with its OpenAPI description.
pub fn openapi_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(experiments::router())
        .merge(trajectory::router())
        .merge(events::router())
        .merge(health::router())
        .merge(studies::router())
        .merge(models::router())
        .merge(poses::router())
}

/// The OpenAPI document (what `GET /openapi.json` serves and `gen-openapi` writes).
pub fn openapi() -> utoipa::openapi::OpenApi {
    doc::finish(openapi_router().split_for_parts().1)
}

/// The document as committed in `openapi/openapi.json`: pretty JSON with a final newline.
pub fn openapi_json() -> String {
    let mut s = openapi().to_pretty_json().unwrap_or_default();
    s.push('\n');
    s
}

async fn not_found() -> ApiError {
    ApiError::NotFound("no such route".into())
}

async fn method_not_allowed() -> ApiError {
    ApiError::MethodNotAllowed
}

/// The complete application: routes, docs, and the layers (request id, trace, CORS, body limit, token guard).
pub fn router(state: AppState) -> Router {
    let (routes, _) = openapi_router().split_for_parts();
    let doc = openapi();
    let settings = Arc::clone(&state.settings);
    let x_request_id = HeaderName::from_static("x-request-id");

    // The document serialised once; Swagger UI (vendored in web/vendor/swagger-ui/, configured there to read
    // /openapi.json without an outside validator) from the built-in dashboard's files.
    let doc = axum::body::Bytes::from(serde_json::to_vec(&doc).unwrap_or_default());
    let routes = routes
        .route(
            "/openapi.json",
            axum::routing::get(move || async move { ([(header::CONTENT_TYPE, "application/json")], doc) }),
        )
        .route("/docs", axum::routing::get(web::docs_redirect))
        .route("/docs/", axum::routing::get(web::docs_index))
        .route("/docs/{file}", axum::routing::get(web::docs_file));
    // The dashboard's files are the fallback: every path no API route claims, and a problem+json 404 past them;
    // from `--web-dir` when given, else the copy built into the binary.
    let routes = match &settings.web_dir {
        Some(dir) => routes.fallback_service(
            tower_http::services::ServeDir::new(dir)
                .not_found_service(axum::handler::HandlerWithoutStateExt::into_service(not_found)),
        ),
        None => routes.fallback(web::embedded),
    };
    let mut app = routes
        .method_not_allowed_fallback(method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(state.clone(), auth::require_token))
        .layer(DefaultBodyLimit::max(settings.body_limit))
        .layer(Extension(BodyLimit(settings.body_limit)))
        .layer(Extension(BodyTimeout(settings.body_timeout)))
        .with_state(state);

    if let Some(cors) = cors_layer(&settings.cors_origins) {
        app = app.layer(cors);
    }
    app.layer(
        TraceLayer::new_for_http()
            .make_span_with(|req: &Request<_>| {
                let id = req.headers().get("x-request-id").and_then(|v| v.to_str().ok()).unwrap_or("-");
                tracing::info_span!("request", request_id = %id, method = %req.method(), uri = %req.uri())
            })
            .on_request(())
            .on_response(DefaultOnResponse::new().level(tracing::Level::INFO).latency_unit(LatencyUnit::Micros))
            .on_failure(()),
    )
    .layer(PropagateRequestIdLayer::new(x_request_id.clone()))
    .layer(SetRequestIdLayer::new(x_request_id, MakeRequestUuid))
    .layer(axum::middleware::from_fn_with_state(Arc::clone(&settings.allowed_hosts), defence::defend))
}

fn cors_layer(origins: &[String]) -> Option<CorsLayer> {
    if origins.is_empty() {
        return None;
    }
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()))
    };
    Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([Method::GET, Method::POST, Method::DELETE])
            .allow_headers([
                header::CONTENT_TYPE,
                header::AUTHORIZATION,
                HeaderName::from_static("idempotency-key"),
                HeaderName::from_static("last-event-id"),
            ])
            .expose_headers([header::LOCATION, header::RETRY_AFTER])
            .max_age(Duration::from_secs(600)),
    )
}
