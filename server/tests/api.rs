//! The API against a real PostgreSQL + PostGIS (`#[sqlx::test]`, a fresh database per test),
//! called in-process through `oneshot`; health, auth failures and `serve` also without one.

use std::time::Duration;

#[path = "../../tests/support/skip.rs"]
mod skip;

use axum::Router;
use axum::body::Body;
use axum::http::{HeaderMap, Method, Request, StatusCode, header};
use axum::routing::get;
use bytes::Bytes;
use http_body_util::BodyExt;
use roadtruth_objects::Objects;
use roadtruth_server::auth::{Caller, RequireRole};
use roadtruth_server::{AppState, app};
use roadtruth_store::recordings::Indexed;
use roadtruth_store::tokens::Role;
use roadtruth_store::{
    FrameRow, ModelKind, NewEvaluation, NewModel, NewRecording, QueueConfig, Store,
};
use serde_json::{Value, json};
use sqlx::PgPool;
use sqlx::postgres::PgPoolOptions;
use tower::ServiceExt;
use uuid::Uuid;

const VERSION: &str = "9.9.9-test";
const PROBLEM: &str = "application/problem+json";

fn state(store: Store) -> AppState {
    AppState::new(
        store,
        Objects::from_url("memory://").expect("memory object store"),
        VERSION,
    )
}

/// A state whose database is never there: a lazy pool to a closed loopback port.
fn state_without_database() -> AppState {
    let pool = PgPoolOptions::new()
        .acquire_timeout(Duration::from_secs(2))
        .connect_lazy("postgres://roadtruth@127.0.0.1:1/absent")
        .expect("lazy pool");
    state(Store::from_pool(pool))
}

struct Answer {
    status: StatusCode,
    headers: HeaderMap,
    body: Bytes,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "body is not JSON ({e}): {}",
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    fn content_type(&self) -> &str {
        self.headers
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
    }

    /// Asserts a problem+json of `status` with the type slug `kind`, and returns it.
    fn problem(&self, status: StatusCode, kind: &str) -> Value {
        assert_eq!(
            self.status,
            status,
            "body: {}",
            String::from_utf8_lossy(&self.body)
        );
        assert_eq!(self.content_type(), PROBLEM);
        let p = self.json();
        assert_eq!(
            p["type"],
            json!(format!("https://roadtruth.invalid/problems/{kind}"))
        );
        assert_eq!(p["status"], json!(status.as_u16()));
        assert!(p["title"].as_str().is_some_and(|t| !t.is_empty()));
        assert!(p["detail"].as_str().is_some_and(|t| !t.is_empty()));
        p
    }
}

async fn send(app: &Router, request: Request<Body>) -> Answer {
    let response = app.clone().oneshot(request).await.expect("infallible");
    let (parts, body) = response.into_parts();
    let body = body.collect().await.expect("body").to_bytes();
    Answer {
        status: parts.status,
        headers: parts.headers,
        body,
    }
}

fn get_req(path: &str, token: Option<&str>) -> Request<Body> {
    let mut builder = Request::get(path);
    if let Some(token) = token {
        builder = builder.header(header::AUTHORIZATION, format!("Bearer {token}"));
    }
    builder.body(Body::empty()).expect("request")
}

async fn get_as(app: &Router, path: &str, token: &str) -> Answer {
    send(app, get_req(path, Some(token))).await
}

async fn recording(store: &Store, name: &str) -> Uuid {
    let (r, _) = store
        .add_recording(&NewRecording {
            name: name.to_owned(),
            size_bytes: 1234,
            sha256: roadtruth_store::sha256_hex(name.as_bytes()),
            object_key: format!("recordings/{name}"),
            is_folder: false,
            tags: vec!["week:12".into()],
            owner: None,
        })
        .await
        .expect("recording stored");
    r.id
}

async fn model(store: &Store, topic: &str) -> Uuid {
    store
        .add_model(&NewModel {
            name: topic.to_owned(),
            kind: ModelKind::LabelTopic,
            identity: topic.to_owned(),
            manifest: None,
            object_key: None,
            sha256: None,
        })
        .await
        .expect("model stored")
        .0
        .id
}

async fn evaluation(store: &Store, recording: Uuid, model: Uuid) -> Uuid {
    store
        .add_evaluation(&NewEvaluation {
            recording_id: recording,
            model_id: model,
            params: json!({"score": {"band_thresholds": [95, 90, 85]}}),
            params_hash: "p1".into(),
        })
        .await
        .expect("evaluation stored")
        .0
        .id
}

async fn viewer(store: &Store) -> String {
    store
        .create_token(Role::Viewer, "test viewer")
        .await
        .expect("token")
        .1
}

/// A frame row; without `position` it has no lat/lon (and so no geometry).
fn frame(index: u64, position: bool) -> FrameRow {
    let mut r = FrameRow::new();
    r.insert("frame_index".into(), json!(index));
    r.insert(
        "stamp_ns".into(),
        json!(1_000_000_000 + index as i64 * 100_000_000),
    );
    if position {
        r.insert("lat".into(), json!(-33.8882 + index as f64 * 1e-5));
        r.insert("lon".into(), json!(151.1873 - index as f64 * 2e-6));
        r.insert("position_source".into(), json!("gnss"));
    } else {
        r.insert("position_source".into(), json!("none"));
    }
    r.insert("validation_pct".into(), json!(80.0 + (index % 20) as f64));
    r.insert("band".into(), json!(index % 4 + 1));
    r.insert("true_positive".into(), json!(1000 + index));
    r.insert("deskewed".into(), json!(index.is_multiple_of(2)));
    r.insert("shadow_class".into(), json!("moderate"));
    r
}

#[tokio::test]
async fn health_answers_without_a_token_or_a_database() {
    let app = app(state_without_database());
    let a = send(&app, get_req("/healthz", None)).await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(a.json(), json!({"status": "ok", "version": VERSION}));
    assert!(a.headers.contains_key("x-request-id"));
}

#[tokio::test]
async fn readyz_is_503_saying_what_is_missing_when_the_database_is_unreachable() {
    let app = app(state_without_database());
    let a = send(&app, get_req("/readyz", None)).await;
    assert_eq!(a.status, StatusCode::SERVICE_UNAVAILABLE);
    let r = a.json();
    assert_eq!(r["status"], "not_ready");
    assert_eq!(r["database"], false);
    assert_eq!(r["migrations_applied"], false);
    assert_eq!(r["postgis_version"], Value::Null);
}

#[tokio::test]
async fn a_request_without_a_token_is_refused_before_the_database_is_asked() {
    let app = app(state_without_database());
    let a = send(&app, get_req("/api/v1/recordings", None)).await;
    a.problem(StatusCode::UNAUTHORIZED, "unauthorized");
    let challenge = a.headers.get(header::WWW_AUTHENTICATE).expect("challenge");
    assert!(challenge.to_str().is_ok_and(|c| c.starts_with("Bearer")));
}

#[tokio::test]
#[allow(clippy::print_stderr, reason = "a skipped part says why")]
async fn the_dashboard_and_its_settings_are_public_and_the_api_is_not() {
    let mut state = state_without_database();
    state.dashboard.basemap_style = Some("https://tiles.example/style.json".into());
    let app = app(state);
    let page = send(&app, get_req("/", None)).await;
    assert_eq!(page.status, StatusCode::OK);
    assert_eq!(page.content_type(), "text/html; charset=utf-8");
    assert_eq!(page.headers[header::CACHE_CONTROL], "no-cache");
    let html = String::from_utf8_lossy(&page.body).into_owned();
    assert!(html.contains("roadtruth"), "{html}");

    let config = send(&app, get_req("/config.json", None)).await;
    assert_eq!(config.status, StatusCode::OK);
    assert_eq!(
        config.json(),
        json!({"basemap_style": "https://tiles.example/style.json", "version": VERSION})
    );

    // Only the built files: no way out of the embedded folder, whatever the path says.
    for path in [
        "/assets/nothing.js",
        "/assets/../Cargo.toml",
        "/assets/%2e%2e/Cargo.toml",
    ] {
        send(&app, get_req(path, None))
            .await
            .problem(StatusCode::NOT_FOUND, "not-found");
    }
    send(&app, get_req("/api/v1/recordings", None))
        .await
        .problem(StatusCode::UNAUTHORIZED, "unauthorized");

    // With the dashboard built (web/dist), the page's own script comes with its type, a year of
    // cache, and 304 once the client has it.
    let Some(script) = html
        .split("src=\"")
        .nth(1)
        .and_then(|rest| rest.split('"').next())
        .filter(|src| src.starts_with("/assets/"))
    else {
        skip::skip_or_fail("(the asset part) web/dist is not built, so / is the placeholder page");
        return;
    };
    let asset = send(&app, get_req(script, None)).await;
    assert_eq!(asset.status, StatusCode::OK);
    assert_eq!(asset.content_type(), "text/javascript; charset=utf-8");
    assert_eq!(
        asset.headers[header::CACHE_CONTROL],
        "public, max-age=31536000, immutable"
    );
    assert!(!asset.body.is_empty());
    let etag = asset.headers[header::ETAG].clone();
    let again = Request::get(script)
        .header(header::IF_NONE_MATCH, etag)
        .body(Body::empty())
        .expect("request");
    assert_eq!(send(&app, again).await.status, StatusCode::NOT_MODIFIED);
}

#[tokio::test]
async fn serve_answers_on_its_listener_and_stops_on_shutdown() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind loopback");
    let address = listener.local_addr().expect("address");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(roadtruth_server::serve(
        listener,
        state_without_database(),
        async move {
            let _ = stopped.await;
        },
    ));
    let mut stream = tokio::net::TcpStream::connect(address)
        .await
        .expect("connect");
    stream
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
        .await
        .expect("write");
    let mut answer = String::new();
    stream.read_to_string(&mut answer).await.expect("read");
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(answer.contains(VERSION), "{answer}");
    stop.send(()).expect("server still running");
    let served = server.await.expect("server task");
    assert!(served.is_ok(), "{served:?}");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn readyz_is_200_on_a_migrated_database(pool: PgPool) {
    let app = app(state(Store::from_pool(pool)));
    let a = send(&app, get_req("/readyz", None)).await;
    assert_eq!(a.status, StatusCode::OK);
    let r = a.json();
    assert_eq!(r["status"], "ready");
    assert_eq!(r["database"], true);
    assert_eq!(r["migrations_applied"], true);
    assert!(
        r["postgis_version"]
            .as_str()
            .is_some_and(|v| v.starts_with('3'))
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn every_api_route_is_401_without_a_token_and_with_a_wrong_one(pool: PgPool) {
    let store = Store::from_pool(pool);
    let r = recording(&store, "drive").await;
    let m = model(&store, "/segmentation/truth").await;
    let e = evaluation(&store, r, m).await;
    let (revoked_id, revoked) = store.create_token(Role::Admin, "old").await.expect("token");
    assert!(store.revoke_token(revoked_id).await.expect("revoke"));
    let app = app(state(store));
    let routes = [
        "/api/v1/recordings".to_owned(),
        format!("/api/v1/recordings/{r}"),
        "/api/v1/evaluations".to_owned(),
        format!("/api/v1/evaluations/{e}"),
        format!("/api/v1/evaluations/{e}/frames.geojson"),
        "/api/v1/models".to_owned(),
    ];
    let wrong = format!("rt_{}", "0".repeat(64));
    for route in &routes {
        for token in [
            None,
            Some("not-a-token"),
            Some(wrong.as_str()),
            Some(revoked.as_str()),
        ] {
            let a = send(&app, get_req(route, token)).await;
            a.problem(StatusCode::UNAUTHORIZED, "unauthorized");
            let challenge = a
                .headers
                .get(header::WWW_AUTHENTICATE)
                .and_then(|v| v.to_str().ok())
                .unwrap_or("");
            assert!(
                challenge.starts_with("Bearer "),
                "{route} {token:?}: {challenge}"
            );
            if token.is_some() {
                assert!(challenge.contains("invalid_token"), "{challenge}");
            }
        }
        // Another scheme is no bearer token at all.
        let basic = Request::get(route)
            .header(header::AUTHORIZATION, "Basic dXNlcjpwdw==")
            .body(Body::empty())
            .expect("request");
        send(&app, basic)
            .await
            .problem(StatusCode::UNAUTHORIZED, "unauthorized");
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_viewer_token_lists_recordings_evaluations_and_models(pool: PgPool) {
    let store = Store::from_pool(pool);
    let r = recording(&store, "drive").await;
    let m = model(&store, "/segmentation/truth").await;
    let e = evaluation(&store, r, m).await;
    let token = viewer(&store).await;
    let app = app(state(store));

    let recordings = get_as(&app, "/api/v1/recordings", &token).await;
    assert_eq!(recordings.status, StatusCode::OK);
    assert_eq!(recordings.content_type(), "application/json");
    let recordings = recordings.json();
    assert_eq!(recordings["next"], Value::Null);
    assert_eq!(recordings["items"].as_array().map(Vec::len), Some(1));
    let item = &recordings["items"][0];
    assert_eq!(item["id"], json!(r));
    assert_eq!(item["name"], "drive");
    assert_eq!(item["size_bytes"], 1234);
    assert_eq!(item["status"], "pending");
    assert_eq!(item["tags"], json!(["week:12"]));
    assert!(item.get("object_key").is_none(), "object keys stay inside");

    let evaluations = get_as(&app, "/api/v1/evaluations", &token).await.json();
    assert_eq!(evaluations["next"], Value::Null);
    let item = &evaluations["items"][0];
    assert_eq!(item["id"], json!(e));
    assert_eq!(item["recording_id"], json!(r));
    assert_eq!(item["model_id"], json!(m));
    // The names, so a list shows what an evaluation is without a request per item.
    assert_eq!(item["recording_name"], "drive");
    assert_eq!(item["model_name"], "/segmentation/truth");
    assert_eq!(item["status"], "queued");
    assert_eq!(
        item["progress"],
        json!({"frames_done": 0, "frames_total": null, "fraction": null})
    );

    let models = get_as(&app, "/api/v1/models", &token).await.json();
    assert_eq!(models["next"], Value::Null);
    assert_eq!(models["items"][0]["id"], json!(m));
    assert_eq!(models["items"][0]["kind"], "label_topic");
    assert_eq!(models["items"][0]["name"], "/segmentation/truth");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn pagination_next_walks_every_recording_once_newest_first(pool: PgPool) {
    let store = Store::from_pool(pool);
    let mut made = Vec::new();
    for i in 0..5 {
        made.push(recording(&store, &format!("drive-{i}")).await);
    }
    let token = viewer(&store).await;
    let app = app(state(store));
    let mut seen = Vec::new();
    let mut pages = 0;
    let mut path = "/api/v1/recordings?limit=2".to_owned();
    loop {
        let page = get_as(&app, &path, &token).await;
        assert_eq!(page.status, StatusCode::OK);
        let page = page.json();
        pages += 1;
        let items = page["items"].as_array().expect("items");
        assert!(items.len() <= 2);
        seen.extend(
            items
                .iter()
                .map(|i| i["name"].as_str().unwrap_or("?").to_owned()),
        );
        match page["next"].as_str() {
            Some(next) => {
                assert_eq!(Some(next), items.last().and_then(|i| i["id"].as_str()));
                path = format!("/api/v1/recordings?limit=2&after={next}");
            }
            None => break,
        }
        assert!(pages < 10, "pagination does not end");
    }
    assert_eq!(pages, 3);
    assert_eq!(
        seen,
        ["drive-4", "drive-3", "drive-2", "drive-1", "drive-0"]
    );
    // An exact multiple of the page size ends without an empty page.
    let full = get_as(&app, "/api/v1/recordings?limit=5", &token)
        .await
        .json();
    assert_eq!(full["items"].as_array().map(Vec::len), Some(5));
    assert_eq!(full["next"], Value::Null);
    // Empty values are absent values.
    let empty = get_as(&app, "/api/v1/recordings?after=&limit=", &token)
        .await
        .json();
    assert_eq!(empty["items"].as_array().map(Vec::len), Some(5));
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn evaluations_filter_by_recording_model_and_status_and_page(pool: PgPool) {
    let store = Store::from_pool(pool);
    let r1 = recording(&store, "one").await;
    let r2 = recording(&store, "two").await;
    let truth = model(&store, "/segmentation/truth").await;
    let other = model(&store, "/segmentation/other").await;
    let e11 = evaluation(&store, r1, truth).await;
    let e12 = evaluation(&store, r1, other).await;
    let e21 = evaluation(&store, r2, truth).await;
    store.start_evaluation(e12, Some(40)).await.expect("start");
    store
        .evaluation_progress(e12, 10, 9)
        .await
        .expect("progress");
    let token = viewer(&store).await;
    let app = app(state(store));

    let ids = |v: &Value| -> Vec<String> {
        v["items"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|i| i["id"].as_str().unwrap_or("?").to_owned())
                    .collect()
            })
            .unwrap_or_default()
    };
    let by_recording = get_as(&app, &format!("/api/v1/evaluations?recording={r1}"), &token)
        .await
        .json();
    assert_eq!(ids(&by_recording), [e12.to_string(), e11.to_string()]);
    let by_model = get_as(&app, &format!("/api/v1/evaluations?model={truth}"), &token)
        .await
        .json();
    assert_eq!(ids(&by_model), [e21.to_string(), e11.to_string()]);
    let running = get_as(&app, "/api/v1/evaluations?status=running", &token)
        .await
        .json();
    assert_eq!(ids(&running), [e12.to_string()]);
    assert_eq!(
        running["items"][0]["progress"],
        json!({"frames_done": 10, "frames_total": 40, "fraction": 0.25})
    );
    let both = get_as(
        &app,
        &format!("/api/v1/evaluations?recording={r1}&model={truth}&status=queued"),
        &token,
    )
    .await
    .json();
    assert_eq!(ids(&both), [e11.to_string()]);

    let first = get_as(&app, "/api/v1/evaluations?limit=2", &token)
        .await
        .json();
    assert_eq!(ids(&first), [e21.to_string(), e12.to_string()]);
    assert_eq!(first["next"], json!(e12.to_string()));
    let second = get_as(
        &app,
        &format!("/api/v1/evaluations?limit=2&after={e12}"),
        &token,
    )
    .await
    .json();
    assert_eq!(ids(&second), [e11.to_string()]);
    assert_eq!(second["next"], Value::Null);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn details_carry_summary_track_params_and_names(pool: PgPool) {
    let store = Store::from_pool(pool);
    let r = recording(&store, "drive").await;
    let m = model(&store, "/segmentation/truth").await;
    let e = evaluation(&store, r, m).await;
    // Index the recording: its job is the first claimable one.
    let job = store
        .claim("test", &QueueConfig::default())
        .await
        .expect("claim")
        .expect("the index job");
    assert_eq!(job.recording_id, Some(r));
    let indexed = Indexed {
        format: "rosbag1".into(),
        summary: json!({"topics": 7, "duration_s": 12.5}),
        track: vec![
            (151.1873, -33.8882),
            (151.1874, -33.8881),
            (151.1876, -33.8879),
        ],
        start_ns: Some(1_700_000_000_000_000_000),
        end_ns: Some(1_700_000_012_500_000_000),
        duration_s: 12.5,
    };
    assert!(store.finish_index(&job, &indexed).await.expect("index"));
    let token = viewer(&store).await;
    let app = app(state(store));

    let rec = get_as(&app, &format!("/api/v1/recordings/{r}"), &token).await;
    assert_eq!(rec.status, StatusCode::OK);
    let rec = rec.json();
    assert_eq!(rec["id"], json!(r));
    assert_eq!(rec["status"], "ready");
    assert_eq!(rec["format"], "rosbag1");
    assert_eq!(rec["summary"], json!({"topics": 7, "duration_s": 12.5}));
    assert_eq!(rec["track"]["type"], "LineString");
    assert_eq!(
        rec["track"]["coordinates"],
        json!([
            [151.1873, -33.8882],
            [151.1874, -33.8881],
            [151.1876, -33.8879]
        ])
    );

    let ev = get_as(&app, &format!("/api/v1/evaluations/{e}"), &token).await;
    assert_eq!(ev.status, StatusCode::OK);
    let ev = ev.json();
    assert_eq!(ev["id"], json!(e));
    assert_eq!(ev["status"], "queued");
    assert_eq!(
        ev["params"],
        json!({"score": {"band_thresholds": [95, 90, 85]}})
    );
    assert_eq!(ev["params_hash"], "p1");
    assert_eq!(ev["summary"], Value::Null);
    assert_eq!(ev["provenance"], Value::Null);
    assert_eq!(ev["recording_name"], "drive");
    assert_eq!(ev["model_name"], "/segmentation/truth");
    assert_eq!(ev["progress"]["frames_done"], 0);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn frames_geojson_streams_every_geolocated_frame_with_its_properties(pool: PgPool) {
    let store = Store::from_pool(pool);
    let r = recording(&store, "drive").await;
    let m = model(&store, "/segmentation/truth").await;
    let e = evaluation(&store, r, m).await;
    // More than one export page, and three frames without a position (no geometry: left out).
    let rows: Vec<FrameRow> = (0..2503)
        .map(|i| frame(i, !(i == 0 || i == 1000 || i == 2502)))
        .collect();
    let written = store.write_frames(e, &rows).await.expect("frames written");
    assert_eq!(written, 2503);
    let token = viewer(&store).await;
    let store2 = store.clone();
    let app = app(state(store));

    let a = get_as(
        &app,
        &format!("/api/v1/evaluations/{e}/frames.geojson"),
        &token,
    )
    .await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(a.content_type(), "application/geo+json");
    let collection = a.json();
    assert_eq!(collection["type"], "FeatureCollection");
    let features = collection["features"].as_array().expect("features");
    let located: Vec<&FrameRow> = rows.iter().filter(|r| r.contains_key("lat")).collect();
    assert_eq!(features.len(), located.len());
    assert_eq!(features.len(), 2500);
    for (feature, row) in features.iter().zip(&located) {
        assert_eq!(feature["type"], "Feature");
        assert_eq!(feature["geometry"]["type"], "Point");
        // The geometry is written with 9 decimals (0.1 mm); the properties keep every digit.
        let at = |v: &Value, i: usize| v["geometry"]["coordinates"][i].as_f64().unwrap_or(f64::NAN);
        let (lon, lat) = (at(feature, 0), at(feature, 1));
        let (want_lon, want_lat) = (
            row["lon"].as_f64().unwrap_or(f64::NAN),
            row["lat"].as_f64().unwrap_or(f64::NAN),
        );
        assert!(
            (lon - want_lon).abs() < 1e-9 && (lat - want_lat).abs() < 1e-9,
            "frame {}: ({lon}, {lat}) is not ({want_lon}, {want_lat})",
            row["frame_index"]
        );
        let properties = &feature["properties"];
        for (key, value) in *row {
            // JSON numbers compare by value (jsonb writes 81.0 as 81), every digit kept.
            let got = &properties[key];
            let same = match (got.as_f64(), value.as_f64()) {
                (Some(a), Some(b)) => a.to_bits() == b.to_bits(),
                _ => got == value,
            };
            assert!(
                same,
                "frame {} field {key}: {got} is not {value}",
                row["frame_index"]
            );
        }
        assert_eq!(properties["unscored_reason"], Value::Null);
        assert!(properties.get("evaluation_id").is_none());
    }

    // An evaluation without frames is an empty collection.
    let bare = evaluation(&store2, r, model(&store2, "/segmentation/other").await).await;
    let empty = get_as(
        &app,
        &format!("/api/v1/evaluations/{bare}/frames.geojson"),
        &token,
    )
    .await;
    assert_eq!(empty.status, StatusCode::OK);
    assert_eq!(
        empty.json(),
        json!({"type": "FeatureCollection", "features": []})
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn unknown_ids_and_routes_are_404_problems(pool: PgPool) {
    let store = Store::from_pool(pool);
    let token = viewer(&store).await;
    let app = app(state(store));
    let nobody = Uuid::now_v7();
    for path in [
        format!("/api/v1/recordings/{nobody}"),
        format!("/api/v1/evaluations/{nobody}"),
        format!("/api/v1/evaluations/{nobody}/frames.geojson"),
        "/api/v1/nothing-here".to_owned(),
        "/nothing-here".to_owned(),
    ] {
        let p = get_as(&app, &path, &token)
            .await
            .problem(StatusCode::NOT_FOUND, "not-found");
        assert!(
            p["detail"]
                .as_str()
                .is_some_and(|d| d.contains("does not exist")),
            "{p}"
        );
    }
    let p = get_as(&app, &format!("/api/v1/evaluations/{nobody}"), &token)
        .await
        .problem(StatusCode::NOT_FOUND, "not-found");
    assert_eq!(
        p["detail"],
        json!(format!("evaluation {nobody} does not exist"))
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn malformed_ids_and_parameters_are_400_problems(pool: PgPool) {
    let store = Store::from_pool(pool);
    let token = viewer(&store).await;
    let app = app(state(store));
    for path in [
        "/api/v1/recordings/not-a-uuid",
        "/api/v1/evaluations/12345",
        "/api/v1/evaluations/zzz/frames.geojson",
        "/api/v1/recordings?limit=abc",
        "/api/v1/recordings?limit=-1",
        "/api/v1/recordings?limit=0",
        "/api/v1/recordings?limit=100000",
        "/api/v1/recordings?after=yesterday",
        "/api/v1/recordings?colour=red",
        "/api/v1/evaluations?status=exploded",
        "/api/v1/evaluations?recording=abc",
        "/api/v1/evaluations?model=1",
    ] {
        let p = get_as(&app, path, &token)
            .await
            .problem(StatusCode::BAD_REQUEST, "bad-request");
        assert!(!p["detail"].as_str().unwrap_or("").is_empty(), "{path}");
    }
    let p = get_as(&app, "/api/v1/recordings/not-a-uuid", &token)
        .await
        .problem(StatusCode::BAD_REQUEST, "bad-request");
    assert!(
        p["detail"]
            .as_str()
            .is_some_and(|d| d.contains("not-a-uuid")),
        "{p}"
    );
    let p = get_as(&app, "/api/v1/evaluations?status=exploded", &token)
        .await
        .problem(StatusCode::BAD_REQUEST, "bad-request");
    assert!(
        p["detail"]
            .as_str()
            .is_some_and(|d| d.contains("succeeded")),
        "{p}"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_internal_error_is_a_500_problem_with_the_request_id_and_no_internals(pool: PgPool) {
    let store = Store::from_pool(pool);
    let token = viewer(&store).await;
    sqlx::query("DROP TABLE models CASCADE")
        .execute(store.pool())
        .await
        .expect("drop");
    let app = app(state(store));
    let a = get_as(&app, "/api/v1/models", &token).await;
    let p = a.problem(StatusCode::INTERNAL_SERVER_ERROR, "internal");
    let id = a
        .headers
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .expect("request id header")
        .to_owned();
    assert_eq!(p["request_id"], json!(id));
    assert_eq!(
        p["detail"],
        json!(format!("internal error, see server log (request id {id})"))
    );
    let body = String::from_utf8_lossy(&a.body).to_lowercase();
    assert!(!body.contains("relation") && !body.contains("models") && !body.contains("database"));

    // A request id the client sent is kept and echoed.
    let mut request = get_req("/api/v1/models", Some(&token));
    request
        .headers_mut()
        .insert("x-request-id", "client-chose-this".parse().expect("header"));
    let a = send(&app, request).await;
    assert_eq!(
        a.headers.get("x-request-id").and_then(|v| v.to_str().ok()),
        Some("client-chose-this")
    );
    assert_eq!(a.json()["request_id"], "client-chose-this");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_body_over_the_cap_and_a_wrong_method_are_problems(pool: PgPool) {
    let store = Store::from_pool(pool);
    let token = viewer(&store).await;
    let (_, admin) = store
        .create_token(Role::Admin, "admin")
        .await
        .expect("token");
    let app = app(state(store));
    let big = vec![b' '; roadtruth_server::limits::BODY_LIMIT_BYTES + 1];
    let request = Request::get("/api/v1/models")
        .header(header::AUTHORIZATION, format!("Bearer {token}"))
        .header(header::CONTENT_LENGTH, big.len())
        .body(Body::from(big))
        .expect("request");
    send(&app, request)
        .await
        .problem(StatusCode::PAYLOAD_TOO_LARGE, "payload-too-large");

    // An admin passes every gate on the path (GET is viewer's, POST uploader's), so the
    // method is what is wrong. (A viewer gets the uploader gate's 403 first: both groups
    // answer for the path.)
    let request = Request::builder()
        .method(Method::DELETE)
        .uri("/api/v1/recordings")
        .header(header::AUTHORIZATION, format!("Bearer {admin}"))
        .body(Body::empty())
        .expect("request");
    let a = send(&app, request).await;
    a.problem(StatusCode::METHOD_NOT_ALLOWED, "method-not-allowed");
    let allow = a
        .headers
        .get(header::ALLOW)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    assert!(
        allow.contains("GET") && allow.contains("POST"),
        "Allow: {allow:?}"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_role_gate_refuses_lower_roles_with_403_and_tells_handlers_the_caller(pool: PgPool) {
    let store = Store::from_pool(pool);
    let token = viewer(&store).await;
    let (_, admin) = store
        .create_token(Role::Admin, "admin")
        .await
        .expect("token");
    let state = state(store);
    let routes = Router::new().route(
        "/secret",
        get(|caller: Caller| async move { caller.role.as_str() }),
    );
    let gated = RequireRole(Role::Uploader)
        .guard(routes, &state)
        .with_state(state);

    let a = send(&gated, get_req("/secret", Some(&token))).await;
    let p = a.problem(StatusCode::FORBIDDEN, "forbidden");
    assert_eq!(
        p["detail"],
        "this route needs the uploader role; the token has viewer"
    );
    let a = send(&gated, get_req("/secret", Some(&admin))).await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(&a.body[..], b"admin");
}
