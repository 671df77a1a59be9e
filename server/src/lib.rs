//! The HTTP API of roadtruth (SPEC §7): an axum [`Router`] over the store and the object
//! store. It reads and writes only through `roadtruth-store` (no SQL here) and
//! `roadtruth-objects`.
//!
//! Start from [`app`] (the routes and the layers around them), then [`problem`] (every error a
//! client sees, RFC 9457) and [`auth`] (the bearer-token gates); [`assets`] serves the map
//! dashboard (the built `web/`). Not here: running jobs
//! (`roadtruth-worker`) and the command line (the `roadtruth` binary, which calls [`serve`]).

pub mod assets;
pub mod auth;
pub mod cors;
pub mod evaluations;
pub mod events;
pub mod export;
pub mod extract;
pub mod frames;
pub mod geo;
pub mod health;
pub mod limits;
pub mod models;
pub mod openapi;
pub mod overlay;
pub mod page;
pub mod problem;
pub mod recordings;
pub mod uploads;

use std::future::Future;

use axum::Router;
use axum::extract::Request;
use axum::http::{HeaderName, StatusCode};
use axum::middleware;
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
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::auth::RequireRole;
use crate::cors::Cors;
use crate::limits::{BODY_LIMIT_BYTES, MODEL_LIMIT_BYTES, MODEL_TIMEOUT, REQUEST_TIMEOUT};
use crate::problem::{ApiError, PanicAsProblem, REQUEST_ID};

/// What every handler shares. Cloning is cheap (pools and `Arc`s).
#[derive(Debug, Clone)]
pub struct AppState {
    pub store: Store,
    pub objects: Objects,
    /// The server's version, reported by `/healthz`.
    pub version: &'static str,
    /// The upload routes' caps and locks.
    pub uploads: uploads::Uploads,
    /// Which other origins' pages may call the API.
    pub cors: Cors,
    /// What the dashboard page is told (`/config.json`).
    pub dashboard: assets::Dashboard,
    /// Tiles of finished evaluations, in memory.
    pub tiles: geo::answer_cache::AnswerCache,
    /// Region statistics over finished evaluations (JSON answers), in memory.
    pub stats: geo::answer_cache::AnswerCache,
    /// Finished evaluations' frames, in memory, for region statistics of areas not asked
    /// before.
    pub frames: geo::frame_cache::FrameCache,
}

impl AppState {
    /// A state with the defaults for everything but the store and objects (no CORS).
    #[must_use]
    pub fn new(store: Store, objects: Objects, version: &'static str) -> Self {
        Self {
            store,
            objects,
            version,
            cors: Cors::Off,
            dashboard: assets::Dashboard {
                basemap_style: None,
                version,
            },
            uploads: uploads::Uploads::new(
                limits::DEFAULT_MAX_UPLOAD_BYTES,
                limits::DEFAULT_UPLOAD_CONCURRENCY,
            ),
            tiles: geo::answer_cache::AnswerCache::default(),
            stats: geo::answer_cache::AnswerCache::new(
                geo::answer_cache::DEFAULT_STATS_CACHE_BYTES,
            ),
            frames: geo::frame_cache::FrameCache::default(),
        }
    }
}

/// A group of routes that share a gate and layers. [`groups`] lists them all; [`app`] and
/// [`openapi_document`] both read that one list, so the document and the server agree.
pub struct Group {
    /// The least role the routes need; `None` for the public health routes.
    pub role: Option<Role>,
    /// How long the response may take to start; `None` for streams that run as long as the
    /// client reads (the store's acquire timeout bounds their first byte).
    pub timeout: Option<std::time::Duration>,
    /// The largest body the routes read.
    pub body_limit: usize,
    /// Headers set on every response of the routes, the gate's refusals included.
    pub response_headers: &'static [(&'static str, &'static str)],
    pub routes: OpenApiRouter<AppState>,
}

impl std::fmt::Debug for Group {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Group")
            .field("role", &self.role)
            .field("timeout", &self.timeout)
            .field("body_limit", &self.body_limit)
            .field("response_headers", &self.response_headers)
            .finish_non_exhaustive()
    }
}

impl Group {
    fn new(role: Option<Role>, routes: OpenApiRouter<AppState>) -> Self {
        Self {
            role,
            timeout: Some(REQUEST_TIMEOUT),
            body_limit: BODY_LIMIT_BYTES,
            response_headers: &[],
            routes,
        }
    }

    fn streamed(mut self) -> Self {
        self.timeout = None;
        self
    }

    fn with_limits(mut self, body_limit: usize, timeout: std::time::Duration) -> Self {
        self.body_limit = body_limit;
        self.timeout = Some(timeout);
        self
    }

    /// Upload routes: no timeout, and no body cap here (their handlers hold bodies to the
    /// upload's length and the server's `--max-upload-bytes`, which a static list cannot know).
    fn uploads(mut self) -> Self {
        self.timeout = None;
        self.body_limit = usize::MAX;
        self
    }

    fn with_headers(mut self, headers: &'static [(&'static str, &'static str)]) -> Self {
        self.response_headers = headers;
        self
    }
}

/// Every route of the server, by gate.
#[must_use]
pub fn groups() -> Vec<Group> {
    let mut groups = vec![
        Group::new(
            None,
            OpenApiRouter::new()
                .routes(routes!(health::healthz))
                .routes(routes!(health::readyz)),
        ),
        Group::new(
            Some(Role::Viewer),
            OpenApiRouter::new()
                .routes(routes!(openapi::openapi_json))
                .routes(routes!(auth::session))
                .routes(routes!(recordings::list))
                .routes(routes!(recordings::get))
                .routes(routes!(evaluations::list))
                .routes(routes!(evaluations::get))
                .routes(routes!(overlay::overlay))
                .routes(routes!(models::list))
                .routes(routes!(models::get)),
        ),
        Group::new(
            Some(Role::Viewer),
            OpenApiRouter::new()
                .routes(routes!(frames::geojson))
                .routes(routes!(events::events)),
        )
        .streamed(),
        Group::new(
            Some(Role::Uploader),
            OpenApiRouter::new()
                .routes(routes!(evaluations::create))
                .routes(routes!(evaluations::cancel))
                .routes(routes!(recordings::update))
                .routes(routes!(evaluations::delete))
                .routes(routes!(recordings::delete)),
        ),
        Group::new(
            Some(Role::Uploader),
            OpenApiRouter::new().routes(routes!(models::create)),
        )
        .with_limits(MODEL_LIMIT_BYTES + (2 << 20), MODEL_TIMEOUT),
        Group::new(
            Some(Role::Admin),
            OpenApiRouter::new().routes(routes!(models::delete)),
        ),
        Group::new(
            Some(Role::Uploader),
            OpenApiRouter::new()
                .routes(routes!(uploads::tus::options, uploads::tus::create))
                .routes(routes!(
                    uploads::tus::head,
                    uploads::tus::status,
                    uploads::tus::patch,
                    uploads::tus::terminate
                )),
        )
        .uploads()
        .with_headers(uploads::tus::RESPONSE_HEADERS),
        Group::new(
            Some(Role::Uploader),
            OpenApiRouter::new().routes(routes!(uploads::plain::create)),
        )
        .uploads(),
    ];
    // Frames by place, regions, comparisons and tiles.
    groups.extend(geo::groups());
    groups
}

/// The OpenAPI document of [`groups`] (served by [`openapi::openapi_json`]).
#[must_use]
pub fn openapi_document() -> utoipa::openapi::OpenApi {
    let mut document = openapi::base();
    for group in groups() {
        let mut part = group.routes.into_openapi();
        openapi::mark(&mut part, group.role);
        document.merge(part);
    }
    document
}

/// The whole application: [`groups`] behind their gates, the public dashboard
/// ([`assets::routes`], not part of the API document), and the layers every request passes.
///
/// Outermost first: a request id (`x-request-id`, kept when the client sent one), a trace span
/// carrying it, the id echoed on the response, [`problem::finish_problems`], panics caught as
/// internal errors. Per group: the token gate, a body cap and (but for streams) a timeout.
pub fn app(state: AppState) -> Router {
    let request_id = HeaderName::from_static(REQUEST_ID);
    let mut router = Router::new();
    for group in groups() {
        router = router.merge(layered(group, &state));
    }
    // Outside the gates: a browser's preflight carries no token.
    if let Some(cors) = state.cors.layer() {
        router = router.layer(cors);
    }
    router
        .merge(assets::routes(state.dashboard.clone()))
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

/// The routes of `group` with its layers (innermost first: timeout, gate, body cap, headers).
fn layered(group: Group, state: &AppState) -> Router<AppState> {
    let headers = group.response_headers;
    let (mut routes, _) = group.routes.split_for_parts();
    if let Some(timeout) = group.timeout {
        routes = routes.route_layer(TimeoutLayer::with_status_code(
            StatusCode::GATEWAY_TIMEOUT,
            timeout,
        ));
    }
    if let Some(role) = group.role {
        routes = RequireRole(role).guard(routes, state);
    }
    routes = routes.route_layer(RequestBodyLimitLayer::new(group.body_limit));
    if !headers.is_empty() {
        routes = routes.route_layer(middleware::map_response(
            move |mut response: axum::response::Response| async move {
                for (name, value) in headers {
                    response.headers_mut().insert(
                        HeaderName::from_static(name),
                        axum::http::HeaderValue::from_static(value),
                    );
                }
                response
            },
        ));
    }
    routes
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
