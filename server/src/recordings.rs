//! Recordings: list, get, and `PATCH` of the name, tags and manual conditions.

use axum::Json;
use axum::extract::State;
use roadtruth_store::Recording;
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiJson, ApiPath, ApiQuery, check_name, empty_as_none, has_nul};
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

/// What a client may change of a recording: its display name, tags and manual conditions.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RecordingUpdate {
    /// A display name (1–256 characters).
    #[serde(default)]
    pub name: Option<String>,
    /// The tags, replacing the old ones (at most 32, each 1–64 characters).
    #[serde(default)]
    pub tags: Option<Vec<String>>,
    /// Conditions noted by hand (weather, light, road works …), a JSON object replacing the
    /// old one (at most 16 KiB).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub conditions: Option<serde_json::Value>,
}

/// Limits of [`RecordingUpdate`].
pub const MAX_TAGS: usize = 32;
pub const MAX_TAG_CHARS: usize = 64;
pub const MAX_CONDITIONS_BYTES: usize = 16 * 1024;

impl RecordingUpdate {
    fn validate(&self) -> Result<(), ApiError> {
        if let Some(name) = &self.name {
            check_name("name", name, 256)?;
        }
        if let Some(tags) = &self.tags {
            if tags.len() > MAX_TAGS {
                return Err(ApiError::Unprocessable(format!(
                    "{} tags; at most {MAX_TAGS}",
                    tags.len()
                )));
            }
            for tag in tags {
                check_name("tag", tag, MAX_TAG_CHARS)?;
            }
        }
        if let Some(conditions) = &self.conditions {
            if !conditions.is_object() {
                return Err(ApiError::Unprocessable(
                    "conditions must be a JSON object, e.g. {\"weather\": \"overcast\"}".into(),
                ));
            }
            if has_nul(conditions) {
                return Err(ApiError::Unprocessable(
                    "conditions hold a NUL character (\\u0000), which cannot be stored".into(),
                ));
            }
            if conditions.to_string().len() > MAX_CONDITIONS_BYTES {
                return Err(ApiError::Unprocessable(format!(
                    "conditions are over {MAX_CONDITIONS_BYTES} bytes"
                )));
            }
        }
        Ok(())
    }
}

/// Changes a recording's name, tags or manual conditions (what is absent stays).
#[utoipa::path(patch, path = "/api/v1/recordings/{id}", operation_id = "update_recording", tag = "recordings",
    params(("id" = Uuid, Path, description = "The recording's id")),
    request_body = RecordingUpdate,
    responses((status = 200, body = Recording),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json")))]
pub async fn update(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiJson(body): ApiJson<RecordingUpdate>,
) -> Result<Json<Recording>, ApiError> {
    body.validate()?;
    let mut tags = body.tags;
    if let Some(tags) = &mut tags {
        tags.sort();
        tags.dedup();
    }
    state
        .store
        .update_recording(
            id,
            body.name.as_deref(),
            tags.as_deref(),
            body.conditions.as_ref(),
        )
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found("recording", id))
}

/// Deletes a recording with its evaluations, their frames and overlays, and its file: the
/// uploader that stored it, or an admin.
#[utoipa::path(delete, path = "/api/v1/recordings/{id}", operation_id = "delete_recording", tag = "recordings",
    params(("id" = Uuid, Path, description = "The recording's id")),
    responses(
        (status = 204, description = "Deleted, with every evaluation of it"),
        (status = 403, body = Problem, content_type = "application/problem+json", description = "An uploader token that did not upload it"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "It is being indexed, or an evaluation of it is queued or running")))]
pub async fn delete(
    State(state): State<AppState>,
    caller: crate::auth::Caller,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<axum::http::StatusCode, ApiError> {
    let token = caller.token.to_string();
    let deletion = state
        .store
        .delete_recording(id, deleter(&caller, &token))
        .await?;
    finish_deletion(&state, deletion, "recording", id).await
}

/// Who deletes: an admin anything, an uploader what its token stored.
pub(crate) fn deleter<'a>(
    caller: &crate::auth::Caller,
    token: &'a str,
) -> roadtruth_store::Deleter<'a> {
    if caller.role == roadtruth_store::tokens::Role::Admin {
        roadtruth_store::Deleter::Admin
    } else {
        roadtruth_store::Deleter::Owner(token)
    }
}

/// After the rows: the files, and the answers kept in memory (tiles, region statistics). A
/// file that cannot be removed is logged and left (space, not correctness).
pub(crate) async fn finish_deletion(
    state: &AppState,
    deletion: roadtruth_store::Deletion,
    what: &'static str,
    id: Uuid,
) -> Result<axum::http::StatusCode, ApiError> {
    use roadtruth_store::Deletion;
    match deletion {
        Deletion::Deleted { prefixes } => {
            for prefix in prefixes {
                let key = match roadtruth_objects::ObjectKey::new(prefix.trim_end_matches('/')) {
                    Ok(key) => key,
                    Err(e) => {
                        tracing::warn!(%id, error = %e, "stored object key");
                        continue;
                    }
                };
                let removed = if prefix.ends_with('/') {
                    state.objects.delete_prefix(&key).await
                } else {
                    state.objects.delete(&key).await
                };
                if let Err(e) = removed
                    && !e.is_not_found()
                {
                    tracing::warn!(%id, key = %key.as_str(), error = %e, "{what} files not deleted");
                }
            }
            state.tiles.clear();
            state.stats.clear();
            state.frames.clear();
            Ok(axum::http::StatusCode::NO_CONTENT)
        }
        Deletion::Busy(why) => Err(ApiError::Conflict(why)),
        Deletion::NotOwner => Err(ApiError::ForbiddenOwner(format!(
            "{what} {id} was stored by another token: an uploader deletes only its own, an admin any"
        ))),
        Deletion::Missing => Err(ApiError::not_found(what, id)),
    }
}
