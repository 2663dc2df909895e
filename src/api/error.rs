//! One error type for every handler, rendered as RFC 9457 `application/problem+json`.
//!
//! The cause of a 500 is logged with the request's span and never shown to the client.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{ToResponse, ToSchema};

use crate::spec::FieldError;
use crate::store::StoreError;

/// The media type of error bodies.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An RFC 9457 problem document: the body of every error response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "type": "urn:foftsim:problem:invalid-spec",
    "title": "The experiment spec is invalid",
    "status": 422,
    "detail": "2 fields are invalid",
    "errors": [
        {"pointer": "/controller/beta", "message": "must be in (0, 1), got 1.5"},
        {"pointer": "/solver/dt", "message": "must be in [0.00001, 0.01], got 0.5"}
    ]
}))]
pub struct Problem {
    /// A URI that identifies the kind of problem (`urn:foftsim:problem:<kind>`).
    #[serde(rename = "type")]
    pub type_: String,
    /// A short summary of the kind of problem; the same for every occurrence.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong in this occurrence.
    pub detail: String,
    /// For an invalid spec: every invalid field, with its JSON pointer and the allowed range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub errors: Option<Vec<FieldError>>,
}

// The problem responses that several routes share, declared once as components (`#/components/responses/…`) and
// referenced from each route's `responses(...)`; a route with its own wording of a status keeps it inline.

/// `400` of a route with an `{id}` path segment that is not a UUID.
#[derive(ToResponse)]
#[response(description = "The id is not a UUID.", content_type = "application/problem+json")]
pub struct InvalidId(pub Problem);

/// `401` of the mutating routes when a token is configured.
#[derive(ToResponse)]
#[response(
    description = "A token is configured and the request has no valid `Authorization: Bearer`.",
    content_type = "application/problem+json"
)]
pub struct Unauthorized(pub Problem);

/// `404` of the routes of one experiment.
#[derive(ToResponse)]
#[response(description = "No experiment has this id.", content_type = "application/problem+json")]
pub struct ExperimentNotFound(pub Problem);

/// `404` of the routes of one study.
#[derive(ToResponse)]
#[response(description = "No study has this id.", content_type = "application/problem+json")]
pub struct StudyNotFound(pub Problem);

/// `404` of the routes of one model.
#[derive(ToResponse)]
#[response(
    description = "No built-in model has this name and no uploaded model this id.",
    content_type = "application/problem+json"
)]
pub struct ModelNotFound(pub Problem);

/// Every way a request can fail.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// Malformed JSON, a bad query parameter or path segment, a bad header.
    #[error("{detail}")]
    BadRequest { kind: &'static str, detail: String },
    #[error("a bearer token is required for this route")]
    Unauthorized,
    #[error("{0}")]
    NotFound(String),
    #[error("method not allowed")]
    MethodNotAllowed,
    /// The resource is not in a state that allows this request.
    #[error("{detail}")]
    Conflict { kind: &'static str, detail: String },
    #[error("the request body did not arrive within {secs} s")]
    RequestTimeout { secs: f64 },
    #[error("the request body is larger than {limit} bytes")]
    PayloadTooLarge { limit: usize },
    #[error("the request body must be application/json")]
    UnsupportedMediaType,
    /// A body of a route that takes other media types than JSON; names them.
    #[error("the request body must be {allowed}")]
    UnsupportedMedia { allowed: &'static str },
    #[error("{} invalid field(s)", .0.len())]
    InvalidSpec(Vec<FieldError>),
    /// A study spec with invalid fields (its own, or a child's).
    #[error("{} invalid field(s)", .0.len())]
    InvalidStudy(Vec<FieldError>),
    /// An uploaded model (URDF) that cannot be used: where (`/urdf`, `/name`, or `""` for an XML body) and why.
    #[error("{} invalid field(s)", .0.len())]
    InvalidModel(Vec<FieldError>),
    #[error("this Idempotency-Key was used before with a different spec")]
    IdempotencyKeyReused,
    #[error("the queue is full")]
    QueueFull { retry_after_secs: u64 },
    #[error("{0}")]
    Unavailable(String),
    /// A stored result that does not match its row (a trajectory blob missing, or of another size or hash): a 500
    /// that names the experiment, instead of wrong numbers.
    #[error("{0}")]
    DamagedResult(String),
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

impl From<StoreError> for ApiError {
    /// A database that cannot serve now (full disk, I/O error, file gone) is a 503 naming why; anything else a 500.
    fn from(e: StoreError) -> Self {
        if let StoreError::DamagedResult { .. } = &e {
            tracing::error!(error = %e, "a stored result is damaged");
            return Self::DamagedResult(e.to_string());
        }
        match e.unavailable() {
            Some(why) => {
                tracing::warn!(error = %e, "the database cannot serve this request");
                Self::Unavailable(why)
            }
            None => Self::Internal(e.into()),
        }
    }
}

impl ApiError {
    /// The HTTP status of this error.
    pub fn status_code(&self) -> StatusCode {
        match self {
            Self::BadRequest { .. } => StatusCode::BAD_REQUEST,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::NotFound(_) => StatusCode::NOT_FOUND,
            Self::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            Self::Conflict { .. } => StatusCode::CONFLICT,
            Self::RequestTimeout { .. } => StatusCode::REQUEST_TIMEOUT,
            Self::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Self::UnsupportedMediaType | Self::UnsupportedMedia { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::InvalidSpec(_) | Self::InvalidStudy(_) | Self::InvalidModel(_) | Self::IdempotencyKeyReused => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            Self::QueueFull { .. } | Self::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            Self::Internal(_) | Self::DamagedResult(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// A bad request of a named kind.
    pub fn bad_request(kind: &'static str, detail: impl Into<String>) -> Self {
        Self::BadRequest { kind, detail: detail.into() }
    }

    /// A conflict of a named kind.
    pub fn conflict(kind: &'static str, detail: impl Into<String>) -> Self {
        Self::Conflict { kind, detail: detail.into() }
    }

    fn kind_and_title(&self) -> (&'static str, &'static str) {
        match self {
            Self::BadRequest { kind, .. } => (kind, "Bad request"),
            Self::Unauthorized => ("unauthorized", "Authentication required"),
            Self::NotFound(_) => ("not-found", "Not found"),
            Self::MethodNotAllowed => ("method-not-allowed", "Method not allowed"),
            Self::Conflict { kind, .. } => (kind, "Conflict with the current state"),
            Self::RequestTimeout { .. } => ("request-timeout", "Request body too slow"),
            Self::PayloadTooLarge { .. } => ("payload-too-large", "Request body too large"),
            Self::UnsupportedMediaType | Self::UnsupportedMedia { .. } => {
                ("unsupported-media-type", "Unsupported media type")
            }
            Self::InvalidSpec(_) => ("invalid-spec", "The experiment spec is invalid"),
            Self::InvalidStudy(_) => ("invalid-study", "The study spec is invalid"),
            Self::InvalidModel(_) => ("invalid-model", "The model is invalid"),
            Self::IdempotencyKeyReused => ("idempotency-key-reused", "Idempotency-Key reused with a different body"),
            Self::QueueFull { .. } => ("queue-full", "The queue is full"),
            Self::Unavailable(_) => ("unavailable", "Service unavailable"),
            Self::Internal(_) => ("internal", "Internal server error"),
            Self::DamagedResult(_) => ("damaged-result", "A stored result is damaged"),
        }
    }

    /// The problem document of this error.
    pub fn problem(&self) -> Problem {
        let (kind, title) = self.kind_and_title();
        let detail = match self {
            // A URDF sent as XML has no JSON pointer: its error names the element and its line.
            Self::InvalidModel(errors) if errors.len() == 1 && errors[0].pointer.is_empty() => {
                errors[0].message.clone()
            }
            Self::InvalidSpec(errors) | Self::InvalidStudy(errors) | Self::InvalidModel(errors) => {
                match errors.as_slice() {
                    [one] => format!("{one}"),
                    many => format!("{} fields are invalid", many.len()),
                }
            }
            Self::QueueFull { retry_after_secs } => {
                format!("the queue is full; nothing was accepted; try again in {retry_after_secs} s")
            }
            // The cause of a 500 is logged, not shown.
            Self::Internal(_) => "the server could not complete the request; the cause is logged".to_owned(),
            other => other.to_string(),
        };
        Problem {
            type_: format!("urn:foftsim:problem:{kind}"),
            title: title.to_owned(),
            status: self.status_code().as_u16(),
            detail,
            errors: match self {
                Self::InvalidSpec(errors) | Self::InvalidStudy(errors) | Self::InvalidModel(errors) => {
                    Some(errors.clone())
                }
                _ => None,
            },
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let Self::Internal(cause) = &self {
            tracing::error!(error = ?cause, "request failed");
        }
        let status = self.status_code();
        let body = serde_json::to_vec(&self.problem()).unwrap_or_default();
        let mut res = (status, body).into_response();
        let headers = res.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        match &self {
            Self::QueueFull { retry_after_secs } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(*retry_after_secs));
            }
            Self::Unauthorized => {
                headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            // The rest of the body may still be on its way: the connection cannot carry another request.
            Self::RequestTimeout { .. } => {
                headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            _ => {}
        }
        res
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_spec_lists_every_field() {
        let err = ApiError::InvalidSpec(vec![
            FieldError { pointer: "/a".into(), message: "bad".into() },
            FieldError { pointer: "/b".into(), message: "worse".into() },
        ]);
        let p = err.problem();
        assert_eq!(p.status, 422);
        assert_eq!(p.type_, "urn:foftsim:problem:invalid-spec");
        assert_eq!(p.errors.as_ref().map(Vec::len), Some(2));
    }

    #[test]
    fn a_damaged_result_is_a_500_naming_the_experiment() {
        let id = uuid::Uuid::now_v7();
        let why = "the SHA-256 of its blob trajectories/x/1.ab is not the one the database recorded".to_owned();
        let p = ApiError::from(StoreError::DamagedResult { experiment: id, why }).problem();
        assert_eq!((p.status, p.type_.as_str()), (500, "urn:foftsim:problem:damaged-result"));
        assert!(p.detail.contains(&id.to_string()) && p.detail.contains("SHA-256"), "{}", p.detail);
    }

    #[test]
    fn internal_errors_hide_their_cause() {
        let p = ApiError::Internal(anyhow::anyhow!("secret path /etc/x")).problem();
        assert_eq!(p.status, 500);
        assert!(!p.detail.contains("secret"));
    }
}
