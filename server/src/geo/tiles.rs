//! Vector tiles of an evaluation (`GET /tiles/{z}/{x}/{y}.mvt?evaluation=`), made by PostGIS,
//! with an ETag that changes whenever the evaluation's frames can have; and the TileJSON 3.0
//! document that tells a map where they are (`GET /api/v1/evaluations/{id}/tiles.json`).

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use roadtruth_store::Evaluation;
use roadtruth_store::tiles::{MAX_ZOOM, TileId};
use serde::Deserialize;
use serde_json::{Value, json};
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiPath, ApiQuery};
use crate::problem::{ApiError, Problem};

/// The media type of a Mapbox Vector Tile.
pub const MVT: &str = "application/vnd.mapbox-vector-tile";

/// Bumped when a tile's content changes for the same frames (layers, properties).
const TILE_SCHEMA: u32 = 1;

/// The query of a tile.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TileQuery {
    /// The evaluation whose frames the tile shows.
    pub evaluation: Uuid,
}

/// A vector tile: layer `frames` (Points with `frame_index`, `band` — 0 for unscored —,
/// `validation_pct`, `unscored_reason`) and layer `track` (the recording's GNSS track,
/// `recording_id`). The path's last segment is the row with the `.mvt` suffix, e.g.
/// `/tiles/16/60293/39332.mvt`. An ETag names the tile's content: `If-None-Match` with it is
/// a 304. Tiles of a finished evaluation may be cached for 5 minutes, others are revalidated.
#[utoipa::path(get, path = "/tiles/{z}/{x}/{y}", operation_id = "frame_tile", tag = "tiles",
    params(
        ("z" = u32, Path, description = "Zoom, 0–22"),
        ("x" = u32, Path, description = "Column, below 2^z"),
        ("y" = String, Path, description = "Row below 2^z followed by `.mvt`, e.g. `39332.mvt`"),
        TileQuery),
    responses(
        (status = 200, description = "The tile (empty when nothing is in it)", content_type = "application/vnd.mapbox-vector-tile", body = Vec<u8>),
        (status = 304, description = "The tile is the one the If-None-Match names"),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn tile(
    State(state): State<AppState>,
    ApiPath((z, x, y)): ApiPath<(u32, u32, String)>,
    ApiQuery(query): ApiQuery<TileQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let row = y
        .strip_suffix(".mvt")
        .ok_or_else(|| ApiError::BadRequest(format!("tile row {y:?} does not end in .mvt")))?;
    let row: u32 = row
        .parse()
        .map_err(|e| ApiError::BadRequest(format!("tile row {row:?}: {e}")))?;
    let tile = TileId::new(z, x, row)?;
    let evaluation = state
        .store
        .evaluation(query.evaluation)
        .await?
        .ok_or_else(|| ApiError::not_found("evaluation", query.evaluation))?;
    let etag = etag(&evaluation, tile);
    let finished = evaluation.status == "succeeded";
    let cache = if finished {
        "private, max-age=300"
    } else {
        "private, no-cache"
    };
    let etag_value = HeaderValue::from_str(&etag)
        .map_err(|e| ApiError::Internal(format!("etag header: {e}")))?;
    let common = [
        (header::ETAG, etag_value),
        (header::CACHE_CONTROL, HeaderValue::from_static(cache)),
    ];
    if matches_etag(&headers, &etag) {
        return Ok((StatusCode::NOT_MODIFIED, common).into_response());
    }
    // A finished evaluation's tile is the same bytes until it runs again (which changes the
    // ETag, the cache's key).
    let kept = if finished {
        state.tiles.get(&etag)
    } else {
        None
    };
    let bytes = if let Some(kept) = kept {
        kept
    } else {
        let made = Bytes::from(state.store.tile(evaluation.id, tile).await?);
        if finished {
            state.tiles.put(etag, made.clone());
        }
        made
    };
    Ok((
        common,
        [(header::CONTENT_TYPE, HeaderValue::from_static(MVT))],
        bytes,
    )
        .into_response())
}

/// A strong ETag of the tile's content: the evaluation, the state of its frames (every write
/// moves `frames_done`, every run `started_at` and `finished_at`), the tile and the schema.
fn etag(e: &Evaluation, tile: TileId) -> String {
    let text = format!(
        "{TILE_SCHEMA}:{}:{}/{}/{}",
        super::run_state(e),
        tile.z,
        tile.x,
        tile.y
    );
    format!(
        "\"{}\"",
        &roadtruth_store::sha256_hex(text.as_bytes())[..32]
    )
}

/// Whether `If-None-Match` names `etag` (or is `*`); weak tags compare by their opaque part
/// (RFC 9110 §13.1.2 uses the weak comparison).
fn matches_etag(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .any(|tag| tag == "*" || tag.trim_start_matches("W/") == etag)
}

/// The TileJSON 3.0 document of an evaluation's tiles: the tile URL template (on the host the
/// request came to), zooms, the frames' bounds and the layers with their fields.
#[utoipa::path(get, path = "/api/v1/evaluations/{id}/tiles.json", operation_id = "evaluation_tilejson", tag = "tiles",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses(
        (status = 200, description = "A TileJSON 3.0.0 document", body = Object),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn tilejson(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    headers: HeaderMap,
) -> Result<Json<Value>, ApiError> {
    let evaluation = state
        .store
        .evaluation(id)
        .await?
        .ok_or_else(|| ApiError::not_found("evaluation", id))?;
    let extent = state.store.frame_extent(id).await?;
    let bounds = extent.unwrap_or([-180.0, -85.051_128_78, 180.0, 85.051_128_78]);
    let center = [
        f64::midpoint(bounds[0], bounds[2]),
        f64::midpoint(bounds[1], bounds[3]),
        if extent.is_some() { 15.0 } else { 0.0 },
    ];
    let template = format!(
        "{}/tiles/{{z}}/{{x}}/{{y}}.mvt?evaluation={id}",
        origin(&headers)
    );
    Ok(Json(json!({
        "tilejson": "3.0.0",
        "name": format!("roadtruth evaluation {id}"),
        "description": format!(
            "Frames of evaluation {id} (recording {}, model {}) coloured by band",
            evaluation.recording_id, evaluation.model_id
        ),
        "tiles": [template],
        "scheme": "xyz",
        "minzoom": 0,
        "maxzoom": MAX_ZOOM,
        "bounds": bounds,
        "center": center,
        "vector_layers": [
            {
                "id": "frames",
                "description": "One point per located frame",
                "minzoom": 0,
                "maxzoom": MAX_ZOOM,
                "fields": {
                    "frame_index": "Number",
                    "band": "Number: 1 ≥ 95 %, 2 90–95, 3 85–90, 4 < 85, 0 unscored",
                    "validation_pct": "Number (absent when unscored)",
                    "unscored_reason": "String (absent when scored)",
                },
            },
            {
                "id": "track",
                "description": "The recording's GNSS track",
                "minzoom": 0,
                "maxzoom": MAX_ZOOM,
                "fields": {"recording_id": "String"},
            },
        ],
    })))
}

/// `scheme://host` of the request (`X-Forwarded-Proto` or http, the `Host` header); empty
/// (a path-absolute URL) when the host is missing or not a plain host name.
fn origin(headers: &HeaderMap) -> String {
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .filter(|h| {
            !h.is_empty()
                && h.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b".-:[]".contains(&b))
        });
    let scheme = match headers
        .get("x-forwarded-proto")
        .and_then(|v| v.to_str().ok())
    {
        Some("https") => "https",
        _ => "http",
    };
    host.map_or_else(String::new, |h| format!("{scheme}://{h}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn if_none_match_takes_lists_weak_tags_and_star() {
        let mut h = HeaderMap::new();
        h.insert(
            header::IF_NONE_MATCH,
            HeaderValue::from_static("\"x\", W/\"abc\""),
        );
        assert!(matches_etag(&h, "\"abc\""));
        assert!(!matches_etag(&h, "\"abd\""));
        h.insert(header::IF_NONE_MATCH, HeaderValue::from_static("*"));
        assert!(matches_etag(&h, "\"abd\""));
        assert!(!matches_etag(&HeaderMap::new(), "\"abc\""));
    }
}
