//! Rows the store and queue tests build on.
#![allow(dead_code, reason = "each test binary uses a different part")]

use roadtruth_store::{ModelKind, NewEvaluation, NewModel, NewRecording, Store};
use uuid::Uuid;

/// A recording named `name` with a content hash derived from it.
pub async fn recording(store: &Store, name: &str) -> Uuid {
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

/// The label-topic model `/segmentation/truth`.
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

/// An evaluation of a new recording with the truth model (its job queued).
pub async fn evaluation(store: &Store, name: &str) -> Uuid {
    let recording = recording(store, name).await;
    let model = model(store, "/segmentation/truth").await;
    let (e, created) = store
        .add_evaluation(&NewEvaluation {
            recording_id: recording,
            model_id: model,
            params: serde_json::json!({"score": {"band_thresholds": [95, 90, 85]}}),
            params_hash: "p1".into(),
        })
        .await
        .expect("evaluation stored");
    assert!(created);
    e.id
}

/// Marks every queued `index` job succeeded, so only evaluate jobs remain claimable.
pub async fn drop_index_jobs(store: &Store) {
    sqlx::query("UPDATE jobs SET status = 'succeeded' WHERE kind = 'index'")
        .execute(store.pool())
        .await
        .expect("index jobs cleared");
}
