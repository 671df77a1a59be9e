//! The end of a tus upload: its parts streamed in order into one object (a multipart put), the
//! object's SHA-256 checked against the hash of the bytes as they arrived, the recording
//! registered as `roadtruth add` registers one (`roadtruth_ingest::register`: stored once per
//! sha256, its `index` job queued), then the upload `finished` and its parts deleted. Bytes
//! whose SHA-256 a stored recording already has are not composed again: the upload finishes
//! as that recording.
//!
//! The last part is recorded only together with the recording: if anything fails on the way
//! (the server dies, the store is down), the upload stays one part short of complete and the
//! client's retry of its last request finishes it.

use futures::StreamExt as _;
use roadtruth_ingest::StoredRecording;
use roadtruth_objects::{ObjectKey, ObjectWriter, Objects};
use roadtruth_store::{Recording, Upload, UploadPart};

use super::error::UploadError;
use super::{MAGIC_BYTES, Sniffed, not_a_recording, sniff};
use crate::AppState;
use crate::problem::ApiError;

/// Parts read ahead while the previous one is written.
const PARTS_READ_AHEAD: usize = 2;

/// The parts of an upload at its end.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Parts<'a> {
    /// Recorded, in order, up to `from_offset`.
    pub recorded: &'a [UploadPart],
    /// Stored but not recorded: the rest, up to the upload's length.
    pub pending: &'a [UploadPart],
    pub from_offset: u64,
}

/// Composes, checks and registers the upload whose bytes hash to `sha256` (see the module's
/// text). A file that turns out not to be a recording is deleted with its upload (422).
pub(crate) async fn finish(
    state: &AppState,
    upload: &Upload,
    parts: Parts<'_>,
    sha256: &str,
    owner: &str,
) -> Result<Recording, UploadError> {
    let pending_keys: Vec<String> = parts.pending.iter().map(|p| p.object_key.clone()).collect();
    match compose_and_register(state, upload, parts, sha256, owner).await {
        Ok(recording) => {
            let finished = state
                .store
                .finish_upload(
                    upload.id,
                    parts.from_offset,
                    parts.pending,
                    sha256,
                    recording.id,
                )
                .await;
            delete_objects(&state.objects, &pending_keys).await;
            match finished? {
                Some(recorded_keys) => {
                    delete_objects(&state.objects, &recorded_keys).await;
                    Ok(recording)
                }
                None => Err(ApiError::Conflict(
                    "another request finished this upload meanwhile".to_owned(),
                )
                .into()),
            }
        }
        Err(e @ UploadError::Unprocessable(_)) => {
            delete_objects(&state.objects, &pending_keys).await;
            if let Some(keys) = state.store.delete_upload(upload.id).await? {
                delete_objects(&state.objects, &keys).await;
            }
            Err(e)
        }
        Err(e) => {
            delete_objects(&state.objects, &pending_keys).await;
            Err(e)
        }
    }
}

async fn compose_and_register(
    state: &AppState,
    upload: &Upload,
    parts: Parts<'_>,
    sha256: &str,
    owner: &str,
) -> Result<Recording, UploadError> {
    // The same bytes are stored already (a second upload of one file): the recording is that
    // one, and composing a copy only to delete it would need the whole file's size in free
    // space once more.
    if let Some(existing) = state.store.recording_by_sha256(sha256).await?
        && existing.size_bytes == upload.length_bytes
    {
        tracing::info!(upload = %upload.id, recording = %existing.id, "upload of a stored recording's bytes");
        return Ok(existing);
    }
    let key = roadtruth_ingest::recording_key(&upload.filename)?;
    let mut writer = state.objects.writer(&key);
    if let Err(e) = compose(&state.objects, &parts, &mut writer).await {
        if let Err(abort) = writer.abort().await {
            tracing::warn!(%key, error = %abort, "cannot abort a failed composition");
        }
        return Err(e);
    }
    let stored = writer.finish().await?;
    let length = upload.length_bytes as u64;
    if stored.size != length || stored.sha256 != sha256 {
        delete_objects(&state.objects, &[key.to_string()]).await;
        return Err(ApiError::Internal(format!(
            "upload {}: the composed object holds {} bytes with sha256 {}, but {length} bytes \
             with sha256 {sha256} arrived (a part changed in the object store?)",
            upload.id, stored.size, stored.sha256
        ))
        .into());
    }
    let (recording, _created) = roadtruth_ingest::register(
        &state.store,
        &state.objects,
        StoredRecording {
            key: &key,
            stored: &stored,
            name: upload.filename.clone(),
            is_folder: false,
            tags: Vec::new(),
            owner: Some(owner.to_owned()),
        },
    )
    .await?;
    Ok(recording)
}

/// Streams every part, in order, into `writer`, checking each one's size and the file's first
/// bytes.
async fn compose(
    objects: &Objects,
    parts: &Parts<'_>,
    writer: &mut ObjectWriter,
) -> Result<(), UploadError> {
    // Owned keys and sizes: futures that borrowed the parts would not be `Send` for every
    // lifetime, which axum's handlers must be.
    let all: Vec<(String, i64)> = parts
        .recorded
        .iter()
        .chain(parts.pending)
        .map(|part| (part.object_key.clone(), part.size_bytes))
        .collect();
    let mut reads = futures::stream::iter(all.into_iter().map(|(object_key, size_bytes)| {
        let objects = objects.clone();
        async move {
            let key = ObjectKey::new(object_key.as_str())?;
            let bytes = objects.get_bytes(&key).await?;
            Ok::<_, UploadError>((object_key, size_bytes, bytes))
        }
    }))
    .buffered(PARTS_READ_AHEAD);
    let mut head: Vec<u8> = Vec::with_capacity(MAGIC_BYTES);
    while let Some(read) = reads.next().await {
        let (object_key, size_bytes, bytes) = read?;
        if bytes.len() as u64 != size_bytes as u64 {
            return Err(ApiError::Internal(format!(
                "part {object_key} of an upload holds {} bytes, not the {size_bytes} recorded",
                bytes.len(),
            ))
            .into());
        }
        if head.len() < MAGIC_BYTES {
            let n = (MAGIC_BYTES - head.len()).min(bytes.len());
            head.extend_from_slice(&bytes[..n]);
            if head.len() == MAGIC_BYTES {
                check_whole_head(&head)?;
            }
        }
        writer.write(&bytes).await?;
    }
    if head.len() < MAGIC_BYTES {
        check_whole_head(&head)?;
    }
    Ok(())
}

/// The first bytes of the whole file: they must start a recording, not merely be undecided.
fn check_whole_head(head: &[u8]) -> Result<(), UploadError> {
    match sniff(head) {
        Sniffed::Recording(_) => Ok(()),
        Sniffed::Undecided | Sniffed::NotARecording => {
            Err(UploadError::Unprocessable(not_a_recording(head)))
        }
    }
}

/// Deletes objects by key, best effort: a failure is logged (the object stays until a sweep),
/// never the request's error.
pub(crate) async fn delete_objects(objects: &Objects, keys: &[String]) {
    for key in keys {
        let deleted = match ObjectKey::new(key.as_str()) {
            Ok(k) => objects.delete(&k).await,
            Err(e) => Err(e),
        };
        if let Err(e) = deleted {
            tracing::warn!(%key, error = %e, "cannot delete an upload's part; it stays in the object store");
        }
    }
}
