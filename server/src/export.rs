//! Streamed exports (frames.geojson, frames.csv, a region's frames.geojson): a head, the
//! items of one page after another fetched by frame index from the store, a tail — so an
//! export of a million frames costs one page of memory.

use std::future::Future;

use axum::body::Body;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use futures::Stream;
use roadtruth_store::StoreError;

use crate::limits::EXPORT_PAGE_FRAMES;
use crate::problem::ApiError;

/// The frame of an export: what comes before, between and after the items.
#[derive(Debug, Clone)]
pub struct Frame {
    pub head: Bytes,
    pub separator: Bytes,
    pub tail: Bytes,
}

/// An RFC 7946 FeatureCollection around Features.
pub const FEATURE_COLLECTION: Frame = Frame {
    head: Bytes::from_static(br#"{"type":"FeatureCollection","features":["#),
    separator: Bytes::from_static(b","),
    tail: Bytes::from_static(b"]}\n"),
};

/// Where the stream is.
enum Cursor {
    Start,
    /// After this frame index (`None`: before the first), `first` while no item was written.
    After {
        index: Option<i64>,
        first: bool,
    },
    Done,
}

/// The export's text in chunks: the head, one chunk per page of items (`fetch(after)` gives
/// up to [`EXPORT_PAGE_FRAMES`] `(frame_index, text)` after the frame index `after`), the tail.
/// A store failure midway is logged and ends the body with an error, so the client sees a
/// broken transfer rather than an export that looks complete.
pub fn paged<F, Fut>(
    frame: Frame,
    what: &'static str,
    fetch: F,
) -> impl Stream<Item = Result<Bytes, StoreError>>
where
    F: Fn(Option<i64>) -> Fut + Send + 'static,
    Fut: Future<Output = Result<Vec<(i64, String)>, StoreError>> + Send,
{
    futures::stream::try_unfold(Cursor::Start, move |cursor| {
        let (index, first) = match cursor {
            Cursor::Start => {
                let next = Cursor::After {
                    index: None,
                    first: true,
                };
                return futures::future::Either::Left(futures::future::ok(Some((
                    frame.head.clone(),
                    next,
                ))));
            }
            Cursor::After { index, first } => (index, first),
            Cursor::Done => return futures::future::Either::Left(futures::future::ok(None)),
        };
        let page = fetch(index);
        let frame = frame.clone();
        futures::future::Either::Right(async move {
            let page = page.await.inspect_err(|e| {
                tracing::error!(export = what, error = %e, "an export stream broke off");
            })?;
            let Some(&(last, _)) = page.last() else {
                return Ok(Some((frame.tail, Cursor::Done)));
            };
            let size: usize = page
                .iter()
                .map(|(_, item)| item.len() + frame.separator.len())
                .sum();
            let mut chunk = Vec::with_capacity(size + frame.tail.len());
            for (n, (_, item)) in page.iter().enumerate() {
                if !(first && n == 0) {
                    chunk.extend_from_slice(&frame.separator);
                }
                chunk.extend_from_slice(item.as_bytes());
            }
            // A short page is the last: end here rather than ask for an empty one.
            let next = if (page.len() as i64) < EXPORT_PAGE_FRAMES {
                chunk.extend_from_slice(&frame.tail);
                Cursor::Done
            } else {
                Cursor::After {
                    index: Some(last),
                    first: false,
                }
            };
            Ok(Some((Bytes::from(chunk), next)))
        })
    })
}

/// A streamed download: its media type, a `Content-Disposition` naming `filename` (made by
/// the server, never taken from the client), and the body.
pub fn download(
    media_type: &'static str,
    filename: &str,
    body: impl Stream<Item = Result<Bytes, StoreError>> + Send + 'static,
) -> Result<Response, ApiError> {
    let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{filename}\""))
        .map_err(|e| ApiError::Internal(format!("content-disposition header: {e}")))?;
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(media_type)),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        Body::from_stream(body),
    )
        .into_response())
}
