//! The routes that change things, against a real PostgreSQL + PostGIS (`#[sqlx::test]`):
//! evaluations (create, cancel, live events), a frame's overlay, models (label topic as JSON,
//! ONNX as multipart, delete), recording tags and conditions, CORS, and tokens.

use std::path::PathBuf;

#[path = "../../tests/support/skip.rs"]
mod skip;

use axum::Router;
use axum::body::Body;
use axum::http::{HeaderMap, Method, Request, StatusCode, header};
use bytes::Bytes;
use http_body_util::BodyExt;
use roadtruth_objects::{ObjectKey, Objects};
use roadtruth_server::cors::Cors;
use roadtruth_server::{AppState, app};
use roadtruth_store::tokens::Role;
use roadtruth_store::{FrameRow, ModelKind, NewModel, NewRecording, Store};
use serde_json::{Value, json};
use sqlx::PgPool;
use tower::ServiceExt;
use uuid::Uuid;

struct Answer {
    status: StatusCode,
    headers: HeaderMap,
    body: Bytes,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "{}: body is not JSON ({e}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    /// Asserts a problem+json with this status and type slug; returns its detail.
    fn problem(&self, status: StatusCode, slug: &str) -> String {
        assert_eq!(
            self.status,
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert_eq!(
            self.headers
                .get(header::CONTENT_TYPE)
                .map(axum::http::HeaderValue::as_bytes),
            Some(&b"application/problem+json"[..])
        );
        let p = self.json();
        assert_eq!(
            p["type"],
            json!(format!("https://roadtruth.invalid/problems/{slug}")),
            "{p}"
        );
        p["detail"].as_str().unwrap_or_default().to_owned()
    }
}

struct Api {
    app: Router,
    store: Store,
    objects: Objects,
    uploader: String,
    admin: String,
}

impl Api {
    async fn new(pool: PgPool) -> Self {
        Self::with_cors(pool, Cors::Off).await
    }

    async fn with_cors(pool: PgPool, cors: Cors) -> Self {
        let store = Store::from_pool(pool);
        let objects = Objects::from_url("memory://").expect("memory object store");
        let mut state = AppState::new(store.clone(), objects.clone(), "test");
        state.cors = cors;
        let token = |role: Role| {
            let store = store.clone();
            async move { store.create_token(role, "test").await.expect("token").1 }
        };
        Self {
            app: app(state),
            uploader: token(Role::Uploader).await,
            admin: token(Role::Admin).await,
            store,
            objects,
        }
    }

    async fn send(&self, request: Request<Body>) -> Answer {
        let response = self.app.clone().oneshot(request).await.expect("infallible");
        let (parts, body) = response.into_parts();
        Answer {
            status: parts.status,
            headers: parts.headers,
            body: body.collect().await.expect("body").to_bytes(),
        }
    }

    /// `method uri` as `token`, with a JSON body when given.
    async fn call(&self, method: Method, uri: &str, token: &str, body: Option<Value>) -> Answer {
        let mut request = Request::builder()
            .method(method)
            .uri(uri)
            .header(header::AUTHORIZATION, format!("Bearer {token}"));
        let body = match body {
            Some(json) => {
                request = request.header(header::CONTENT_TYPE, "application/json");
                Body::from(json.to_string())
            }
            None => Body::empty(),
        };
        self.send(request.body(body).expect("request")).await
    }

    async fn recording(&self, name: &str) -> Uuid {
        self.store
            .add_recording(&NewRecording {
                name: name.to_owned(),
                size_bytes: 10,
                sha256: roadtruth_store::sha256_hex(name.as_bytes()),
                object_key: format!("recordings/{name}"),
                is_folder: false,
                tags: Vec::new(),
                owner: None,
            })
            .await
            .expect("recording")
            .0
            .id
    }

    /// An evaluation's first overlay, stored where the worker stores it.
    async fn put_overlay(&self, evaluation: Uuid) -> ObjectKey {
        let key =
            ObjectKey::new(format!("evaluations/{evaluation}/overlays/000000.jpg")).expect("key");
        self.objects
            .put_bytes(&key, Bytes::from_static(b"\xff\xd8\xff\xd9"))
            .await
            .expect("overlay");
        key
    }

    /// A deleted evaluation took its row, its frames and its overlay with it.
    async fn assert_evaluation_gone(&self, evaluation: Uuid, overlay: &ObjectKey) {
        let store = &self.store;
        assert!(store.evaluation(evaluation).await.expect("get").is_none());
        let frames = store.frames(evaluation, None, 10).await.expect("frames");
        assert!(frames.is_empty(), "its frames go too: {frames:?}");
        assert!(
            !self.objects.exists(overlay).await.expect("exists"),
            "its overlays go too"
        );
    }

    async fn model(&self, topic: &str) -> Uuid {
        self.store
            .add_model(&NewModel {
                name: topic.to_owned(),
                kind: ModelKind::LabelTopic,
                identity: topic.to_owned(),
                manifest: None,
                object_key: None,
                sha256: None,
            })
            .await
            .expect("model")
            .0
            .id
    }

    async fn evaluate(&self, recording: Uuid, model: Uuid, params: Option<Value>) -> Answer {
        let mut body = json!({"recording": recording, "model": model});
        if let Some(params) = params {
            body["params"] = params;
        }
        self.call(
            Method::POST,
            "/api/v1/evaluations",
            &self.uploader,
            Some(body),
        )
        .await
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_evaluation_is_created_once_and_bad_requests_say_what_was_wrong(pool: PgPool) {
    let api = Api::new(pool).await;
    let (recording, model) = (api.recording("r").await, api.model("/seg/truth").await);

    let first = api.evaluate(recording, model, None).await;
    assert_eq!(first.status, StatusCode::ACCEPTED, "{:?}", first.body);
    let id = first.json()["id"].as_str().expect("id").to_owned();
    assert_eq!(first.json()["status"], "queued");
    assert_eq!(
        first
            .headers
            .get(header::LOCATION)
            .map(axum::http::HeaderValue::as_bytes),
        Some(format!("/api/v1/evaluations/{id}").as_bytes())
    );
    let again = api.evaluate(recording, model, None).await;
    assert_eq!(again.status, StatusCode::OK);
    assert_eq!(again.json()["id"], json!(id));
    // Other parameters: another evaluation.
    let other = api
        .evaluate(
            recording,
            model,
            Some(json!({"clean": {"median_window": 7}})),
        )
        .await;
    assert_eq!(other.status, StatusCode::ACCEPTED);
    assert_ne!(other.json()["id"], json!(id));

    let detail = api
        .evaluate(
            recording,
            model,
            Some(json!({"clean": {"median_window": 4}})),
        )
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(detail.contains("median_window"), "{detail}");
    assert_eq!(
        detail.matches("params: ").count(),
        1,
        "one prefix: {detail}"
    );
    let detail = api
        .evaluate(recording, model, Some(json!({"no_such_step": {}})))
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(detail.contains("no_such_step"), "{detail}");
    assert_eq!(
        detail.matches("params: ").count(),
        1,
        "one prefix: {detail}"
    );
    let missing = Uuid::now_v7();
    let detail = api
        .evaluate(missing, model, None)
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(detail.contains(&missing.to_string()), "{detail}");
    api.evaluate(recording, missing, None)
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");

    // A malformed body is a 400, and nothing is stored.
    let mut request = Request::post("/api/v1/evaluations")
        .header(header::AUTHORIZATION, format!("Bearer {}", api.uploader))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from("{\"recording\": "))
        .expect("request");
    let _ = &mut request;
    api.send(request)
        .await
        .problem(StatusCode::BAD_REQUEST, "bad-request");
    let listed = api
        .call(Method::GET, "/api/v1/evaluations", &api.uploader, None)
        .await
        .json();
    assert_eq!(listed["items"].as_array().map(Vec::len), Some(2));

    // A recording that failed to index cannot be evaluated.
    let broken = api.recording("broken").await;
    api.store
        .set_recording_failed(broken, "bag: truncated chunk at byte 4096")
        .await
        .expect("failed");
    let detail = api
        .evaluate(broken, model, None)
        .await
        .problem(StatusCode::CONFLICT, "conflict");
    assert!(detail.contains("truncated chunk"), "{detail}");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_evaluation_request_samples_frames_into_its_params_and_bad_sampling_is_named(
    pool: PgPool,
) {
    let api = Api::new(pool).await;
    let (recording, model) = (api.recording("r").await, api.model("/seg/truth").await);
    let sampled = |sampling: Value| {
        api.call(
            Method::POST,
            "/api/v1/evaluations",
            &api.uploader,
            Some(json!({"recording": recording, "model": model, "sampling": sampling})),
        )
    };
    let all = api.evaluate(recording, model, None).await;
    assert_eq!(all.status, StatusCode::ACCEPTED);
    let every_2m = sampled(json!({"every_m": 2})).await;
    assert_eq!(every_2m.status, StatusCode::ACCEPTED, "{:?}", every_2m.body);
    let id = every_2m.json()["id"].as_str().expect("id").to_owned();
    assert_ne!(
        json!(id),
        all.json()["id"],
        "another evaluation than every frame's"
    );
    let details = api
        .call(
            Method::GET,
            &format!("/api/v1/evaluations/{id}"),
            &api.uploader,
            None,
        )
        .await
        .json();
    assert_eq!(
        details["params"]["sample"]["every_m"],
        json!(2.0),
        "{details}"
    );
    assert_eq!(details["params"]["sample"]["every"], json!(1));
    // The same sampling again is the same evaluation; the same rule as params too.
    assert_eq!(sampled(json!({"every_m": 2})).await.json()["id"], json!(id));
    let as_params = api
        .evaluate(recording, model, Some(json!({"sample": {"every_m": 2.0}})))
        .await;
    assert_eq!(as_params.json()["id"], json!(id));

    for (bad, named) in [
        (json!({"every_m": -1}), "sampling.every_m"),
        (json!({"every_s": 0}), "sampling.every_s"),
        (json!({"every": 0}), "sample.every"),
        (json!({"every": 3, "every_m": 2}), "at most one"),
        (json!({"every_km": 2}), "every_km"),
    ] {
        let answer = sampled(bad.clone()).await;
        assert!(
            answer.status == StatusCode::UNPROCESSABLE_ENTITY
                || answer.status == StatusCode::BAD_REQUEST,
            "{bad}: {}",
            answer.status
        );
        let detail = answer.json()["detail"]
            .as_str()
            .unwrap_or_default()
            .to_owned();
        assert!(detail.contains(named), "{bad}: {detail}");
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn cancel_stops_a_queued_evaluation_once_and_its_events_end(pool: PgPool) {
    let api = Api::new(pool).await;
    let (recording, model) = (api.recording("r").await, api.model("/seg/truth").await);
    let id = api.evaluate(recording, model, None).await.json()["id"]
        .as_str()
        .expect("id")
        .to_owned();

    // Events of a queued evaluation: the first `progress` at once; cancel it meanwhile and the
    // stream sends `end` with the final state and closes.
    let events = {
        let app = api.app.clone();
        let token = api.uploader.clone();
        let uri = format!("/api/v1/evaluations/{id}/events");
        tokio::spawn(async move {
            let request = Request::get(uri)
                .header(header::AUTHORIZATION, format!("Bearer {token}"))
                .body(Body::empty())
                .expect("request");
            let response = app.oneshot(request).await.expect("infallible");
            let content_type = response.headers().get(header::CONTENT_TYPE).cloned();
            let body = tokio::time::timeout(
                std::time::Duration::from_secs(30),
                response.into_body().collect(),
            )
            .await
            .expect("the stream ends after the evaluation does")
            .expect("body")
            .to_bytes();
            (content_type, String::from_utf8_lossy(&body).into_owned())
        })
    };
    tokio::time::sleep(std::time::Duration::from_millis(700)).await;
    let cancelled = api
        .call(
            Method::POST,
            &format!("/api/v1/evaluations/{id}/cancel"),
            &api.uploader,
            None,
        )
        .await;
    assert_eq!(cancelled.status, StatusCode::ACCEPTED);
    assert_eq!(cancelled.json()["status"], "cancelled");
    let detail = api
        .call(
            Method::POST,
            &format!("/api/v1/evaluations/{id}/cancel"),
            &api.uploader,
            None,
        )
        .await
        .problem(StatusCode::CONFLICT, "conflict");
    assert!(detail.contains("cancelled"), "{detail}");
    api.call(
        Method::POST,
        &format!("/api/v1/evaluations/{}/cancel", Uuid::now_v7()),
        &api.uploader,
        None,
    )
    .await
    .problem(StatusCode::NOT_FOUND, "not-found");

    let (content_type, text) = events.await.expect("events task");
    assert_eq!(
        content_type.as_ref().map(axum::http::HeaderValue::as_bytes),
        Some(&b"text/event-stream"[..])
    );
    let names: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("event: "))
        .collect();
    assert_eq!(names, ["progress", "end"], "{text}");
    let last_data = text
        .lines()
        .filter_map(|l| l.strip_prefix("data: "))
        .next_back()
        .expect("data");
    let last: Value = serde_json::from_str(last_data).expect("event data is JSON");
    assert_eq!(last["status"], "cancelled");
    assert_eq!(last["id"], json!(id));

    // The same evaluation asked for again is queued again.
    let again = api.evaluate(recording, model, None).await;
    assert_eq!(again.status, StatusCode::OK);
    assert_eq!(again.json()["status"], "queued");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_frames_overlay_comes_from_the_object_store(pool: PgPool) {
    let api = Api::new(pool).await;
    let (recording, model) = (api.recording("r").await, api.model("/seg/truth").await);
    let id: Uuid = api.evaluate(recording, model, None).await.json()["id"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .expect("id");
    let jpeg = Bytes::from_static(b"\xff\xd8\xff\xe0 a triptych \xff\xd9");
    let key = format!("overlays/{id}/000003.jpg");
    api.objects
        .put_bytes(&ObjectKey::new(key.clone()).expect("key"), jpeg.clone())
        .await
        .expect("stored");
    let row = |index: i64, overlay: Option<&str>| {
        let mut r = FrameRow::new();
        r.insert("frame_index".into(), json!(index));
        r.insert("stamp_ns".into(), json!(index * 100_000_000));
        r.insert("validation_pct".into(), json!(91.0));
        r.insert("band".into(), json!(2));
        r.insert("position_source".into(), json!("none"));
        if let Some(key) = overlay {
            r.insert("overlay_key".into(), json!(key));
        }
        r
    };
    api.store
        .write_frames(id, &[row(3, Some(&key)), row(4, None)])
        .await
        .expect("frames");

    let got = api
        .call(
            Method::GET,
            &format!("/api/v1/evaluations/{id}/frames/3/overlay.jpg"),
            &api.uploader,
            None,
        )
        .await;
    assert_eq!(got.status, StatusCode::OK);
    assert_eq!(
        got.headers
            .get(header::CONTENT_TYPE)
            .map(axum::http::HeaderValue::as_bytes),
        Some(&b"image/jpeg"[..])
    );
    assert_eq!(got.body, jpeg);
    for (index, what) in [(4, "overlay of frame"), (5, "frame")] {
        let detail = api
            .call(
                Method::GET,
                &format!("/api/v1/evaluations/{id}/frames/{index}/overlay.jpg"),
                &api.uploader,
                None,
            )
            .await
            .problem(StatusCode::NOT_FOUND, "not-found");
        assert!(detail.starts_with(what), "{detail}");
    }
    api.call(
        Method::GET,
        &format!("/api/v1/evaluations/{id}/frames/x/overlay.jpg"),
        &api.uploader,
        None,
    )
    .await
    .problem(StatusCode::BAD_REQUEST, "bad-request");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn label_topic_models_are_stored_once_and_deleted_only_when_unused(pool: PgPool) {
    let api = Api::new(pool).await;
    let body = json!({"kind": "label_topic", "topic": "/segmentation/shadow_blind", "name": "shadow blind"});
    let first = api
        .call(
            Method::POST,
            "/api/v1/models",
            &api.uploader,
            Some(body.clone()),
        )
        .await;
    assert_eq!(first.status, StatusCode::CREATED, "{:?}", first.body);
    let model = first.json();
    assert_eq!(model["kind"], "label_topic");
    assert_eq!(model["name"], "shadow blind");
    let again = api
        .call(Method::POST, "/api/v1/models", &api.uploader, Some(body))
        .await;
    assert_eq!(again.status, StatusCode::OK);
    assert_eq!(again.json()["id"], model["id"]);
    let id = model["id"].as_str().expect("id");
    let fetched = api
        .call(
            Method::GET,
            &format!("/api/v1/models/{id}"),
            &api.uploader,
            None,
        )
        .await;
    assert_eq!(fetched.json()["identity"], "/segmentation/shadow_blind");

    for bad in [
        json!({"kind": "onnx", "topic": "/x"}),
        json!({"kind": "label_topic", "topic": "no-slash"}),
        json!({"kind": "label_topic", "topic": "/x", "name": ""}),
    ] {
        api.call(Method::POST, "/api/v1/models", &api.uploader, Some(bad))
            .await
            .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    }
    let text = Request::post("/api/v1/models")
        .header(header::AUTHORIZATION, format!("Bearer {}", api.uploader))
        .header(header::CONTENT_TYPE, "text/plain")
        .body(Body::from("onnx please"))
        .expect("request");
    api.send(text)
        .await
        .problem(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported-media-type");

    // In use: refused, and still there.
    let recording = api.recording("r").await;
    let model_id: Uuid = id.parse().expect("uuid");
    api.evaluate(recording, model_id, None).await;
    let delete = |who: &str, id: Uuid| {
        let who = who.to_owned();
        let api = &api;
        async move {
            api.call(Method::DELETE, &format!("/api/v1/models/{id}"), &who, None)
                .await
        }
    };
    let detail = delete(&api.admin, model_id)
        .await
        .problem(StatusCode::CONFLICT, "conflict");
    assert!(detail.contains("1 evaluation"), "{detail}");
    assert!(api.store.model(model_id).await.expect("model").is_some());
    delete(&api.uploader, model_id)
        .await
        .problem(StatusCode::FORBIDDEN, "forbidden");
    // Unused: deleted, then gone.
    let spare = api.model("/seg/spare").await;
    assert_eq!(
        delete(&api.admin, spare).await.status,
        StatusCode::NO_CONTENT
    );
    delete(&api.admin, spare)
        .await
        .problem(StatusCode::NOT_FOUND, "not-found");
}

/// The ESPNet manifest and weights from `../shared/data`, or why they are not usable here.
fn espnet() -> Result<(String, PathBuf), String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let manifest = root.join("models/espnet_p2_q3.toml");
    let shared = std::env::var_os("ROADTRUTH_SHARED_DATA")
        .map_or_else(|| root.join("../shared/data"), PathBuf::from);
    let weights = shared.join("models/espnet_cityscapes/espnet_p2_q3.onnx");
    if !weights.is_file() {
        return Err(format!("{} is absent", weights.display()));
    }
    let runtime = roadtruth_segmentation::runtime::runtime(
        &roadtruth_segmentation::RuntimeOptions::default(),
    );
    if let Err(e) = runtime {
        return Err(format!("no ONNX Runtime: {e}"));
    }
    let text = std::fs::read_to_string(&manifest).map_err(|e| e.to_string())?;
    Ok((text, weights))
}

fn multipart(parts: &[(&str, &[u8])]) -> (String, Vec<u8>) {
    let boundary = format!("roadtruth-{}", Uuid::new_v4().simple());
    let mut body = Vec::new();
    for (name, bytes) in parts {
        body.extend_from_slice(
            format!(
                "--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{name}\"\r\nContent-Type: application/octet-stream\r\n\r\n"
            )
            .as_bytes(),
        );
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={boundary}"), body)
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_onnx_model_is_checked_by_its_golden_cases_before_it_is_stored(pool: PgPool) {
    let (manifest, weights) = match espnet() {
        Ok(found) => found,
        Err(why) => {
            skip::skip_or_fail(why);
            return;
        }
    };
    let api = Api::new(pool).await;
    let onnx = std::fs::read(&weights).expect("weights");
    let post = |parts: Vec<(&str, Vec<u8>)>| {
        let borrowed: Vec<(&str, &[u8])> = parts.iter().map(|(n, b)| (*n, b.as_slice())).collect();
        let (content_type, body) = multipart(&borrowed);
        Request::post("/api/v1/models")
            .header(header::AUTHORIZATION, format!("Bearer {}", api.uploader))
            .header(header::CONTENT_TYPE, content_type)
            .body(Body::from(body))
            .expect("request")
    };

    // The manifest's own `onnx` path points elsewhere: the uploaded weights replace it.
    let stored = api
        .send(post(vec![
            ("manifest", manifest.clone().into_bytes()),
            ("onnx", onnx.clone()),
            ("name", b"espnet q3".to_vec()),
        ]))
        .await;
    assert_eq!(stored.status, StatusCode::CREATED, "{:?}", stored.body);
    let model = stored.json();
    assert_eq!(model["kind"], "onnx");
    assert_eq!(model["name"], "espnet q3");
    let golden = model["golden"].as_array().expect("golden reports");
    assert_eq!(golden.len(), 2, "{model}");
    assert!(golden.iter().all(|g| g["passed"] == json!(true)), "{model}");
    let again = api
        .send(post(vec![
            ("manifest", manifest.clone().into_bytes()),
            ("onnx", onnx.clone()),
        ]))
        .await;
    assert_eq!(again.status, StatusCode::OK);
    assert_eq!(again.json()["id"], model["id"]);

    // A channel order the golden values contradict: refused with the finding, nothing stored.
    let swapped = manifest.replace("channel_order = \"BGR\"", "channel_order = \"RGB\"");
    assert_ne!(swapped, manifest);
    let detail = api
        .send(post(vec![
            ("manifest", swapped.into_bytes()),
            ("onnx", onnx.clone()),
        ]))
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(detail.contains("channel_order"), "{detail}");
    let missing = api
        .send(post(vec![("manifest", manifest.clone().into_bytes())]))
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(missing.contains("onnx"), "{missing}");
    let not_onnx = api
        .send(post(vec![
            ("manifest", manifest.into_bytes()),
            ("onnx", b"not a model".to_vec()),
        ]))
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(
        !not_onnx.contains("/tmp"),
        "no server path leaks: {not_onnx}"
    );
    assert_eq!(api.store.models().await.expect("models").len(), 1);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn tags_and_conditions_are_edited_and_filter_evaluations(pool: PgPool) {
    let api = Api::new(pool).await;
    let (tagged, other) = (
        api.recording("week 12").await,
        api.recording("week 14").await,
    );
    let model = api.model("/seg/truth").await;
    let wanted = api.evaluate(tagged, model, None).await.json()["id"].clone();
    api.evaluate(other, model, None).await;

    let changed = api
        .call(
            Method::PATCH,
            &format!("/api/v1/recordings/{tagged}"),
            &api.uploader,
            Some(json!({"tags": ["week-12", "campus", "week-12"], "conditions": {"sky": "clear", "sun": "low"}})),
        )
        .await;
    assert_eq!(changed.status, StatusCode::OK, "{:?}", changed.body);
    assert_eq!(changed.json()["tags"], json!(["campus", "week-12"]));
    assert_eq!(changed.json()["conditions"]["sun"], "low");
    assert_eq!(changed.json()["name"], "week 12");

    let listed = api
        .call(
            Method::GET,
            "/api/v1/evaluations?tag=week-12",
            &api.uploader,
            None,
        )
        .await
        .json();
    let ids: Vec<&Value> = listed["items"]
        .as_array()
        .expect("items")
        .iter()
        .map(|e| &e["id"])
        .collect();
    assert_eq!(ids, [&wanted]);

    for bad in [
        json!({"tags": [""]}),
        json!({"tags": ["a\u{0007}"]}),
        json!({"conditions": ["not", "an", "object"]}),
        json!({"conditions": {"sky": "clear\u{0}"}}),
        json!({"conditions": {"\u{0}": 1}}),
        json!({"tags": (0..40).map(|i| format!("t{i}")).collect::<Vec<_>>()}),
    ] {
        api.call(
            Method::PATCH,
            &format!("/api/v1/recordings/{tagged}"),
            &api.uploader,
            Some(bad),
        )
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    }
    api.call(
        Method::PATCH,
        &format!("/api/v1/recordings/{}", Uuid::now_v7()),
        &api.uploader,
        Some(json!({"tags": ["x"]})),
    )
    .await
    .problem(StatusCode::NOT_FOUND, "not-found");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn cors_answers_preflights_for_allowed_origins_only(pool: PgPool) {
    let cors = Cors::parse(&["http://127.0.0.1:5173"]).expect("origin");
    let api = Api::with_cors(pool, cors).await;
    let preflight = |origin: &'static str| {
        Request::builder()
            .method(Method::OPTIONS)
            .uri("/api/v1/evaluations")
            .header(header::ORIGIN, origin)
            .header(header::ACCESS_CONTROL_REQUEST_METHOD, "POST")
            .header(
                header::ACCESS_CONTROL_REQUEST_HEADERS,
                "authorization, content-type",
            )
            .body(Body::empty())
            .expect("request")
    };
    let allowed = api.send(preflight("http://127.0.0.1:5173")).await;
    assert!(allowed.status.is_success(), "{}", allowed.status);
    assert_eq!(
        allowed
            .headers
            .get(header::ACCESS_CONTROL_ALLOW_ORIGIN)
            .map(axum::http::HeaderValue::as_bytes),
        Some(&b"http://127.0.0.1:5173"[..])
    );
    let methods = allowed
        .headers
        .get(header::ACCESS_CONTROL_ALLOW_METHODS)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_owned();
    assert!(methods.contains("POST"), "{methods}");
    let other = api.send(preflight("http://evil.example")).await;
    assert!(
        other
            .headers
            .get(header::ACCESS_CONTROL_ALLOW_ORIGIN)
            .is_none()
    );
    // A real request still needs its token.
    let request = Request::get("/api/v1/evaluations")
        .header(header::ORIGIN, "http://127.0.0.1:5173")
        .body(Body::empty())
        .expect("request");
    let answer = api.send(request).await;
    answer.problem(StatusCode::UNAUTHORIZED, "unauthorized");
    assert!(
        answer
            .headers
            .get(header::ACCESS_CONTROL_ALLOW_ORIGIN)
            .is_some()
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn tokens_are_listed_without_their_secret_and_revoked_ones_are_refused(pool: PgPool) {
    let api = Api::new(pool).await;
    let (id, token) = api
        .store
        .create_token(Role::Viewer, "notebook")
        .await
        .expect("token");
    let secret = token.strip_prefix("rt_").expect("prefix");
    assert_eq!(secret.len(), 64);
    let listed = api.store.tokens().await.expect("tokens");
    assert_eq!(listed.len(), 3);
    let text = serde_json::to_string(&listed).expect("json");
    assert!(!text.contains(secret));
    let mine = listed.iter().find(|t| t.id == id).expect("listed");
    assert_eq!(
        (mine.role.as_str(), mine.name.as_str()),
        ("viewer", "notebook")
    );
    assert!(mine.last_used_at.is_none() && mine.revoked_at.is_none());

    let ok = api.call(Method::GET, "/api/v1/models", &token, None).await;
    assert_eq!(ok.status, StatusCode::OK);
    let used = api.store.tokens().await.expect("tokens");
    assert!(used.iter().any(|t| t.id == id && t.last_used_at.is_some()));
    assert!(api.store.revoke_token(id).await.expect("revoke"));
    assert!(!api.store.revoke_token(id).await.expect("revoke again"));
    api.call(Method::GET, "/api/v1/models", &token, None)
        .await
        .problem(StatusCode::UNAUTHORIZED, "unauthorized");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn bad_input_by_hand_is_a_4xx_problem_and_stores_nothing(pool: PgPool) {
    let api = Api::new(pool).await;
    let (recording, model) = (api.recording("r").await, api.model("/seg/truth").await);
    let models_before = api.store.models().await.expect("models").len();

    // A body over the 1 MiB cap of the JSON routes.
    let huge = format!(
        "{{\"recording\": \"{recording}\", \"model\": \"{model}\", \"params\": {{\"x\": \"{}\"}}}}",
        "a".repeat(2 << 20)
    );
    let request = Request::post("/api/v1/evaluations")
        .header(header::AUTHORIZATION, format!("Bearer {}", api.uploader))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(huge))
        .expect("request");
    api.send(request)
        .await
        .problem(StatusCode::PAYLOAD_TOO_LARGE, "payload-too-large");

    // Names that read as paths, on every route that takes a name.
    for (method, uri, body) in [
        (
            Method::POST,
            "/api/v1/models".to_owned(),
            json!({"kind": "label_topic", "topic": "/seg/../../etc/passwd"}),
        ),
        (
            Method::POST,
            "/api/v1/models".to_owned(),
            json!({"kind": "label_topic", "topic": "/seg/x", "name": "../../../tmp/owned"}),
        ),
        (
            Method::PATCH,
            format!("/api/v1/recordings/{recording}"),
            json!({"name": "..\\..\\windows"}),
        ),
        (
            Method::PATCH,
            format!("/api/v1/recordings/{recording}"),
            json!({"tags": ["ok", ".."]}),
        ),
    ] {
        let detail = api
            .call(method, &uri, &api.uploader, Some(body))
            .await
            .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
        assert!(detail.contains(".."), "{detail}");
    }
    // Ids that are not ids, including an escaped path: 400 before anything is looked up.
    for uri in [
        "/api/v1/evaluations/..%2F..%2Fetc%2Fpasswd/frames/0/overlay.jpg".to_owned(),
        format!("/api/v1/evaluations/{model}/frames/..%2F1/overlay.jpg"),
        "/api/v1/models/not-a-uuid".to_owned(),
    ] {
        api.call(Method::GET, &uri, &api.uploader, None)
            .await
            .problem(StatusCode::BAD_REQUEST, "bad-request");
    }
    // Unknown ids: 404 (paths) or 422 (references in a body).
    api.call(
        Method::GET,
        &format!("/api/v1/models/{}", Uuid::now_v7()),
        &api.uploader,
        None,
    )
    .await
    .problem(StatusCode::NOT_FOUND, "not-found");
    // Wrong JSON shapes.
    for body in [
        json!({"recording": recording}),
        json!({"recording": "nope", "model": model}),
        json!("a string"),
        json!({"recording": recording, "model": model, "params": []}),
    ] {
        let a = api
            .call(
                Method::POST,
                "/api/v1/evaluations",
                &api.uploader,
                Some(body),
            )
            .await;
        assert!(a.status.is_client_error(), "{}", a.status);
        assert_eq!(
            a.headers
                .get(header::CONTENT_TYPE)
                .map(axum::http::HeaderValue::as_bytes),
            Some(&b"application/problem+json"[..])
        );
    }
    // Nothing of the above was stored.
    assert_eq!(
        api.store.models().await.expect("models").len(),
        models_before
    );
    let r = api.store.recording(recording).await.expect("r").expect("r");
    assert_eq!((r.name.as_str(), r.tags.len()), ("r", 0));
    let listed = api
        .call(Method::GET, "/api/v1/evaluations", &api.uploader, None)
        .await
        .json();
    assert_eq!(listed["items"].as_array().map(Vec::len), Some(0));
}

/// Where the deletion test's frame lies (Sydney).
const LAT: f64 = -33.888;
const LON: f64 = 151.187;

/// Marks an evaluation finished, as a worker does at its end.
async fn succeed(pool: &PgPool, id: Uuid) {
    sqlx::query(
        "UPDATE evaluations SET status = 'succeeded', started_at = now(), finished_at = now() \
         WHERE id = $1",
    )
    .bind(id)
    .execute(pool)
    .await
    .expect("succeeded");
}

/// The zoom-16 tile holding (`LAT`, `LON`), of evaluation `id`.
fn tile_path(id: Uuid) -> String {
    let n = f64::from(1u32 << 16);
    let x = ((LON + 180.0) / 360.0 * n).floor();
    let lat = LAT.to_radians();
    let y = ((1.0 - (lat.tan() + 1.0 / lat.cos()).ln() / std::f64::consts::PI) / 2.0 * n).floor();
    format!("/tiles/16/{x}/{y}.mvt?evaluation={id}")
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_uploader_deletes_what_it_stored_an_admin_anything_and_everything_of_it_goes(
    pool: PgPool,
) {
    let api = Api::new(pool.clone()).await;
    let (_, other) = api
        .store
        .create_token(Role::Uploader, "other")
        .await
        .expect("token");
    // A recording uploaded by the uploader (a ROS1 bag's first bytes are enough to store it).
    let upload = Request::post("/api/v1/recordings?name=mine.bag")
        .header(header::AUTHORIZATION, format!("Bearer {}", api.uploader))
        .header(header::CONTENT_TYPE, "application/octet-stream")
        .body(Body::from(b"#ROSBAG V2.0\nnot really a bag".to_vec()))
        .expect("request");
    let stored = api.send(upload).await;
    assert_eq!(stored.status, StatusCode::CREATED, "{:?}", stored.body);
    let recording: Uuid = stored.json()["id"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .expect("id");
    let object = api
        .store
        .recording(recording)
        .await
        .expect("get")
        .expect("row")
        .object_key;
    // Indexed (the index job is not what this test is about).
    sqlx::query("UPDATE recordings SET status = 'ready' WHERE id = $1")
        .bind(recording)
        .execute(&pool)
        .await
        .expect("ready");
    let model_answer = api
        .call(
            Method::POST,
            "/api/v1/models",
            &api.uploader,
            Some(json!({"kind": "label_topic", "topic": "/seg/x"})),
        )
        .await;
    assert_eq!(model_answer.status, StatusCode::CREATED);
    let model_id = model_answer.json()["id"].as_str().expect("id").to_owned();
    assert_eq!(
        model_answer
            .headers
            .get(header::LOCATION)
            .map(|v| v.to_str().expect("ascii")),
        Some(format!("/api/v1/models/{model_id}").as_str()),
        "POST /models names what it made"
    );
    let model: Uuid = model_id.parse().expect("uuid");
    let created = api.evaluate(recording, model, None).await;
    assert_eq!(created.status, StatusCode::ACCEPTED);
    assert_eq!(created.json()["recording_name"], "mine.bag");
    let evaluation: Uuid = created.json()["id"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .expect("id");
    let overlay = api.put_overlay(evaluation).await;
    let mut row = FrameRow::new();
    row.insert("frame_index".into(), json!(0));
    row.insert("stamp_ns".into(), json!(0));
    row.insert("validation_pct".into(), json!(97.5));
    row.insert("band".into(), json!(1));
    row.insert("lat".into(), json!(LAT));
    row.insert("lon".into(), json!(LON));
    row.insert("position_source".into(), json!("gnss"));
    api.store
        .write_frames(evaluation, std::slice::from_ref(&row))
        .await
        .expect("frame");

    let delete = |token: String, path: String| {
        let api = &api;
        async move { api.call(Method::DELETE, &path, &token, None).await }
    };
    let eval_path = format!("/api/v1/evaluations/{evaluation}");
    let detail = delete(api.uploader.clone(), eval_path.clone())
        .await
        .problem(StatusCode::CONFLICT, "conflict");
    assert!(
        detail.contains("queued") && detail.contains("cancel"),
        "{detail}"
    );
    api.call(
        Method::POST,
        &format!("/api/v1/evaluations/{evaluation}/cancel"),
        &api.uploader,
        None,
    )
    .await;
    let detail = delete(other.clone(), eval_path.clone())
        .await
        .problem(StatusCode::FORBIDDEN, "forbidden");
    assert!(detail.contains("another token"), "{detail}");
    // Finished, its tile and its region statistics are served (and kept by the server).
    succeed(&pool, evaluation).await;
    let tile = tile_path(evaluation);
    let served = api.call(Method::GET, &tile, &api.uploader, None).await;
    assert_eq!(served.status, StatusCode::OK);
    assert!(!served.body.is_empty(), "the frame is in its tile");
    let stats = |id: Uuid| {
        let api = &api;
        async move {
            api.call(
                Method::POST,
                "/api/v1/regions/stats",
                &api.uploader,
                Some(json!({"evaluations": [id], "bbox": [LON - 0.01, LAT - 0.01, LON + 0.01, LAT + 0.01]})),
            )
            .await
        }
    };
    let before = stats(evaluation).await;
    assert_eq!(before.status, StatusCode::OK, "{:?}", before.body);
    assert_eq!(before.json()["evaluations"][0]["frames_total"], json!(1));
    // While the evaluation exists its model cannot go.
    delete(api.admin.clone(), format!("/api/v1/models/{model}"))
        .await
        .problem(StatusCode::CONFLICT, "conflict");
    assert_eq!(
        delete(api.uploader.clone(), eval_path.clone()).await.status,
        StatusCode::NO_CONTENT
    );
    delete(api.uploader.clone(), eval_path.clone())
        .await
        .problem(StatusCode::NOT_FOUND, "not-found");
    api.assert_evaluation_gone(evaluation, &overlay).await;
    // Nothing the server kept serves it any more.
    api.call(Method::GET, &tile, &api.uploader, None)
        .await
        .problem(StatusCode::NOT_FOUND, "not-found");
    stats(evaluation)
        .await
        .problem(StatusCode::NOT_FOUND, "not-found");
    assert_eq!(
        delete(api.admin.clone(), format!("/api/v1/models/{model}"))
            .await
            .status,
        StatusCode::NO_CONTENT,
        "its model can be deleted once its evaluations are gone"
    );

    // A finished evaluation the recording still has, with its frame and overlay.
    let model = api.model("/seg/y").await;
    let kept = api.evaluate(recording, model, None).await;
    assert_eq!(kept.status, StatusCode::ACCEPTED);
    let kept: Uuid = kept.json()["id"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .expect("id");
    api.store.write_frames(kept, &[row]).await.expect("frame");
    succeed(&pool, kept).await;
    let kept_overlay = api.put_overlay(kept).await;

    // The recording: not by another uploader; by its own, with its file.
    let rec_path = format!("/api/v1/recordings/{recording}");
    delete(other, rec_path.clone())
        .await
        .problem(StatusCode::FORBIDDEN, "forbidden");
    assert_eq!(
        delete(api.uploader.clone(), rec_path.clone()).await.status,
        StatusCode::NO_CONTENT
    );
    assert!(api.store.recording(recording).await.expect("get").is_none());
    // Its finished evaluation went with it: the row, the frames, the overlay.
    api.assert_evaluation_gone(kept, &kept_overlay).await;
    api.call(
        Method::GET,
        &format!("/api/v1/evaluations/{kept}"),
        &api.uploader,
        None,
    )
    .await
    .problem(StatusCode::NOT_FOUND, "not-found");
    assert!(
        !api.objects
            .exists(&ObjectKey::new(object).expect("key"))
            .await
            .expect("exists"),
        "the recording's file goes too"
    );
    // An admin deletes what no token of its own stored (a recording added by the CLI).
    let added = api.recording("added-by-cli").await;
    sqlx::query("UPDATE recordings SET status = 'ready' WHERE id = $1")
        .bind(added)
        .execute(&pool)
        .await
        .expect("ready");
    delete(api.uploader.clone(), format!("/api/v1/recordings/{added}"))
        .await
        .problem(StatusCode::FORBIDDEN, "forbidden");
    assert_eq!(
        delete(api.admin.clone(), format!("/api/v1/recordings/{added}"))
            .await
            .status,
        StatusCode::NO_CONTENT
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_evaluation_of_a_label_topic_the_indexed_recording_lacks_is_422_naming_the_topics(
    pool: PgPool,
) {
    let api = Api::new(pool.clone()).await;
    let recording = api.recording("indexed").await;
    // The indexed summary of a drive with two label topics and a camera.
    let topic = |name: &str, encoding: &str| {
        json!({"name": name, "type": "sensor_msgs/msg/Image", "encoding": "cdr", "count": 10,
               "first_stamp_ns": 0, "last_stamp_ns": 1, "rate_hz": 5.0, "median_period_s": 0.2,
               "max_gap_s": 0.2, "max_header_skew_ms": 0.0, "decodable": true,
               "image": {"width": 4, "height": 2, "encoding": encoding}})
    };
    let summary = json!({"path": "indexed", "format": "mcap", "format_detail": {"kind": "mcap"}, "size_bytes": 10,
        "message_count": 30, "start_ns": 0, "end_ns": 1, "duration_s": 1e-9,
        "topics": [topic("/camera/image_raw", "rgb8"), topic("/segmentation/shadow_blind", "mono8"), topic("/segmentation/truth", "mono8")],
        "roles": {"lidar": null, "camera": null, "gnss": null, "odometry": null, "imu": null, "tf": []},
        "gnss_fixes": 0, "warnings": []});
    sqlx::query("UPDATE recordings SET status = 'ready', summary = $2 WHERE id = $1")
        .bind(recording)
        .bind(&summary)
        .execute(&pool)
        .await
        .expect("indexed");
    // The summary must parse as the evaluation reads it, or the check is skipped.
    assert!(
        serde_json::from_value::<roadtruth_evaluate::RecordingSummary>(summary).is_ok(),
        "the test's summary is a real summary"
    );
    let typo = api.model("/segmentation/shadowblind").await;
    let detail = api
        .evaluate(recording, typo, None)
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(
        detail.contains("label topic /segmentation/shadowblind is not in the recording")
            && detail.contains("/segmentation/truth")
            && detail.contains("did you mean /segmentation/shadow_blind?"),
        "{detail}"
    );
    let camera = api.model("/camera/image_raw").await;
    let detail = api
        .evaluate(recording, camera, None)
        .await
        .problem(StatusCode::UNPROCESSABLE_ENTITY, "unprocessable");
    assert!(
        detail.contains("not a class-id image topic: rgb8"),
        "{detail}"
    );
    let good = api.model("/segmentation/truth").await;
    assert_eq!(
        api.evaluate(recording, good, None).await.status,
        StatusCode::ACCEPTED
    );
}
