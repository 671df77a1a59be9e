//! `POST /api/v1/recordings`: a recording in one streamed request body (for curl and small
//! files; large ones and flaky networks want tus). The body goes straight into the recording's
//! object through a multipart put, hashed on the way; nothing is kept if it breaks off.

use axum::Json;
use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use futures::StreamExt as _;
use roadtruth_ingest::StoredRecording;
use roadtruth_objects::ObjectWriter;
use roadtruth_store::Recording;
use serde::Deserialize;

use super::error::UploadError;
use super::tus::content_length;
use super::{MAGIC_BYTES, Sniffed, display_name, not_a_recording, sniff};
use crate::AppState;
use crate::extract::ApiQuery;
use crate::limits::UPLOAD_IDLE_TIMEOUT;
use crate::problem::{ApiError, Problem};

/// The media type of the body.
pub const OCTET_STREAM: &str = "application/octet-stream";

/// The query of a plain upload.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// The recording's display name (default `recording`); never a path.
    pub name: Option<String>,
}

/// Stores a recording sent as the whole request body (`application/octet-stream`). The same
/// bytes stored before give the existing recording (200) and store nothing new.
#[utoipa::path(post, path = "/api/v1/recordings", operation_id = "upload_recording", tag = "recordings",
    params(UploadQuery),
    request_body(content = Vec<u8>, content_type = "application/octet-stream", description = "The recording file: ROS1 bag, MCAP or rosbag2 .db3"),
    responses(
        (status = 201, description = "Stored; its index job is queued", body = Recording,
            headers(("Location" = String, description = "/api/v1/recordings/{id}"))),
        (status = 200, description = "The same bytes were stored before: that recording", body = Recording),
        (status = 413, description = "Over the server's upload cap", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/octet-stream, or no recording's first bytes", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Every upload slot is taken; retry after Retry-After seconds", body = Problem, content_type = "application/problem+json"),
        (status = 507, description = "The server's storage is full; nothing of the body is kept", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create(
    State(state): State<AppState>,
    caller: crate::auth::Caller,
    ApiQuery(query): ApiQuery<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, UploadError> {
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok());
    if !content_type
        .and_then(|v| v.split(';').next())
        .is_some_and(|v| v.trim().eq_ignore_ascii_case(OCTET_STREAM))
    {
        return Err(UploadError::MediaType {
            expected: OCTET_STREAM,
            got: content_type.map(str::to_owned),
        });
    }
    let max = state.uploads.max_bytes();
    if let Some(declared) = content_length(&headers)
        && declared > max
    {
        return Err(too_large(max));
    }
    let _permit = state.uploads.permit()?;
    let name = display_name(query.name.as_deref().unwrap_or(""), "recording");
    let key = roadtruth_ingest::recording_key(&name)?;
    let mut writer = state.objects.writer(&key);
    if let Err(e) = stream_into(body, &mut writer, max).await {
        if let Err(abort) = writer.abort().await {
            tracing::warn!(%key, error = %abort, "cannot abort a failed upload");
        }
        return Err(e);
    }
    let stored = writer.finish().await?;
    let (recording, created) = roadtruth_ingest::register(
        &state.store,
        &state.objects,
        StoredRecording {
            key: &key,
            stored: &stored,
            name,
            is_folder: false,
            tags: Vec::new(),
            owner: Some(caller.token.to_string()),
        },
    )
    .await?;
    tracing::info!(recording = %recording.id, created, bytes = stored.size, "recording uploaded");
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    let mut response = (status, Json(&recording)).into_response();
    if let Ok(location) = HeaderValue::from_str(&format!("/api/v1/recordings/{}", recording.id)) {
        response.headers_mut().insert(header::LOCATION, location);
    }
    Ok(response)
}

fn too_large(max: u64) -> UploadError {
    UploadError::TooLarge(format!(
        "the body is over this server's {max}-byte upload cap"
    ))
}

/// Streams the body into `writer`: at most `max` bytes, starting with a recording's magic.
async fn stream_into(body: Body, writer: &mut ObjectWriter, max: u64) -> Result<(), UploadError> {
    let mut stream = body.into_data_stream();
    let mut head: Vec<u8> = Vec::with_capacity(MAGIC_BYTES);
    let mut received: u64 = 0;
    loop {
        let chunk = match tokio::time::timeout(UPLOAD_IDLE_TIMEOUT, stream.next()).await {
            Err(_) => {
                return Err(ApiError::BadRequest(format!(
                    "the body stalled for {} s; nothing was stored",
                    UPLOAD_IDLE_TIMEOUT.as_secs()
                ))
                .into());
            }
            Ok(None) => break,
            Ok(Some(Err(e))) => {
                return Err(ApiError::BadRequest(format!(
                    "the body broke off ({e}); nothing was stored"
                ))
                .into());
            }
            Ok(Some(Ok(chunk))) => chunk,
        };
        received += chunk.len() as u64;
        if received > max {
            return Err(too_large(max));
        }
        if head.len() < MAGIC_BYTES {
            let n = (MAGIC_BYTES - head.len()).min(chunk.len());
            head.extend_from_slice(&chunk[..n]);
            if head.len() == MAGIC_BYTES && sniff(&head) == Sniffed::NotARecording {
                return Err(UploadError::NotARecording(not_a_recording(&head)));
            }
        }
        writer.write(&chunk).await?;
    }
    match sniff(&head) {
        Sniffed::Recording(_) => Ok(()),
        Sniffed::Undecided | Sniffed::NotARecording => {
            Err(UploadError::NotARecording(not_a_recording(&head)))
        }
    }
}
