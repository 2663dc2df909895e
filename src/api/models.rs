//! `/models`: the model registry. `POST /models` uploads a URDF (as `application/xml`, or JSON `{name?, urdf}`),
//! `GET /models` lists the built-in models and then the uploaded ones, `GET /models/{id}` (and `…/urdf`) reads one
//! by id or built-in name, `DELETE /models/{id}` removes an uploaded model no experiment or study names.

use axum::Json;
use axum::body::Bytes;
use axum::extract::{FromRequest, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::AppState;
use super::error::{ApiError, ModelNotFound, Problem, Unauthorized};
use super::extract::{ApiPath, ApiQuery, read_body};
use super::types::{LIST_PAGE, close_page};
use crate::registry::{self, MAX_NAME_CHARS, MAX_URDF_BYTES, ModelSummary};
use crate::spec::FieldError;
use crate::store::models::{DeleteModel, InsertModel, ModelRow, NewModel, content_hash};
use crate::store::{self as db};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload_model, list_models))
        .routes(routes!(get_model, delete_model))
        .routes(routes!(get_model_urdf))
}

/// Related resources of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelLinks {
    #[serde(rename = "self")]
    pub self_: String,
    /// The URDF text as uploaded (`application/xml`).
    pub urdf: String,
}

/// A model a spec can name in its `model` field: built in, or uploaded with `POST /models`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "id": "0193b0a4-7c3e-7000-8000-000000000000",
    "name": "two_link",
    "builtin": false,
    "sha256": "9f2c…",
    "created_at": "2026-01-01T00:00:00.000Z",
    "summary": {"robot": "two_link", "joints": [
        {"name": "j1", "type": "revolute", "lower": -1.5, "upper": 1.5, "effort": 50.0, "velocity": 3.0,
         "parent": "base", "child": "l1", "mass": 1.0}],
        "fixed_joints": 0, "link_count": 2, "total_mass": 1.0},
    "links": {"self": "/models/0193b0a4-7c3e-7000-8000-000000000000",
              "urdf": "/models/0193b0a4-7c3e-7000-8000-000000000000/urdf"}
}))]
pub struct Model {
    /// What a spec's `model` names: the UUID of an uploaded model, or the name of a built-in one.
    pub id: String,
    /// The name given at upload (default: the URDF's `<robot name>`); a built-in model's name is its id.
    pub name: String,
    /// Built-in models ship with the service and cannot be deleted.
    pub builtin: bool,
    /// Hex SHA-256 of the URDF text.
    pub sha256: String,
    /// When it was uploaded; `null` for a built-in model.
    #[schema(required = true)]
    pub created_at: Option<DateTime<Utc>>,
    pub summary: ModelSummary,
    pub links: ModelLinks,
}

/// A page of models: the built-in ones first, then the uploaded ones, oldest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ModelList {
    pub items: Vec<Model>,
    /// Pass as `cursor` for the next page; `null` on the last page.
    #[schema(required = true)]
    pub next_cursor: Option<String>,
}

/// Query of `GET /models`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ModelListQuery {
    /// Page size.
    #[param(minimum = 1, maximum = 100, default = super::types::list_page_default)]
    pub limit: Option<u32>,
    /// The `next_cursor` of the previous page (a model id).
    pub cursor: Option<String>,
}

/// URDF text (UTF-8 XML), sent or read as raw bytes.
#[derive(Debug, Clone, ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct UrdfText(pub String);

/// The JSON form of an upload.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelUpload {
    /// 1 to 200 characters. Default: the URDF's `<robot name>`.
    #[schema(min_length = 1, max_length = 200)]
    pub name: Option<String>,
    /// The URDF text (at most 524 288 characters; a JSON body within the service's body limit).
    #[schema(max_length = 524288)]
    pub urdf: String,
}

fn links(id: &str) -> ModelLinks {
    ModelLinks { self_: format!("/models/{id}"), urdf: format!("/models/{id}/urdf") }
}

fn builtin_model(name: &str, summary: &ModelSummary) -> Model {
    Model {
        id: name.to_owned(),
        name: name.to_owned(),
        builtin: true,
        sha256: content_hash(foftsim_urdf::builtin(name).unwrap_or_default()),
        created_at: None,
        summary: summary.clone(),
        links: links(name),
    }
}

fn stored_model(row: ModelRow) -> Result<Model, ApiError> {
    let summary: ModelSummary = serde_json::from_str(&row.summary)
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("the stored summary of model {} is corrupt: {e}", row.id)))?;
    let id = row.id.to_string();
    Ok(Model {
        links: links(&id),
        id,
        name: row.name,
        builtin: false,
        sha256: row.sha256,
        created_at: Some(row.created_at),
        summary,
    })
}

fn not_found(id: &str) -> ApiError {
    let names: Vec<&str> = foftsim_urdf::BUILTIN.iter().map(|(n, _)| *n).collect();
    ApiError::NotFound(format!(
        "no model {id:?}: a model is a built-in name ({}) or the id of an uploaded model",
        names.join(", ")
    ))
}

/// What a model id names.
enum Named {
    Builtin(&'static str, &'static ModelSummary),
    Stored(Uuid),
}

fn named(id: &str) -> Result<Named, ApiError> {
    if let Some((name, summary)) = registry::builtin_summaries().iter().find(|(n, _)| *n == id) {
        return Ok(Named::Builtin(name, summary));
    }
    id.parse::<Uuid>().map(Named::Stored).map_err(|_| not_found(id))
}

/// An upload body: URDF text (`application/xml`, `text/xml`, `application/*+xml`) or JSON (`application/json`).
#[derive(Debug)]
enum UploadBody {
    Xml(Bytes),
    Json(Bytes),
}

const UPLOAD_TYPES: &str = "application/xml (the URDF text) or application/json ({\"name\"?, \"urdf\"})";

impl<S: Send + Sync> FromRequest<S> for UploadBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let mime = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<mime::Mime>().ok())
            .ok_or(ApiError::UnsupportedMedia { allowed: UPLOAD_TYPES })?;
        let xml = (mime.type_() == mime::APPLICATION || mime.type_() == mime::TEXT)
            && (mime.subtype() == mime::XML || mime.suffix() == Some(mime::XML));
        let json =
            mime.type_() == mime::APPLICATION && (mime.subtype() == mime::JSON || mime.suffix() == Some(mime::JSON));
        if !xml && !json {
            return Err(ApiError::UnsupportedMedia { allowed: UPLOAD_TYPES });
        }
        // The JSON form is read within the service's body limit and its `urdf` checked for length (422 at /urdf):
        // the schema's maxLength counts characters, which escapes and UTF-8 make fewer than the body's bytes.
        let body = read_body(req, state).await?;
        if xml && body.len() > MAX_URDF_BYTES {
            return Err(ApiError::PayloadTooLarge { limit: MAX_URDF_BYTES });
        }
        Ok(if xml { Self::Xml(body) } else { Self::Json(body) })
    }
}

fn invalid(pointer: &str, message: impl Into<String>) -> ApiError {
    ApiError::InvalidModel(vec![FieldError { pointer: pointer.into(), message: message.into() }])
}

/// The name and URDF text of an upload; the pointer that a URDF error is reported at.
fn read_upload(body: UploadBody) -> Result<(Option<String>, String, &'static str), ApiError> {
    match body {
        UploadBody::Xml(bytes) => {
            let text = String::from_utf8(bytes.to_vec())
                .map_err(|e| invalid("", format!("the URDF must be UTF-8 text: {e}")))?;
            Ok((None, text, ""))
        }
        UploadBody::Json(bytes) => {
            let value: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| {
                ApiError::bad_request(
                    "malformed-json",
                    format!("the body is not valid JSON at line {}, column {}: {e}", e.line(), e.column()),
                )
            })?;
            let serde_json::Value::Object(mut obj) = value else {
                return Err(invalid("", "must be an object {\"name\"?, \"urdf\"}"));
            };
            let mut errors = Vec::new();
            for key in obj.keys().filter(|k| *k != "name" && *k != "urdf") {
                errors.push(FieldError {
                    pointer: format!("/{}", key.replace('~', "~0").replace('/', "~1")),
                    message: "unknown field; allowed: name, urdf".into(),
                });
            }
            let name = match obj.remove("name") {
                None | Some(serde_json::Value::Null) => None,
                Some(serde_json::Value::String(s)) => Some(s),
                Some(_) => {
                    errors.push(FieldError { pointer: "/name".into(), message: "must be a string or null".into() });
                    None
                }
            };
            let urdf = match obj.remove("urdf") {
                Some(serde_json::Value::String(s)) if s.chars().count() > MAX_URDF_BYTES => {
                    errors.push(FieldError {
                        pointer: "/urdf".into(),
                        message: format!(
                            "must be at most {MAX_URDF_BYTES} characters (512 KiB), got {}",
                            s.chars().count()
                        ),
                    });
                    None
                }
                Some(serde_json::Value::String(s)) => Some(s),
                Some(_) => {
                    errors.push(FieldError {
                        pointer: "/urdf".into(),
                        message: "must be a string (the URDF text)".into(),
                    });
                    None
                }
                None => {
                    errors.push(FieldError { pointer: "/urdf".into(), message: "is required (the URDF text)".into() });
                    None
                }
            };
            match urdf {
                Some(urdf) if errors.is_empty() => Ok((name, urdf, "/urdf")),
                _ => Err(ApiError::InvalidModel(errors)),
            }
        }
    }
}

fn check_name(name: &str) -> Result<(), ApiError> {
    let chars = name.chars().count();
    if name.trim().is_empty() || chars > MAX_NAME_CHARS || name.chars().any(char::is_control) {
        return Err(invalid(
            "/name",
            format!("must be 1 to {MAX_NAME_CHARS} characters, not blank, without control characters; got {chars}"),
        ));
    }
    Ok(())
}

fn with_location(status: StatusCode, model: Model) -> Response {
    let location = HeaderValue::from_str(&model.links.self_).ok();
    let mut res = (status, Json(model)).into_response();
    if let Some(loc) = location {
        res.headers_mut().insert(header::LOCATION, loc);
    }
    res
}

/// Upload a model (URDF).
///
/// The body is the URDF text as `application/xml`, or JSON `{"name"?: string, "urdf": string}`. The URDF is
/// parsed and checked (XML, an `<inertial>` on every moving link, no loop, positive-definite inertias, known
/// joint types, at most 64 actuated joints); an error names the element and its line. Meshes, visuals and
/// collisions are ignored. The name defaults to the URDF's `<robot name>` (always so for an XML body).
///
/// The same URDF text uploaded again under the same name is the same model: the answer is `200` with the model
/// stored first, and nothing is stored twice. A spec names the model by its `id`.
#[utoipa::path(
    post,
    path = "/models",
    tag = "models",
    operation_id = "upload_model",
    request_body(
        description = "The URDF (at most 512 KiB).",
        content(
            (UrdfText = "application/xml", example = json!("<robot name=\"r\">…</robot>")),
            (ModelUpload = "application/json"),
        ),
    ),
    responses(
        (status = 201, description = "Stored.", body = Model,
            headers(("Location" = String, description = "Path of the new model."))),
        (status = 200, description = "The same URDF text was uploaded before under the same name: that model.",
            body = Model, headers(("Location" = String, description = "Path of the model."))),
        (status = 400, description = "Malformed JSON.", body = Problem, content_type = "application/problem+json"),
        (status = 401, response = Unauthorized),
        (status = 413, description = "An XML body larger than 512 KiB, or a body over the service's body limit.", body = Problem,
            content_type = "application/problem+json"),
        (status = 415, description = "The body is neither `application/xml` nor `application/json`.", body = Problem,
            content_type = "application/problem+json"),
        (status = 422, description = "The URDF cannot be used (`errors[0].message` names the element and its \
            line; pointer `/urdf` for a JSON body, `\"\"` for an XML body), or a JSON field is invalid.",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database cannot store the model now (full disk, I/O error, file gone).",
            body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn upload_model(State(st): State<AppState>, body: UploadBody) -> Result<Response, ApiError> {
    let (name, urdf, pointer) = read_upload(body)?;
    if let Some(name) = &name {
        check_name(name)?;
    }
    // Parsing a URDF near the size limit is milliseconds of CPU: off the async threads.
    let (urdf, summary) = tokio::task::spawn_blocking(move || {
        registry::summarize(&urdf).map(|(parsed, summary)| (urdf, (parsed, summary)))
    })
    .await
    .map_err(|e| ApiError::Internal(anyhow::anyhow!("the URDF check panicked: {e}")))?
    .map(|(text, (_, summary))| (text, summary))
    .map_err(|e| invalid(pointer, e.0))?;
    let name = name.unwrap_or_else(|| summary.robot.clone());
    if name.trim().is_empty() || name.chars().count() > MAX_NAME_CHARS {
        return Err(invalid(
            pointer,
            format!("<robot name> must be 1 to {MAX_NAME_CHARS} characters to name the model; give a `name`"),
        ));
    }
    let new = NewModel {
        id: Uuid::now_v7(),
        name,
        urdf,
        summary: serde_json::to_string(&summary).map_err(|e| ApiError::Internal(e.into()))?,
        created_at: db::now(),
    };
    match st.store.insert_model(&new).await? {
        InsertModel::Created(row) => {
            tracing::info!(model_id = %row.id, name = %row.name, joints = summary.joints.len(), "model stored");
            Ok(with_location(StatusCode::CREATED, stored_model(row)?))
        }
        InsertModel::Existing(row) => Ok(with_location(StatusCode::OK, stored_model(row)?)),
    }
}

/// List models: the built-in ones first, then the uploaded ones, oldest first.
///
/// Page with `limit` and the `next_cursor` of the previous page.
#[utoipa::path(
    get,
    path = "/models",
    tag = "models",
    operation_id = "list_models",
    params(ModelListQuery),
    responses(
        (status = 200, description = "A page of models.", body = ModelList),
        (status = 400, description = "A query parameter is invalid (`limit` out of range, `cursor` not a model id).",
            body = Problem, content_type = "application/problem+json"),
    ),
)]
async fn list_models(
    State(st): State<AppState>,
    ApiQuery(q): ApiQuery<ModelListQuery>,
) -> Result<Json<ModelList>, ApiError> {
    let limit = LIST_PAGE.resolve(q.limit)?;
    let builtins = registry::builtin_summaries();
    // A cursor is the last id of the previous page: a built-in name (continue after it) or an uploaded id.
    let (first_builtin, after) = match q.cursor.as_deref() {
        None => (0, None),
        Some(c) => match named(c) {
            Ok(Named::Builtin(name, _)) => (builtins.iter().position(|(n, _)| *n == name).map_or(0, |i| i + 1), None),
            Ok(Named::Stored(id)) => (builtins.len(), Some(id)),
            Err(_) => {
                return Err(ApiError::bad_request(
                    "invalid-query",
                    format!("cursor must be the next_cursor of a previous page (a model id); got {c:?}"),
                ));
            }
        },
    };
    let want = limit as usize + 1;
    let mut items: Vec<Model> =
        builtins[first_builtin..].iter().take(want).map(|(name, s)| builtin_model(name, s)).collect();
    if items.len() < want {
        let rest = u32::try_from(want - items.len()).unwrap_or(LIST_PAGE.max + 1);
        for row in st.store.list_models(after, rest).await? {
            items.push(stored_model(row)?);
        }
    }
    let next_cursor = close_page(&mut items, limit, |m| m.id.clone());
    Ok(Json(ModelList { items, next_cursor }))
}

async fn load(st: &AppState, id: &str) -> Result<(Model, Option<String>), ApiError> {
    match named(id)? {
        Named::Builtin(name, summary) => Ok((builtin_model(name, summary), None)),
        Named::Stored(uuid) => {
            let row = st.store.get_model(uuid).await?.ok_or_else(|| not_found(id))?;
            let text = row.urdf.clone();
            Ok((stored_model(row)?, Some(text)))
        }
    }
}

/// Get a model by id or built-in name: its joints (in q order, with limits and masses), total mass, links.
#[utoipa::path(
    get,
    path = "/models/{id}",
    tag = "models",
    operation_id = "get_model",
    params(("id" = String, Path, description = "The id of an uploaded model, or a built-in name (`ur5`, `panda`, \
        `double_pendulum`, `paper_arm`).")),
    responses(
        (status = 200, description = "The model.", body = Model),
        (status = 404, response = ModelNotFound),
    ),
)]
async fn get_model(State(st): State<AppState>, ApiPath(id): ApiPath<String>) -> Result<Json<Model>, ApiError> {
    Ok(Json(load(&st, &id).await?.0))
}

/// Get a model's URDF text, as uploaded (or as built in).
#[utoipa::path(
    get,
    path = "/models/{id}/urdf",
    tag = "models",
    operation_id = "get_model_urdf",
    params(("id" = String, Path, description = "The id of an uploaded model, or a built-in name.")),
    responses(
        (status = 200, description = "The URDF.", body = UrdfText, content_type = "application/xml"),
        (status = 404, response = ModelNotFound),
    ),
)]
async fn get_model_urdf(State(st): State<AppState>, ApiPath(id): ApiPath<String>) -> Result<Response, ApiError> {
    let text = match named(&id)? {
        Named::Builtin(name, _) => foftsim_urdf::builtin(name).unwrap_or_default().to_owned(),
        Named::Stored(uuid) => st.store.get_model(uuid).await?.ok_or_else(|| not_found(&id))?.urdf,
    };
    Ok(([(header::CONTENT_TYPE, HeaderValue::from_static("application/xml"))], text).into_response())
}

/// Delete an uploaded model.
///
/// Refused (409) while any experiment — finished ones included, so that a stored result stays reproducible — or
/// any study names the model: delete those first. Built-in models cannot be deleted (409, type
/// `urn:foftsim:problem:builtin-model`).
#[utoipa::path(
    delete,
    path = "/models/{id}",
    tag = "models",
    operation_id = "delete_model",
    params(("id" = String, Path, description = "The id of an uploaded model.")),
    responses(
        (status = 204, description = "Deleted."),
        (status = 401, response = Unauthorized),
        (status = 404, response = ModelNotFound),
        (status = 409, description = "Experiments or studies name the model (`model-in-use`), or it is built in \
            (`builtin-model`).", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database cannot write now.", body = Problem,
            content_type = "application/problem+json"),
    ),
    security(("bearer" = [])),
)]
async fn delete_model(State(st): State<AppState>, ApiPath(id): ApiPath<String>) -> Result<StatusCode, ApiError> {
    let uuid = match named(&id)? {
        Named::Builtin(name, _) => {
            return Err(ApiError::conflict(
                "builtin-model",
                format!("model {name:?} is built into the service and cannot be deleted"),
            ));
        }
        Named::Stored(uuid) => uuid,
    };
    match st.store.delete_model(uuid).await? {
        DeleteModel::Deleted => {
            st.jobs.models().forget(uuid);
            tracing::info!(model_id = %uuid, "model deleted");
            Ok(StatusCode::NO_CONTENT)
        }
        DeleteModel::NotFound => Err(not_found(&id)),
        DeleteModel::InUse { experiments, studies } => Err(ApiError::conflict(
            "model-in-use",
            format!(
                "model {uuid} is named by {experiments} experiment(s) and {studies} study(ies); finished experiments \
                 count (their results stay reproducible): delete them first"
            ),
        )),
    }
}
