//! `/healthz` (the process is up) and `/readyz` (the database can serve), without tokens.

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use roadtruth_store::Readiness;
use serde::Serialize;

use crate::AppState;

#[derive(Debug, Serialize)]
struct Health {
    status: &'static str,
    version: &'static str,
}

/// 200 whenever the process answers.
pub async fn healthz(State(state): State<AppState>) -> Json<impl Serialize> {
    Json(Health {
        status: "ok",
        version: state.version,
    })
}

#[derive(Debug, Serialize)]
struct Ready {
    status: &'static str,
    #[serde(flatten)]
    readiness: Readiness,
}

/// 200 when the database is reachable, migrated and has PostGIS; else 503 saying which
/// is missing.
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
