//! `GET /api/v1/evaluations` and `GET /api/v1/evaluations/{id}`, with live progress.

use axum::Json;
use axum::extract::State;
use roadtruth_store::{Evaluation, EvaluationFilter};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiPath, ApiQuery, empty_as_none};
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

/// An evaluation in a list.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct EvaluationItem {
    #[serde(flatten)]
    pub evaluation: Evaluation,
    pub progress: Progress,
}

impl From<Evaluation> for EvaluationItem {
    fn from(evaluation: Evaluation) -> Self {
        Self {
            progress: Progress::of(&evaluation),
            evaluation,
        }
    }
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
            after: query.after,
            limit: i64::from(limit) + 1,
        })
        .await?;
    let page = Page::from_overfetch(fetched, limit, |e| e.id.to_string());
    Ok(Json(Page {
        items: page.items.into_iter().map(EvaluationItem::from).collect(),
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
