//! The geospatial reads (SPEC §7): frames filtered by place and score ([`frames`]), saved
//! regions and their statistics ([`regions`]), comparisons of evaluations and of models over
//! drives ([`compare`]), and vector tiles ([`tiles`]).
//!
//! Places come as a bbox (`minlon,minlat,maxlon,maxlat`, WGS 84), a GeoJSON Polygon or
//! MultiPolygon (checked by the store: closed rings, ranges, `ST_IsValid`), or a saved region's
//! id; a malformed one is a 400 problem saying what is wrong, never a 500.

pub mod answer_cache;
pub mod compare;
pub mod frame_cache;
pub mod frames;
pub mod regions;
pub mod tiles;

use std::str::FromStr;

use roadtruth_store::area::{Area, Bbox};
use roadtruth_store::tokens::Role;
use roadtruth_store::{Evaluation, Store};
use serde_json::Value;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use crate::Group;
use crate::problem::ApiError;

/// The route groups of this module, by gate.
pub(crate) fn groups() -> Vec<Group> {
    vec![
        Group::new(
            Some(Role::Viewer),
            OpenApiRouter::new()
                .routes(routes!(frames::list))
                .routes(routes!(frames::search))
                .routes(routes!(regions::stats))
                .routes(routes!(regions::list))
                .routes(routes!(regions::get))
                .routes(routes!(compare::compare))
                .routes(routes!(compare::table))
                .routes(routes!(tiles::tile))
                .routes(routes!(tiles::tilejson)),
        ),
        Group::new(
            Some(Role::Viewer),
            OpenApiRouter::new()
                .routes(routes!(frames::csv))
                .routes(routes!(regions::frames_geojson)),
        )
        .streamed(),
        Group::new(
            Some(Role::Uploader),
            OpenApiRouter::new().routes(routes!(regions::create)),
        ),
        Group::new(
            Some(Role::Admin),
            OpenApiRouter::new().routes(routes!(regions::delete)),
        ),
    ]
}

/// The condition classes a frame can have (the pipeline's step 10), for checking filters.
pub const SHADOW_CLASSES: &[&str] = &["none", "moderate", "strong", "full"];
pub const SUGGESTED_CONDITIONS: &[&str] = &["good_quality", "poor_exposure", "direct_sunlight"];
pub const POSITION_SOURCES: &[&str] = &["gnss", "dead_reckoning", "none"];

/// A comma-separated list (`band=1,2`), each item parsed; empty items are refused.
pub fn comma_list<T>(what: &str, text: &str) -> Result<Vec<T>, ApiError>
where
    T: FromStr,
    T::Err: std::fmt::Display,
{
    text.split(',')
        .map(str::trim)
        .map(|item| {
            item.parse()
                .map_err(|e| ApiError::BadRequest(format!("{what} {item:?}: {e}")))
        })
        .collect()
}

/// Refuses a value outside `known`, naming the ones there are.
pub fn check_known(what: &str, values: &[String], known: &[&str]) -> Result<(), ApiError> {
    match values.iter().find(|v| !known.contains(&v.as_str())) {
        Some(v) => Err(ApiError::BadRequest(format!(
            "{what} {v:?} is not one of {}",
            known.join(", ")
        ))),
        None => Ok(()),
    }
}

/// The area named by at most one of a bbox, a GeoJSON polygon and a region id; `required`
/// refuses none.
pub async fn area(
    store: &Store,
    bbox: Option<Bbox>,
    polygon: Option<&Value>,
    region: Option<Uuid>,
    required: bool,
) -> Result<Option<Area>, ApiError> {
    let given = usize::from(bbox.is_some())
        + usize::from(polygon.is_some())
        + usize::from(region.is_some());
    if given > 1 {
        return Err(ApiError::BadRequest(
            "give one of bbox, polygon and region, not several".into(),
        ));
    }
    if given == 0 && required {
        return Err(ApiError::BadRequest(
            "an area is needed: bbox, polygon or region".into(),
        ));
    }
    Ok(match (bbox, polygon, region) {
        (Some(b), _, _) => Some(Area::Bbox(b)),
        (_, Some(p), _) => Some(Area::Shape(store.shape(p).await?)),
        (_, _, Some(r)) => Some(Area::Region(r)),
        _ => None,
    })
}

/// The state of an evaluation's frames, for the keys of answers computed from them (tile
/// ETags, kept statistics): every write moves `frames_done`, every run `started_at` and
/// `finished_at`.
pub(crate) fn run_state(e: &Evaluation) -> String {
    format!(
        "{}:{}:{}:{:?}:{:?}",
        e.id, e.status, e.frames_done, e.started_at, e.finished_at
    )
}

/// A bbox from its query text.
pub fn parse_bbox(text: &str) -> Result<Bbox, ApiError> {
    Ok(text.parse::<Bbox>()?)
}

/// A bbox from a JSON array of four numbers.
pub fn bbox_of(corners: [f64; 4]) -> Result<Bbox, ApiError> {
    let [a, b, c, d] = corners;
    Ok(Bbox::new(a, b, c, d)?)
}

/// A GeoJSON geometry from query text.
pub fn parse_geometry(what: &str, text: &str) -> Result<Value, ApiError> {
    serde_json::from_str(text)
        .map_err(|e| ApiError::BadRequest(format!("{what} is not GeoJSON: {e}")))
}

/// 404 unless the evaluation exists.
pub async fn evaluation_exists(store: &Store, id: Uuid) -> Result<(), ApiError> {
    match store.evaluation(id).await? {
        Some(_) => Ok(()),
        None => Err(ApiError::not_found("evaluation", id)),
    }
}
