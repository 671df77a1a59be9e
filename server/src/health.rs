//! `/healthz` (the process is up) and `/readyz` (the database can serve), without tokens.

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use roadtruth_store::Readiness;
use serde::Serialize;

use crate::AppState;

/// The answer of `/healthz`.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Health {
    /// Always `ok`.
    status: &'static str,
    version: &'static str,
}

/// 200 whenever the process answers.
#[utoipa::path(get, path = "/healthz", operation_id = "healthz", tag = "health", responses((status = 200, body = Health)))]
pub async fn healthz(State(state): State<AppState>) -> Json<Health> {
    Json(Health {
        status: "ok",
        version: state.version,
    })
}

/// The answer of `/readyz`.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Ready {
    /// `ready` or `not_ready`.
    status: &'static str,
    #[serde(flatten)]
    readiness: Readiness,
}

/// 200 when the database is reachable, migrated and has PostGIS; else 503 saying which
/// is missing.
#[utoipa::path(
    get,
    path = "/readyz", operation_id = "readyz",
    tag = "health",
    responses(
        (status = 200, body = Ready, description = "The database is reachable, migrated and has PostGIS"),
        (status = 503, body = Ready, description = "Not ready; the fields say what is missing"),
    )
)]
pub async fn readyz(State(state): State<AppState>) -> Response {
    let readiness = state.store.readiness().await;
    let ready =
        readiness.database && readiness.migrations_applied && readiness.postgis_version.is_some();
    let (status, word) = if ready {
        (StatusCode::OK, "ready")
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, "not_ready")
    };
    (
        status,
        Json(Ready {
            status: word,
            readiness,
        }),
    )
        .into_response()
}
