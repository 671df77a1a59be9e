//! Getting a job's inputs onto this machine: a recording or a model in the local object store
//! is read where it lies; from a remote store it is downloaded into the job's scratch folder,
//! which is removed when the job ends.

use std::path::{Path, PathBuf};

use roadtruth_evaluate::Model as ModelSpec;
use roadtruth_objects::{ObjectKey, Objects};
use roadtruth_store::{Model, ModelKind, Recording};

use crate::JobError;

/// A job's own folder for downloads, removed on drop.
#[derive(Debug)]
pub struct Scratch {
    dir: PathBuf,
}

impl Scratch {
    /// `root/job-<id>-<token>`, created empty.
    pub fn create(root: &Path, job: &roadtruth_store::ClaimedJob) -> Result<Self, JobError> {
        let dir = root.join(format!("job-{}-{}", job.id, job.lease_token.simple()));
        std::fs::create_dir_all(&dir).map_err(|e| {
            JobError::Transient(format!(
                "cannot create scratch folder {}: {e}",
                dir.display()
            ))
        })?;
        Ok(Self { dir })
    }

    #[must_use]
    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if let Err(e) = std::fs::remove_dir_all(&self.dir)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!("cannot remove scratch folder {}: {e}", self.dir.display());
        }
    }
}

fn key(s: &str) -> Result<ObjectKey, JobError> {
    ObjectKey::new(s).map_err(|e| JobError::Permanent(format!("stored object key {s:?}: {e}")))
}

/// The last segment of a key (the file or folder name to give a download).
fn file_name(key: &ObjectKey) -> String {
    key.segments().last().unwrap_or("recording").to_owned()
}

/// Where the recording can be opened.
pub fn recording(
    objects: &Objects,
    scratch: &Scratch,
    recording: &Recording,
) -> impl Future<Output = Result<PathBuf, JobError>> + Send + 'static {
    let key = key(&recording.object_key);
    let (objects, scratch, folder) = (
        objects.clone(),
        scratch.path().to_owned(),
        recording.is_folder,
    );
    async move { fetch(objects, scratch, key?, folder).await }
}

// Owned arguments: borrowed ones trip rustc's higher-ranked `Send` check on the spawned job.
async fn fetch(
    objects: Objects,
    scratch: PathBuf,
    key: ObjectKey,
    folder: bool,
) -> Result<PathBuf, JobError> {
    let key = &key;
    if let Some(path) = objects.local_path(key) {
        return if path.exists() {
            Ok(path)
        } else {
            Err(JobError::Transient(format!(
                "object {key} is not in the object store {}",
                objects.redacted_url()
            )))
        };
    }
    let dest = scratch.join(file_name(key));
    if folder {
        objects.download_prefix(key, &dest).await?;
    } else {
        objects.download(key, &dest).await?;
    }
    Ok(dest)
}

/// The segmentation source of a stored model, with its files on this machine.
pub fn model(
    objects: &Objects,
    scratch: &Scratch,
    model: &Model,
) -> impl Future<Output = Result<ModelSpec, JobError>> + Send + 'static {
    let (objects, scratch, model) = (objects.clone(), scratch.path().to_owned(), model.clone());
    async move { model_files(objects, scratch, model).await }
}

async fn model_files(
    objects: Objects,
    scratch: PathBuf,
    model: Model,
) -> Result<ModelSpec, JobError> {
    let kind = model
        .kind()
        .map_err(|e| JobError::Permanent(e.to_string()))?;
    let stored = model
        .object_key
        .as_deref()
        .ok_or_else(|| JobError::Permanent(format!("model {} has no stored files", model.name)))
        .and_then(key);
    match kind {
        ModelKind::LabelTopic => Ok(ModelSpec::LabelTopic(model.identity.clone())),
        ModelKind::LabelDir => {
            let dir = fetch(objects, scratch, stored?, true).await?;
            Ok(ModelSpec::LabelDir(dir))
        }
        ModelKind::Onnx => {
            let dir = fetch(objects, scratch, stored?, true).await?;
            let manifest = dir.join("manifest.toml");
            if !manifest.is_file() {
                return Err(JobError::Permanent(format!(
                    "model {}: its stored files hold no manifest.toml",
                    model.name
                )));
            }
            Ok(ModelSpec::Onnx(manifest))
        }
    }
}
