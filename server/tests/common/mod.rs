//! Fixtures of the geospatial API tests: an app over a `#[sqlx::test]` store, requests as
//! tokens of each role, and stored recordings, models and evaluations.

#![allow(dead_code, reason = "each test file uses a part")]

pub mod mvt;

use axum::Router;
use axum::body::Body;
use axum::http::{HeaderMap, Request, StatusCode, header};
use bytes::Bytes;
use http_body_util::BodyExt;
use roadtruth_objects::Objects;
use roadtruth_server::{AppState, app};
use roadtruth_store::tokens::Role;
use roadtruth_store::{ModelKind, NewEvaluation, NewModel, NewRecording, Store};
use serde_json::{Value, json};
use tower::ServiceExt;
use uuid::Uuid;

pub const PROBLEM: &str = "application/problem+json";

/// The app, and a token of each role.
pub struct Api {
    pub app: Router,
    /// The state the app serves (its caches can be looked at).
    pub state: AppState,
    pub store: Store,
    pub viewer: String,
    pub uploader: String,
    pub admin: String,
}

impl Api {
    pub async fn new(store: Store) -> Self {
        let token = |role: Role| {
            let store = store.clone();
            async move {
                store
                    .create_token(role, role.as_str())
                    .await
                    .expect("token")
                    .1
            }
        };
        let (viewer, uploader, admin) = (
            token(Role::Viewer).await,
            token(Role::Uploader).await,
            token(Role::Admin).await,
        );
        let state = AppState::new(
            store.clone(),
            Objects::from_url("memory://").expect("memory object store"),
            "test",
        );
        Self {
            app: app(state.clone()),
            state,
            store,
            viewer,
            uploader,
            admin,
        }
    }

    pub async fn send(&self, request: Request<Body>) -> Answer {
        let response = self.app.clone().oneshot(request).await.expect("infallible");
        let (parts, body) = response.into_parts();
        let body = body.collect().await.expect("body").to_bytes();
        Answer {
            status: parts.status,
            headers: parts.headers,
            body,
        }
    }

    /// `GET path` as the viewer.
    pub async fn get(&self, path: &str) -> Answer {
        self.send(request("GET", path, &self.viewer, None)).await
    }

    /// `method path` with a JSON body as `token`.
    pub async fn json(&self, method: &str, path: &str, token: &str, body: &Value) -> Answer {
        self.send(request(method, path, token, Some(body))).await
    }
}

pub fn request(method: &str, path: &str, token: &str, body: Option<&Value>) -> Request<Body> {
    let builder = Request::builder()
        .method(method)
        .uri(path)
        .header(header::AUTHORIZATION, format!("Bearer {token}"));
    match body {
        Some(b) => builder
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(b.to_string())),
        None => builder.body(Body::empty()),
    }
    .expect("request")
}

pub struct Answer {
    pub status: StatusCode,
    pub headers: HeaderMap,
    pub body: Bytes,
}

impl Answer {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "{}: body is not JSON ({e}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    /// Asserts a 200 and returns the JSON body.
    pub fn ok(&self) -> Value {
        assert_eq!(
            self.status,
            StatusCode::OK,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        self.json()
    }

    pub fn header(&self, name: header::HeaderName) -> &str {
        self.headers
            .get(name)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
    }

    /// Asserts a problem+json with this status and returns its detail.
    pub fn problem(&self, status: StatusCode) -> String {
        assert_eq!(
            self.status,
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert_eq!(self.header(header::CONTENT_TYPE), PROBLEM);
        let p = self.json();
        assert_eq!(p["status"], json!(status.as_u16()));
        let detail = p["detail"].as_str().unwrap_or("").to_owned();
        assert!(!detail.is_empty(), "{p}");
        detail
    }
}

pub async fn recording(store: &Store, name: &str) -> Uuid {
    store
        .add_recording(&NewRecording {
            name: name.to_owned(),
            size_bytes: 1,
            sha256: roadtruth_store::sha256_hex(name.as_bytes()),
            object_key: format!("recordings/{name}"),
            is_folder: false,
            tags: vec!["week:12".into()],
            owner: None,
        })
        .await
        .expect("recording stored")
        .0
        .id
}

pub async fn model(store: &Store, topic: &str) -> Uuid {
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

pub async fn evaluation(store: &Store, recording: Uuid, model: Uuid) -> Uuid {
    store
        .add_evaluation(&NewEvaluation {
            recording_id: recording,
            model_id: model,
            params: json!({}),
            params_hash: "p".into(),
        })
        .await
        .expect("evaluation stored")
        .0
        .id
}

/// An evaluation of a fresh recording and model with these frames (queued).
pub async fn stored(store: &Store, name: &str, rows: &[roadtruth_store::FrameRow]) -> Uuid {
    let r = recording(store, name).await;
    let m = model(store, &format!("/segmentation/{name}")).await;
    let e = evaluation(store, r, m).await;
    store.write_frames(e, rows).await.expect("frames written");
    e
}

/// Sets the evaluation's status, its run started and (for any status) finished at `at`.
pub async fn set_run(pool: &sqlx::PgPool, e: Uuid, status: &str, at: &str) {
    sqlx::query(
        "UPDATE evaluations SET status = $2, started_at = $3::timestamptz, \
         finished_at = $3::timestamptz WHERE id = $1",
    )
    .bind(e)
    .bind(status)
    .bind(at)
    .execute(pool)
    .await
    .expect("status");
}
