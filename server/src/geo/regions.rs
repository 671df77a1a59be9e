//! Saved regions (`POST`/`GET`/`DELETE /api/v1/regions…`), their frames as GeoJSON, and the
//! statistics of any area (`POST /api/v1/regions/stats`).

use std::fmt::Write as _;
use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use roadtruth_store::area::Area;
use roadtruth_store::kept_frames::AreaRings;
use roadtruth_store::{AreaStats, Evaluation, Region};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use uuid::Uuid;

use crate::AppState;
use crate::export::{FEATURE_COLLECTION, download, paged};
use crate::extract::{ApiJson, ApiPath, ApiQuery, empty_as_none};
use crate::frames::GEO_JSON;
use crate::geo::{area, bbox_of, evaluation_exists};
use crate::limits::{EXPORT_PAGE_FRAMES, MAX_STATS_EVALUATIONS};
use crate::page::{Page, page_size};
use crate::problem::{ApiError, Problem};

/// A region to save.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewRegion {
    /// 1–256 characters, unique.
    pub name: String,
    /// A GeoJSON Polygon or MultiPolygon (WGS 84), valid (`ST_IsValid`), at most 10 000
    /// vertices.
    #[schema(value_type = Object)]
    pub geometry: Value,
}

/// A saved region with its geometry.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RegionDetails {
    #[serde(flatten)]
    pub region: Region,
    /// A GeoJSON MultiPolygon (WGS 84).
    #[schema(value_type = Object)]
    pub geometry: Value,
}

/// Saves a region.
#[utoipa::path(post, path = "/api/v1/regions", operation_id = "create_region", tag = "regions",
    request_body = NewRegion,
    responses(
        (status = 201, body = RegionDetails, description = "Saved"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "The name is taken")))]
pub async fn create(
    State(state): State<AppState>,
    ApiJson(new): ApiJson<NewRegion>,
) -> Result<Response, ApiError> {
    let shape = state.store.shape(&new.geometry).await?;
    let region = state.store.add_region(&new.name, &shape).await?;
    let details = details(&state, region.id).await?;
    Ok((StatusCode::CREATED, Json(details)).into_response())
}

/// The query of the regions list.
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

/// Saved regions, oldest first, without their geometry (`GET /regions/{id}` has it).
#[utoipa::path(get, path = "/api/v1/regions", operation_id = "list_regions", tag = "regions", params(ListQuery),
    responses((status = 200, body = Page<Region>)))]
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<ListQuery>,
) -> Result<Json<Page<Region>>, ApiError> {
    let limit = page_size(query.limit)?;
    let fetched = state
        .store
        .regions(query.after, i64::from(limit) + 1)
        .await?;
    Ok(Json(Page::from_overfetch(fetched, limit, |r| {
        r.id.to_string()
    })))
}

async fn details(state: &AppState, id: Uuid) -> Result<RegionDetails, ApiError> {
    let (region, geometry) = state
        .store
        .region(id)
        .await?
        .ok_or_else(|| ApiError::not_found("region", id))?;
    Ok(RegionDetails { region, geometry })
}

/// One region with its geometry.
#[utoipa::path(get, path = "/api/v1/regions/{id}", operation_id = "get_region", tag = "regions",
    params(("id" = Uuid, Path, description = "The region's id")),
    responses((status = 200, body = RegionDetails), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Json<RegionDetails>, ApiError> {
    Ok(Json(details(&state, id).await?))
}

/// Deletes a region.
#[utoipa::path(delete, path = "/api/v1/regions/{id}", operation_id = "delete_region", tag = "regions",
    params(("id" = Uuid, Path, description = "The region's id")),
    responses((status = 204, description = "Deleted"), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn delete(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<StatusCode, ApiError> {
    if state.store.delete_region(id).await? {
        // A kept answer for the region must not outlive it (it would be served, not a 404).
        state.stats.clear();
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found("region", id))
    }
}

/// The query of a region's frames export.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct RegionFramesQuery {
    /// The evaluation whose frames to export.
    pub evaluation: Uuid,
}

/// The frames of an evaluation inside a saved region, as frames.geojson writes them.
#[utoipa::path(get, path = "/api/v1/regions/{id}/frames.geojson", operation_id = "region_frames_geojson", tag = "regions",
    params(("id" = Uuid, Path, description = "The region's id"), RegionFramesQuery),
    responses(
        (status = 200, description = "An RFC 7946 FeatureCollection of Points (WGS 84)", content_type = "application/geo+json", body = Object),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn frames_geojson(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiQuery(query): ApiQuery<RegionFramesQuery>,
) -> Result<Response, ApiError> {
    let evaluation = query.evaluation;
    evaluation_exists(&state.store, evaluation).await?;
    state
        .store
        .check_area(&roadtruth_store::area::Area::Region(id))
        .await?;
    let store = state.store;
    let body = paged(FEATURE_COLLECTION, "region frames.geojson", move |after| {
        let store = store.clone();
        async move {
            store
                .region_frame_features(id, evaluation, after, EXPORT_PAGE_FRAMES)
                .await
        }
    });
    download(
        GEO_JSON,
        &format!("region-{id}-evaluation-{evaluation}.geojson"),
        body,
    )
}

/// Which area, and which evaluations, to summarise: exactly one of `polygon`, `bbox` and
/// `region`.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatsRequest {
    /// A GeoJSON Polygon or MultiPolygon (WGS 84).
    #[schema(value_type = Option<Object>)]
    pub polygon: Option<Value>,
    /// `[minlon, minlat, maxlon, maxlat]`.
    #[schema(value_type = Option<Vec<f64>>)]
    pub bbox: Option<[f64; 4]>,
    /// A saved region's id.
    pub region: Option<Uuid>,
    /// The evaluations, 1 to 50; the answer keeps their order.
    pub evaluations: Vec<Uuid>,
}

/// The statistics of an area, per evaluation.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct StatsResponse {
    pub evaluations: Vec<AreaStats>,
}

/// Per evaluation, the frames inside the area: totals, band counts, mean, median and 10th
/// percentile of validation_pct (interpolated), the 1 % histogram, unscored frames by reason.
/// Over evaluations that have all succeeded, the answer is made from their frames kept in
/// memory (`AppState::frames`) and kept itself (`AppState::stats`) until one of them runs
/// again.
#[utoipa::path(post, path = "/api/v1/regions/stats", operation_id = "region_stats", tag = "regions",
    request_body = StatsRequest,
    responses(
        (status = 200, body = StatsResponse),
        (status = 404, body = Problem, content_type = "application/problem+json", description = "An evaluation or the region does not exist")))]
pub async fn stats(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<StatsRequest>,
) -> Result<Response, ApiError> {
    let n = request.evaluations.len();
    if n == 0 || n > MAX_STATS_EVALUATIONS {
        return Err(ApiError::BadRequest(format!(
            "evaluations lists {n}; 1 to {MAX_STATS_EVALUATIONS} are allowed"
        )));
    }
    let bbox = request.bbox.map(bbox_of).transpose()?;
    let area = area(
        &state.store,
        bbox,
        request.polygon.as_ref(),
        request.region,
        true,
    )
    .await?
    .ok_or_else(|| ApiError::BadRequest("an area is needed".into()))?;
    let found = state.store.evaluations_by_id(&request.evaluations).await?;
    let key = stats_key(&found, &request.evaluations, &area);
    if let Some(kept) = key.as_ref().and_then(|k| state.stats.get(k)) {
        return Ok(json_bytes(kept));
    }
    // Over succeeded evaluations, from their frames in memory; otherwise (or when one of them
    // ran again meanwhile) by the statement.
    let from_memory = if key.is_some() {
        from_kept_frames(&state, &found, &request.evaluations, &area).await?
    } else {
        None
    };
    let evaluations = match from_memory {
        Some(evaluations) => evaluations,
        None => state.store.area_stats(&request.evaluations, &area).await?,
    };
    let body = Bytes::from(
        serde_json::to_vec(&StatsResponse { evaluations })
            .map_err(|e| ApiError::Internal(format!("statistics as JSON: {e}")))?,
    );
    if let Some(key) = key {
        state.stats.put(key, body.clone());
    }
    Ok(json_bytes(body))
}

/// The statistics of `area` over `ids`, every one of them found `succeeded` (in `found`), from
/// their frames kept in memory ([`super::frame_cache`]), read now when not held. `None` when
/// nothing may be kept, or when an evaluation's frames, read now, are no longer of the run
/// state the request found (it ran again meanwhile): the caller asks the statement.
async fn from_kept_frames(
    state: &AppState,
    found: &[Evaluation],
    ids: &[Uuid],
    area: &Area,
) -> Result<Option<Vec<AreaStats>>, ApiError> {
    if !state.frames.enabled() {
        return Ok(None);
    }
    let mut frames = Vec::with_capacity(ids.len());
    for id in ids {
        let Some(e) = found.iter().find(|e| e.id == *id) else {
            return Ok(None);
        };
        let run = super::run_state(e);
        if let Some(kept) = state.frames.get(*id, &run) {
            frames.push(kept);
            continue;
        }
        let _reading = state.frames.reading().await;
        if let Some(kept) = state.frames.get(*id, &run) {
            frames.push(kept);
            continue;
        }
        let Some(read) = state.store.kept_frames(*id).await? else {
            return Ok(None);
        };
        if read.evaluation.status != "succeeded" || super::run_state(&read.evaluation) != run {
            return Ok(None);
        }
        let read = Arc::new(read);
        state.frames.put(*id, run, Arc::clone(&read));
        frames.push(read);
    }
    let rings = match area {
        Area::Bbox(b) => AreaRings::of_bbox(b),
        Area::Shape(shape) => AreaRings::of_shape(shape),
        Area::Region(id) => state.store.region_rings(*id).await?,
    };
    let stats = roadtruth_store::cpu::heavy(|| {
        frames
            .iter()
            .map(|f| f.area_stats(&rings))
            .collect::<Result<Vec<_>, _>>()
    })?;
    Ok(Some(stats))
}

fn json_bytes(body: Bytes) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        body,
    )
        .into_response()
}

/// The key the statistics of `area` over `ids` are kept under, when every one of the
/// evaluations has succeeded: their frames no longer change until they run again, and a run
/// moves the state named in the key ([`super::run_state`], as in the tiles' ETag). `None` (not
/// kept) otherwise.
fn stats_key(found: &[Evaluation], ids: &[Uuid], area: &Area) -> Option<String> {
    let mut text = String::from("stats-v1");
    for id in ids {
        let e = found.iter().find(|e| e.id == *id)?;
        if e.status != "succeeded" {
            return None;
        }
        let _ = write!(text, "|{}", super::run_state(e));
    }
    // Saved regions never change (they are created and deleted, not edited; a deletion forgets
    // every kept answer).
    match area {
        Area::Bbox(b) => {
            let _ = write!(text, "|bbox:{:?}", b.corners());
        }
        Area::Shape(shape) => {
            let _ = write!(text, "|shape:{}", shape.geojson());
        }
        Area::Region(id) => {
            let _ = write!(text, "|region:{id}");
        }
    }
    Some(roadtruth_store::sha256_hex(text.as_bytes()))
}
