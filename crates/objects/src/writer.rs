//! Streaming uploads: [`ObjectWriter`] and what it reports, [`Stored`].

use bytes::{Bytes, BytesMut};
use object_store::{ObjectStoreExt, WriteMultipart};
use sha2::{Digest, Sha256};

use crate::error::ObjectsError;
use crate::key::ObjectKey;
use crate::store::Objects;

/// The size of the parts of a multipart upload, and so the memory one upload buffers
/// (S3 requires at least 5 MiB for every part but the last).
pub const PART_SIZE_BYTES: usize = 8 * 1024 * 1024;

/// How many parts of one upload may be in flight while the next one fills; with the part being
/// filled this bounds an upload's memory to `(PARTS_IN_FLIGHT + 1) * PART_SIZE_BYTES`.
pub const PARTS_IN_FLIGHT: usize = 2;

/// What was stored: its size and content hash, to be checked against what the client sent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stored {
    /// Bytes stored.
    pub size: u64,
    /// SHA-256 of the bytes stored, lower-case hex. For a directory see [`Objects::put_dir`].
    pub sha256: String,
}

/// A streaming upload of one object of unknown length.
///
/// [`ObjectWriter::write`] buffers up to [`PART_SIZE_BYTES`] and uploads each full part; an
/// object that never fills one part is stored with a single request on
/// [`ObjectWriter::finish`]. Nothing is visible under the key before `finish` succeeds. After
/// an error the upload is already aborted and the writer refuses further writes. Dropping a
/// writer without `finish` or `abort` aborts the upload in the background (within a tokio
/// runtime).
#[derive(Debug)]
pub struct ObjectWriter {
    objects: Objects,
    key: ObjectKey,
    /// The part being filled.
    pub(crate) buffer: BytesMut,
    /// Started when the first part is full.
    upload: Option<WriteMultipart>,
    /// `None` after a failure (the hash of the stream is then unknown).
    hasher: Option<Sha256>,
    size: u64,
}

impl Objects {
    /// Starts a streaming upload to `key` (for uploads whose length is not known up front).
    /// Nothing is sent before the first part fills or [`ObjectWriter::finish`] is called.
    #[must_use]
    pub fn writer(&self, key: &ObjectKey) -> ObjectWriter {
        ObjectWriter::new(self.clone(), key.clone(), 0)
    }
}

impl ObjectWriter {
    pub(crate) fn new(objects: Objects, key: ObjectKey, size_hint: usize) -> Self {
        Self {
            objects,
            key,
            buffer: BytesMut::with_capacity(size_hint.min(PART_SIZE_BYTES)),
            upload: None,
            hasher: Some(Sha256::new()),
            size: 0,
        }
    }

    /// The key being written.
    #[must_use]
    pub fn key(&self) -> &ObjectKey {
        &self.key
    }

    /// Bytes accepted so far.
    #[must_use]
    pub fn written(&self) -> u64 {
        self.size + self.buffer.len() as u64
    }

    /// Appends `data`, uploading every part that fills.
    pub async fn write(&mut self, mut data: &[u8]) -> Result<(), ObjectsError> {
        self.check_usable()?;
        while !data.is_empty() {
            let room = PART_SIZE_BYTES - self.buffer.len();
            let n = room.min(data.len());
            self.buffer.extend_from_slice(&data[..n]);
            data = &data[n..];
            if self.buffer.len() == PART_SIZE_BYTES {
                self.send_part().await?;
            }
        }
        Ok(())
    }

    /// Room left in the part being filled; [`ObjectWriter::send_part`] once it is zero.
    pub(crate) fn room(&self) -> usize {
        PART_SIZE_BYTES - self.buffer.len()
    }

    /// Uploads the full buffer as the next part (aborting the upload on failure).
    pub(crate) async fn send_part(&mut self) -> Result<(), ObjectsError> {
        self.check_usable()?;
        let result = self.try_send_part().await;
        if result.is_err() {
            self.fail().await;
        }
        result
    }

    async fn try_send_part(&mut self) -> Result<(), ObjectsError> {
        let part = self.buffer.split().freeze();
        self.buffer.reserve(PART_SIZE_BYTES);
        self.hash(part.clone()).await?;
        if self.upload.is_none() {
            let upload = self
                .objects
                .store()
                .put_multipart(&self.key.to_path())
                .await
                .map_err(|e| self.objects.error("start an upload of", &self.key, e))?;
            self.upload = Some(WriteMultipart::new_with_chunk_size(upload, PART_SIZE_BYTES));
        }
        let upload = self.upload.as_mut().expect("the upload was started above");
        // Back pressure: at most PARTS_IN_FLIGHT parts uploading while the next one fills.
        if let Err(e) = upload.wait_for_capacity(PARTS_IN_FLIGHT).await {
            return Err(self.objects.error("upload a part of", &self.key, e));
        }
        upload.put(part);
        Ok(())
    }

    /// Uploads what is left and completes the object.
    pub async fn finish(mut self) -> Result<Stored, ObjectsError> {
        self.check_usable()?;
        let result = self.try_finish().await;
        if result.is_err() {
            self.fail().await;
        }
        result
    }

    async fn try_finish(&mut self) -> Result<Stored, ObjectsError> {
        let part = self.buffer.split().freeze();
        self.hash(part.clone()).await?;
        let path = self.key.to_path();
        match self.upload.take() {
            None => {
                self.objects
                    .store()
                    .put(&path, part.into())
                    .await
                    .map_err(|e| self.objects.error("put", &self.key, e))?;
            }
            Some(mut upload) => {
                if !part.is_empty() {
                    upload.put(part);
                }
                // On failure `finish` aborts the upload itself.
                upload
                    .finish()
                    .await
                    .map_err(|e| self.objects.error("complete the upload of", &self.key, e))?;
            }
        }
        let hasher = self.hasher.take().expect("check_usable saw the hasher");
        Ok(Stored {
            size: self.size,
            sha256: hex(&hasher.finalize()),
        })
    }

    /// Abandons the upload: the parts sent are discarded and nothing is stored under the key.
    pub async fn abort(mut self) -> Result<(), ObjectsError> {
        self.hasher = None;
        match self.upload.take() {
            Some(upload) => upload
                .abort()
                .await
                .map_err(|e| self.objects.error("abort the upload of", &self.key, e)),
            None => Ok(()),
        }
    }

    /// Adds `part` to the running hash, off the async threads (8 MiB of SHA-256 is milliseconds
    /// of CPU).
    async fn hash(&mut self, part: Bytes) -> Result<(), ObjectsError> {
        let mut hasher = self.hasher.take().expect("check_usable saw the hasher");
        self.size += part.len() as u64;
        let hasher = tokio::task::spawn_blocking(move || {
            hasher.update(&part);
            hasher
        })
        .await
        .map_err(|source| ObjectsError::Task {
            op: "hash",
            key: self.key.clone(),
            store: self.objects.redacted_url(),
            source,
        })?;
        self.hasher = Some(hasher);
        Ok(())
    }

    fn check_usable(&self) -> Result<(), ObjectsError> {
        if self.hasher.is_some() {
            Ok(())
        } else {
            Err(ObjectsError::WriterFailed {
                key: self.key.clone(),
                store: self.objects.redacted_url(),
            })
        }
    }

    /// After an error: abort the upload (best effort, the error at hand is the one to report)
    /// and refuse further use.
    async fn fail(&mut self) {
        self.hasher = None;
        self.buffer = BytesMut::new();
        if let Some(upload) = self.upload.take()
            && let Err(e) = upload.abort().await
        {
            tracing::warn!(key = %self.key, store = %self.objects.redacted_url(), error = %e,
                "cannot abort a failed upload; its parts stay until the store expires them");
        }
    }
}

impl Drop for ObjectWriter {
    fn drop(&mut self) {
        if let Some(upload) = self.upload.take()
            && let Ok(runtime) = tokio::runtime::Handle::try_current()
        {
            let key = self.key.clone();
            let store = self.objects.redacted_url();
            runtime.spawn(async move {
                if let Err(e) = upload.abort().await {
                    tracing::warn!(%key, %store, error = %e, "cannot abort a dropped upload");
                }
            });
        }
    }
}

/// Lower-case hex of `bytes`.
pub(crate) fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes
        .iter()
        .fold(String::with_capacity(bytes.len() * 2), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}
