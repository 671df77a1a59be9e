//! Cross-origin requests (`--cors-origin`): off by default, since the dashboard is served by
//! the server itself; a list of origins, or `*`, lets pages elsewhere (a notebook, another
//! dashboard) call the API with their own tokens. Tokens travel in the `Authorization` header,
//! never in cookies, so credentials are not allowed.

use std::time::Duration;

use axum::http::{HeaderName, HeaderValue, Method, header};
use tower_http::cors::{AllowOrigin, CorsLayer};

/// Which origins may call the API from a browser.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Cors {
    /// Same origin only (no CORS headers).
    #[default]
    Off,
    /// Any origin.
    Any,
    /// These origins (`scheme://host[:port]`).
    Origins(Vec<HeaderValue>),
}

/// A `--cors-origin` value that is not an origin.
#[derive(Debug, thiserror::Error)]
#[error("CORS origin {given:?}: {why}")]
pub struct BadOrigin {
    given: String,
    why: &'static str,
}

impl Cors {
    /// From the `--cors-origin` values: none → off, `*` → any, else each must be an origin
    /// such as `https://maps.example.org` (no path, no trailing slash).
    pub fn parse<S: AsRef<str>>(values: &[S]) -> Result<Self, BadOrigin> {
        let values: Vec<&str> = values
            .iter()
            .flat_map(|v| v.as_ref().split(','))
            .map(str::trim)
            .filter(|v| !v.is_empty())
            .collect();
        if values.is_empty() {
            return Ok(Self::Off);
        }
        if values.contains(&"*") {
            return Ok(Self::Any);
        }
        let mut origins = Vec::with_capacity(values.len());
        for v in values {
            let bad = |why| BadOrigin {
                given: v.to_owned(),
                why,
            };
            let rest = v
                .strip_prefix("https://")
                .or_else(|| v.strip_prefix("http://"))
                .ok_or_else(|| bad("an origin starts with http:// or https://"))?;
            if rest.is_empty() || rest.contains('/') {
                return Err(bad(
                    "an origin is scheme://host[:port], without a path or trailing slash",
                ));
            }
            origins.push(HeaderValue::from_str(v).map_err(|_| bad("not a valid header value"))?);
        }
        Ok(Self::Origins(origins))
    }

    /// The layer, or `None` when off.
    #[must_use]
    pub fn layer(&self) -> Option<CorsLayer> {
        let origin = match self {
            Self::Off => return None,
            Self::Any => AllowOrigin::any(),
            Self::Origins(list) => AllowOrigin::list(list.clone()),
        };
        let tus = |name: &'static str| HeaderName::from_static(name);
        Some(
            CorsLayer::new()
                .allow_origin(origin)
                .allow_methods([
                    Method::GET,
                    Method::HEAD,
                    Method::POST,
                    Method::PATCH,
                    Method::DELETE,
                    Method::OPTIONS,
                ])
                .allow_headers([
                    header::AUTHORIZATION,
                    header::CONTENT_TYPE,
                    header::IF_NONE_MATCH,
                    tus("tus-resumable"),
                    tus("upload-length"),
                    tus("upload-offset"),
                    tus("upload-metadata"),
                    tus("upload-checksum"),
                    tus("upload-defer-length"),
                    tus("x-request-id"),
                ])
                .expose_headers([
                    header::LOCATION,
                    header::ETAG,
                    header::CONTENT_DISPOSITION,
                    header::RETRY_AFTER,
                    tus("tus-resumable"),
                    tus("tus-version"),
                    tus("tus-extension"),
                    tus("tus-max-size"),
                    tus("upload-offset"),
                    tus("upload-length"),
                    tus("x-request-id"),
                ])
                .max_age(Duration::from_mins(10)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_parse_and_bad_ones_are_named() {
        assert_eq!(Cors::parse::<&str>(&[]).ok(), Some(Cors::Off));
        assert_eq!(Cors::parse(&["*"]).ok(), Some(Cors::Any));
        assert_eq!(
            Cors::parse(&["https://a.example, http://127.0.0.1:8080"]).ok(),
            Some(Cors::Origins(vec![
                HeaderValue::from_static("https://a.example"),
                HeaderValue::from_static("http://127.0.0.1:8080"),
            ]))
        );
        let e = Cors::parse(&["https://a.example/"]).expect_err("trailing slash");
        assert!(e.to_string().contains("https://a.example/"), "{e}");
        let e = Cors::parse(&["a.example"]).expect_err("no scheme");
        assert_eq!(
            (e.given.as_str(), e.why),
            ("a.example", "an origin starts with http:// or https://")
        );
    }
}
