//! The OpenAPI 3.1 document, generated from the handlers' `#[utoipa::path]` annotations and
//! the route groups of [`crate::groups`], served at `/api/v1/openapi.json`.
//!
//! The document's security is not written by hand on each handler: [`mark`] sets it from the
//! group's gate, the same value that [`crate::app`] enforces, so the document cannot claim a
//! role that the server does not check (and the route-table test holds the server to it).

use std::sync::OnceLock;

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use roadtruth_store::tokens::Role;
use utoipa::openapi::path::Operation;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme};
use utoipa::openapi::{ContentBuilder, OpenApi, Ref, RefOr, ResponseBuilder};
use utoipa::{Modify, OpenApi as _};

use crate::problem::{PROBLEM_JSON, Problem};

/// The name of the bearer scheme in `components.securitySchemes`.
pub const BEARER: &str = "bearer";

#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "roadtruth",
        description = "Lidar-derived ground truth for camera road segmentation: recordings, \
            models, evaluations, their geolocated frame scores, regions and comparisons. \
            Every route but /healthz and /readyz takes `Authorization: Bearer <token>` \
            (`roadtruth token create`); the role a route needs is the scope of its security \
            requirement (viewer < uploader < admin). Errors are RFC 9457 problem details.",
        license(name = "Apache-2.0", identifier = "Apache-2.0"),
    ),
    components(schemas(Problem)),
    modifiers(&BearerScheme),
    tags(
        (name = "health", description = "Liveness and readiness, without a token"),
        (name = "recordings", description = "Uploaded drives"),
        (name = "uploads", description = "Resumable uploads of recordings (tus 1.0: creation, termination, checksum)"),
        (name = "models", description = "Segmentation sources: label topics, label folders, ONNX"),
        (name = "evaluations", description = "A model scored on a recording, and its frames"),
        (name = "regions", description = "Saved regions, and the statistics of any area"),
        (name = "comparisons", description = "Evaluations cell by cell; models over drives (Table II)"),
        (name = "tiles", description = "Vector tiles of frames (MVT) and their TileJSON"),
        (name = "meta", description = "This document"),
    )
)]
struct ApiDoc;

struct BearerScheme;

impl Modify for BearerScheme {
    fn modify(&self, openapi: &mut OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            BEARER,
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "An API token (`rt_…`); its role must be at least the scope listed",
                    ))
                    .build(),
            ),
        );
    }
}

/// The document's head: info, tags, the problem schema and the bearer scheme, no paths.
pub(crate) fn base() -> OpenApi {
    ApiDoc::openapi()
}

/// Gives every operation of `part` the security of its gate (`None`: public) and the error
/// responses every route can answer: 401 and 403 behind a gate, 413, 500, 503 and a problem
/// as `default` everywhere, so a client (and a schema checker) knows the shape of any error.
pub(crate) fn mark(part: &mut OpenApi, role: Option<Role>) {
    for item in part.paths.paths.values_mut() {
        let operations = [
            &mut item.get,
            &mut item.put,
            &mut item.post,
            &mut item.delete,
            &mut item.options,
            &mut item.head,
            &mut item.patch,
        ];
        for operation in operations.into_iter().flatten() {
            mark_operation(operation, role);
        }
    }
}

fn mark_operation(operation: &mut Operation, role: Option<Role>) {
    let mut errors = vec![
        (
            "400",
            "The request is malformed (the detail says which part)",
        ),
        ("500", "A failure of the server; quote the request id"),
        (
            "503",
            "The database or the object store is unavailable; retry after the Retry-After seconds",
        ),
        ("default", "Any other error, as a problem"),
    ];
    if let Some(role) = role {
        operation.security = Some(vec![SecurityRequirement::new(BEARER, [role.as_str()])]);
        errors.push(("401", "No token, or a token that is not valid"));
        errors.push(("403", "The token's role is below the one this route needs"));
    } else {
        operation.security = Some(Vec::new());
    }
    // OpenAPI requires a description on every response; utoipa leaves it empty when the
    // annotation gives none.
    for response in operation.responses.responses.values_mut() {
        if let RefOr::T(response) = response
            && response.description.is_empty()
        {
            "Success".clone_into(&mut response.description);
        }
    }
    for (status, description) in errors {
        operation
            .responses
            .responses
            .entry(status.to_owned())
            .or_insert_with(|| problem_response(description));
    }
}

/// A response whose body is a [`Problem`].
pub(crate) fn problem_response(description: &str) -> RefOr<utoipa::openapi::Response> {
    RefOr::T(
        ResponseBuilder::new()
            .description(description)
            .content(
                PROBLEM_JSON,
                ContentBuilder::new()
                    .schema(Some(Ref::from_schema_name("Problem")))
                    .build(),
            )
            .build(),
    )
}

/// The whole document, built once.
pub fn document() -> &'static serde_json::Value {
    static DOCUMENT: OnceLock<serde_json::Value> = OnceLock::new();
    DOCUMENT.get_or_init(|| {
        serde_json::to_value(crate::openapi_document())
            .unwrap_or_else(|e| serde_json::json!({ "error": e.to_string() }))
    })
}

/// This document.
#[utoipa::path(
    get,
    path = "/api/v1/openapi.json", operation_id = "openapi",
    tag = "meta",
    responses((status = 200, description = "The OpenAPI 3.1 document", content_type = "application/json", body = Object))
)]
pub async fn openapi_json() -> Response {
    (StatusCode::OK, Json(document())).into_response()
}
