//! Uploads through the API in-process (`oneshot`, a fresh database per test): tus creation,
//! HEAD, PATCH in pieces, its refusals (409, 412, 413, 415, 460), termination, a body that
//! breaks off, the plain POST, and the same bytes stored once however they arrive.

use std::io;

use axum::Router;
use axum::body::Body;
use axum::http::{HeaderMap, Method, Request, StatusCode, header};
use base64::Engine as _;
use bytes::Bytes;
use http_body_util::BodyExt;
use roadtruth_objects::{ObjectKey, Objects};
use roadtruth_server::uploads::{UPLOAD_PART_BYTES, Uploads};
use roadtruth_server::{AppState, app};
use roadtruth_store::Store;
use roadtruth_store::tokens::Role;
use serde_json::Value;
use sqlx::PgPool;
use tower::ServiceExt;
use uuid::Uuid;

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const MIB: usize = 1024 * 1024;

/// `n` bytes that start like an MCAP file, the rest pseudo-random (xorshift of `seed`).
fn recording_bytes(n: usize, seed: u64) -> Vec<u8> {
    let mut out = MCAP_MAGIC.to_vec();
    let mut x = seed | 1;
    while out.len() < n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        out.extend_from_slice(&x.to_le_bytes());
    }
    out.truncate(n);
    out
}

fn sha256_b64(bytes: &[u8]) -> String {
    use sha2::Digest as _;
    base64::engine::general_purpose::STANDARD.encode(sha2::Sha256::digest(bytes))
}

struct Fixture {
    app: Router,
    store: Store,
    objects: Objects,
    token: String,
}

async fn fixture(pool: PgPool, uploads: Uploads) -> Fixture {
    let store = Store::from_pool(pool);
    let objects = Objects::from_url("memory://").expect("memory store");
    let (_, token) = store
        .create_token(Role::Uploader, "uploads test")
        .await
        .expect("token");
    let mut state = AppState::new(store.clone(), objects.clone(), "test");
    state.uploads = uploads;
    let app = app(state);
    Fixture {
        app,
        store,
        objects,
        token,
    }
}

struct Answer {
    status: StatusCode,
    headers: HeaderMap,
    body: Bytes,
}

impl Answer {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.get(name).and_then(|v| v.to_str().ok())
    }

    fn offset(&self) -> u64 {
        self.header("upload-offset")
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no Upload-Offset: {} {:?}", self.status, self.headers))
    }

    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or(Value::Null)
    }

    fn problem_type(&self) -> String {
        self.json()["type"].as_str().unwrap_or("").to_owned()
    }
}

impl Fixture {
    async fn send(&self, mut request: Request<Body>) -> Answer {
        request.headers_mut().insert(
            header::AUTHORIZATION,
            format!("Bearer {}", self.token).parse().expect("header"),
        );
        let response = self.app.clone().oneshot(request).await.expect("infallible");
        let (parts, body) = response.into_parts();
        Answer {
            status: parts.status,
            headers: parts.headers,
            body: body
                .collect()
                .await
                .map(http_body_util::Collected::to_bytes)
                .unwrap_or_default(),
        }
    }

    /// A tus request: `Tus-Resumable: 1.0.0` and the given headers.
    fn tus(method: Method, uri: &str, headers: &[(&str, String)]) -> axum::http::request::Builder {
        let mut builder = Request::builder()
            .method(method)
            .uri(uri)
            .header("tus-resumable", "1.0.0");
        for (name, value) in headers {
            builder = builder.header(*name, value);
        }
        builder
    }

    /// Creates an upload of `length` bytes named `filename`; returns its URL.
    async fn create(&self, length: usize, filename: &str) -> String {
        let metadata = format!(
            "filename {},filetype {}",
            base64::engine::general_purpose::STANDARD.encode(filename),
            base64::engine::general_purpose::STANDARD.encode("application/octet-stream"),
        );
        let a = self
            .send(
                Self::tus(
                    Method::POST,
                    "/api/v1/uploads",
                    &[
                        ("upload-length", length.to_string()),
                        ("upload-metadata", metadata),
                    ],
                )
                .body(Body::empty())
                .expect("request"),
            )
            .await;
        assert_eq!(a.status, StatusCode::CREATED, "{:?}", a.body);
        assert_eq!(a.header("tus-resumable"), Some("1.0.0"));
        a.header("location").expect("Location").to_owned()
    }

    async fn patch(&self, url: &str, offset: u64, body: Body, checksum: Option<String>) -> Answer {
        let mut headers = vec![
            ("upload-offset", offset.to_string()),
            ("content-type", "application/offset+octet-stream".to_owned()),
        ];
        if let Some(c) = checksum {
            headers.push(("upload-checksum", c));
        }
        self.send(
            Self::tus(Method::PATCH, url, &headers)
                .body(body)
                .expect("request"),
        )
        .await
    }

    async fn head(&self, url: &str) -> Answer {
        self.send(
            Self::tus(Method::HEAD, url, &[])
                .body(Body::empty())
                .expect("request"),
        )
        .await
    }

    async fn objects_under(&self, prefix: &str) -> Vec<String> {
        let key = ObjectKey::new(prefix).expect("key");
        self.objects
            .list(&key)
            .await
            .expect("list")
            .into_iter()
            .map(|(k, _)| k.to_string())
            .collect()
    }

    async fn count(&self, sql: &'static str) -> i64 {
        sqlx::query_scalar(sql)
            .fetch_one(self.store.pool())
            .await
            .expect("count")
    }
}

fn upload_id(url: &str) -> Uuid {
    url.rsplit('/')
        .next()
        .and_then(|s| s.parse().ok())
        .expect("an upload id in the URL")
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_tus_upload_in_several_patches_becomes_one_recording_with_its_index_job(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let options = f
        .send(
            Fixture::tus(Method::OPTIONS, "/api/v1/uploads", &[])
                .body(Body::empty())
                .expect("r"),
        )
        .await;
    assert_eq!(options.status, StatusCode::NO_CONTENT);
    assert_eq!(options.header("tus-version"), Some("1.0.0"));
    assert_eq!(options.header("tus-checksum-algorithm"), Some("sha256"));
    let extensions = options.header("tus-extension").unwrap_or("");
    for extension in ["creation", "termination", "checksum"] {
        assert!(
            extensions.split(',').any(|e| e == extension),
            "{extensions}"
        );
    }
    assert_eq!(options.header("tus-max-size"), Some("68719476736"));

    // Over two parts and a bit: 8 MiB parts, patched in pieces that do not line up with them.
    let bytes = recording_bytes(2 * UPLOAD_PART_BYTES + 12_345, 7);
    let url = f.create(bytes.len(), "drive.mcap").await;
    let head = f.head(&url).await;
    assert_eq!(head.status, StatusCode::OK);
    assert_eq!(head.offset(), 0);
    assert_eq!(
        head.header("upload-length"),
        Some(bytes.len().to_string().as_str())
    );
    assert_eq!(head.header("cache-control"), Some("no-store"));
    assert_eq!(head.header("tus-resumable"), Some("1.0.0"));

    let cuts = [0, 5 * MIB, 5 * MIB + 1, 12 * MIB, bytes.len()];
    let mut recording = None;
    for (i, pair) in cuts.windows(2).enumerate() {
        let piece = bytes[pair[0]..pair[1]].to_vec();
        // One piece checksummed, the others not.
        let checksum = (i == 2).then(|| format!("sha256 {}", sha256_b64(&piece)));
        let a = f
            .patch(&url, pair[0] as u64, Body::from(piece), checksum)
            .await;
        assert_eq!(a.status, StatusCode::NO_CONTENT, "piece {i}: {:?}", a.body);
        assert_eq!(a.offset(), pair[1] as u64);
        assert_eq!(a.header("tus-resumable"), Some("1.0.0"));
        recording = a.header("roadtruth-recording").map(str::to_owned);
        assert_eq!(recording.is_some(), pair[1] == bytes.len(), "piece {i}");
    }
    let recording: Uuid = recording
        .and_then(|r| r.parse().ok())
        .expect("a recording id");

    let status = f
        .send(Request::get(&url).body(Body::empty()).expect("r"))
        .await
        .json();
    assert_eq!(status["status"], "finished");
    assert_eq!(status["offset_bytes"], bytes.len() as u64);
    assert_eq!(status["recording_id"], recording.to_string());
    let sha256 = roadtruth_store::sha256_hex(&bytes);
    assert_eq!(status["sha256"], sha256);

    let stored = f
        .store
        .recording(recording)
        .await
        .expect("read")
        .expect("the recording");
    assert_eq!(stored.name, "drive.mcap");
    assert_eq!(stored.sha256, sha256);
    assert_eq!(stored.size_bytes, bytes.len() as i64);
    assert_eq!(stored.status, "pending");
    let object = f
        .objects
        .get_bytes(&ObjectKey::new(stored.object_key.as_str()).expect("key"))
        .await
        .expect("the recording's object");
    assert!(object == bytes, "the stored object is the uploaded file");
    assert_eq!(
        f.count("SELECT count(*) FROM jobs WHERE kind = 'index' AND status = 'queued'")
            .await,
        1
    );
    // The parts are gone, in the store and in the database.
    assert!(f.objects_under("uploads").await.is_empty());
    assert_eq!(f.count("SELECT count(*) FROM upload_parts").await, 0);
    // A repeat of the last request (its answer lost) names the recording again.
    let again = f.patch(&url, bytes.len() as u64, Body::empty(), None).await;
    assert_eq!(again.status, StatusCode::NO_CONTENT);
    assert_eq!(
        again.header("roadtruth-recording"),
        Some(recording.to_string().as_str())
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_patch_at_the_wrong_offset_is_409_and_names_the_stored_one(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let bytes = recording_bytes(3 * MIB, 1);
    let url = f.create(bytes.len(), "a.mcap").await;
    let a = f
        .patch(&url, 0, Body::from(bytes[..MIB].to_vec()), None)
        .await;
    assert_eq!(a.offset(), MIB as u64);
    for wrong in [0, MIB as u64 - 1, MIB as u64 + 1] {
        let a = f
            .patch(&url, wrong, Body::from(bytes[MIB..].to_vec()), None)
            .await;
        assert_eq!(a.status, StatusCode::CONFLICT);
        assert_eq!(
            a.problem_type(),
            "https://roadtruth.invalid/problems/conflict"
        );
        assert_eq!(a.offset(), MIB as u64);
    }
    assert_eq!(f.head(&url).await.offset(), MIB as u64);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_wrong_checksum_is_460_and_nothing_of_its_body_is_stored(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let bytes = recording_bytes(20 * MIB, 2);
    let url = f.create(bytes.len(), "a.mcap").await;
    let id = upload_id(&url);
    let first = f
        .patch(&url, 0, Body::from(bytes[..MIB].to_vec()), None)
        .await;
    assert_eq!(first.offset(), MIB as u64);
    let parts_before = f.objects_under(&format!("uploads/{id}")).await;
    assert_eq!(parts_before.len(), 1);
    // 10 MiB (more than a part) whose checksum is another body's.
    let body = bytes[MIB..11 * MIB].to_vec();
    let wrong = format!("sha256 {}", sha256_b64(&bytes[..10 * MIB]));
    let a = f
        .patch(&url, MIB as u64, Body::from(body.clone()), Some(wrong))
        .await;
    assert_eq!(a.status.as_u16(), 460, "{:?}", a.body);
    assert_eq!(
        a.problem_type(),
        "https://roadtruth.invalid/problems/checksum-mismatch"
    );
    assert_eq!(f.head(&url).await.offset(), MIB as u64);
    assert_eq!(
        f.objects_under(&format!("uploads/{id}")).await,
        parts_before
    );
    assert_eq!(f.count("SELECT count(*) FROM upload_parts").await, 1);
    // Another algorithm is not understood: 400.
    let sha1 = f
        .patch(
            &url,
            MIB as u64,
            Body::from(body.clone()),
            Some("sha1 AAAA".into()),
        )
        .await;
    assert_eq!(sha1.status, StatusCode::BAD_REQUEST);
    // The right checksum is taken.
    let right = format!("sha256 {}", sha256_b64(&body));
    let a = f
        .patch(&url, MIB as u64, Body::from(body), Some(right))
        .await;
    assert_eq!(a.status, StatusCode::NO_CONTENT);
    assert_eq!(a.offset(), 11 * MIB as u64);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_request_without_tus_resumable_is_412_and_every_answer_says_the_version(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let url = f.create(100, "a.mcap").await;
    let requests = [
        Request::post("/api/v1/uploads")
            .header("upload-length", "100")
            .body(Body::empty()),
        Request::head(&url).body(Body::empty()),
        Request::patch(&url)
            .header("upload-offset", "0")
            .header("content-type", "application/offset+octet-stream")
            .body(Body::from(MCAP_MAGIC)),
        Request::delete(&url).body(Body::empty()),
        Request::post("/api/v1/uploads")
            .header("tus-resumable", "0.2.2")
            .header("upload-length", "100")
            .body(Body::empty()),
    ];
    for request in requests {
        let a = f.send(request.expect("request")).await;
        assert_eq!(a.status, StatusCode::PRECONDITION_FAILED);
        assert_eq!(a.header("tus-version"), Some("1.0.0"));
        assert_eq!(a.header("tus-resumable"), Some("1.0.0"));
    }
    // Refusals of the gate carry it too.
    let anonymous = app(AppState::new(f.store.clone(), f.objects.clone(), "test"))
        .oneshot(Request::head(&url).body(Body::empty()).expect("r"))
        .await
        .expect("infallible");
    assert_eq!(anonymous.status(), StatusCode::UNAUTHORIZED);
    assert_eq!(
        anonymous
            .headers()
            .get("tus-resumable")
            .and_then(|v| v.to_str().ok()),
        Some("1.0.0")
    );
    assert_eq!(f.head(&url).await.offset(), 0, "nothing was stored");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn more_bytes_than_the_upload_or_the_server_takes_are_413(pool: PgPool) {
    let f = fixture(pool, Uploads::new(10 * MIB as u64, 4)).await;
    let over_cap = f
        .send(
            Fixture::tus(
                Method::POST,
                "/api/v1/uploads",
                &[("upload-length", (10 * MIB + 1).to_string())],
            )
            .body(Body::empty())
            .expect("r"),
        )
        .await;
    assert_eq!(over_cap.status, StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(
        over_cap.problem_type(),
        "https://roadtruth.invalid/problems/payload-too-large"
    );

    let bytes = recording_bytes(MIB, 3);
    let url = f.create(bytes.len(), "a.mcap").await;
    let longer = recording_bytes(MIB + 1, 3);
    // Declared too long (Content-Length).
    let a = f.patch(&url, 0, Body::from(longer.clone()), None).await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE);
    // Streamed too long (no Content-Length): found while reading.
    let chunks: Vec<Result<Bytes, io::Error>> = longer
        .chunks(64 * 1024)
        .map(|c| Ok(Bytes::copy_from_slice(c)))
        .collect();
    let a = f
        .patch(
            &url,
            0,
            Body::from_stream(futures::stream::iter(chunks)),
            None,
        )
        .await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(f.head(&url).await.offset(), 0);
    assert!(f.objects_under("uploads").await.is_empty());

    // A plain POST over the cap.
    let big = recording_bytes(10 * MIB + 1, 4);
    let chunks: Vec<Result<Bytes, io::Error>> = big
        .chunks(MIB)
        .map(|c| Ok(Bytes::copy_from_slice(c)))
        .collect();
    let a = f
        .send(
            Request::post("/api/v1/recordings")
                .header("content-type", "application/octet-stream")
                .body(Body::from_stream(futures::stream::iter(chunks)))
                .expect("r"),
        )
        .await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE);
    assert!(f.objects_under("recordings").await.is_empty());
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn termination_deletes_the_upload_and_every_part(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let bytes = recording_bytes(30 * MIB, 5);
    let url = f.create(bytes.len(), "a.mcap").await;
    let a = f
        .patch(&url, 0, Body::from(bytes[..17 * MIB].to_vec()), None)
        .await;
    assert_eq!(a.offset(), 17 * MIB as u64);
    // Two full parts and the request's tail.
    assert_eq!(f.objects_under("uploads").await.len(), 3);
    let deleted = f
        .send(
            Fixture::tus(Method::DELETE, &url, &[])
                .body(Body::empty())
                .expect("r"),
        )
        .await;
    assert_eq!(deleted.status, StatusCode::NO_CONTENT);
    assert_eq!(deleted.header("tus-resumable"), Some("1.0.0"));
    assert_eq!(f.head(&url).await.status, StatusCode::NOT_FOUND);
    let gone = f
        .patch(
            &url,
            17 * MIB as u64,
            Body::from(bytes[17 * MIB..].to_vec()),
            None,
        )
        .await;
    assert_eq!(gone.status, StatusCode::NOT_FOUND);
    assert!(f.objects_under("uploads").await.is_empty());
    assert_eq!(f.count("SELECT count(*) FROM uploads").await, 0);
    assert_eq!(f.count("SELECT count(*) FROM upload_parts").await, 0);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_body_that_breaks_off_keeps_every_byte_received_and_resumes_there(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let bytes = recording_bytes(20 * MIB, 6);
    let url = f.create(bytes.len(), "a.mcap").await;
    // 9 MiB and 100 bytes arrive, then the connection drops.
    let cut = 9 * MIB + 100;
    let mut chunks: Vec<Result<Bytes, io::Error>> = bytes[..cut]
        .chunks(256 * 1024)
        .map(|c| Ok(Bytes::copy_from_slice(c)))
        .collect();
    chunks.push(Err(io::Error::new(io::ErrorKind::ConnectionReset, "cut")));
    let a = f
        .patch(
            &url,
            0,
            Body::from_stream(futures::stream::iter(chunks)),
            None,
        )
        .await;
    assert!(a.status.is_client_error(), "{}", a.status);
    let head = f.head(&url).await;
    assert_eq!(head.offset(), cut as u64, "HEAD counts every byte received");
    let a = f
        .patch(&url, cut as u64, Body::from(bytes[cut..].to_vec()), None)
        .await;
    assert_eq!(a.status, StatusCode::NO_CONTENT, "{:?}", a.body);
    let recording: Uuid = a
        .header("roadtruth-recording")
        .and_then(|r| r.parse().ok())
        .expect("id");
    let stored = f
        .store
        .recording(recording)
        .await
        .expect("read")
        .expect("recording");
    assert_eq!(stored.sha256, roadtruth_store::sha256_hex(&bytes));

    // A checksummed body that breaks off counts for nothing.
    let url = f.create(bytes.len(), "b.mcap").await;
    let mut chunks: Vec<Result<Bytes, io::Error>> = bytes[..cut]
        .chunks(MIB)
        .map(|c| Ok(Bytes::copy_from_slice(c)))
        .collect();
    chunks.push(Err(io::Error::new(io::ErrorKind::ConnectionReset, "cut")));
    let checksum = format!("sha256 {}", sha256_b64(&bytes));
    let a = f
        .patch(
            &url,
            0,
            Body::from_stream(futures::stream::iter(chunks)),
            Some(checksum),
        )
        .await;
    assert!(a.status.is_client_error(), "{}", a.status);
    assert_eq!(f.head(&url).await.offset(), 0);
    assert!(
        f.objects_under(&format!("uploads/{}", upload_id(&url)))
            .await
            .is_empty()
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn the_same_bytes_by_plain_post_and_by_tus_are_one_recording_with_no_orphan_objects(
    pool: PgPool,
) {
    let f = fixture(pool, Uploads::default()).await;
    let bytes = recording_bytes(9 * MIB + 7, 8);
    let post = |name: &str| {
        Request::post(format!("/api/v1/recordings?name={name}"))
            .header("content-type", "application/octet-stream")
            .body(Body::from(bytes.clone()))
            .expect("request")
    };
    let first = f.send(post("drive.bag")).await;
    assert_eq!(first.status, StatusCode::CREATED, "{:?}", first.body);
    let id = first.json()["id"].as_str().expect("id").to_owned();
    assert_eq!(
        first.header("location"),
        Some(format!("/api/v1/recordings/{id}").as_str())
    );
    assert_eq!(first.json()["sha256"], roadtruth_store::sha256_hex(&bytes));
    assert_eq!(first.json()["name"], "drive.bag");
    let second = f.send(post("again.bag")).await;
    assert_eq!(second.status, StatusCode::OK);
    assert_eq!(second.json()["id"], id.as_str());

    let url = f.create(bytes.len(), "third.mcap").await;
    let a = f.patch(&url, 0, Body::from(bytes.clone()), None).await;
    assert_eq!(a.status, StatusCode::NO_CONTENT);
    assert_eq!(a.header("roadtruth-recording"), Some(id.as_str()));

    assert_eq!(f.count("SELECT count(*) FROM recordings").await, 1);
    assert_eq!(f.count("SELECT count(*) FROM jobs").await, 1);
    assert_eq!(
        f.objects_under("recordings").await.len(),
        1,
        "no orphan recording objects"
    );
    assert!(
        f.objects_under("uploads").await.is_empty(),
        "no orphan parts"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_second_tus_upload_of_stored_bytes_finishes_as_that_recording_without_a_copy(
    pool: PgPool,
) {
    let f = fixture(pool, Uploads::default()).await;
    let bytes = recording_bytes(2 * UPLOAD_PART_BYTES + 99, 11);
    let first = f.create(bytes.len(), "drive.mcap").await;
    let a = f.patch(&first, 0, Body::from(bytes.clone()), None).await;
    assert_eq!(a.status, StatusCode::NO_CONTENT, "{:?}", a.body);
    let recording = a
        .header("roadtruth-recording")
        .expect("a recording")
        .to_owned();

    // The same bytes again, in two requests; before the last one, a stored part of the second
    // upload disappears. Composing the parts again could not succeed; finishing as the stored
    // recording (the SHA-256 of what arrived is known) needs no part.
    let second = f.create(bytes.len(), "again.mcap").await;
    let cut = UPLOAD_PART_BYTES + 5;
    let b = f
        .patch(&second, 0, Body::from(bytes[..cut].to_vec()), None)
        .await;
    assert_eq!(b.status, StatusCode::NO_CONTENT, "{:?}", b.body);
    assert_eq!(b.offset(), cut as u64);
    let parts = f
        .objects_under(&format!("uploads/{}", upload_id(&second)))
        .await;
    assert!(!parts.is_empty(), "the first request stored parts");
    for part in &parts {
        f.objects
            .delete(&ObjectKey::new(part.as_str()).expect("key"))
            .await
            .expect("delete");
    }
    let c = f
        .patch(&second, cut as u64, Body::from(bytes[cut..].to_vec()), None)
        .await;
    assert_eq!(c.status, StatusCode::NO_CONTENT, "{:?}", c.body);
    assert_eq!(c.header("roadtruth-recording"), Some(recording.as_str()));
    assert_eq!(f.count("SELECT count(*) FROM recordings").await, 1);
    assert_eq!(f.objects_under("recordings").await.len(), 1);
    assert!(
        f.objects_under("uploads").await.is_empty(),
        "no orphan parts"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_client_file_name_is_only_a_display_name_never_a_path(pool: PgPool) {
    let store = Store::from_pool(pool);
    let dir = tempfile::tempdir().expect("tempdir");
    let objects =
        Objects::from_url(&dir.path().join("objects").display().to_string()).expect("local");
    let (_, token) = store
        .create_token(Role::Uploader, "t")
        .await
        .expect("token");
    let f = Fixture {
        app: app(AppState::new(store.clone(), objects.clone(), "test")),
        store,
        objects,
        token,
    };
    let bytes = recording_bytes(MIB, 9);
    let url = f
        .create(bytes.len(), "../../../../tmp/evil/../passwd.mcap")
        .await;
    let a = f.patch(&url, 0, Body::from(bytes.clone()), None).await;
    let recording: Uuid = a
        .header("roadtruth-recording")
        .and_then(|r| r.parse().ok())
        .expect("id");
    let stored = f
        .store
        .recording(recording)
        .await
        .expect("read")
        .expect("recording");
    assert_eq!(stored.name, "passwd.mcap");
    assert!(
        stored.object_key.starts_with("recordings/"),
        "{}",
        stored.object_key
    );
    assert!(
        stored.object_key.ends_with("/passwd.mcap"),
        "{}",
        stored.object_key
    );
    assert!(!stored.object_key.contains(".."), "{}", stored.object_key);

    let plain = f
        .send(
            Request::post("/api/v1/recordings?name=..%2F..%2Fetc%2Fshadow")
                .header("content-type", "application/octet-stream")
                .body(Body::from(recording_bytes(MIB, 10)))
                .expect("r"),
        )
        .await;
    assert_eq!(plain.status, StatusCode::CREATED);
    assert_eq!(plain.json()["name"], "shadow");
    // Everything written lies under the store's directory.
    let entries: Vec<String> = std::fs::read_dir(dir.path())
        .expect("list")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries, ["objects"]);
    assert!(!std::path::Path::new("/tmp/evil").exists());
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_file_that_is_no_recording_or_the_wrong_media_type_is_415(pool: PgPool) {
    let f = fixture(pool, Uploads::default()).await;
    let zip = b"PK\x03\x04\x14\x00\x00\x00\x08\x00 a zipped rosbag2 folder".to_vec();
    let url = f.create(zip.len(), "drive.zip").await;
    let a = f.patch(&url, 0, Body::from(zip.clone()), None).await;
    assert_eq!(a.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    assert_eq!(
        a.problem_type(),
        "https://roadtruth.invalid/problems/not-a-recording"
    );
    let detail = a.json()["detail"].as_str().unwrap_or("").to_owned();
    assert!(
        detail.contains("0x50 0x4b 0x03 0x04 0x14 0x00 0x00 0x00 (\"PK......\")"),
        "the first bytes as 0x hex and ASCII: {detail}"
    );
    assert_eq!(f.head(&url).await.offset(), 0);
    let wrong_type = f
        .send(
            Fixture::tus(
                Method::PATCH,
                &url,
                &[
                    ("upload-offset", "0".into()),
                    ("content-type", "application/json".into()),
                ],
            )
            .body(Body::from(MCAP_MAGIC))
            .expect("r"),
        )
        .await;
    assert_eq!(wrong_type.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let plain = f
        .send(
            Request::post("/api/v1/recordings")
                .header("content-type", "application/octet-stream")
                .body(Body::from(zip))
                .expect("r"),
        )
        .await;
    assert_eq!(plain.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    // A first request too short to tell is taken; the whole file, once complete, is not.
    let url = f.create(40, "short.mcap").await;
    let a = f.patch(&url, 0, Body::from(&b"\x89MCA"[..]), None).await;
    assert_eq!(a.offset(), 4);
    let a = f.patch(&url, 4, Body::from(vec![b'x'; 36]), None).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        f.head(&url).await.status,
        StatusCode::NOT_FOUND,
        "the upload is deleted"
    );
    assert!(f.objects_under("uploads").await.is_empty());
    assert!(f.objects_under("recordings").await.is_empty());
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn uploads_over_the_concurrency_limit_are_503_with_retry_after(pool: PgPool) {
    let uploads = Uploads::new(1 << 30, 1);
    let f = fixture(pool, uploads.clone()).await;
    let url = f.create(4 * MIB, "a.mcap").await;
    // The first PATCH holds the only slot while its body trickles in.
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Bytes, io::Error>>(1);
    tx.send(Ok(Bytes::from_static(MCAP_MAGIC)))
        .await
        .expect("send");
    let stream =
        futures::stream::unfold(rx, |mut rx| async move { rx.recv().await.map(|c| (c, rx)) });
    let slow = {
        let request = Fixture::tus(
            Method::PATCH,
            &url,
            &[
                ("upload-offset", "0".into()),
                ("content-type", "application/offset+octet-stream".into()),
            ],
        )
        .header(header::AUTHORIZATION, format!("Bearer {}", f.token))
        .body(Body::from_stream(stream))
        .expect("r");
        let app = f.app.clone();
        tokio::spawn(async move { app.oneshot(request).await })
    };
    // Wait until the slow request holds the slot. Starting the second request earlier races
    // it: the second could take the slot first and the slow one would be the refused one.
    for _ in 0..1000 {
        if uploads.streaming() == 1 || slow.is_finished() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    assert!(
        !slow.is_finished(),
        "the slow request streams until its body ends"
    );
    assert_eq!(
        uploads.streaming(),
        1,
        "the slow request holds the only slot"
    );
    let other = f.create(4 * MIB, "b.mcap").await;
    let busy = f
        .patch(&other, 0, Body::from(recording_bytes(MIB, 1)), None)
        .await;
    assert_eq!(busy.status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(busy.header("retry-after"), Some("10"));
    assert_eq!(
        busy.problem_type(),
        "https://roadtruth.invalid/problems/unavailable"
    );
    drop(tx);
    let done = slow.await.expect("task").expect("infallible");
    assert_eq!(done.status(), StatusCode::NO_CONTENT);
    assert_eq!(uploads.streaming(), 0, "the slot is given back");
    let again = f
        .patch(&other, 0, Body::from(recording_bytes(MIB, 1)), None)
        .await;
    assert_eq!(
        again.status,
        StatusCode::NO_CONTENT,
        "a freed slot is taken"
    );
}
