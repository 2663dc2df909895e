//! Extractors whose rejections are problem documents: the JSON body of a spec, path and query parameters.

use axum::body::Bytes;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::{StatusCode, header};

use super::error::ApiError;

/// A request body that must be `application/json` (or `application/*+json`), within the body limit.
/// It is only buffered here; parsing is the handler's job so that syntax errors (400) and spec errors (422)
/// stay apart.
#[derive(Debug)]
pub struct JsonBody(pub Bytes);

impl<S: Send + Sync> FromRequest<S> for JsonBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let is_json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<mime::Mime>().ok())
            .is_some_and(|m| {
                m.type_() == mime::APPLICATION && (m.subtype() == mime::JSON || m.suffix() == Some(mime::JSON))
            });
        if !is_json {
            return Err(ApiError::UnsupportedMediaType);
        }
        read_body(req, state).await.map(Self)
    }
}

/// Reads a request body within the configured body limit (413) and body timeout (408).
pub(crate) async fn read_body<S: Send + Sync>(req: Request, state: &S) -> Result<Bytes, ApiError> {
    let limit = req.extensions().get::<BodyLimit>().map(|l| l.0).unwrap_or(usize::MAX);
    let timeout = req.extensions().get::<BodyTimeout>().and_then(|t| t.0);
    let read = Bytes::from_request(req, state);
    let read = match timeout {
        Some(t) => {
            tokio::time::timeout(t, read).await.map_err(|_| ApiError::RequestTimeout { secs: t.as_secs_f64() })?
        }
        None => read.await,
    };
    match read {
        Ok(bytes) => Ok(bytes),
        Err(rej) if rej.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(ApiError::PayloadTooLarge { limit }),
        Err(rej) => Err(ApiError::bad_request("unreadable-body", rej.body_text())),
    }
}

/// The configured body limit, put into request extensions so that the 413 message can name it.
#[derive(Debug, Clone, Copy)]
pub struct BodyLimit(pub usize);

/// The configured body timeout (`--body-timeout`), put into request extensions; `None`: no limit.
#[derive(Debug, Clone, Copy)]
pub struct BodyTimeout(pub Option<std::time::Duration>);

/// `axum::extract::Path` with a problem-document rejection.
#[derive(Debug, FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(ApiError))]
pub struct ApiPath<T>(pub T);

/// `axum::extract::Query` with a problem-document rejection.
#[derive(Debug, FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(ApiError))]
pub struct ApiQuery<T>(pub T);

impl From<PathRejection> for ApiError {
    fn from(rej: PathRejection) -> Self {
        ApiError::bad_request("invalid-path", rej.body_text())
    }
}

impl From<QueryRejection> for ApiError {
    fn from(rej: QueryRejection) -> Self {
        ApiError::bad_request("invalid-query", rej.body_text())
    }
}
