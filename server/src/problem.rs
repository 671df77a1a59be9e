//! Every error a client sees: an RFC 9457 `application/problem+json` body with a stable `type`.
//!
//! Handlers return [`ApiError`]. An internal failure carries its message to
//! [`finish_problems`], the one middleware that logs it (once, inside the request's span) and
//! answers the client with the request id instead of the message. The same middleware turns the
//! bare error responses of layers (body limit, timeout, 405) into problems, so every 4xx and
//! 5xx has one shape.

use axum::extract::Request;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use roadtruth_store::StoreError;
use roadtruth_store::tokens::Role;
use serde::Serialize;

/// The media type of problem details (RFC 9457 §3).
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Where the problem types live; a type URI is this plus the kind's slug.
pub const PROBLEM_BASE: &str = "https://roadtruth.invalid/problems/";

/// The header carrying the request id (set when the client sent none, echoed on the response).
pub const REQUEST_ID: &str = "x-request-id";

/// The stable kinds of problem; the slug is part of the API.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemKind {
    /// A malformed id, parameter or body.
    BadRequest,
    /// No token, or one that is not valid.
    Unauthorized,
    /// A valid token whose role is too low.
    Forbidden,
    /// No such resource (or route).
    NotFound,
    /// The route exists, the method does not.
    MethodNotAllowed,
    /// The request conflicts with stored state.
    Conflict,
    /// The request body is over the cap.
    PayloadTooLarge,
    /// The body is not of a media type the route takes.
    UnsupportedMediaType,
    /// The body is well-formed but its content is not acceptable (unknown references,
    /// parameters out of range, a model that fails its checks).
    Unprocessable,
    /// The request took longer than the server allows.
    Timeout,
    /// A dependency (the database) is unavailable for now; try again.
    Unavailable,
    /// The server's storage has no room left (RFC 4918's 507): not worth a retry until an
    /// operator frees space.
    InsufficientStorage,
    /// A failure of the server; details are in its log.
    Internal,
    /// A status without a kind of its own.
    Other(StatusCode),
}

impl ProblemKind {
    /// The kind the status of a bare error response stands for.
    #[must_use]
    pub fn from_status(status: StatusCode) -> Self {
        match status {
            StatusCode::BAD_REQUEST => Self::BadRequest,
            StatusCode::UNAUTHORIZED => Self::Unauthorized,
            StatusCode::FORBIDDEN => Self::Forbidden,
            StatusCode::NOT_FOUND => Self::NotFound,
            StatusCode::METHOD_NOT_ALLOWED => Self::MethodNotAllowed,
            StatusCode::CONFLICT => Self::Conflict,
            StatusCode::PAYLOAD_TOO_LARGE => Self::PayloadTooLarge,
            StatusCode::UNSUPPORTED_MEDIA_TYPE => Self::UnsupportedMediaType,
            StatusCode::UNPROCESSABLE_ENTITY => Self::Unprocessable,
            StatusCode::GATEWAY_TIMEOUT | StatusCode::REQUEST_TIMEOUT => Self::Timeout,
            StatusCode::SERVICE_UNAVAILABLE => Self::Unavailable,
            StatusCode::INSUFFICIENT_STORAGE => Self::InsufficientStorage,
            StatusCode::INTERNAL_SERVER_ERROR => Self::Internal,
            other => Self::Other(other),
        }
    }

    /// The HTTP status.
    #[must_use]
    pub fn status(self) -> StatusCode {
        match self {
            Self::BadRequest => StatusCode::BAD_REQUEST,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::Forbidden => StatusCode::FORBIDDEN,
            Self::NotFound => StatusCode::NOT_FOUND,
            Self::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            Self::Conflict => StatusCode::CONFLICT,
            Self::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            Self::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::Unprocessable => StatusCode::UNPROCESSABLE_ENTITY,
            Self::Timeout => StatusCode::GATEWAY_TIMEOUT,
            Self::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
            Self::InsufficientStorage => StatusCode::INSUFFICIENT_STORAGE,
            Self::Internal => StatusCode::INTERNAL_SERVER_ERROR,
            Self::Other(status) => status,
        }
    }

    /// The `type` URI; `about:blank` (RFC 9457 §4.2.1) for statuses without a kind.
    #[must_use]
    pub fn type_uri(self) -> String {
        let slug = match self {
            Self::BadRequest => "bad-request",
            Self::Unauthorized => "unauthorized",
            Self::Forbidden => "forbidden",
            Self::NotFound => "not-found",
            Self::MethodNotAllowed => "method-not-allowed",
            Self::Conflict => "conflict",
            Self::PayloadTooLarge => "payload-too-large",
            Self::UnsupportedMediaType => "unsupported-media-type",
            Self::Unprocessable => "unprocessable",
            Self::Timeout => "timeout",
            Self::Unavailable => "unavailable",
            Self::InsufficientStorage => "insufficient-storage",
            Self::Internal => "internal",
            Self::Other(_) => return "about:blank".to_owned(),
        };
        format!("{PROBLEM_BASE}{slug}")
    }

    /// The `title`: the same for every occurrence of the kind.
    #[must_use]
    pub fn title(self) -> &'static str {
        match self {
            Self::BadRequest => "Bad request",
            Self::Unauthorized => "Authentication required",
            Self::Forbidden => "Not allowed for this token's role",
            Self::NotFound => "Not found",
            Self::MethodNotAllowed => "Method not allowed",
            Self::Conflict => "Conflict",
            Self::PayloadTooLarge => "Request body too large",
            Self::UnsupportedMediaType => "Unsupported media type",
            Self::Unprocessable => "Request not acceptable as sent",
            Self::Timeout => "Request timed out",
            Self::Unavailable => "Service unavailable",
            Self::InsufficientStorage => "Insufficient storage",
            Self::Internal => "Internal error",
            Self::Other(status) => status.canonical_reason().unwrap_or("Error"),
        }
    }

    /// What to say when a layer answered with a bare status.
    fn default_detail(self) -> String {
        match self {
            Self::PayloadTooLarge => format!(
                "the request body is over the {}-byte cap",
                crate::limits::BODY_LIMIT_BYTES
            ),
            Self::Timeout => format!(
                "the request took longer than {} s",
                crate::limits::REQUEST_TIMEOUT.as_secs()
            ),
            Self::MethodNotAllowed => {
                "this route does not take that method (see the Allow header)".to_owned()
            }
            Self::NotFound => "no such route".to_owned(),
            Self::Internal => INTERNAL_DETAIL.to_owned(),
            other => other.title().to_owned(),
        }
    }
}

const INTERNAL_DETAIL: &str = "internal error, see server log";

/// A problem details object (RFC 9457 §3.1).
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Problem {
    /// A URI naming the kind of problem, stable across versions.
    #[serde(rename = "type")]
    pub type_uri: String,
    pub title: &'static str,
    pub status: u16,
    pub detail: String,
    /// The request id, on internal errors: what to quote when asking for the server log.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}

impl Problem {
    /// A problem of `kind` with `detail`.
    #[must_use]
    pub fn new(kind: ProblemKind, detail: impl Into<String>) -> Self {
        Self {
            type_uri: kind.type_uri(),
            title: kind.title(),
            status: kind.status().as_u16(),
            detail: detail.into(),
            request_id: None,
        }
    }

    /// The body and content type, with `status`.
    fn into_response_with(self, status: StatusCode) -> Response {
        let body = serde_json::to_vec(&self).unwrap_or_else(|_| b"{}".to_vec());
        (
            status,
            [(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON))],
            body,
        )
            .into_response()
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        self.into_response_with(status)
    }
}

/// What a handler or extractor can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// A malformed id, parameter or body: the message says which and why.
    #[error("{0}")]
    BadRequest(String),
    /// No `Authorization: Bearer` header.
    #[error("this route needs an `Authorization: Bearer <token>` header")]
    MissingToken,
    /// A token that is unknown, revoked or malformed.
    #[error("the bearer token is not valid (unknown, revoked or malformed)")]
    InvalidToken,
    /// The token is valid but its role is below what the route needs.
    #[error("this route needs the {needed} role; the token has {has}", needed = .needed.as_str(), has = .has.as_str())]
    Forbidden { needed: Role, has: Role },
    /// The role may do this, but not to what another token stored.
    #[error("{0}")]
    ForbiddenOwner(String),
    /// No such resource.
    #[error("{what} {id} does not exist")]
    NotFound { what: &'static str, id: String },
    /// The request conflicts with stored state.
    #[error("{0}")]
    Conflict(String),
    /// The body is not of a media type the route takes: the message names the ones it does.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// A well-formed request whose content cannot be accepted: the message says what.
    #[error("{0}")]
    Unprocessable(String),
    /// A body (or one part of it) over its cap.
    #[error("{0}")]
    PayloadTooLarge(String),
    /// The database or the object store is unreachable or restarting: worth a retry. Names
    /// which.
    #[error("the {0} is unavailable; try again shortly")]
    Unavailable(&'static str),
    /// The object store has no room left (a full disk under a local directory).
    #[error(
        "the server's storage is full (no space left on its disk): nothing more can be stored \
         until its operator frees space"
    )]
    StorageFull,
    /// Something the server needs besides its database is missing (e.g. ONNX Runtime for
    /// checking a model); the message says what, and how to get it.
    #[error("{0}")]
    Dependency(String),
    /// A failure of the server. The message goes to the log, never to the client.
    #[error("internal error: {0}")]
    Internal(String),
}

impl ApiError {
    /// The kind of problem this is.
    #[must_use]
    pub fn kind(&self) -> ProblemKind {
        match self {
            Self::BadRequest(_) => ProblemKind::BadRequest,
            Self::MissingToken | Self::InvalidToken => ProblemKind::Unauthorized,
            Self::Forbidden { .. } | Self::ForbiddenOwner(_) => ProblemKind::Forbidden,
            Self::NotFound { .. } => ProblemKind::NotFound,
            Self::Conflict(_) => ProblemKind::Conflict,
            Self::UnsupportedMediaType(_) => ProblemKind::UnsupportedMediaType,
            Self::Unprocessable(_) => ProblemKind::Unprocessable,
            Self::PayloadTooLarge(_) => ProblemKind::PayloadTooLarge,
            Self::Unavailable(_) | Self::Dependency(_) => ProblemKind::Unavailable,
            Self::StorageFull => ProblemKind::InsufficientStorage,
            Self::Internal(_) => ProblemKind::Internal,
        }
    }

    /// A `NotFound` for the resource `what` with this id.
    pub fn not_found(what: &'static str, id: impl std::fmt::Display) -> Self {
        Self::NotFound {
            what,
            id: id.to_string(),
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        if e.is_transient() {
            // Logged here because the client learns nothing of the cause; not an internal
            // error (nothing is broken in the server), so it is a warning.
            tracing::warn!(error = %e, "database unavailable");
            return Self::Unavailable("database");
        }
        match e {
            StoreError::NotFound { what, id } => Self::NotFound { what, id },
            StoreError::Invalid(m) => Self::BadRequest(m),
            StoreError::InUse(m) => Self::Conflict(m),
            e @ (StoreError::Database(_) | StoreError::Migrate(_)) => Self::Internal(e.to_string()),
        }
    }
}

impl From<roadtruth_objects::ObjectsError> for ApiError {
    fn from(e: roadtruth_objects::ObjectsError) -> Self {
        if e.is_storage_full() {
            tracing::error!(error = %e, "object store full");
            return Self::StorageFull;
        }
        if e.is_transient() {
            tracing::warn!(error = %e, "object store unavailable");
            return Self::Unavailable("object store");
        }
        Self::Internal(format!("object store: {e}"))
    }
}

/// The message of an internal failure, on its way from the handler to [`finish_problems`].
#[derive(Debug, Clone)]
pub struct InternalFailure(pub String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let kind = self.kind();
        let mut response = match &self {
            Self::Internal(message) => {
                let mut r = Problem::new(kind, INTERNAL_DETAIL).into_response();
                r.extensions_mut().insert(InternalFailure(message.clone()));
                r
            }
            other => Problem::new(kind, other.to_string()).into_response(),
        };
        let challenge = match self {
            Self::MissingToken => Some(r#"Bearer realm="roadtruth""#),
            Self::InvalidToken => Some(r#"Bearer realm="roadtruth", error="invalid_token""#),
            Self::Forbidden { .. } => {
                Some(r#"Bearer realm="roadtruth", error="insufficient_scope""#)
            }
            _ => None,
        };
        if let Some(challenge) = challenge {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static(challenge),
            );
        }
        if kind == ProblemKind::Unavailable {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("5"));
        }
        response
    }
}

/// The middleware that gives every error response its final shape: logs internal failures
/// once and answers with the request id; turns bare and plain-text 4xx/5xx responses (of
/// layers, of axum's 405) into problems.
pub async fn finish_problems(request: Request, next: Next) -> Response {
    let request_id = request
        .headers()
        .get(REQUEST_ID)
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned);
    let mut response = next.run(request).await;
    if let Some(InternalFailure(message)) = response.extensions_mut().remove::<InternalFailure>() {
        // The one place an internal error is logged; the span carries the request id.
        tracing::error!(error = %message, "request failed");
        let detail = match &request_id {
            Some(id) => format!("{INTERNAL_DETAIL} (request id {id})"),
            None => INTERNAL_DETAIL.to_owned(),
        };
        let mut problem = Problem::new(ProblemKind::Internal, detail);
        problem.request_id = request_id;
        return problem.into_response();
    }
    let status = response.status();
    if (status.is_client_error() || status.is_server_error()) && !is_json(response.headers()) {
        let kind = ProblemKind::from_status(status);
        let (mut parts, _) = response.into_parts();
        parts.headers.remove(header::CONTENT_LENGTH);
        let fresh = Problem::new(kind, kind.default_detail()).into_response_with(status);
        let (fresh_parts, body) = fresh.into_parts();
        parts.headers.extend(fresh_parts.headers);
        return Response::from_parts(parts, body);
    }
    response
}

/// Problems, and JSON a handler chose to send with an error status (`/readyz`), stay as
/// they are; only bare and plain-text bodies are replaced.
fn is_json(headers: &HeaderMap) -> bool {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|v| {
            let v = v.trim();
            v.eq_ignore_ascii_case("application/json") || v.ends_with("+json")
        })
}

/// The answer to a panicking handler: an internal failure like any other, logged by
/// [`finish_problems`].
#[derive(Debug, Clone, Copy, Default)]
pub struct PanicAsProblem;

impl tower_http::catch_panic::ResponseForPanic for PanicAsProblem {
    type ResponseBody = axum::body::Body;

    fn response_for_panic(
        &mut self,
        panic: Box<dyn std::any::Any + Send + 'static>,
    ) -> axum::http::Response<Self::ResponseBody> {
        let message = panic
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a handler panicked".to_owned());
        ApiError::Internal(format!("handler panicked: {message}")).into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_problem_type_the_server_returns_is_in_the_readmes_list() {
        // Every kind is some status's kind; the upload routes add their own.
        let mut slugs: Vec<String> = (100..=599)
            .filter_map(|code| StatusCode::from_u16(code).ok())
            .map(|status| ProblemKind::from_status(status).type_uri())
            .filter_map(|uri| uri.strip_prefix(PROBLEM_BASE).map(str::to_owned))
            .chain(
                crate::uploads::error::UploadError::slugs()
                    .into_iter()
                    .map(str::to_owned),
            )
            .collect();
        slugs.sort();
        slugs.dedup();
        assert!(slugs.len() >= 16, "{slugs:?}");
        let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
            .expect("the README");
        let missing: Vec<&String> = slugs
            .iter()
            .filter(|slug| !readme.contains(&format!("| `{slug}` |")))
            .collect();
        assert!(
            missing.is_empty(),
            "README.md's problem types lack {missing:?}"
        );
    }
}
