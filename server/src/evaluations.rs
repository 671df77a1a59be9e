//! Evaluations: list, get (with live progress), create, cancel. Their frames are in
//! [`crate::frames`], their live progress as events in [`crate::events`].

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use roadtruth_pipeline::params::Params;
use roadtruth_store::{Evaluation, EvaluationFilter};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiJson, ApiPath, ApiQuery, empty_as_none, has_nul};
use crate::page::{Page, page_size};
use crate::problem::{ApiError, Problem};

/// The statuses an evaluation can have (the `evaluations.status` check constraint).
pub const STATUSES: &[&str] = &["queued", "running", "succeeded", "failed", "cancelled"];

/// The query of the evaluations list.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Only evaluations of this recording.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub recording: Option<Uuid>,
    /// Only evaluations of this model.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub model: Option<Uuid>,
    /// Only evaluations with this status (one of [`STATUSES`]).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub status: Option<String>,
    /// Only evaluations of recordings with this tag.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub tag: Option<String>,
    /// The `next` of the previous page.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub after: Option<Uuid>,
    #[serde(default, deserialize_with = "empty_as_none")]
    pub limit: Option<u32>,
}

/// How far an evaluation has got.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Progress {
    pub frames_done: i64,
    /// `null` until the job has counted the recording's frames.
    pub frames_total: Option<i64>,
    /// `frames_done / frames_total` in 0..=1; 1 once succeeded; `null` when unknown.
    pub fraction: Option<f64>,
}

impl Progress {
    /// The progress of `e`.
    #[must_use]
    pub fn of(e: &Evaluation) -> Self {
        let fraction = if e.status == "succeeded" {
            Some(1.0)
        } else {
            e.frames_total
                .filter(|&total| total > 0)
                .map(|total| (e.frames_done as f64 / total as f64).clamp(0.0, 1.0))
        };
        Self {
            frames_done: e.frames_done,
            frames_total: e.frames_total,
            fraction,
        }
    }
}

/// An evaluation in a list, with the names of its recording and model (so that two
/// evaluations can be told apart without a look-up per row).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct EvaluationItem {
    #[serde(flatten)]
    pub evaluation: Evaluation,
    pub progress: Progress,
    /// The recording's display name.
    pub recording_name: Option<String>,
    /// The model's name.
    pub model_name: Option<String>,
}

impl From<Evaluation> for EvaluationItem {
    fn from(evaluation: Evaluation) -> Self {
        Self {
            progress: Progress::of(&evaluation),
            evaluation,
            recording_name: None,
            model_name: None,
        }
    }
}

/// The evaluations as list items, with their recordings' and models' names (one query).
pub(crate) async fn items(
    state: &AppState,
    evaluations: Vec<Evaluation>,
) -> Result<Vec<EvaluationItem>, ApiError> {
    let ids: Vec<Uuid> = evaluations.iter().map(|e| e.id).collect();
    let names: std::collections::HashMap<Uuid, (String, String)> = state
        .store
        .evaluation_names(&ids)
        .await?
        .into_iter()
        .map(|(id, recording, model)| (id, (recording, model)))
        .collect();
    Ok(evaluations
        .into_iter()
        .map(|e| {
            let (recording_name, model_name) = names
                .get(&e.id)
                .cloned()
                .map_or((None, None), |(r, m)| (Some(r), Some(m)));
            EvaluationItem {
                recording_name,
                model_name,
                ..EvaluationItem::from(e)
            }
        })
        .collect())
}

/// Evaluations, newest first, filtered.
#[utoipa::path(get, path = "/api/v1/evaluations", operation_id = "list_evaluations", tag = "evaluations", params(ListQuery),
    responses((status = 200, body = Page<EvaluationItem>)))]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<ListQuery>,
) -> Result<Json<Page<EvaluationItem>>, ApiError> {
    let limit = page_size(query.limit)?;
    if let Some(status) = &query.status
        && !STATUSES.contains(&status.as_str())
    {
        return Err(ApiError::BadRequest(format!(
            "status {status:?} is not one of {}",
            STATUSES.join(", ")
        )));
    }
    let fetched = state
        .store
        .evaluations(&EvaluationFilter {
            recording: query.recording,
            model: query.model,
            status: query.status,
            tag: query.tag,
            after: query.after,
            limit: i64::from(limit) + 1,
        })
        .await?;
    let page = Page::from_overfetch(fetched, limit, |e| e.id.to_string());
    Ok(Json(Page {
        items: items(&state, page.items).await?,
        next: page.next,
    }))
}

/// An evaluation with its parameters, results and the names of what it evaluated.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct EvaluationDetails {
    #[serde(flatten)]
    pub evaluation: Evaluation,
    pub progress: Progress,
    pub recording_name: Option<String>,
    pub model_name: Option<String>,
    /// The pipeline parameters.
    #[schema(value_type = Object)]
    pub params: serde_json::Value,
    /// The run's `summary.json`; `null` until it succeeded.
    #[schema(value_type = Option<Object>)]
    pub summary: Option<serde_json::Value>,
    /// Versions, hashes and inputs of the run; `null` until it succeeded.
    #[schema(value_type = Option<Object>)]
    pub provenance: Option<serde_json::Value>,
}

/// One evaluation.
#[utoipa::path(get, path = "/api/v1/evaluations/{id}", operation_id = "get_evaluation", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses((status = 200, body = EvaluationDetails), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Json<EvaluationDetails>, ApiError> {
    let (evaluation, details) = tokio::try_join!(
        state.store.evaluation(id),
        state.store.evaluation_details(id)
    )?;
    let (Some(evaluation), Some(details)) = (evaluation, details) else {
        return Err(ApiError::not_found("evaluation", id));
    };
    let (recording, model) = tokio::try_join!(
        state.store.recording(evaluation.recording_id),
        state.store.model(evaluation.model_id)
    )?;
    Ok(Json(EvaluationDetails {
        progress: Progress::of(&evaluation),
        evaluation,
        recording_name: recording.map(|r| r.name),
        model_name: model.map(|m| m.name),
        params: details.params,
        summary: details.summary,
        provenance: details.provenance,
    }))
}

/// An evaluation to run.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewEvaluationBody {
    /// The recording to evaluate.
    pub recording: Uuid,
    /// The model to score.
    pub model: Uuid,
    /// Pipeline parameters (the shape `roadtruth eval --print-default-params` prints, as
    /// JSON); what is left out takes its default. Absent: every default.
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub params: Option<serde_json::Value>,
    /// Which frames to evaluate (sets `params.sample`); absent: every frame. Frames sampled
    /// out are not rows; the evaluation's summary and provenance record the sampling.
    #[serde(default)]
    pub sampling: Option<SamplingBody>,
}

/// Frame sampling of an evaluation: at most one rule.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SamplingBody {
    /// Every n-th frame (≥ 1).
    #[serde(default)]
    pub every: Option<u64>,
    /// A frame each time the vehicle has travelled another this many metres (> 0), and one
    /// frame per stop.
    #[serde(default)]
    pub every_m: Option<f64>,
    /// A frame every this many seconds (> 0).
    #[serde(default)]
    pub every_s: Option<f64>,
}

impl SamplingBody {
    /// Applies the rule to `params.sample` (its other keys, e.g. the stop speed, stay).
    fn apply(self, params: &mut Params) -> Result<(), ApiError> {
        for (name, v) in [("every_m", self.every_m), ("every_s", self.every_s)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(ApiError::Unprocessable(format!(
                    "sampling.{name} must be a positive number, not {v}"
                )));
            }
        }
        let sample = &mut params.sample;
        sample.every = self.every.unwrap_or(1);
        sample.every_m = self.every_m.unwrap_or(0.0);
        sample.every_s = self.every_s.unwrap_or(0.0);
        Ok(())
    }
}

/// Starts an evaluation of a recording with a model, or returns the one that exists for the
/// same recording, model and parameters (queued again when it had failed or been cancelled).
#[utoipa::path(post, path = "/api/v1/evaluations", operation_id = "create_evaluation", tag = "evaluations",
    request_body = NewEvaluationBody,
    responses(
        (status = 202, body = EvaluationItem, description = "Queued; follow it at `Location` or its `/events`"),
        (status = 200, body = EvaluationItem, description = "The same evaluation was asked for before"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "The recording failed to index, so it cannot be evaluated"),
        (status = 422, body = Problem, content_type = "application/problem+json", description = "No such recording or model, parameters that are not valid, or a label topic that the indexed recording does not have or that carries no class-id images")))]
pub async fn create(
    State(state): State<AppState>,
    caller: crate::auth::Caller,
    ApiJson(body): ApiJson<NewEvaluationBody>,
) -> Result<Response, ApiError> {
    let mut params: Params = match body.params {
        None => Params::default(),
        Some(value) if has_nul(&value) => {
            return Err(ApiError::Unprocessable(
                "params hold a NUL character (\\u0000)".into(),
            ));
        }
        Some(value) if value.is_object() => serde_json::from_value(value)
            .map_err(|e| ApiError::Unprocessable(format!("params: {e}")))?,
        Some(other) => {
            return Err(ApiError::Unprocessable(format!(
                "params must be a JSON object of pipeline parameters, not {other}"
            )));
        }
    };
    if let Some(sampling) = body.sampling {
        sampling.apply(&mut params)?;
    }
    params
        .validate()
        .map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let (recording, model) = tokio::try_join!(
        state.store.recording(body.recording),
        state.store.model(body.model)
    )?;
    let recording = recording.ok_or_else(|| {
        ApiError::Unprocessable(format!("recording {} does not exist", body.recording))
    })?;
    let model = model
        .ok_or_else(|| ApiError::Unprocessable(format!("model {} does not exist", body.model)))?;
    if model.kind == "label_topic"
        && let Some((Some(summary), _)) = state.store.recording_details(recording.id).await?
        && let Ok(summary) = serde_json::from_value::<roadtruth_evaluate::RecordingSummary>(summary)
    {
        // Checked here when the recording is indexed (else by the worker, as a failure): an
        // evaluation whose every frame would be `no_prediction` is not started.
        roadtruth_evaluate::check_label_topic(&model.identity, &summary).map_err(|message| {
            ApiError::Unprocessable(format!("model {} ({}): {message}", model.id, model.name))
        })?;
    }
    if recording.status == "failed" {
        return Err(ApiError::Conflict(format!(
            "recording {} failed to index ({}); upload it again once fixed",
            recording.id,
            recording.error.as_deref().unwrap_or("no error kept")
        )));
    }
    let (evaluation, created) =
        roadtruth_worker::submit::evaluation(&state.store, &recording, &model, &params)
            .await
            .map_err(crate::models::submit_error)?;
    let status = if created {
        // Who started it may delete it.
        state
            .store
            .set_evaluation_owner(evaluation.id, &caller.token.to_string())
            .await?;
        StatusCode::ACCEPTED
    } else {
        StatusCode::OK
    };
    let location = HeaderValue::from_str(&format!("/api/v1/evaluations/{}", evaluation.id))
        .map_err(|e| ApiError::Internal(format!("location header: {e}")))?;
    let item = EvaluationItem {
        recording_name: Some(recording.name.clone()),
        model_name: Some(model.name.clone()),
        ..EvaluationItem::from(evaluation)
    };
    Ok((status, [(header::LOCATION, location)], Json(item)).into_response())
}

/// Cancels a queued evaluation at once, a running one at its worker's next heartbeat (a few
/// seconds); frames already written stay.
#[utoipa::path(post, path = "/api/v1/evaluations/{id}/cancel", operation_id = "cancel_evaluation", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses(
        (status = 202, body = EvaluationItem, description = "Cancelled, or asked to cancel (a running job stops at its next heartbeat)"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "The evaluation is already finished")))]
pub async fn cancel(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<(StatusCode, Json<EvaluationItem>), ApiError> {
    if state.store.evaluation(id).await?.is_none() {
        return Err(ApiError::not_found("evaluation", id));
    }
    let asked = state.store.cancel_evaluation(id).await?;
    let evaluation = state
        .store
        .evaluation(id)
        .await?
        .ok_or_else(|| ApiError::not_found("evaluation", id))?;
    if !asked {
        return Err(ApiError::Conflict(format!(
            "evaluation {id} is {}; only a queued or running evaluation can be cancelled",
            evaluation.status
        )));
    }
    let item = items(&state, vec![evaluation])
        .await?
        .pop()
        .ok_or_else(|| ApiError::not_found("evaluation", id))?;
    Ok((StatusCode::ACCEPTED, Json(item)))
}

/// Deletes a finished, failed or cancelled evaluation with its frames and overlays: the
/// uploader that started it, or an admin. A model whose evaluations are all deleted can then
/// be deleted too.
#[utoipa::path(delete, path = "/api/v1/evaluations/{id}", operation_id = "delete_evaluation", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 403, body = Problem, content_type = "application/problem+json", description = "An uploader token that did not start it"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "It is queued or running: cancel it first")))]
pub async fn delete(
    State(state): State<AppState>,
    caller: crate::auth::Caller,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<StatusCode, ApiError> {
    let token = caller.token.to_string();
    let deletion = state
        .store
        .delete_evaluation(id, crate::recordings::deleter(&caller, &token))
        .await?;
    crate::recordings::finish_deletion(&state, deletion, "evaluation", id).await
}
