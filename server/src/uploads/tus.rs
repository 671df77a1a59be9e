//! tus 1.0 (<https://tus.io/protocols/resumable-upload>) at `/api/v1/uploads`: the core
//! protocol (HEAD, PATCH) with the creation, termination and checksum (sha256) extensions,
//! and a JSON status for the dashboard.

use axum::Json;
use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use base64::Engine as _;
use chrono::{DateTime, Utc};
use roadtruth_store::{NewUpload, Upload};
use serde::Serialize;
use uuid::Uuid;

use super::error::UploadError;
use super::receive::{Patch, Received, empty_hasher_state, receive};
use super::{display_name, finish::delete_objects};
use crate::AppState;
use crate::extract::ApiPath;
use crate::problem::{ApiError, Problem};

/// The protocol version this server speaks.
pub const TUS_VERSION: &str = "1.0.0";
/// The extensions this server supports (`creation-with-upload` and `creation-defer-length`
/// are not among them).
pub const TUS_EXTENSIONS: &str = "creation,termination,checksum";
/// The one checksum algorithm accepted in `Upload-Checksum`.
pub const TUS_CHECKSUM_ALGORITHMS: &str = "sha256";
/// The media type of a PATCH body.
pub const OFFSET_OCTET_STREAM: &str = "application/offset+octet-stream";

pub const TUS_RESUMABLE: &str = "tus-resumable";
pub const UPLOAD_OFFSET: &str = "upload-offset";
pub const UPLOAD_LENGTH: &str = "upload-length";
/// What every response of the tus routes carries (the gate's refusals too).
pub const RESPONSE_HEADERS: &[(&str, &str)] = &[(TUS_RESUMABLE, TUS_VERSION)];
/// The id of the recording a finished upload became.
pub const RECORDING_HEADER: &str = "roadtruth-recording";

/// The display name of an upload whose metadata names no file.
const UNNAMED: &str = "upload";

fn header_str<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers
        .get(name)
        .and_then(|v| v.to_str().ok())
        .map(str::trim)
}

/// `Tus-Resumable: 1.0.0`, or 412.
fn require_tus(headers: &HeaderMap) -> Result<(), UploadError> {
    match header_str(headers, TUS_RESUMABLE) {
        Some(TUS_VERSION) => Ok(()),
        got => Err(UploadError::TusVersion {
            got: got.map(str::to_owned),
        }),
    }
}

fn bad(message: impl Into<String>) -> UploadError {
    ApiError::BadRequest(message.into()).into()
}

/// A non-negative decimal header (`Upload-Length`, `Upload-Offset`).
fn number(headers: &HeaderMap, name: &'static str) -> Result<u64, UploadError> {
    let raw =
        header_str(headers, name).ok_or_else(|| bad(format!("the {name} header is missing")))?;
    if raw.is_empty() || !raw.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad(format!("{name} {raw:?} is not a non-negative integer")));
    }
    raw.parse()
        .map_err(|_| bad(format!("{name} {raw:?} is too large")))
}

/// The display name in `Upload-Metadata` (`filename`, else `name`; values are base64).
fn metadata_filename(headers: &HeaderMap) -> Result<String, UploadError> {
    let Some(raw) = header_str(headers, "upload-metadata") else {
        return Ok(UNNAMED.to_owned());
    };
    let mut found: Option<(bool, Vec<u8>)> = None;
    for pair in raw.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once(' ').unwrap_or((pair, ""));
        let preferred = match key {
            "filename" => true,
            "name" => false,
            _ => continue,
        };
        let decoded = base64::engine::general_purpose::STANDARD
            .decode(value.trim())
            .map_err(|e| bad(format!("Upload-Metadata {key}: not base64 ({e})")))?;
        if found
            .as_ref()
            .is_none_or(|(was_preferred, _)| preferred && !was_preferred)
        {
            found = Some((preferred, decoded));
        }
    }
    Ok(found.map_or_else(
        || UNNAMED.to_owned(),
        |(_, bytes)| display_name(&String::from_utf8_lossy(&bytes), UNNAMED),
    ))
}

/// The SHA-256 of `Upload-Checksum: sha256 <base64>`, if sent; 400 for another algorithm.
fn upload_checksum(headers: &HeaderMap) -> Result<Option<[u8; 32]>, UploadError> {
    let Some(raw) = header_str(headers, "upload-checksum") else {
        return Ok(None);
    };
    let (algorithm, value) = raw.split_once(' ').unwrap_or((raw, ""));
    if !algorithm.eq_ignore_ascii_case("sha256") {
        return Err(bad(format!(
            "Upload-Checksum algorithm {algorithm:?} is not supported (only sha256)"
        )));
    }
    let digest = base64::engine::general_purpose::STANDARD
        .decode(value.trim())
        .map_err(|e| bad(format!("Upload-Checksum: not base64 ({e})")))?;
    let digest: [u8; 32] = digest.try_into().map_err(|d: Vec<u8>| {
        bad(format!(
            "Upload-Checksum: a sha256 has 32 bytes, not {}",
            d.len()
        ))
    })?;
    Ok(Some(digest))
}

fn content_type_is(headers: &HeaderMap, expected: &'static str) -> Result<(), UploadError> {
    let got = header_str(headers, header::CONTENT_TYPE.as_str());
    let essence = got.and_then(|v| v.split(';').next()).map(str::trim);
    if essence.is_some_and(|e| e.eq_ignore_ascii_case(expected)) {
        Ok(())
    } else {
        Err(UploadError::MediaType {
            expected,
            got: got.map(str::to_owned),
        })
    }
}

/// The `Content-Length` a request declares, if any.
pub(crate) fn content_length(headers: &HeaderMap) -> Option<u64> {
    header_str(headers, header::CONTENT_LENGTH.as_str()).and_then(|v| v.parse().ok())
}

async fn load(state: &AppState, id: Uuid) -> Result<Upload, UploadError> {
    state
        .store
        .upload(id)
        .await?
        .ok_or_else(|| ApiError::not_found("upload", id).into())
}

/// The offset (and recording, once there) headers of an upload's answer.
fn progress_headers(headers: &mut HeaderMap, offset: u64, recording: Option<Uuid>) {
    headers.insert(UPLOAD_OFFSET, HeaderValue::from(offset));
    if let Some(id) = recording
        && let Ok(value) = HeaderValue::from_str(&id.to_string())
    {
        headers.insert(RECORDING_HEADER, value);
    }
}

/// What this server supports (tus OPTIONS).
#[utoipa::path(options, path = "/api/v1/uploads", operation_id = "tus_options", tag = "uploads",
    responses((status = 204, description = "The tus versions, extensions, checksum algorithms and size cap of this server",
        headers(
            ("Tus-Resumable" = String, description = "1.0.0"),
            ("Tus-Version" = String, description = "1.0.0"),
            ("Tus-Extension" = String, description = "creation,termination,checksum"),
            ("Tus-Checksum-Algorithm" = String, description = "sha256"),
            ("Tus-Max-Size" = u64, description = "The largest upload, bytes (--max-upload-bytes)"),
        ))))]
pub async fn options(State(state): State<AppState>) -> Response {
    let mut response = StatusCode::NO_CONTENT.into_response();
    let headers = response.headers_mut();
    headers.insert("tus-version", HeaderValue::from_static(TUS_VERSION));
    headers.insert("tus-extension", HeaderValue::from_static(TUS_EXTENSIONS));
    headers.insert(
        "tus-checksum-algorithm",
        HeaderValue::from_static(TUS_CHECKSUM_ALGORITHMS),
    );
    headers.insert("tus-max-size", HeaderValue::from(state.uploads.max_bytes()));
    response
}

/// Creates an upload (tus creation): `Upload-Length` bytes, named by `Upload-Metadata`'s
/// base64 `filename` (a display name only, never a path).
#[utoipa::path(post, path = "/api/v1/uploads", operation_id = "create_upload", tag = "uploads",
    params(
        ("Tus-Resumable" = String, Header, description = "1.0.0"),
        ("Upload-Length" = u64, Header, description = "The file's size, bytes (at most Tus-Max-Size)"),
        ("Upload-Metadata" = Option<String>, Header, description = "`filename <base64>` (tus metadata): the display name"),
    ),
    responses(
        (status = 201, description = "Created; PATCH the bytes to the Location",
            headers(
                ("Location" = String, description = "/api/v1/uploads/{id}"),
                ("Tus-Resumable" = String, description = "1.0.0"),
            )),
        (status = 412, description = "No `Tus-Resumable: 1.0.0`", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Upload-Length is over the server's cap", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create(
    State(state): State<AppState>,
    headers: HeaderMap,
) -> Result<Response, UploadError> {
    require_tus(&headers)?;
    if headers.contains_key("upload-defer-length") {
        return Err(bad(
            "Upload-Defer-Length is not supported (creation-defer-length): send Upload-Length",
        ));
    }
    let length = number(&headers, "upload-length")?;
    if length == 0 {
        return Err(bad("Upload-Length is 0: an empty file is not a recording"));
    }
    let max = state.uploads.max_bytes();
    if length > max {
        return Err(UploadError::TooLarge(format!(
            "Upload-Length {length} is over this server's {max}-byte cap"
        )));
    }
    let upload = state
        .store
        .create_upload(&NewUpload {
            length_bytes: length,
            filename: metadata_filename(&headers)?,
            sha256_state: empty_hasher_state(),
        })
        .await?;
    tracing::info!(upload = %upload.id, length, filename = %upload.filename, "upload created");
    let location = format!("/api/v1/uploads/{}", upload.id);
    let mut response = StatusCode::CREATED.into_response();
    if let Ok(value) = HeaderValue::from_str(&location) {
        response.headers_mut().insert(header::LOCATION, value);
    }
    Ok(response)
}

/// The bytes stored so far (tus HEAD): where a client resumes. Waits for a request still
/// writing to the upload to stop (it keeps what it received), so the offset is exact.
#[utoipa::path(head, path = "/api/v1/uploads/{id}", operation_id = "tus_head", tag = "uploads",
    params(("id" = Uuid, Path, description = "The upload's id"), ("Tus-Resumable" = String, Header, description = "1.0.0")),
    responses(
        (status = 200, description = "The upload's progress (no body)",
            headers(
                ("Upload-Offset" = u64, description = "Bytes stored: resume here"),
                ("Upload-Length" = u64, description = "The file's size"),
                ("Cache-Control" = String, description = "no-store"),
                ("Roadtruth-Recording" = Uuid, description = "The recording, once the upload is finished"),
                ("Tus-Resumable" = String, description = "1.0.0"),
            )),
        (status = 404, description = "No such upload"),
    ))]
pub async fn head(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    headers: HeaderMap,
) -> Result<Response, UploadError> {
    require_tus(&headers)?;
    let held = state.uploads.lock(id).await;
    let upload = load(&state, id).await?;
    drop(held);
    let mut response = StatusCode::OK.into_response();
    let h = response.headers_mut();
    progress_headers(h, upload.offset_bytes as u64, upload.recording_id);
    h.insert(UPLOAD_LENGTH, HeaderValue::from(upload.length_bytes));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(response)
}

/// Appends bytes at `Upload-Offset` (tus PATCH), streamed into parts of 8 MiB. With
/// `Upload-Checksum: sha256 <base64>` the body counts only if its hash matches (else 460 and
/// none of it is kept); without, every byte received is kept even if the connection drops.
/// The request that completes the upload stores the recording and names it.
#[utoipa::path(patch, path = "/api/v1/uploads/{id}", operation_id = "tus_patch", tag = "uploads",
    params(
        ("id" = Uuid, Path, description = "The upload's id"),
        ("Tus-Resumable" = String, Header, description = "1.0.0"),
        ("Upload-Offset" = u64, Header, description = "Where these bytes start: the offset HEAD reports"),
        ("Upload-Checksum" = Option<String>, Header, description = "`sha256 <base64 digest>` of this body"),
    ),
    request_body(content = Vec<u8>, content_type = "application/offset+octet-stream", description = "The next bytes of the file"),
    responses(
        (status = 204, description = "Stored",
            headers(
                ("Upload-Offset" = u64, description = "Bytes stored now"),
                ("Roadtruth-Recording" = Uuid, description = "The recording, when this request completed the upload (an existing one when the same bytes were stored before)"),
                ("Tus-Resumable" = String, description = "1.0.0"),
            )),
        (status = 404, description = "No such upload", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Upload-Offset is not the stored offset (the Upload-Offset header has it)", body = Problem, content_type = "application/problem+json"),
        (status = 412, description = "No `Tus-Resumable: 1.0.0`", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "More bytes than the upload has left", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/offset+octet-stream, or the file's first bytes are no recording's", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "The complete file is not a recording (the upload is deleted)", body = Problem, content_type = "application/problem+json"),
        (status = 460, description = "The body's sha256 is not the Upload-Checksum; nothing of it was stored", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Every upload slot is taken; retry after Retry-After seconds", body = Problem, content_type = "application/problem+json"),
        (status = 507, description = "The server's storage is full; what was stored before stays (HEAD says how much)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn patch(
    State(state): State<AppState>,
    caller: crate::auth::Caller,
    ApiPath(id): ApiPath<Uuid>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, UploadError> {
    require_tus(&headers)?;
    content_type_is(&headers, OFFSET_OCTET_STREAM)?;
    let offset = number(&headers, "upload-offset")?;
    let checksum = upload_checksum(&headers)?;
    let _permit = state.uploads.permit()?;
    let mut held = state.uploads.lock(id).await;
    let upload = load(&state, id).await?;
    let (stored, length) = (upload.offset_bytes as u64, upload.length_bytes as u64);
    if offset != stored {
        return Err(UploadError::OffsetMismatch {
            sent: offset,
            stored,
        });
    }
    if upload.is_finished() {
        // A repeat of the last request after its answer was lost: nothing more to take.
        if content_length(&headers).is_some_and(|n| n > 0) {
            return Err(UploadError::TooLarge(format!(
                "the upload is complete ({length} bytes); it takes no more"
            )));
        }
        let mut response = StatusCode::NO_CONTENT.into_response();
        progress_headers(response.headers_mut(), stored, upload.recording_id);
        return Ok(response);
    }
    if let Some(declared) = content_length(&headers)
        && declared > length - stored
    {
        return Err(UploadError::TooLarge(format!(
            "the body's {declared} bytes are more than the {} left of the upload's {length}",
            length - stored
        )));
    }
    let parts = state.store.upload_parts(id).await?;
    let received = receive(
        Patch {
            state: &state,
            upload,
            parts,
            checksum,
            held: &mut held,
            owner: caller.token.to_string(),
        },
        body,
    )
    .await?;
    drop(held);
    let mut response = StatusCode::NO_CONTENT.into_response();
    match received {
        Received::Partial { offset } => progress_headers(response.headers_mut(), offset, None),
        Received::Finished { recording } => {
            tracing::info!(upload = %id, recording = %recording.id, "upload finished");
            progress_headers(response.headers_mut(), length, Some(recording.id));
        }
    }
    Ok(response)
}

/// Deletes an upload and its stored parts (tus termination). The recording of a finished
/// upload stays.
#[utoipa::path(delete, path = "/api/v1/uploads/{id}", operation_id = "tus_delete", tag = "uploads",
    params(("id" = Uuid, Path, description = "The upload's id"), ("Tus-Resumable" = String, Header, description = "1.0.0")),
    responses(
        (status = 204, description = "Deleted", headers(("Tus-Resumable" = String, description = "1.0.0"))),
        (status = 404, description = "No such upload", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn terminate(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    headers: HeaderMap,
) -> Result<Response, UploadError> {
    require_tus(&headers)?;
    let held = state.uploads.lock(id).await;
    let keys = state
        .store
        .delete_upload(id)
        .await?
        .ok_or_else(|| ApiError::not_found("upload", id))?;
    drop(held);
    delete_objects(&state.objects, &keys).await;
    tracing::info!(upload = %id, parts = keys.len(), "upload deleted");
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// An upload's progress, for the dashboard.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct UploadStatus {
    pub id: Uuid,
    /// The display name from the upload's metadata.
    pub filename: String,
    pub length_bytes: u64,
    /// Bytes stored.
    pub offset_bytes: u64,
    /// `receiving` or `finished`.
    pub status: String,
    /// The whole file's, once finished.
    pub sha256: Option<String>,
    /// The recording, once finished.
    pub recording_id: Option<Uuid>,
    pub created_at: DateTime<Utc>,
    pub updated_at: DateTime<Utc>,
}

/// An upload's progress as JSON (not part of tus; for the dashboard). Does not wait for a
/// request writing to it: the offset is what is stored at this moment.
#[utoipa::path(get, path = "/api/v1/uploads/{id}", operation_id = "get_upload", tag = "uploads",
    params(("id" = Uuid, Path, description = "The upload's id")),
    responses(
        (status = 200, body = UploadStatus),
        (status = 404, description = "No such upload", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn status(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Json<UploadStatus>, UploadError> {
    let u = load(&state, id).await?;
    Ok(Json(UploadStatus {
        id: u.id,
        filename: u.filename,
        length_bytes: u.length_bytes as u64,
        offset_bytes: u.offset_bytes as u64,
        status: u.status,
        sha256: u.sha256,
        recording_id: u.recording_id,
        created_at: u.created_at,
        updated_at: u.updated_at,
    }))
}
