//! `GET /api/v1/recordings` and `GET /api/v1/recordings/{id}`.

use axum::Json;
use axum::extract::State;
use roadtruth_store::Recording;
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiPath, ApiQuery, empty_as_none};
use crate::page::{Page, page_size};
use crate::problem::{ApiError, Problem};

/// The query of the recordings list.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// The `next` of the previous page.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub after: Option<Uuid>,
    #[serde(default, deserialize_with = "empty_as_none")]
    pub limit: Option<u32>,
}

/// Recordings, newest first.
#[utoipa::path(get, path = "/api/v1/recordings", operation_id = "list_recordings", tag = "recordings", params(ListQuery),
    responses((status = 200, body = Page<Recording>)))]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<ListQuery>,
) -> Result<Json<Page<Recording>>, ApiError> {
    let limit = page_size(query.limit)?;
    let fetched = state
        .store
        .recordings(query.after, i64::from(limit) + 1)
        .await?;
    Ok(Json(Page::from_overfetch(fetched, limit, |r| {
        r.id.to_string()
    })))
}

/// A recording with what its index job found.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RecordingDetails {
    #[serde(flatten)]
    pub recording: Recording,
    /// The summary of the index job (topics, sensors, duration …); `null` until indexed.
    #[schema(value_type = Option<Object>)]
    pub summary: Option<serde_json::Value>,
    /// The GNSS track, a GeoJSON LineString (WGS 84); `null` without one.
    #[schema(value_type = Option<Object>)]
    pub track: Option<serde_json::Value>,
}

/// One recording.
#[utoipa::path(get, path = "/api/v1/recordings/{id}", operation_id = "get_recording", tag = "recordings",
    params(("id" = Uuid, Path, description = "The recording's id")),
    responses((status = 200, body = RecordingDetails), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Json<RecordingDetails>, ApiError> {
    let (recording, details) =
        tokio::try_join!(state.store.recording(id), state.store.recording_details(id))?;
    let (Some(recording), Some((summary, track))) = (recording, details) else {
        return Err(ApiError::not_found("recording", id));
    };
    Ok(Json(RecordingDetails {
        recording,
        summary,
        track,
    }))
}
