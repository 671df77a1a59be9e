//! The store against a real PostgreSQL + PostGIS: recordings once per content, evaluations
//! once per (recording, model, params), frames idempotent by key, tokens, readiness.

mod common;

use roadtruth_store::evaluations::Finished;
use roadtruth_store::recordings::Indexed;
use roadtruth_store::tokens::Role;
use roadtruth_store::{FrameRow, NewEvaluation, NewRecording, QueueConfig, Store, StoreError};
use serde_json::json;
use sqlx::PgPool;

fn row(index: u64, pct: Option<f64>) -> FrameRow {
    let mut r = FrameRow::new();
    r.insert("frame_index".into(), json!(index));
    r.insert("stamp_ns".into(), json!(1_000_000_000 + index as i64));
    r.insert("lat".into(), json!(-33.8882 + index as f64 * 1e-5));
    r.insert("lon".into(), json!(151.1873));
    r.insert("position_source".into(), json!("gnss"));
    r.insert("validation_pct".into(), json!(pct));
    r.insert("band".into(), json!(pct.map(|_| 1)));
    r.insert(
        "unscored_reason".into(),
        json!(if pct.is_none() { Some("no_scan") } else { None }),
    );
    r.insert("deskewed".into(), json!(true));
    r.insert("shadow_class".into(), json!("moderate"));
    r
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn the_same_content_is_stored_once_with_one_index_job(pool: PgPool) {
    let store = Store::from_pool(pool);
    let new = NewRecording {
        name: "drive.bag".into(),
        size_bytes: 10,
        sha256: "AB".repeat(32),
        object_key: "recordings/x/drive.bag".into(),
        is_folder: false,
        tags: vec![],
        owner: None,
    };
    let (a, created_a) = store.add_recording(&new).await.expect("first");
    let (b, created_b) = store
        .add_recording(&NewRecording {
            name: "again.bag".into(),
            ..new.clone()
        })
        .await
        .expect("second");
    assert!(created_a && !created_b);
    assert_eq!(a.id, b.id);
    assert_eq!(b.name, "drive.bag");
    assert_eq!(a.sha256, "ab".repeat(32), "stored lower-case");
    assert_eq!(
        store.jobs_of(Some(a.id), None).await.expect("jobs").len(),
        1
    );
    let bad = store
        .add_recording(&NewRecording {
            sha256: "xyz".into(),
            ..new
        })
        .await;
    assert!(matches!(bad, Err(StoreError::Invalid(m)) if m.contains("64 hex digits")));
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_index_job_stores_the_summary_and_the_track_as_a_linestring(pool: PgPool) {
    let store = Store::from_pool(pool);
    let id = common::recording(&store, "drive").await;
    let job = store
        .claim("w", &QueueConfig::default())
        .await
        .expect("claim")
        .expect("index job");
    let indexed = Indexed {
        format: "mcap".into(),
        summary: json!({"duration_s": 60.0}),
        track: vec![(151.18, -33.88), (151.181, -33.881), (151.182, -33.881)],
        start_ns: Some(1_700_000_000_000_000_000),
        end_ns: Some(1_700_000_060_000_000_000),
        duration_s: 60.0,
    };
    assert!(store.finish_index(&job, &indexed).await.expect("finish"));
    let r = store.recording(id).await.expect("get").expect("exists");
    assert_eq!(r.status, "ready");
    assert_eq!(r.format.as_deref(), Some("mcap"));
    assert_eq!(r.duration_s, Some(60.0));
    let (summary, track) = store
        .recording_details(id)
        .await
        .expect("details")
        .expect("row");
    assert_eq!(summary, Some(json!({"duration_s": 60.0})));
    let track = track.expect("a track");
    assert_eq!(track["type"], "LineString");
    assert_eq!(track["coordinates"][2], json!([151.182, -33.881]));
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn asking_twice_for_an_evaluation_returns_the_first_and_a_failed_one_is_queued_again(
    pool: PgPool,
) {
    let store = Store::from_pool(pool);
    let recording = common::recording(&store, "drive").await;
    let model = common::model(&store, "/segmentation/truth").await;
    assert_eq!(common::model(&store, "/segmentation/truth").await, model);
    let new = NewEvaluation {
        recording_id: recording,
        model_id: model,
        params: json!({}),
        params_hash: "h".into(),
    };
    let (a, created) = store.add_evaluation(&new).await.expect("first");
    let (b, again) = store.add_evaluation(&new).await.expect("second");
    assert!(created && !again);
    assert_eq!(a.id, b.id);
    assert_eq!(
        store.jobs_of(None, Some(a.id)).await.expect("jobs").len(),
        1
    );

    sqlx::query("UPDATE evaluations SET status = 'failed', error = 'x' WHERE id = $1")
        .bind(a.id)
        .execute(store.pool())
        .await
        .expect("failed");
    sqlx::query("UPDATE jobs SET status = 'failed' WHERE evaluation_id = $1")
        .bind(a.id)
        .execute(store.pool())
        .await
        .expect("failed");
    let (c, _) = store.add_evaluation(&new).await.expect("third");
    assert_eq!(c.id, a.id);
    assert_eq!(c.status, "queued");
    assert_eq!(
        store.jobs_of(None, Some(a.id)).await.expect("jobs").len(),
        2
    );

    let missing = store
        .add_evaluation(&NewEvaluation {
            recording_id: uuid::Uuid::now_v7(),
            ..new
        })
        .await;
    assert!(matches!(
        missing,
        Err(StoreError::NotFound {
            what: "recording",
            ..
        })
    ));
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn frames_written_twice_leave_one_row_each_with_the_second_values(pool: PgPool) {
    let store = Store::from_pool(pool);
    let evaluation = common::evaluation(&store, "drive").await;
    let first: Vec<FrameRow> = (0..500).map(|i| row(i, Some(90.0))).collect();
    assert_eq!(
        store.write_frames(evaluation, &first).await.expect("write"),
        500
    );
    let second: Vec<FrameRow> = (0..500)
        .map(|i| row(i, if i == 7 { None } else { Some(99.5) }))
        .collect();
    store
        .write_frames(evaluation, &second)
        .await
        .expect("rewrite");
    assert_eq!(store.frame_count(evaluation).await.expect("count"), 500);
    let frames = store.frames(evaluation, Some(5), 3).await.expect("page");
    let indices: Vec<i64> = frames
        .iter()
        .map(|f| f["frame_index"].as_i64().unwrap_or(-1))
        .collect();
    assert_eq!(indices, vec![6, 7, 8]);
    assert_eq!(frames[0]["validation_pct"], json!(99.5));
    assert_eq!(frames[1]["validation_pct"], json!(null));
    assert_eq!(frames[1]["unscored_reason"], json!("no_scan"));
    assert_eq!(frames[0]["shadow_class"], json!("moderate"));
    assert_eq!(frames[0]["geom"]["type"], json!("Point"));
    assert_eq!(frames[0]["geom"]["coordinates"][0], json!(151.1873));

    let features = store
        .frame_features(evaluation, None, 2)
        .await
        .expect("features");
    let feature: serde_json::Value = serde_json::from_str(&features[1].1).expect("json");
    assert_eq!(feature["type"], "Feature");
    assert_eq!(feature["properties"]["frame_index"], json!(1));
    assert_eq!(feature["geometry"]["coordinates"][1], json!(-33.88819));

    let mut bad = row(0, Some(1.0));
    bad.insert("drop table".into(), json!(1));
    let refused = store.write_frames(evaluation, &[bad]).await;
    assert!(matches!(refused, Err(StoreError::Invalid(m)) if m.contains("drop table")));
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn finishing_an_evaluation_stores_its_summary_and_drops_frames_past_the_last(pool: PgPool) {
    let store = Store::from_pool(pool);
    let evaluation = common::evaluation(&store, "drive").await;
    common::drop_index_jobs(&store).await;
    let job = store
        .claim("w", &QueueConfig::default())
        .await
        .expect("claim")
        .expect("job");
    store
        .start_evaluation(evaluation, Some(12))
        .await
        .expect("start");
    let rows: Vec<FrameRow> = (0..12).map(|i| row(i, Some(97.0))).collect();
    store.write_frames(evaluation, &rows).await.expect("write");
    store
        .evaluation_progress(evaluation, 12, 12)
        .await
        .expect("progress");
    let finished = Finished {
        frames_total: 10,
        frames_end: 10,
        frames_scored: 9,
        warnings: 1,
        summary: json!({"frames_total": 10}),
        provenance: json!({"roadtruth_version": "0.1.0"}),
    };
    assert!(
        store
            .finish_evaluation(&job, &finished)
            .await
            .expect("finish")
    );
    assert_eq!(store.frame_count(evaluation).await.expect("count"), 10);
    let e = store
        .evaluation(evaluation)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(
        (
            e.status.as_str(),
            e.frames_done,
            e.frames_scored,
            e.warnings
        ),
        ("succeeded", 10, 9, 1)
    );
    let details = store
        .evaluation_details(evaluation)
        .await
        .expect("details")
        .expect("row");
    assert_eq!(details.summary, Some(json!({"frames_total": 10})));
    assert!(
        !store
            .finish_evaluation(&job, &finished)
            .await
            .expect("twice"),
        "lease is gone"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn tokens_are_stored_hashed_and_stop_working_when_revoked(pool: PgPool) {
    let store = Store::from_pool(pool);
    let (id, token) = store
        .create_token(Role::Uploader, "ci")
        .await
        .expect("token");
    assert!(token.starts_with("rt_") && token.len() == 67);
    let stored: String = sqlx::query_scalar("SELECT token_sha256 FROM api_tokens WHERE id = $1")
        .bind(id)
        .fetch_one(store.pool())
        .await
        .expect("row");
    assert_ne!(stored, token);
    assert_eq!(stored, roadtruth_store::sha256_hex(token.as_bytes()));
    assert_eq!(
        store.authenticate(&token).await.expect("auth"),
        Some(Role::Uploader)
    );
    assert_eq!(store.authenticate("rt_guess").await.expect("auth"), None);
    assert_eq!(store.authenticate("").await.expect("auth"), None);
    assert!(store.revoke_token(id).await.expect("revoke"));
    assert_eq!(store.authenticate(&token).await.expect("auth"), None);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_tokens_use_is_noted_once_per_resolution_not_on_every_request(pool: PgPool) {
    let store = Store::from_pool(pool);
    let (id, token) = store
        .create_token(Role::Viewer, "busy")
        .await
        .expect("token");
    let last_used = || async {
        let (at, xmin): (Option<chrono::DateTime<chrono::Utc>>, String) =
            sqlx::query_as("SELECT last_used_at, xmin::text FROM api_tokens WHERE id = $1")
                .bind(id)
                .fetch_one(store.pool())
                .await
                .expect("row");
        (at, xmin)
    };
    assert_eq!(last_used().await.0, None, "never used yet");
    assert_eq!(
        store.authenticate(&token).await.expect("auth"),
        Some(Role::Viewer)
    );
    let (first, version) = last_used().await;
    assert!(first.is_some(), "the first use is noted");
    for _ in 0..5 {
        assert_eq!(
            store.authenticate(&token).await.expect("auth"),
            Some(Role::Viewer)
        );
    }
    assert_eq!(
        last_used().await,
        (first, version),
        "uses within the resolution leave the row as it was (no new row version)"
    );
    // A use older than the resolution is rewritten by the next request.
    sqlx::query(
        "UPDATE api_tokens SET last_used_at = now() - make_interval(secs => $2) WHERE id = $1",
    )
    .bind(id)
    .bind(roadtruth_store::tokens::LAST_USED_RESOLUTION_S + 1.0)
    .execute(store.pool())
    .await
    .expect("age it");
    let aged = last_used().await.0.expect("aged");
    store.authenticate(&token).await.expect("auth");
    let renewed = last_used().await.0.expect("renewed");
    assert!(renewed > aged, "{renewed} after {aged}");
    assert!(store.revoke_token(id).await.expect("revoke"));
    assert_eq!(store.authenticate(&token).await.expect("auth"), None);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_migrated_database_is_ready_with_postgis(pool: PgPool) {
    let store = Store::from_pool(pool);
    let ready = store.readiness().await;
    assert!(ready.database && ready.migrations_applied, "{ready:?}");
    assert!(ready.postgis_version.expect("postgis").starts_with('3'));
    store
        .migrate()
        .await
        .expect("migrating again changes nothing");
}
