//! The map dashboard (SPEC §8): the built `web/dist` embedded in the binary with `rust-embed`
//! (read from disk in debug builds), served at `/` and `/assets/*`, and the page's settings
//! at `/config.json`. These routes are public — the page must load before anyone can sign
//! in — and they serve nothing but the embedded files: no path from a request reaches the
//! file system. Every API route stays behind its token.
//!
//! Without `web/dist` at build time (no Node.js where the binary was built) the server still
//! compiles, and `/` answers a short page that says how to build the dashboard.

use axum::Json;
use axum::Router;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use rust_embed::RustEmbed;
use serde::Serialize;

use crate::problem::ApiError;

/// The built dashboard (`npm run build` in `web/`).
#[derive(RustEmbed)]
#[folder = "../web/dist/"]
#[allow_missing = true]
struct Dist;

/// What the page is told by the server (`GET /config.json`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Dashboard {
    /// A MapLibre style URL for the basemap (`ROADTRUTH_BASEMAP_STYLE`); `None`: a plain
    /// background, which needs no network.
    pub basemap_style: Option<String>,
    /// The server's version.
    pub version: &'static str,
}

/// Hashed file names under `/assets/` never change content: cache them for a year.
const IMMUTABLE: &str = "public, max-age=31536000, immutable";
/// The page itself names the current assets: revalidate it every time.
const REVALIDATE: &str = "no-cache";

const MISSING: &str = "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>roadtruth</title></head>\
<body><h1>roadtruth</h1><p>The map dashboard was not built into this binary. Run <code>make setup</code> \
(it runs <code>npm ci &amp;&amp; npm run build</code> in <code>web/</code>, which needs Node.js), then build \
roadtruth again. The API is at <a href=\"/api/v1/openapi.json\">/api/v1/openapi.json</a>.</p></body></html>\n";

/// The public routes of the dashboard.
pub fn routes<S: Clone + Send + Sync + 'static>(dashboard: Dashboard) -> Router<S> {
    Router::new()
        .route("/", get(index))
        .route("/index.html", get(index))
        .route("/assets/{*path}", get(asset))
        .route("/config.json", get(config))
        .with_state(dashboard)
}

async fn index(headers: HeaderMap) -> Response {
    match Dist::get("index.html") {
        Some(file) => file_response(&file, "text/html; charset=utf-8", REVALIDATE, &headers),
        None => (
            [
                (header::CONTENT_TYPE, "text/html; charset=utf-8"),
                (header::CACHE_CONTROL, REVALIDATE),
            ],
            MISSING,
        )
            .into_response(),
    }
}

async fn asset(Path(path): Path<String>, headers: HeaderMap) -> Response {
    // Only names the build produced are served: the embedded set is the whole namespace.
    let name = format!("assets/{path}");
    match Dist::get(&name) {
        Some(file) => file_response(&file, content_type(&name), IMMUTABLE, &headers),
        None => ApiError::NotFound {
            what: "asset",
            id: name,
        }
        .into_response(),
    }
}

async fn config(State(dashboard): State<Dashboard>) -> Response {
    ([(header::CACHE_CONTROL, REVALIDATE)], Json(dashboard)).into_response()
}

/// The file with its type, cache policy and an ETag from its content hash; `304` when the
/// client already has it.
fn file_response(
    file: &rust_embed::EmbeddedFile,
    content_type: &'static str,
    cache: &'static str,
    request: &HeaderMap,
) -> Response {
    let etag = format!("\"{}\"", hex(&file.metadata.sha256_hash()[..16]));
    let fresh = request
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag));
    let etag = HeaderValue::from_str(&etag).expect("hex digits in quotes are a valid header");
    let headers = [
        (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
        (header::CACHE_CONTROL, HeaderValue::from_static(cache)),
        (header::ETAG, etag),
        (
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ),
    ];
    if fresh {
        return (StatusCode::NOT_MODIFIED, headers).into_response();
    }
    (headers, file.data.clone().into_owned()).into_response()
}

/// The media type of a built file, by its extension (the few kinds Vite writes).
fn content_type(name: &str) -> &'static str {
    match name.rsplit_once('.').map(|(_, ext)| ext) {
        Some("html") => "text/html; charset=utf-8",
        // Module workers need a JavaScript type, .mjs included.
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("json" | "map") => "application/json",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("jpg" | "jpeg") => "image/jpeg",
        Some("webp") => "image/webp",
        Some("ico") => "image/x-icon",
        Some("woff2") => "font/woff2",
        Some("wasm") => "application/wasm",
        _ => "application/octet-stream",
    }
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_files_get_their_media_types() {
        assert_eq!(
            content_type("assets/index-1a2b.js"),
            "text/javascript; charset=utf-8"
        );
        assert_eq!(
            content_type("assets/maplibre-gl-worker-x.mjs"),
            "text/javascript; charset=utf-8"
        );
        assert_eq!(
            content_type("assets/index-1a2b.css"),
            "text/css; charset=utf-8"
        );
        assert_eq!(content_type("assets/blob"), "application/octet-stream");
    }
}
