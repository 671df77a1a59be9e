//! `GET /api/v1/evaluations/{id}/frames.geojson`: every geolocated frame as an RFC 7946
//! FeatureCollection, streamed page by page from the store, so a drive of a million frames
//! costs one page of memory.

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use futures::Stream;
use roadtruth_store::{Store, StoreError};
use uuid::Uuid;

use crate::AppState;
use crate::extract::ApiPath;
use crate::limits::EXPORT_PAGE_FRAMES;
use crate::problem::{ApiError, Problem};

/// The media type of GeoJSON (RFC 7946 §12).
pub const GEO_JSON: &str = "application/geo+json";

const HEAD: &[u8] = br#"{"type":"FeatureCollection","features":["#;
const TAIL: &[u8] = b"]}\n";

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
    let disposition =
        HeaderValue::from_str(&format!("attachment; filename=\"evaluation-{id}.geojson\""))
            .map_err(|e| ApiError::Internal(format!("content-disposition header: {e}")))?;
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(GEO_JSON)),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        Body::from_stream(feature_collection(state.store, id)),
    )
        .into_response())
}

/// Where the stream is.
enum Cursor {
    Start,
    /// After this frame index (`None`: before the first), `first` while no feature was written.
    After {
        index: Option<i64>,
        first: bool,
    },
    Done,
}

/// The collection's text in chunks: the head, one chunk per page of features, the tail. A
/// store failure midway is logged and ends the body with an error, so the client sees a
/// broken transfer rather than a collection that looks complete.
fn feature_collection(store: Store, id: Uuid) -> impl Stream<Item = Result<Bytes, StoreError>> {
    futures::stream::try_unfold(Cursor::Start, move |cursor| {
        let store = store.clone();
        async move {
            let (index, first) = match cursor {
                Cursor::Start => {
                    let next = Cursor::After {
                        index: None,
                        first: true,
                    };
                    return Ok(Some((Bytes::from_static(HEAD), next)));
                }
                Cursor::After { index, first } => (index, first),
                Cursor::Done => return Ok(None),
            };
            let page = store
                .frame_features(id, index, EXPORT_PAGE_FRAMES)
                .await
                .inspect_err(|e| {
                    tracing::error!(evaluation = %id, error = %e, "frames.geojson stream broke off");
                })?;
            let Some(&(last, _)) = page.last() else {
                return Ok(Some((Bytes::from_static(TAIL), Cursor::Done)));
            };
            let mut chunk = Vec::with_capacity(page.iter().map(|(_, f)| f.len() + 1).sum());
            for (n, (_, feature)) in page.iter().enumerate() {
                if !(first && n == 0) {
                    chunk.push(b',');
                }
                chunk.extend_from_slice(feature.as_bytes());
            }
            // A short page is the last: end here rather than ask for an empty one.
            let next = if (page.len() as i64) < EXPORT_PAGE_FRAMES {
                chunk.extend_from_slice(TAIL);
                Cursor::Done
            } else {
                Cursor::After {
                    index: Some(last),
                    first: false,
                }
            };
            Ok(Some((Bytes::from(chunk), next)))
        }
    })
}
