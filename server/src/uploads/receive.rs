//! One tus PATCH body into parts: bytes are cut into parts of [`UPLOAD_PART_BYTES`], each
//! stored as an object of its own and recorded with the running SHA-256 after it, so the
//! stored offset moves part by part while the body streams. When the body breaks off, what
//! arrived is stored as a shorter part: the offset a reconnecting client reads (HEAD) is every
//! byte the server received.
//!
//! Two exceptions hold parts back until the body ends: with an `Upload-Checksum` (nothing of a
//! body whose checksum fails may count, so a body that breaks off counts for nothing either),
//! and the part that completes the upload (it counts once the recording is stored, so an
//! upload is never complete without its recording; see [`super::finish`]).

use axum::body::Body;
use bytes::{Bytes, BytesMut};
use futures::StreamExt as _;
use roadtruth_objects::ObjectKey;
use roadtruth_store::{Recording, Upload, UploadPart};
use sha2::digest::array::Array;
use sha2::digest::common::hazmat::SerializableState;
use sha2::{Digest as _, Sha256};
use uuid::Uuid;

use super::error::UploadError;
use super::{Held, MAGIC_BYTES, Sniffed, UPLOAD_PART_BYTES, not_a_recording, sniff};
use crate::AppState;
use crate::limits::UPLOAD_IDLE_TIMEOUT;
use crate::problem::ApiError;

/// The serialised state of `hasher`, as the store keeps it.
#[must_use]
pub fn hasher_state(hasher: &Sha256) -> Vec<u8> {
    hasher.serialize().to_vec()
}

/// The serialised state of a hasher that has seen nothing: a new upload's.
#[must_use]
pub fn empty_hasher_state() -> Vec<u8> {
    hasher_state(&Sha256::new())
}

/// The hasher a stored state describes.
pub fn restore_hasher(state: &[u8]) -> Result<Sha256, UploadError> {
    let corrupt = |why: String| ApiError::Internal(format!("stored sha256 state: {why}"));
    let array = Array::try_from(state).map_err(|_| {
        corrupt(format!(
            "{} bytes is not the size of a serialised state",
            state.len()
        ))
    })?;
    Ok(Sha256::deserialize(&array).map_err(|e| corrupt(e.to_string()))?)
}

/// Lower-case hex of a digest.
pub(crate) fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    bytes.iter().fold(String::with_capacity(64), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// A PATCH request for an upload it holds.
#[derive(Debug)]
pub(crate) struct Patch<'a> {
    pub state: &'a AppState,
    pub upload: Upload,
    /// The parts recorded before this request.
    pub parts: Vec<UploadPart>,
    /// The `Upload-Checksum` (SHA-256 of the body), if sent.
    pub checksum: Option<[u8; 32]>,
    pub held: &'a mut Held,
    /// The token of the request (the recording's owner, when this request completes it).
    pub owner: String,
}

/// What a PATCH achieved.
#[derive(Debug)]
pub(crate) enum Received {
    /// The upload is stored up to `offset`; more is to come.
    Partial { offset: u64 },
    /// The last byte arrived: the recording is stored (or was, with the same content).
    Finished { recording: Box<Recording> },
}

/// How a body ended.
#[derive(Debug)]
enum End {
    Complete,
    Broken(String),
    Idle,
    TakenOver,
}

/// Streams `body` into parts of the upload (see the module's text).
pub(crate) async fn receive(patch: Patch<'_>, body: Body) -> Result<Received, UploadError> {
    let Patch {
        state,
        upload,
        parts,
        checksum,
        held,
        owner,
    } = patch;
    let length = upload.length_bytes as u64;
    let start = upload.offset_bytes as u64;
    let room = length - start;
    let mut writer = PartWriter {
        state,
        id: upload.id,
        length,
        hasher: restore_hasher(&upload.sha256_state)?,
        request_hasher: checksum.map(|_| Sha256::new()),
        committed: start,
        next_index: parts.last().map_or(0, |p| p.part_index + 1),
        recorded: parts,
        pending: Vec::new(),
        hold_back: checksum.is_some(),
        owner,
    };
    // The magic is checked by the request that carries the file's first bytes.
    let mut head_checked = start > 0;
    let mut buffer = BytesMut::with_capacity(UPLOAD_PART_BYTES.min(room as usize));
    let mut received: u64 = 0;
    let mut stream = body.into_data_stream();
    let end = loop {
        let next = tokio::select! {
            biased;
            () = held.wanted_elsewhere() => break End::TakenOver,
            next = tokio::time::timeout(UPLOAD_IDLE_TIMEOUT, stream.next()) => next,
        };
        let chunk = match next {
            Err(_) => break End::Idle,
            Ok(None) => break End::Complete,
            Ok(Some(Err(e))) => break End::Broken(e.to_string()),
            Ok(Some(Ok(chunk))) => chunk,
        };
        received += chunk.len() as u64;
        if received > room {
            writer.discard().await;
            return Err(UploadError::TooLarge(format!(
                "the body carries more than the {room} bytes left of the upload's {length}"
            )));
        }
        let mut data = &chunk[..];
        while !data.is_empty() {
            let n = (UPLOAD_PART_BYTES - buffer.len()).min(data.len());
            buffer.extend_from_slice(&data[..n]);
            data = &data[n..];
            if !head_checked && buffer.len() >= MAGIC_BYTES {
                if let Err(e) = check_head(&buffer) {
                    writer.discard().await;
                    return Err(e);
                }
                head_checked = true;
            }
            if buffer.len() == UPLOAD_PART_BYTES {
                let part = buffer.split().freeze();
                buffer.reserve(UPLOAD_PART_BYTES.min((room - received) as usize));
                writer.store(part).await?;
            }
        }
    };
    if !head_checked && let Err(e) = check_head(&buffer) {
        writer.discard().await;
        return Err(e);
    }
    let id = upload.id;
    match end {
        End::Complete => {}
        // A body that counts only whole (checksummed) counts for nothing when it breaks off.
        _ if writer.hold_back => {
            writer.discard().await;
            return Err(interrupted(id, &end, writer.committed));
        }
        // Otherwise what arrived is kept (below), and the client resumes after it.
        _ => {}
    }
    if !buffer.is_empty() {
        writer.store(buffer.freeze()).await?;
    }
    if let (Some(expected), Some(request)) = (checksum, writer.request_hasher.take())
        && request.finalize().as_slice() != expected.as_slice()
    {
        writer.discard().await;
        return Err(UploadError::Checksum {
            expected: format!("sha256 {}", base64_of(&expected)),
        });
    }
    if writer.stored_to() == length {
        let recording = writer.finish(&upload).await?;
        return Ok(Received::Finished {
            recording: Box::new(recording),
        });
    }
    writer.record_pending().await?;
    match end {
        End::Complete => Ok(Received::Partial {
            offset: writer.committed,
        }),
        _ => Err(interrupted(id, &end, writer.committed)),
    }
}

/// The answer to a body that ended early (rarely seen: its client is usually gone).
fn interrupted(id: Uuid, end: &End, offset: u64) -> UploadError {
    let why = match end {
        End::Broken(e) => format!("the body broke off ({e})"),
        End::Idle => format!(
            "the body stalled for {} s",
            crate::limits::UPLOAD_IDLE_TIMEOUT.as_secs()
        ),
        End::TakenOver => "another request took the upload over".to_owned(),
        End::Complete => "the body ended".to_owned(),
    };
    tracing::info!(upload = %id, offset, "{why}; the upload is stored up to the offset");
    let message = format!("{why}; the upload is stored up to offset {offset}: resume there");
    match end {
        End::TakenOver => UploadError::Api(ApiError::Conflict(message)),
        _ => UploadError::Api(ApiError::BadRequest(message)),
    }
}

fn check_head(head: &[u8]) -> Result<(), UploadError> {
    let head = &head[..head.len().min(MAGIC_BYTES)];
    match sniff(head) {
        Sniffed::NotARecording => Err(UploadError::NotARecording(not_a_recording(head))),
        Sniffed::Recording(_) | Sniffed::Undecided => Ok(()),
    }
}

fn base64_of(bytes: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// A generated key for part `index` of upload `id`; the random tail makes every write's key
/// its own, so a losing writer never overwrites the winner's part.
pub(crate) fn part_key(id: Uuid, index: i32) -> Result<ObjectKey, UploadError> {
    ObjectKey::new(format!(
        "uploads/{id}/part-{index:06}-{}",
        Uuid::new_v4().simple()
    ))
    .map_err(|e| ApiError::Internal(e.to_string()).into())
}

/// Stores and records the parts of one request.
#[derive(Debug)]
struct PartWriter<'a> {
    state: &'a AppState,
    id: Uuid,
    length: u64,
    /// The SHA-256 of the upload's bytes up to the last part stored.
    hasher: Sha256,
    /// The SHA-256 of this request's body, when it carries a checksum.
    request_hasher: Option<Sha256>,
    /// The stored offset.
    committed: u64,
    next_index: i32,
    /// The parts recorded, in order (before this request and by it).
    recorded: Vec<UploadPart>,
    /// Parts stored as objects but not yet recorded.
    pending: Vec<UploadPart>,
    /// Record nothing before the body ends (a checksummed body).
    hold_back: bool,
    /// The token of the request.
    owner: String,
}

impl PartWriter<'_> {
    /// The offset after the pending parts.
    fn stored_to(&self) -> u64 {
        self.committed
            + self
                .pending
                .iter()
                .map(|p| p.size_bytes as u64)
                .sum::<u64>()
    }

    /// Stores `part` as the next part, and records it unless it is held back.
    async fn store(&mut self, part: Bytes) -> Result<(), UploadError> {
        let result = self.try_store(part).await;
        if result.is_err() {
            self.discard().await;
        }
        result
    }

    async fn try_store(&mut self, part: Bytes) -> Result<(), UploadError> {
        let start = self.stored_to();
        let size = part.len() as u64;
        // Hash off the async threads; the hashers change only once the part is stored.
        let (hasher, request_hasher) = {
            let (mut hasher, mut request) = (self.hasher.clone(), self.request_hasher.clone());
            let bytes = part.clone();
            tokio::task::spawn_blocking(move || {
                hasher.update(&bytes);
                if let Some(r) = request.as_mut() {
                    r.update(&bytes);
                }
                (hasher, request)
            })
            .await
            .map_err(|e| ApiError::Internal(format!("hashing a part: {e}")))?
        };
        let key = part_key(self.id, self.next_index)?;
        self.state.objects.put_bytes(&key, part).await?;
        let row = UploadPart {
            part_index: self.next_index,
            start_bytes: start as i64,
            size_bytes: size as i64,
            object_key: key.to_string(),
        };
        self.next_index += 1;
        self.hasher = hasher;
        self.request_hasher = request_hasher;
        self.pending.push(row);
        if self.hold_back || start + size == self.length {
            return Ok(());
        }
        self.record_pending().await
    }

    /// Records the pending parts: from now on the stored offset counts them.
    async fn record_pending(&mut self) -> Result<(), UploadError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let recorded = self
            .state
            .store
            .append_upload_parts(
                self.id,
                self.committed,
                &self.pending,
                &hasher_state(&self.hasher),
            )
            .await;
        match recorded {
            Ok(true) => {
                self.committed = self.stored_to();
                self.recorded.append(&mut self.pending);
                Ok(())
            }
            Ok(false) => {
                self.discard().await;
                Err(ApiError::Conflict(
                    "another request wrote to this upload meanwhile: send HEAD and resume at its offset"
                        .to_owned(),
                )
                .into())
            }
            Err(e) => {
                self.discard().await;
                Err(e.into())
            }
        }
    }

    /// Deletes the parts stored but not recorded (best effort: the error at hand is the one
    /// to report).
    async fn discard(&mut self) {
        let keys: Vec<String> = self.pending.drain(..).map(|p| p.object_key).collect();
        super::finish::delete_objects(&self.state.objects, &keys).await;
    }

    /// Every byte is stored: the recording, then the upload `finished`.
    async fn finish(&mut self, upload: &Upload) -> Result<Recording, UploadError> {
        let pending = std::mem::take(&mut self.pending);
        let sha256 = hex(&self.hasher.clone().finalize());
        super::finish::finish(
            self.state,
            upload,
            super::finish::Parts {
                recorded: &self.recorded,
                pending: &pending,
                from_offset: self.committed,
            },
            &sha256,
            &self.owner,
        )
        .await
    }
}
