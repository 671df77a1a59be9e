//! Putting work into the service from this machine: a local recording into the object store
//! and the database (its `index` job queued), a model's files likewise, and evaluations. Used
//! by `roadtruth add` and `roadtruth demo`.
//!
//! Object keys are generated (a fresh id, then a file name reduced to safe characters), never
//! taken from a client path; a recording's key and row come from `roadtruth-ingest`, which the
//! HTTP uploads use too.

use std::path::Path;

use roadtruth_evaluate::Model as ModelSpec;
use roadtruth_ingest::{IngestError, StoredRecording};
use roadtruth_objects::{ObjectKey, Objects};
use roadtruth_pipeline::params::Params;
use roadtruth_store::{Evaluation, Model, ModelKind, NewEvaluation, NewModel, Recording, Store};
use uuid::Uuid;

/// Why something could not be submitted.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    #[error("{path}: {message}")]
    Input { path: String, message: String },
    #[error(transparent)]
    Objects(#[from] roadtruth_objects::ObjectsError),
    #[error(transparent)]
    Store(#[from] roadtruth_store::StoreError),
}

impl From<IngestError> for SubmitError {
    fn from(e: IngestError) -> Self {
        match e {
            IngestError::Objects(e) => Self::Objects(e),
            IngestError::Store(e) => Self::Store(e),
        }
    }
}

pub use roadtruth_ingest::safe_name;

fn key(s: String) -> Result<ObjectKey, SubmitError> {
    Ok(ObjectKey::new(s)?)
}

/// Stores the recording at `path` (a file, or a folder such as a rosbag2 or KITTI folder).
/// When its content is stored already, the existing recording is returned (and `false`), and
/// the bytes just written are removed again.
pub async fn recording(
    store: &Store,
    objects: &Objects,
    path: &Path,
    name: Option<&str>,
    tags: &[String],
) -> Result<(Recording, bool), SubmitError> {
    let meta = std::fs::metadata(path).map_err(|e| SubmitError::Input {
        path: path.display().to_string(),
        message: format!("cannot read: {e}"),
    })?;
    let file_name = path.file_name().map_or_else(
        || "recording".to_owned(),
        |n| n.to_string_lossy().into_owned(),
    );
    let object = roadtruth_ingest::recording_key(&file_name)?;
    let stored = if meta.is_dir() {
        objects.put_dir(&object, path).await?
    } else {
        objects.put_file(&object, path).await?
    };
    Ok(roadtruth_ingest::register(
        store,
        objects,
        StoredRecording {
            key: &object,
            stored: &stored,
            name: name.map_or(file_name, str::to_owned),
            is_folder: meta.is_dir(),
            tags: tags.to_vec(),
            owner: None,
        },
    )
    .await?)
}

/// Stores a segmentation source: a label topic by its name; a label folder or an ONNX model
/// (manifest and weights) as files, identified by their content. `false` when the same model
/// was stored before (it is returned, and the files just written are removed).
pub async fn model(
    store: &Store,
    objects: &Objects,
    spec: &ModelSpec,
    name: Option<&str>,
) -> Result<(Model, bool), SubmitError> {
    match spec {
        ModelSpec::LabelTopic(topic) => Ok(store
            .add_model(&NewModel {
                name: name.unwrap_or(topic).to_owned(),
                kind: ModelKind::LabelTopic,
                identity: topic.clone(),
                manifest: None,
                object_key: None,
                sha256: None,
            })
            .await?),
        ModelSpec::LabelDir(dir) => {
            let object = key(format!("models/{}", Uuid::now_v7()))?;
            let stored = objects.put_dir(&object, dir).await?;
            let default_name = dir
                .file_name()
                .map_or_else(|| "labels".to_owned(), |n| n.to_string_lossy().into_owned());
            store_files(
                store,
                objects,
                object,
                NewModel {
                    name: name.map_or(default_name, str::to_owned),
                    kind: ModelKind::LabelDir,
                    identity: stored.sha256.clone(),
                    manifest: None,
                    object_key: None,
                    sha256: Some(stored.sha256),
                },
            )
            .await
        }
        ModelSpec::Onnx(manifest_path) => onnx(store, objects, manifest_path, name).await,
    }
}

/// Stores the model row; when the same content was stored before, the new files go again.
async fn store_files(
    store: &Store,
    objects: &Objects,
    object: ObjectKey,
    mut new: NewModel,
) -> Result<(Model, bool), SubmitError> {
    new.object_key = Some(object.to_string());
    let (model, created) = store.add_model(&new).await?;
    if model.object_key.as_deref() != Some(object.as_str()) {
        objects.delete_prefix(&object).await?;
    }
    Ok((model, created))
}

/// An ONNX model: the manifest is checked, then stored as `manifest.toml` beside its weights
/// (`model.onnx`), the manifest's `onnx` path rewritten to match.
async fn onnx(
    store: &Store,
    objects: &Objects,
    manifest_path: &Path,
    name: Option<&str>,
) -> Result<(Model, bool), SubmitError> {
    let bad = |message: String| SubmitError::Input {
        path: manifest_path.display().to_string(),
        message,
    };
    // The same loader `roadtruth model check` uses.
    let manifest =
        roadtruth_segmentation::Manifest::load(manifest_path).map_err(|e| bad(e.to_string()))?;
    let text =
        std::fs::read_to_string(manifest_path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let mut table: toml::Table = text.parse().map_err(|e| bad(format!("not TOML: {e}")))?;
    table.insert("onnx".into(), toml::Value::String("model.onnx".into()));
    let staging = tempfile::tempdir().map_err(|e| bad(format!("cannot stage the model: {e}")))?;
    let rewritten = toml::to_string(&table).map_err(|e| bad(e.to_string()))?;
    std::fs::write(staging.path().join("manifest.toml"), rewritten)
        .map_err(|e| bad(format!("cannot stage the manifest: {e}")))?;
    let weights = staging.path().join("model.onnx");
    if std::fs::hard_link(&manifest.onnx, &weights).is_err() {
        std::fs::copy(&manifest.onnx, &weights).map_err(|e| {
            bad(format!(
                "cannot read the weights {}: {e}",
                manifest.onnx.display()
            ))
        })?;
    }
    let object = key(format!("models/{}", Uuid::now_v7()))?;
    let stored = objects.put_dir(&object, staging.path()).await?;
    let json = serde_json::to_value(&table).map_err(|e| bad(e.to_string()))?;
    store_files(
        store,
        objects,
        object,
        NewModel {
            name: name.map_or(manifest.name, str::to_owned),
            kind: ModelKind::Onnx,
            identity: stored.sha256.clone(),
            manifest: Some(json),
            object_key: None,
            sha256: Some(stored.sha256),
        },
    )
    .await
}

/// Queues an evaluation of `recording` with `model` (the existing one if asked before).
pub async fn evaluation(
    store: &Store,
    recording: &Recording,
    model: &Model,
    params: &Params,
) -> Result<(Evaluation, bool), SubmitError> {
    let params_json = serde_json::to_value(params).map_err(|e| SubmitError::Input {
        path: "params".into(),
        message: e.to_string(),
    })?;
    Ok(store
        .add_evaluation(&NewEvaluation {
            recording_id: recording.id,
            model_id: model.id,
            params: params_json,
            params_hash: roadtruth_evaluate::summary::params_hash(params),
        })
        .await?)
}
