//! Models: `GET /api/v1/models[/{id}]`, `POST /api/v1/models` (a label topic as JSON, or an
//! ONNX model with its manifest as multipart, checked like `roadtruth model check` before it
//! is stored), `DELETE /api/v1/models/{id}` (refused while evaluations use it).

use std::path::Path;

use axum::Json;
use axum::extract::{FromRequest, Multipart, Request, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use roadtruth_evaluate::Model as ModelSpec;
use roadtruth_segmentation::golden::{GoldenReport, check_golden};
use roadtruth_segmentation::{Manifest, OnnxSegmenter, RuntimeOptions, SegError};
use roadtruth_store::{Model, ModelDeletion, ModelKind, NewModel};
use serde::{Deserialize, Serialize};
use tokio::io::AsyncWriteExt;
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiJson, ApiPath, check_name};
use crate::limits::{MANIFEST_LIMIT_BYTES, MODEL_LIMIT_BYTES};
use crate::page::Page;
use crate::problem::{ApiError, Problem};

/// Every model, oldest first, in one page (there are few).
#[utoipa::path(get, path = "/api/v1/models", operation_id = "list_models", tag = "models", responses((status = 200, body = Page<Model>)))]
pub async fn list(State(state): State<AppState>) -> Result<Json<Page<Model>>, ApiError> {
    Ok(Json(Page::all(state.store.models().await?)))
}

/// One model.
#[utoipa::path(get, path = "/api/v1/models/{id}", operation_id = "get_model", tag = "models",
    params(("id" = Uuid, Path, description = "The model's id")),
    responses((status = 200, body = Model), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Json<Model>, ApiError> {
    state
        .store
        .model(id)
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found("model", id))
}

/// A label-topic model, as JSON.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewLabelTopic {
    /// Must be `label_topic` (ONNX models come as multipart/form-data).
    pub kind: String,
    /// The recording topic carrying label images, e.g. `/segmentation/labels`.
    pub topic: String,
    /// A display name; the topic when absent.
    #[serde(default)]
    pub name: Option<String>,
}

/// The multipart form of an ONNX model (documentation only: the parts are read as a stream).
#[derive(Debug, utoipa::ToSchema)]
#[allow(dead_code)] // the schema of the form; the handler reads the parts one by one
pub struct NewOnnxForm {
    /// The manifest (TOML, models/README.md); its `onnx` path is replaced by the uploaded file.
    manifest: String,
    /// The ONNX weights.
    #[schema(value_type = String, format = Binary)]
    onnx: Vec<u8>,
    /// A display name; the manifest's `name` when absent.
    name: Option<String>,
}

/// A model stored, with the golden checks it passed (ONNX only).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct CreatedModel {
    #[serde(flatten)]
    pub model: Model,
    /// The manifest's golden cases as run on this server (empty for label topics).
    #[schema(value_type = Vec<Object>)]
    pub golden: Vec<GoldenReport>,
}

/// Stores a model: a label topic (`application/json`) or an ONNX model with its manifest
/// (`multipart/form-data`, parts `manifest`, `onnx`, optional `name`). An ONNX model is loaded
/// by ONNX Runtime and its manifest's golden cases run before anything is stored; a model
/// already stored (same kind and content) is returned with 200.
#[utoipa::path(post, path = "/api/v1/models", operation_id = "create_model", tag = "models",
    request_body(content(
        (NewLabelTopic = "application/json"),
        (NewOnnxForm = "multipart/form-data"))),
    responses(
        (status = 201, body = CreatedModel, description = "Stored; `Location` names it"),
        (status = 200, body = CreatedModel, description = "The same model was stored before"),
        (status = 415, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json", description = "The manifest is wrong, ONNX Runtime refused the model, or a golden case failed")))]
pub async fn create(State(state): State<AppState>, request: Request) -> Result<Response, ApiError> {
    let content_type = request
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    let (model, created, golden) = if content_type.starts_with("application/json") {
        let body = match ApiJson::<NewLabelTopic>::from_request(request, &state).await {
            Ok(ApiJson(body)) => body,
            Err(rejection) => return Ok(rejection.into_response()),
        };
        let (model, created) = label_topic(&state, body).await?;
        (model, created, Vec::new())
    } else if content_type.starts_with("multipart/form-data") {
        let multipart = Multipart::from_request(request, &state)
            .await
            .map_err(|e| ApiError::BadRequest(format!("multipart body: {}", e.body_text())))?;
        onnx(&state, multipart).await?
    } else {
        return Err(ApiError::UnsupportedMediaType(
            "a model is application/json (a label topic) or multipart/form-data (manifest + onnx)"
                .into(),
        ));
    };
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    let location = axum::http::HeaderValue::from_str(&format!("/api/v1/models/{}", model.id))
        .map_err(|e| ApiError::Internal(format!("location header: {e}")))?;
    Ok((
        status,
        [(header::LOCATION, location)],
        Json(CreatedModel { model, golden }),
    )
        .into_response())
}

async fn label_topic(state: &AppState, body: NewLabelTopic) -> Result<(Model, bool), ApiError> {
    if body.kind != ModelKind::LabelTopic.as_str() {
        return Err(ApiError::Unprocessable(format!(
            "kind {:?}: JSON creates `label_topic` models; send an ONNX model as multipart/form-data",
            body.kind
        )));
    }
    let topic = body.topic.as_str();
    check_name("topic", topic, 256)?;
    if !topic.starts_with('/') {
        return Err(ApiError::Unprocessable(format!(
            "topic {topic:?}: a topic name starts with `/`"
        )));
    }
    let name = body.name.as_deref().unwrap_or(topic);
    check_name("name", name, 256)?;
    Ok(state
        .store
        .add_model(&NewModel {
            name: name.to_owned(),
            kind: ModelKind::LabelTopic,
            identity: topic.to_owned(),
            manifest: None,
            object_key: None,
            sha256: None,
        })
        .await?)
}

/// Reads the form into a staging folder (the weights streamed to disk, never whole in memory),
/// checks the model, then stores it through the same code as `roadtruth add`.
async fn onnx(
    state: &AppState,
    mut form: Multipart,
) -> Result<(Model, bool, Vec<GoldenReport>), ApiError> {
    let staging = tempfile::tempdir()
        .map_err(|e| ApiError::Internal(format!("staging folder for a model: {e}")))?;
    let manifest_path = staging.path().join("manifest.toml");
    let onnx_path = staging.path().join("model.onnx");
    let (mut manifest_text, mut have_onnx, mut name) = (None, false, None);
    while let Some(mut field) = form
        .next_field()
        .await
        .map_err(|e| ApiError::BadRequest(format!("multipart body: {}", e.body_text())))?
    {
        match field.name().unwrap_or("") {
            "manifest" => {
                let bytes = field.bytes().await.map_err(|e| {
                    ApiError::BadRequest(format!("part `manifest`: {}", e.body_text()))
                })?;
                if bytes.len() > MANIFEST_LIMIT_BYTES {
                    return Err(ApiError::PayloadTooLarge(format!(
                        "part `manifest` is over {MANIFEST_LIMIT_BYTES} bytes"
                    )));
                }
                let text = String::from_utf8(bytes.to_vec()).map_err(|_| {
                    ApiError::Unprocessable("part `manifest` is not UTF-8 text".into())
                })?;
                manifest_text = Some(text);
            }
            "onnx" => {
                let mut file = tokio::fs::File::create(&onnx_path)
                    .await
                    .map_err(|e| ApiError::Internal(format!("staging the weights: {e}")))?;
                let mut written = 0usize;
                while let Some(chunk) = field
                    .chunk()
                    .await
                    .map_err(|e| ApiError::BadRequest(format!("part `onnx`: {}", e.body_text())))?
                {
                    written += chunk.len();
                    if written > MODEL_LIMIT_BYTES {
                        return Err(ApiError::PayloadTooLarge(format!(
                            "part `onnx` is over {MODEL_LIMIT_BYTES} bytes"
                        )));
                    }
                    file.write_all(&chunk)
                        .await
                        .map_err(|e| ApiError::Internal(format!("staging the weights: {e}")))?;
                }
                file.flush()
                    .await
                    .map_err(|e| ApiError::Internal(format!("staging the weights: {e}")))?;
                have_onnx = written > 0;
            }
            "name" => {
                let text = field
                    .text()
                    .await
                    .map_err(|e| ApiError::BadRequest(format!("part `name`: {}", e.body_text())))?;
                name = Some(text.trim().to_owned());
            }
            other => {
                return Err(ApiError::Unprocessable(format!(
                    "unknown part {other:?}; the parts are `manifest`, `onnx` and `name`"
                )));
            }
        }
    }
    let manifest_text = manifest_text
        .ok_or_else(|| ApiError::Unprocessable("part `manifest` is missing".into()))?;
    if !have_onnx {
        return Err(ApiError::Unprocessable(
            "part `onnx` (the weights) is missing or empty".into(),
        ));
    }
    if let Some(name) = &name {
        check_name("name", name, 256)?;
    }
    // The manifest names its weights by a path: here they are always the uploaded file.
    let mut table: toml::Table = manifest_text
        .parse()
        .map_err(|e| ApiError::Unprocessable(format!("manifest is not TOML: {e}")))?;
    table.insert("onnx".into(), toml::Value::String("model.onnx".into()));
    let rewritten = toml::to_string(&table)
        .map_err(|e| ApiError::Internal(format!("writing the manifest: {e}")))?;
    tokio::fs::write(&manifest_path, rewritten)
        .await
        .map_err(|e| ApiError::Internal(format!("staging the manifest: {e}")))?;

    let checked = manifest_path.clone();
    let golden = tokio::task::spawn_blocking(move || check(&checked))
        .await
        .map_err(|e| ApiError::Internal(format!("the model check panicked: {e}")))?
        .map_err(|e| seg_error(e, staging.path()))?;
    if let Some(failed) = golden.iter().find(|g| !g.passed) {
        let findings: Vec<String> = failed
            .findings
            .iter()
            .map(|f| format!("{}: {}", f.field, f.message))
            .collect();
        return Err(ApiError::Unprocessable(format!(
            "golden case {:?} failed: {}",
            failed.case,
            findings.join("; ")
        )));
    }
    let (model, created) = roadtruth_worker::submit::model(
        &state.store,
        &state.objects,
        &ModelSpec::Onnx(manifest_path),
        name.as_deref(),
    )
    .await
    .map_err(submit_error)?;
    Ok((model, created, golden))
}

/// What `roadtruth model check` does before its timing runs: load the manifest (checked against
/// the graph by ONNX Runtime) and run its golden cases.
fn check(manifest_path: &Path) -> Result<Vec<GoldenReport>, SegError> {
    let manifest = Manifest::load(manifest_path)?;
    let mut seg = OnnxSegmenter::new(&manifest, &RuntimeOptions::default())?;
    check_golden(&mut seg)
}

/// A failed check as the client sees it: the staging folder is ours, so its path is replaced.
fn seg_error(e: SegError, staging: &Path) -> ApiError {
    match e {
        SegError::Runtime(message) => ApiError::Dependency(message),
        SegError::Io { .. } => ApiError::Internal(e.to_string()),
        other => ApiError::Unprocessable(
            other
                .to_string()
                .replace(&staging.display().to_string(), "(upload)"),
        ),
    }
}

pub(crate) fn submit_error(e: roadtruth_worker::submit::SubmitError) -> ApiError {
    use roadtruth_worker::submit::SubmitError;
    match e {
        SubmitError::Input { message, .. } => ApiError::Unprocessable(message),
        SubmitError::Objects(e) => ApiError::from(e),
        SubmitError::Store(e) => ApiError::from(e),
    }
}

/// Deletes a model that no evaluation uses (its files in the object store too).
#[utoipa::path(delete, path = "/api/v1/models/{id}", operation_id = "delete_model", tag = "models",
    params(("id" = Uuid, Path, description = "The model's id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "Evaluations use the model")))]
pub async fn delete(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<StatusCode, ApiError> {
    match state.store.delete_model(id).await? {
        ModelDeletion::Deleted { object_key } => {
            if let Some(key) = object_key {
                match roadtruth_objects::ObjectKey::new(key) {
                    Ok(key) => {
                        if let Err(e) = state.objects.delete_prefix(&key).await {
                            // The row is gone; files left behind cost space, not correctness.
                            tracing::warn!(model = %id, error = %e, "model files not deleted");
                        }
                    }
                    Err(e) => tracing::warn!(model = %id, error = %e, "stored model key"),
                }
            }
            Ok(StatusCode::NO_CONTENT)
        }
        ModelDeletion::InUse { evaluations } => Err(ApiError::Conflict(format!(
            "model {id} is used by {evaluations} evaluation(s); delete those first"
        ))),
        ModelDeletion::Missing => Err(ApiError::not_found("model", id)),
    }
}
