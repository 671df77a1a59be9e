//! `GET /api/v1/evaluations/{id}/frames` (filters in the query), `POST
//! /api/v1/evaluations/{id}/frames/search` (the same filters in a JSON body, for polygons too
//! long for a URL) and `GET /api/v1/evaluations/{id}/frames.csv` (every frame, streamed).

use axum::Json;
use axum::extract::State;
use axum::response::Response;
use bytes::Bytes;
use roadtruth_store::FrameFilter;
use roadtruth_store::search::CSV_FIELDS;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use uuid::Uuid;

use crate::AppState;
use crate::export::{Frame, download, paged};
use crate::extract::{ApiJson, ApiPath, ApiQuery, empty_as_none};
use crate::geo::{
    POSITION_SOURCES, SHADOW_CLASSES, SUGGESTED_CONDITIONS, area, bbox_of, check_known, comma_list,
    evaluation_exists, parse_bbox, parse_geometry,
};
use crate::limits::EXPORT_PAGE_FRAMES;
use crate::page::{Page, page_size};
use crate::problem::{ApiError, Problem};

/// The filters of the frames list, in the query. Lists are comma-separated; every filter is
/// optional and they combine with AND.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct FramesQuery {
    /// `minlon,minlat,maxlon,maxlat` (WGS 84 degrees, min ≤ max).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub bbox: Option<String>,
    /// A GeoJSON Polygon or MultiPolygon geometry (URL-encoded JSON); refused when not valid
    /// (`ST_IsValid`), e.g. self-intersecting.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub polygon: Option<String>,
    /// A saved region's id.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub region: Option<Uuid>,
    /// Bands, e.g. `3,4` (1: ≥ 95 %, 2: 90–95, 3: 85–90, 4: < 85).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub band: Option<String>,
    /// Least validation_pct (inclusive); unscored frames never pass a score bound.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub min_pct: Option<f64>,
    /// Greatest validation_pct (inclusive).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub max_pct: Option<f64>,
    /// Computed shadow classes: `none`, `moderate`, `strong`, `full` (the road wholly in shade).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub shadow_class: Option<String>,
    /// Suggested condition classes: `good_quality`, `poor_exposure`, `direct_sunlight`.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub suggested_condition: Option<String>,
    /// Whether the sun is in the camera's view.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub sun_in_view: Option<bool>,
    /// Position sources: `gnss`, `dead_reckoning`, `none`.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub position_source: Option<String>,
    /// `true`: only unscored frames; `false`: only scored ones.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub unscored: Option<bool>,
    /// The `next` of the previous page (a frame index).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub after: Option<u64>,
    #[serde(default, deserialize_with = "empty_as_none")]
    pub limit: Option<u32>,
}

/// The filters of the frames list, as a JSON body: the query's filters with lists as arrays,
/// the bbox as four numbers and the polygon as a GeoJSON object.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameSearch {
    /// `[minlon, minlat, maxlon, maxlat]` (WGS 84 degrees).
    #[schema(value_type = Option<Vec<f64>>)]
    pub bbox: Option<[f64; 4]>,
    /// A GeoJSON Polygon or MultiPolygon geometry.
    #[schema(value_type = Option<Object>)]
    pub polygon: Option<Value>,
    /// A saved region's id.
    pub region: Option<Uuid>,
    pub band: Option<Vec<u8>>,
    pub min_pct: Option<f64>,
    pub max_pct: Option<f64>,
    pub shadow_class: Option<Vec<String>>,
    pub suggested_condition: Option<Vec<String>>,
    pub sun_in_view: Option<bool>,
    pub position_source: Option<Vec<String>>,
    pub unscored: Option<bool>,
    pub after: Option<u64>,
    pub limit: Option<u32>,
}

impl FramesQuery {
    fn into_search(self) -> Result<FrameSearch, ApiError> {
        let list = |what: &str, v: Option<String>| v.map(|t| comma_list(what, &t)).transpose();
        Ok(FrameSearch {
            bbox: self
                .bbox
                .map(|b| parse_bbox(&b).map(|b| b.corners()))
                .transpose()?,
            polygon: self
                .polygon
                .map(|p| parse_geometry("polygon", &p))
                .transpose()?,
            region: self.region,
            band: self.band.map(|b| comma_list("band", &b)).transpose()?,
            min_pct: self.min_pct,
            max_pct: self.max_pct,
            shadow_class: list("shadow_class", self.shadow_class)?,
            suggested_condition: list("suggested_condition", self.suggested_condition)?,
            sun_in_view: self.sun_in_view,
            position_source: list("position_source", self.position_source)?,
            unscored: self.unscored,
            after: self.after,
            limit: self.limit,
        })
    }
}

/// A page of frames.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct FramesPage {
    /// Frames: every stored column, the position as a GeoJSON Point in `geom` (null without
    /// one).
    #[schema(value_type = Vec<Object>)]
    pub items: Vec<Value>,
    /// The `after` of the next page; null on the last.
    pub next: Option<String>,
}

/// Frames of an evaluation that pass every filter, in frame order, a page at a time.
#[utoipa::path(get, path = "/api/v1/evaluations/{id}/frames", operation_id = "list_evaluation_frames", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id"), FramesQuery),
    responses(
        (status = 200, description = "A page of frames (`next` is the `after` of the following page)", body = FramesPage),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn list(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiQuery(query): ApiQuery<FramesQuery>,
) -> Result<Json<FramesPage>, ApiError> {
    let search = query.into_search()?;
    Ok(Json(frames_page(&state, id, search).await?))
}

/// The frames list with its filters in a JSON body (a polygon of many vertices fits here).
#[utoipa::path(post, path = "/api/v1/evaluations/{id}/frames/search", operation_id = "search_evaluation_frames", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    request_body = FrameSearch,
    responses(
        (status = 200, description = "A page of frames (`next` goes into the body's `after`)", body = FramesPage),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn search(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiJson(search): ApiJson<FrameSearch>,
) -> Result<Json<FramesPage>, ApiError> {
    Ok(Json(frames_page(&state, id, search).await?))
}

async fn frames_page(
    state: &AppState,
    id: Uuid,
    search: FrameSearch,
) -> Result<FramesPage, ApiError> {
    let limit = page_size(search.limit)?;
    let after = search
        .after
        .map(|a| {
            i64::try_from(a).map_err(|_| ApiError::BadRequest(format!("after {a} is too large")))
        })
        .transpose()?;
    evaluation_exists(&state.store, id).await?;
    let filter = filter(&state.store, search).await?;
    let fetched = state
        .store
        .search_frames(id, &filter, after, i64::from(limit) + 1)
        .await?;
    let page = Page::from_overfetch(fetched, limit, |(index, _)| index.to_string());
    Ok(FramesPage {
        items: page.items.into_iter().map(|(_, frame)| frame).collect(),
        next: page.next,
    })
}

/// The store's filter from the request's, each value checked.
async fn filter(store: &roadtruth_store::Store, s: FrameSearch) -> Result<FrameFilter, ApiError> {
    let bbox = s.bbox.map(bbox_of).transpose()?;
    let area = area(store, bbox, s.polygon.as_ref(), s.region, false).await?;
    if let Some(a) = &area {
        store.check_area(a).await?;
    }
    if let Some(bands) = &s.band
        && let Some(b) = bands.iter().find(|b| !(1..=4).contains(*b))
    {
        return Err(ApiError::BadRequest(format!("band {b} is not one of 1–4")));
    }
    for (what, pct) in [("min_pct", s.min_pct), ("max_pct", s.max_pct)] {
        if let Some(p) = pct
            && !(0.0..=100.0).contains(&p)
        {
            return Err(ApiError::BadRequest(format!(
                "{what} {p} is outside 0..100"
            )));
        }
    }
    if let (Some(lo), Some(hi)) = (s.min_pct, s.max_pct)
        && lo > hi
    {
        return Err(ApiError::BadRequest(format!(
            "min_pct {lo} is above max_pct {hi}"
        )));
    }
    for (what, values, known) in [
        ("shadow_class", &s.shadow_class, SHADOW_CLASSES),
        (
            "suggested_condition",
            &s.suggested_condition,
            SUGGESTED_CONDITIONS,
        ),
        ("position_source", &s.position_source, POSITION_SOURCES),
    ] {
        if let Some(v) = values {
            check_known(what, v, known)?;
        }
    }
    Ok(FrameFilter {
        area,
        bands: s.band.map(|b| b.into_iter().map(i16::from).collect()),
        min_pct: s.min_pct,
        max_pct: s.max_pct,
        shadow_classes: s.shadow_class,
        suggested_conditions: s.suggested_condition,
        sun_in_view: s.sun_in_view,
        position_sources: s.position_source,
        unscored: s.unscored,
    })
}

/// The media type of CSV (RFC 4180), with its header row announced.
pub const CSV: &str = "text/csv; charset=utf-8; header=present";

/// Every frame of an evaluation, scored and unscored, as the offline `roadtruth eval` writes
/// `frames.csv`: the same columns in the same order, the same number formats.
#[utoipa::path(get, path = "/api/v1/evaluations/{id}/frames.csv", operation_id = "evaluation_frames_csv", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses(
        (status = 200, description = "RFC 4180 CSV with a header row, one line per frame", content_type = "text/csv", body = String),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn csv(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Response, ApiError> {
    evaluation_exists(&state.store, id).await?;
    let frame = Frame {
        head: Bytes::from(format!("{}\n", CSV_FIELDS.join(","))),
        separator: Bytes::new(),
        tail: Bytes::new(),
    };
    let store = state.store;
    let body = paged(frame, "frames.csv", move |after| {
        let store = store.clone();
        async move { store.frame_csv_lines(id, after, EXPORT_PAGE_FRAMES).await }
    });
    download(CSV, &format!("evaluation-{id}.csv"), body)
}
