//! The route table of the OpenAPI document, held against the server: every operation the
//! document lists answers 401 without a token, 403 to every role below the one its security
//! names, and 2xx to that role. The list comes from the document (which `groups()` builds from
//! the handlers), so a new route is tested the moment it exists, and this test fails until
//! [`request_for`] knows how to call it.

use axum::Router;
use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use http_body_util::BodyExt;
use roadtruth_objects::{ObjectKey, Objects};
use roadtruth_server::{AppState, app, openapi_document};
use roadtruth_store::tokens::Role;
use roadtruth_store::{
    FrameRow, ModelKind, NewEvaluation, NewModel, NewRecording, NewUpload, Store,
};
use serde_json::{Value, json};
use sqlx::PgPool;
use tower::ServiceExt;
use uuid::Uuid;

const ROLES: [Role; 3] = [Role::Viewer, Role::Uploader, Role::Admin];

/// What the calls of one operation need, made fresh for each operation (so a `DELETE` finds
/// its target whatever ran before).
#[derive(Debug, Clone, Copy)]
struct Fixture {
    recording: Uuid,
    model: Uuid,
    /// Queued, with frame 0 (which has an overlay).
    evaluation: Uuid,
    /// Cancelled: its event stream ends at once.
    finished: Uuid,
    /// A model no evaluation uses.
    spare_model: Uuid,
    /// A recording no evaluation uses (no token stored it: only an admin may delete it).
    spare_recording: Uuid,
    region: Uuid,
    upload: Uuid,
}

/// Routes whose rows belong to the token that stored them: below admin, a token that meets
/// the gate is refused (403) for a row it did not store, as every fixture row is.
const OWNED: &[&str] = &[
    "DELETE /api/v1/evaluations/{id}",
    "DELETE /api/v1/recordings/{id}",
];

/// A label-topic model named after `name`.
async fn topic_model(store: &Store, name: &str) -> Uuid {
    store
        .add_model(&NewModel {
            name: format!("/segmentation/{name}"),
            kind: ModelKind::LabelTopic,
            identity: format!("/segmentation/{name}"),
            manifest: None,
            object_key: None,
            sha256: None,
        })
        .await
        .expect("model stored")
        .0
        .id
}

async fn fixture(store: &Store, objects: &Objects) -> Fixture {
    let name = Uuid::new_v4().to_string();
    let (recording, _) = store
        .add_recording(&NewRecording {
            name: name.clone(),
            size_bytes: 1,
            sha256: roadtruth_store::sha256_hex(name.as_bytes()),
            object_key: format!("recordings/{name}"),
            is_folder: false,
            tags: Vec::new(),
            owner: None,
        })
        .await
        .expect("recording stored");
    let model = topic_model(store, &name).await;
    let evaluate = |hash: String| NewEvaluation {
        recording_id: recording.id,
        model_id: model,
        params: json!({}),
        params_hash: hash,
    };
    let (evaluation, _) = store
        .add_evaluation(&evaluate(name.clone()))
        .await
        .expect("evaluation stored");
    let overlay = format!("overlays/{}/000000.jpg", evaluation.id);
    objects
        .put_bytes(
            &ObjectKey::new(overlay.clone()).expect("key"),
            bytes::Bytes::from_static(b"\xff\xd8\xff\xd9"),
        )
        .await
        .expect("overlay stored");
    let mut row = FrameRow::new();
    row.insert("frame_index".into(), json!(0));
    row.insert("stamp_ns".into(), json!(1_000_000_000));
    row.insert("validation_pct".into(), json!(97.5));
    row.insert("band".into(), json!(1));
    row.insert("position_source".into(), json!("none"));
    row.insert("overlay_key".into(), json!(overlay));
    store
        .write_frames(evaluation.id, &[row])
        .await
        .expect("frame stored");
    let (finished, _) = store
        .add_evaluation(&evaluate(format!("{name}-finished")))
        .await
        .expect("evaluation stored");
    assert!(store.cancel_evaluation(finished.id).await.expect("cancel"));
    let square =
        json!({"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]]});
    let shape = store.shape(&square).await.expect("a valid square");
    let region = store
        .add_region(&format!("region {}", recording.id), &shape)
        .await
        .expect("region stored");
    let upload = store
        .create_upload(&NewUpload {
            length_bytes: 1 << 20,
            filename: "route-table.mcap".into(),
            sha256_state: roadtruth_server::uploads::receive::empty_hasher_state(),
        })
        .await
        .expect("upload stored");
    let spare_name = format!("{name}-spare");
    let (spare_recording, _) = store
        .add_recording(&NewRecording {
            name: spare_name.clone(),
            size_bytes: 1,
            sha256: roadtruth_store::sha256_hex(spare_name.as_bytes()),
            object_key: format!("recordings/{spare_name}"),
            is_folder: false,
            tags: Vec::new(),
            owner: None,
        })
        .await
        .expect("recording stored");
    Fixture {
        recording: recording.id,
        model,
        evaluation: evaluation.id,
        finished: finished.id,
        spare_model: topic_model(store, &format!("{name}-spare")).await,
        spare_recording: spare_recording.id,
        region: region.id,
        upload: upload.id,
    }
}

/// How to call `operation` (`"GET /api/v1/…"`, the path as the document writes it) so that
/// it succeeds for a caller with the right role; `None` for an operation this table does not
/// know yet.
fn request_for(operation: &str, f: Fixture) -> Option<Request<Body>> {
    if let Some(request) = upload_request(operation, f) {
        return Some(request);
    }
    let (method, uri, body): (Method, String, Option<Value>) = match operation {
        "GET /healthz" => (Method::GET, "/healthz".into(), None),
        "GET /readyz" => (Method::GET, "/readyz".into(), None),
        "GET /api/v1/openapi.json" => (Method::GET, "/api/v1/openapi.json".into(), None),
        "GET /api/v1/recordings" => (Method::GET, "/api/v1/recordings".into(), None),
        "GET /api/v1/recordings/{id}" => (
            Method::GET,
            format!("/api/v1/recordings/{}", f.recording),
            None,
        ),
        "GET /api/v1/evaluations" => (Method::GET, "/api/v1/evaluations".into(), None),
        "GET /api/v1/evaluations/{id}" => (
            Method::GET,
            format!("/api/v1/evaluations/{}", f.evaluation),
            None,
        ),
        "GET /api/v1/evaluations/{id}/frames.geojson" => (
            Method::GET,
            format!("/api/v1/evaluations/{}/frames.geojson", f.evaluation),
            None,
        ),
        "GET /api/v1/evaluations/{id}/frames/{index}/overlay.jpg" => (
            Method::GET,
            format!("/api/v1/evaluations/{}/frames/0/overlay.jpg", f.evaluation),
            None,
        ),
        "GET /api/v1/evaluations/{id}/events" => (
            Method::GET,
            format!("/api/v1/evaluations/{}/events", f.finished),
            None,
        ),
        "POST /api/v1/evaluations" => (
            Method::POST,
            "/api/v1/evaluations".into(),
            Some(json!({"recording": f.recording, "model": f.model})),
        ),
        "POST /api/v1/evaluations/{id}/cancel" => (
            Method::POST,
            format!("/api/v1/evaluations/{}/cancel", f.evaluation),
            None,
        ),
        "PATCH /api/v1/recordings/{id}" => (
            Method::PATCH,
            format!("/api/v1/recordings/{}", f.recording),
            Some(json!({"tags": ["week-12"], "conditions": {"sky": "clear"}})),
        ),
        "GET /api/v1/models" => (Method::GET, "/api/v1/models".into(), None),
        "GET /api/v1/models/{id}" => (Method::GET, format!("/api/v1/models/{}", f.model), None),
        "POST /api/v1/models" => (
            Method::POST,
            "/api/v1/models".into(),
            Some(
                json!({"kind": "label_topic", "topic": format!("/segmentation/{}", Uuid::new_v4())}),
            ),
        ),
        "GET /api/v1/session" => (Method::GET, "/api/v1/session".into(), None),
        "DELETE /api/v1/evaluations/{id}" => (
            Method::DELETE,
            format!("/api/v1/evaluations/{}", f.finished),
            None,
        ),
        "DELETE /api/v1/recordings/{id}" => (
            Method::DELETE,
            format!("/api/v1/recordings/{}", f.spare_recording),
            None,
        ),
        "DELETE /api/v1/models/{id}" => (
            Method::DELETE,
            format!("/api/v1/models/{}", f.spare_model),
            None,
        ),
        "GET /api/v1/evaluations/{id}/frames" => (
            Method::GET,
            format!("/api/v1/evaluations/{}/frames?band=1", f.evaluation),
            None,
        ),
        "POST /api/v1/evaluations/{id}/frames/search" => (
            Method::POST,
            format!("/api/v1/evaluations/{}/frames/search", f.evaluation),
            Some(json!({"bbox": [0, 0, 1, 1]})),
        ),
        "GET /api/v1/evaluations/{id}/frames.csv" => (
            Method::GET,
            format!("/api/v1/evaluations/{}/frames.csv", f.evaluation),
            None,
        ),
        "GET /api/v1/evaluations/{id}/tiles.json" => (
            Method::GET,
            format!("/api/v1/evaluations/{}/tiles.json", f.evaluation),
            None,
        ),
        "POST /api/v1/regions/stats" => (
            Method::POST,
            "/api/v1/regions/stats".into(),
            Some(json!({"region": f.region, "evaluations": [f.evaluation]})),
        ),
        "GET /api/v1/regions" => (Method::GET, "/api/v1/regions".into(), None),
        "POST /api/v1/regions" => (
            Method::POST,
            "/api/v1/regions".into(),
            Some(json!({"name": format!("new {}", f.region), "geometry": {
                "type": "Polygon", "coordinates": [[[0, 0], [2, 0], [2, 2], [0, 0]]]}})),
        ),
        "GET /api/v1/regions/{id}" => (Method::GET, format!("/api/v1/regions/{}", f.region), None),
        "DELETE /api/v1/regions/{id}" => (
            Method::DELETE,
            format!("/api/v1/regions/{}", f.region),
            None,
        ),
        "GET /api/v1/regions/{id}/frames.geojson" => (
            Method::GET,
            format!(
                "/api/v1/regions/{}/frames.geojson?evaluation={}",
                f.region, f.evaluation
            ),
            None,
        ),
        "GET /api/v1/compare" => (
            Method::GET,
            format!(
                "/api/v1/compare?evaluations={0},{0}&bbox=0,0,1,1&cell_m=5000",
                f.evaluation
            ),
            None,
        ),
        "GET /api/v1/comparisons/table" => (
            Method::GET,
            format!("/api/v1/comparisons/table?models={}", f.model),
            None,
        ),
        "GET /tiles/{z}/{x}/{y}" => (
            Method::GET,
            format!("/tiles/0/0/0.mvt?evaluation={}", f.evaluation),
            None,
        ),
        _ => return None,
    };
    let mut builder = Request::builder().method(method).uri(uri);
    let body = match body {
        Some(json) => {
            builder = builder.header(header::CONTENT_TYPE, "application/json");
            Body::from(json.to_string())
        }
        None => Body::empty(),
    };
    Some(builder.body(body).expect("request"))
}

/// The upload operations, which take tus headers and raw bodies (an MCAP's first bytes).
fn upload_request(operation: &str, f: Fixture) -> Option<Request<Body>> {
    const MCAP_HEAD: &[u8] = b"\x89MCAP0\r\n route-table bytes";
    let upload = format!("/api/v1/uploads/{}", f.upload);
    let tus = |method: Method, uri: &str| {
        Request::builder()
            .method(method)
            .uri(uri)
            .header("tus-resumable", "1.0.0")
    };
    let request = match operation {
        "OPTIONS /api/v1/uploads" => tus(Method::OPTIONS, "/api/v1/uploads").body(Body::empty()),
        "POST /api/v1/uploads" => tus(Method::POST, "/api/v1/uploads")
            .header("upload-length", "100")
            .body(Body::empty()),
        "HEAD /api/v1/uploads/{id}" => tus(Method::HEAD, &upload).body(Body::empty()),
        "GET /api/v1/uploads/{id}" => tus(Method::GET, &upload).body(Body::empty()),
        "PATCH /api/v1/uploads/{id}" => tus(Method::PATCH, &upload)
            .header("upload-offset", "0")
            .header(header::CONTENT_TYPE, "application/offset+octet-stream")
            .body(Body::from(MCAP_HEAD)),
        "DELETE /api/v1/uploads/{id}" => tus(Method::DELETE, &upload).body(Body::empty()),
        // The same bytes for every role: 201 the first time, 200 (stored before) after.
        "POST /api/v1/recordings" => Request::post("/api/v1/recordings?name=route-table.mcap")
            .header(header::CONTENT_TYPE, "application/octet-stream")
            .body(Body::from(MCAP_HEAD)),
        _ => return None,
    };
    Some(request.expect("request"))
}

/// Every `(METHOD path, role)` of the document; `None` for a public operation.
fn operations() -> Vec<(String, Option<Role>)> {
    let document = serde_json::to_value(openapi_document()).expect("document as JSON");
    assert_eq!(document["openapi"], json!("3.1.0"));
    let mut out = Vec::new();
    let mut ids = std::collections::BTreeSet::new();
    let paths = document["paths"].as_object().expect("paths");
    for (path, item) in paths {
        for (method, operation) in item.as_object().expect("path item") {
            if !["get", "put", "post", "delete", "patch", "head", "options"]
                .contains(&method.as_str())
            {
                continue;
            }
            let security = operation["security"]
                .as_array()
                .unwrap_or_else(|| panic!("{method} {path} has no security list"));
            let role = match security.as_slice() {
                [] => None,
                [requirement] => {
                    let scopes = requirement["bearer"]
                        .as_array()
                        .unwrap_or_else(|| panic!("{method} {path}: not the bearer scheme"));
                    let [scope] = scopes.as_slice() else {
                        panic!("{method} {path}: one role expected, got {scopes:?}");
                    };
                    Some(Role::parse(scope.as_str().unwrap_or("")).expect("a known role"))
                }
                more => panic!("{method} {path}: one requirement expected, got {more:?}"),
            };
            let id = operation["operationId"].as_str().unwrap_or("");
            assert!(
                ids.insert(id.to_owned()),
                "operationId {id:?} is not unique ({method} {path})"
            );
            for (status, response) in operation["responses"].as_object().expect("responses") {
                assert!(
                    response["description"]
                        .as_str()
                        .is_some_and(|d| !d.is_empty()),
                    "{method} {path} {status}: a response needs a description"
                );
            }
            out.push((format!("{} {path}", method.to_uppercase()), role));
        }
    }
    out
}

async fn status(app: &Router, mut request: Request<Body>, token: Option<&str>) -> StatusCode {
    if let Some(token) = token {
        request.headers_mut().insert(
            header::AUTHORIZATION,
            format!("Bearer {token}").parse().expect("header"),
        );
    }
    let response = app.clone().oneshot(request).await.expect("infallible");
    let status = response.status();
    // Read the body, so a streamed answer runs to its end.
    let _ = response.into_body().collect().await;
    status
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn every_documented_route_is_401_403_or_2xx_by_the_role_its_document_names(pool: PgPool) {
    let store = Store::from_pool(pool);
    let mut tokens = Vec::new();
    for role in ROLES {
        let (_, token) = store
            .create_token(role, role.as_str())
            .await
            .expect("token");
        tokens.push((role, token));
    }
    let objects = Objects::from_url("memory://").expect("memory object store");
    let app = app(AppState::new(store.clone(), objects.clone(), "test"));
    let operations = operations();
    assert!(operations.len() >= 9, "{operations:?}");
    let unknown: Vec<&String> = operations
        .iter()
        .map(|(op, _)| op)
        .filter(|op| request_for(op, fixture_ids()).is_none())
        .collect();
    assert!(
        unknown.is_empty(),
        "add a row to request_for for each of {unknown:?}"
    );
    for (operation, needed) in &operations {
        let call =
            || async { request_for(operation, fixture(&store, &objects).await).expect("known") };
        let Some(needed) = *needed else {
            let got = status(&app, call().await, None).await;
            assert!(got.is_success(), "{operation} without a token: {got}");
            assert!(
                ["GET /healthz", "GET /readyz"].contains(&operation.as_str()),
                "{operation} is public; only the health routes may be"
            );
            continue;
        };
        let got = status(&app, call().await, None).await;
        assert_eq!(got, StatusCode::UNAUTHORIZED, "{operation} without a token");
        for (role, token) in &tokens {
            let got = status(&app, call().await, Some(token)).await;
            if *role < needed || (OWNED.contains(&operation.as_str()) && *role < Role::Admin) {
                assert_eq!(got, StatusCode::FORBIDDEN, "{operation} as {role:?}");
            } else {
                assert!(got.is_success(), "{operation} as {role:?}: {got}");
            }
        }
    }
}

/// Ids for checking that [`request_for`] knows an operation (no request is sent with them).
fn fixture_ids() -> Fixture {
    Fixture {
        recording: Uuid::nil(),
        model: Uuid::nil(),
        evaluation: Uuid::nil(),
        finished: Uuid::nil(),
        spare_model: Uuid::nil(),
        spare_recording: Uuid::nil(),
        region: Uuid::nil(),
        upload: Uuid::nil(),
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn tokens_are_stored_as_hashes_never_in_clear(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let (_, token) = store
        .create_token(Role::Admin, "clear-text check")
        .await
        .expect("token");
    // Every column of every row, as text: the token must not appear in any of them.
    let rows: Vec<(String,)> = sqlx::query_as("SELECT to_jsonb(t)::text FROM api_tokens t")
        .fetch_all(&pool)
        .await
        .expect("api_tokens rows");
    assert_eq!(rows.len(), 1);
    let secret = token.trim_start_matches("rt_");
    assert!(
        secret.len() == 64 && secret.bytes().all(|b| b.is_ascii_hexdigit()),
        "a 256-bit token is 64 hex digits: {token}"
    );
    for (row,) in &rows {
        assert!(!row.contains(secret), "the token is stored in clear: {row}");
    }
    assert!(
        rows[0]
            .0
            .contains(&roadtruth_store::sha256_hex(token.as_bytes())),
        "the row holds the token's sha256: {}",
        rows[0].0
    );
}

/// The fields of a schema in the document (`components.schemas.NAME.properties`).
fn schema_fields(document: &serde_json::Value, name: &str) -> Vec<String> {
    document["components"]["schemas"][name]["properties"]
        .as_object()
        .unwrap_or_else(|| panic!("the document has no schema {name}"))
        .keys()
        .cloned()
        .collect()
}

#[test]
fn the_document_names_the_intervals_of_statistics_comparisons_and_table_ii() {
    let document = serde_json::to_value(openapi_document()).expect("document as JSON");
    for (schema, fields) in [
        (
            "AreaStats",
            &[
                "mean_validation_pct_ci",
                "effective_frames",
                "band_shares",
                "by_condition",
            ][..],
        ),
        ("Interval", &["lower", "upper"][..]),
        ("Comparison", &["paired"][..]),
        ("Paired", &["overall", "by_condition"][..]),
        (
            "PairedDifference",
            &["mean_difference", "ci", "effective_frames", "verdict"][..],
        ),
        (
            "TableCell",
            &["mean_validation_pct_ci", "effective_frames", "below_best"][..],
        ),
    ] {
        let have = schema_fields(&document, schema);
        for field in fields {
            assert!(
                have.iter().any(|h| h == field),
                "{schema} lacks {field}: {have:?}"
            );
        }
    }
}

#[test]
fn the_required_query_parameters_of_compare_and_the_table_are_marked_required() {
    let document = serde_json::to_value(openapi_document()).expect("document as JSON");
    for (path, name, required) in [
        ("/api/v1/compare", "evaluations", true),
        ("/api/v1/compare", "bbox", true),
        ("/api/v1/compare", "cell_m", false),
        ("/api/v1/comparisons/table", "models", true),
        ("/api/v1/comparisons/table", "tag", false),
    ] {
        let parameters = document["paths"][path]["get"]["parameters"]
            .as_array()
            .unwrap_or_else(|| panic!("{path} has no parameters"));
        let parameter = parameters
            .iter()
            .find(|p| p["name"] == name && p["in"] == "query")
            .unwrap_or_else(|| panic!("{path} has no query parameter {name}"));
        assert_eq!(
            parameter["required"].as_bool().unwrap_or(false),
            required,
            "{path} {name}: {parameter}"
        );
    }
}
