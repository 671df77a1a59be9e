//! `GET /api/v1/evaluations/{id}/frames.geojson`: every geolocated frame as an RFC 7946
//! FeatureCollection, streamed page by page from the store, so a drive of a million frames
//! costs one page of memory.

use axum::extract::State;
use axum::response::Response;
use uuid::Uuid;

use crate::AppState;
use crate::export::{FEATURE_COLLECTION, download, paged};
use crate::extract::ApiPath;
use crate::limits::EXPORT_PAGE_FRAMES;
use crate::problem::{ApiError, Problem};

/// The media type of GeoJSON (RFC 7946 §12).
pub const GEO_JSON: &str = "application/geo+json";

/// The frames of an evaluation, in frame order, each Feature's properties every stored field.
#[utoipa::path(get, path = "/api/v1/evaluations/{id}/frames.geojson", operation_id = "evaluation_frames_geojson", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses(
        (status = 200, description = "An RFC 7946 FeatureCollection of Points (WGS 84)", content_type = "application/geo+json", body = Object),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn geojson(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Response, ApiError> {
    if state.store.evaluation(id).await?.is_none() {
        return Err(ApiError::not_found("evaluation", id));
    }
    let store = state.store;
    let body = paged(FEATURE_COLLECTION, "frames.geojson", move |after| {
        let store = store.clone();
        async move { store.frame_features(id, after, EXPORT_PAGE_FRAMES).await }
    });
    download(GEO_JSON, &format!("evaluation-{id}.geojson"), body)
}
