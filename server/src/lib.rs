//! The HTTP API of roadtruth (SPEC §7): an axum [`Router`] over the store and the object
//! store. It reads and writes only through `roadtruth-store` (no SQL here) and
//! `roadtruth-objects`.
//!
//! Start from [`app`] (the routes and the layers around them), then [`problem`] (every error a
//! client sees, RFC 9457) and [`auth`] (the bearer-token gates). Not here: running jobs
//! (`roadtruth-worker`) and the command line (the `roadtruth` binary, which calls [`serve`]).

pub mod auth;
pub mod evaluations;
pub mod extract;
pub mod frames;
pub mod health;
pub mod limits;
pub mod models;
pub mod page;
pub mod problem;
pub mod recordings;

use std::future::Future;

use axum::Router;
use axum::extract::Request;
use axum::http::{HeaderName, StatusCode};
use axum::middleware;
use axum::routing::get;
use roadtruth_objects::Objects;
use roadtruth_store::Store;
use roadtruth_store::tokens::Role;
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use tracing::Level;

use crate::auth::RequireRole;
use crate::limits::{BODY_LIMIT_BYTES, REQUEST_TIMEOUT};
use crate::problem::{ApiError, PanicAsProblem, REQUEST_ID};

/// What every handler shares. Cloning is cheap (pools and `Arc`s).
#[derive(Debug, Clone)]
pub struct AppState {
    pub store: Store,
    pub objects: Objects,
    /// The server's version, reported by `/healthz`.
    pub version: &'static str,
}

/// The whole application: health, `/api/v1`, and the layers every request passes.
///
/// Outermost first: a request id (`x-request-id`, kept when the client sent one), a trace span
/// carrying it, the id echoed on the response, [`problem::finish_problems`], panics caught as
/// internal errors. Inside `/api/v1`: a body cap, a timeout (not for streamed exports) and the
/// token gate.
pub fn app(state: AppState) -> Router {
    let request_id = HeaderName::from_static(REQUEST_ID);
    Router::new()
        .route("/healthz", get(health::healthz))
        .route("/readyz", get(health::readyz))
        .nest("/api/v1", api(&state))
        .fallback(not_found)
        .layer(
            ServiceBuilder::new()
                .layer(SetRequestIdLayer::new(request_id.clone(), MakeRequestUuid))
                .layer(
                    TraceLayer::new_for_http()
                        .make_span_with(request_span)
                        .on_response(DefaultOnResponse::new().level(Level::INFO))
                        // Failures are logged once, by finish_problems (and by the stream
                        // of an export that breaks off), not again here.
                        .on_failure(()),
                )
                .layer(PropagateRequestIdLayer::new(request_id))
                .layer(middleware::from_fn(problem::finish_problems))
                .layer(CatchPanicLayer::custom(PanicAsProblem)),
        )
        .with_state(state)
}

/// The `/api/v1` routes.
fn api(state: &AppState) -> Router<AppState> {
    let timed = Router::new()
        .route("/recordings", get(recordings::list))
        .route("/recordings/{id}", get(recordings::get))
        .route("/evaluations", get(evaluations::list))
        .route("/evaluations/{id}", get(evaluations::get))
        .route("/models", get(models::list))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::GATEWAY_TIMEOUT,
            REQUEST_TIMEOUT,
        ));
    // Streams run as long as the client reads; the timeout would only bound the first byte,
    // which the store's own acquire timeout already does.
    let streamed = Router::new().route("/evaluations/{id}/frames.geojson", get(frames::geojson));
    let viewer = RequireRole(Role::Viewer).guard(timed.merge(streamed), state);
    viewer.layer(RequestBodyLimitLayer::new(BODY_LIMIT_BYTES))
}

async fn not_found(request: Request) -> ApiError {
    ApiError::NotFound {
        what: "route",
        id: request.uri().path().to_owned(),
    }
}

/// The span of one request: method, path (never the query, which may be long) and request id.
fn request_span(request: &Request) -> tracing::Span {
    let id = request
        .headers()
        .get(REQUEST_ID)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("-");
    tracing::info_span!(
        "request",
        method = %request.method(),
        path = %request.uri().path(),
        request_id = %id,
    )
}

/// Serves [`app`] on `listener` until `shutdown` completes, then stops accepting and lets the
/// requests in flight finish.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    if let Ok(address) = listener.local_addr() {
        tracing::info!(%address, version = state.version, "serving the roadtruth API");
    }
    axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await
}
