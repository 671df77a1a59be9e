//! Extractors whose rejections are problems: a malformed id, query or body is a 400 (or 413,
//! 415) `application/problem+json`, never axum's plain-text answer.

use axum::extract::FromRequest;
use axum::extract::FromRequestParts;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Deserializer};

use crate::problem::{ApiError, Problem, ProblemKind};

/// `axum::Json`, rejecting with a problem.
#[derive(Debug, Clone, Copy, Default, FromRequest)]
#[from_request(via(axum::Json), rejection(Rejection))]
pub struct ApiJson<T>(pub T);

impl<T: serde::Serialize> IntoResponse for ApiJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

/// `axum::extract::Query`, rejecting with a problem.
#[derive(Debug, Clone, Copy, Default, FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(Rejection))]
pub struct ApiQuery<T>(pub T);

/// `axum::extract::Path`, rejecting with a problem.
#[derive(Debug, Clone, Copy, Default, FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(Rejection))]
pub struct ApiPath<T>(pub T);

/// A rejection of one of the extractors above: its status (400, 413, 415, 422 …) and axum's
/// description of what was wrong (which names the parameter or the JSON position, and never
/// anything of the server).
#[derive(Debug)]
pub struct Rejection {
    status: StatusCode,
    detail: String,
}

impl IntoResponse for Rejection {
    fn into_response(self) -> Response {
        if self.status.is_server_error() {
            return ApiError::Internal(self.detail).into_response();
        }
        // Query and path rejections are all 400; JSON ones keep their status (415 without
        // a JSON content type, 413 over the body cap, 422 for a body of the wrong shape).
        let kind = match ProblemKind::from_status(self.status) {
            ProblemKind::Other(_) => ProblemKind::BadRequest,
            kind => kind,
        };
        let mut problem = Problem::new(kind, self.detail);
        problem.status = self.status.as_u16();
        problem.into_response()
    }
}

macro_rules! rejection_from {
    ($($rejection:ty),*) => {$(
        impl From<$rejection> for Rejection {
            fn from(r: $rejection) -> Self {
                Self { status: r.status(), detail: r.body_text() }
            }
        }
    )*};
}
rejection_from!(JsonRejection, QueryRejection, PathRejection);

/// Checks a name a client gives something (a display name, a tag, a topic): 1 to `max`
/// characters, no control characters, no leading or trailing space, and nothing that reads as
/// a path step upwards (`..` between separators). Names are never used as paths or object
/// keys; refusing path-like ones keeps them from being mistaken for either downstream.
pub fn check_name(what: &str, name: &str, max: usize) -> Result<(), ApiError> {
    let n = name.chars().count();
    let upward = name.split(['/', '\\']).any(|step| step == "..");
    if n == 0 || n > max || name.chars().any(char::is_control) || name.trim() != name || upward {
        return Err(ApiError::Unprocessable(format!(
            "{what} {name:?}: 1–{max} characters, no control characters, no leading or trailing space, no `..` step"
        )));
    }
    Ok(())
}

/// Whether a JSON value holds a NUL character in any string or key: PostgreSQL stores neither
/// `text` nor `jsonb` with one, so such a body is refused before it reaches the database.
#[must_use]
pub fn has_nul(value: &serde_json::Value) -> bool {
    match value {
        serde_json::Value::String(s) => s.contains('\0'),
        serde_json::Value::Array(items) => items.iter().any(has_nul),
        serde_json::Value::Object(map) => map.iter().any(|(k, v)| k.contains('\0') || has_nul(v)),
        _ => false,
    }
}

/// For optional query parameters: an empty value (`?after=`) is the same as none; any other
/// value must parse.
pub fn empty_as_none<'de, D, T>(deserializer: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    let raw: Option<String> = Option::deserialize(deserializer)?;
    match raw.as_deref().map(str::trim) {
        None | Some("") => Ok(None),
        Some(s) => s
            .parse()
            .map(Some)
            .map_err(|e| serde::de::Error::custom(format!("{s:?}: {e}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::Router;
    use axum::body::Body;
    use axum::http::{Request, header};
    use axum::routing::post;
    use serde_json::Value;
    use tower::ServiceExt;

    async fn post_json(content_type: Option<&str>, body: &'static str) -> (StatusCode, Value) {
        let app = Router::new().route(
            "/echo",
            post(|ApiJson(v): ApiJson<Value>| async move { ApiJson(v) }),
        );
        let mut request = Request::post("/echo");
        if let Some(content_type) = content_type {
            request = request.header(header::CONTENT_TYPE, content_type);
        }
        let response = app
            .oneshot(request.body(Body::from(body)).expect("request"))
            .await
            .expect("infallible");
        let status = response.status();
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 20)
            .await
            .expect("body");
        (
            status,
            serde_json::from_slice(&bytes).unwrap_or(Value::Null),
        )
    }

    #[tokio::test]
    async fn json_rejections_are_problems_that_keep_their_status() {
        let (status, body) = post_json(Some("application/json"), r#"{"a": 1}"#).await;
        assert_eq!(
            (status, body),
            (StatusCode::OK, serde_json::json!({"a": 1}))
        );

        let (status, problem) = post_json(Some("application/json"), "{not json").await;
        assert_eq!(status, StatusCode::BAD_REQUEST);
        assert_eq!(
            problem["type"],
            "https://roadtruth.invalid/problems/bad-request"
        );
        assert_eq!(problem["status"], 400);

        let (status, problem) = post_json(None, "{}").await;
        assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
        assert_eq!(
            problem["type"],
            "https://roadtruth.invalid/problems/unsupported-media-type"
        );
        assert_eq!(problem["status"], 415);
        assert!(
            problem["detail"]
                .as_str()
                .is_some_and(|d| d.contains("Content-Type"))
        );
    }
}
