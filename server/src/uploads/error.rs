//! What an upload can fail with, beyond the API's common errors: the tus statuses (409 offset,
//! 412 version, 415 media type, 460 checksum) and the upload caps (413, 503).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use roadtruth_ingest::IngestError;
use roadtruth_objects::ObjectsError;
use roadtruth_store::StoreError;

use super::tus::{TUS_VERSION, UPLOAD_OFFSET};
use crate::limits::UPLOAD_RETRY_AFTER_S;
use crate::problem::{ApiError, PROBLEM_BASE, Problem};

/// The status tus gives a checksum mismatch (tus 1.0 checksum extension).
pub const CHECKSUM_MISMATCH: u16 = 460;

/// Why an upload request failed.
/// A header's value as a message shows it: quoted, or "none" (never Rust's `Some(..)`).
fn shown(value: Option<&str>) -> String {
    value.map_or_else(|| "none".to_owned(), |v| format!("`{v}`"))
}

#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    /// A failure every route can have (not found, bad request, internal …).
    #[error(transparent)]
    Api(#[from] ApiError),
    /// No `Tus-Resumable: 1.0.0`.
    #[error("this route speaks tus 1.0.0: send `Tus-Resumable: 1.0.0` (got {})", shown(got.as_deref()))]
    TusVersion { got: Option<String> },
    /// The body is not of the media type the route reads.
    #[error("the body must be sent as {expected} (got {})", shown(got.as_deref()))]
    MediaType {
        expected: &'static str,
        got: Option<String>,
    },
    /// The first bytes are no recording's: refused before anything is kept.
    #[error("{0}")]
    NotARecording(String),
    /// Every byte arrived, but the whole file is no recording (found only at the end).
    #[error("{0}")]
    Unprocessable(String),
    /// The client's `Upload-Offset` is not the stored one.
    #[error("Upload-Offset {sent} is not the upload's offset {stored}: send HEAD and resume there")]
    OffsetMismatch { sent: u64, stored: u64 },
    /// Over the upload's length or the server's cap.
    #[error("{0}")]
    TooLarge(String),
    /// The body's SHA-256 is not the `Upload-Checksum`.
    #[error(
        "the body's sha256 is not the Upload-Checksum ({expected}); none of its bytes were stored"
    )]
    Checksum { expected: String },
    /// Every upload slot is taken.
    #[error(
        "{limit} uploads are streaming already, the most this server takes at once; retry later"
    )]
    Busy { limit: usize },
}

impl From<StoreError> for UploadError {
    fn from(e: StoreError) -> Self {
        Self::Api(e.into())
    }
}

impl From<ObjectsError> for UploadError {
    fn from(e: ObjectsError) -> Self {
        Self::Api(e.into())
    }
}

impl From<IngestError> for UploadError {
    fn from(e: IngestError) -> Self {
        match e {
            IngestError::Objects(e) => e.into(),
            IngestError::Store(e) => e.into(),
        }
    }
}

impl UploadError {
    /// The status, a problem type slug and a title (of all but [`UploadError::Api`], which
    /// answers as the API does).
    fn parts(&self) -> (StatusCode, &'static str, &'static str) {
        match self {
            Self::Api(_) => (
                StatusCode::INTERNAL_SERVER_ERROR,
                "internal",
                "Internal error",
            ),
            Self::TusVersion { .. } => (
                StatusCode::PRECONDITION_FAILED,
                "tus-version",
                "Unsupported tus version",
            ),
            Self::MediaType { .. } => (
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
            ),
            Self::NotARecording(_) => (
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "not-a-recording",
                "Not a recording",
            ),
            Self::Unprocessable(_) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                "not-a-recording",
                "Not a recording",
            ),
            Self::OffsetMismatch { .. } => (StatusCode::CONFLICT, "conflict", "Conflict"),
            Self::TooLarge(_) => (
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload-too-large",
                "Request body too large",
            ),
            Self::Checksum { .. } => (
                StatusCode::from_u16(CHECKSUM_MISMATCH).expect("460 is a valid status code"),
                "checksum-mismatch",
                "Checksum mismatch",
            ),
            Self::Busy { .. } => (
                StatusCode::SERVICE_UNAVAILABLE,
                "unavailable",
                "Service unavailable",
            ),
        }
    }
}

impl IntoResponse for UploadError {
    fn into_response(self) -> Response {
        if let Self::Api(e) = self {
            return e.into_response();
        }
        let (status, slug, title) = self.parts();
        let mut response = Problem {
            type_uri: format!("{PROBLEM_BASE}{slug}"),
            title,
            status: status.as_u16(),
            detail: self.to_string(),
            request_id: None,
        }
        .into_response();
        let headers = response.headers_mut();
        match self {
            Self::TusVersion { .. } => {
                headers.insert("tus-version", HeaderValue::from_static(TUS_VERSION));
            }
            Self::OffsetMismatch { stored, .. } => {
                headers.insert(UPLOAD_OFFSET, HeaderValue::from(stored));
            }
            Self::Busy { .. } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(UPLOAD_RETRY_AFTER_S));
            }
            _ => {}
        }
        response
    }
}

impl UploadError {
    /// The problem type slug of every upload error but [`UploadError::Api`] (one example of each
    /// variant), for the test that the README lists them.
    #[cfg(test)]
    pub(crate) fn slugs() -> Vec<&'static str> {
        let examples = [
            Self::TusVersion { got: None },
            Self::MediaType {
                expected: "",
                got: None,
            },
            Self::NotARecording(String::new()),
            Self::Unprocessable(String::new()),
            Self::OffsetMismatch { sent: 0, stored: 0 },
            Self::TooLarge(String::new()),
            Self::Checksum {
                expected: String::new(),
            },
            Self::Busy { limit: 0 },
        ];
        // A new variant stops this from compiling until it has an example above.
        for e in &examples {
            match e {
                Self::Api(_)
                | Self::TusVersion { .. }
                | Self::MediaType { .. }
                | Self::NotARecording(_)
                | Self::Unprocessable(_)
                | Self::OffsetMismatch { .. }
                | Self::TooLarge(_)
                | Self::Checksum { .. }
                | Self::Busy { .. } => {}
            }
        }
        examples.iter().map(|e| e.parts().1).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_value_is_shown_as_text_not_as_a_rust_option() {
        let e = UploadError::MediaType {
            expected: "application/octet-stream",
            got: Some("text/plain".into()),
        };
        assert_eq!(
            e.to_string(),
            "the body must be sent as application/octet-stream (got `text/plain`)"
        );
        let none = UploadError::TusVersion { got: None };
        assert!(none.to_string().ends_with("(got none)"), "{none}");
    }
}
