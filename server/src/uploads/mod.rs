//! Uploads of recordings: resumable (tus 1.0 at `/api/v1/uploads`, [`tus`]) and in one request
//! (`POST /api/v1/recordings`, [`plain`]).
//!
//! Bytes are streamed, never held whole: a tus PATCH body is cut into parts of
//! [`UPLOAD_PART_BYTES`] stored as objects of their own ([`receive`]), which [`finish`] composes
//! into the recording's object once every byte is there; a plain POST streams straight into the
//! recording's object. Either way the recording is registered through `roadtruth-ingest`, as
//! `roadtruth add` does: stored once per sha256, its `index` job queued.
//!
//! [`Uploads`] holds what the upload routes share: the size cap, the concurrency limit and the
//! per-upload locks.

pub mod error;
pub mod finish;
pub mod plain;
pub mod receive;
pub mod tus;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

// The magic bytes of the formats the recording readers open by content: a file that starts
// with none of them is refused before it is stored.
use roadtruth_recording::magic::{MAGICS, show_bytes};
use tokio::sync::{OwnedMutexGuard, OwnedSemaphorePermit, Semaphore, watch};
use uuid::Uuid;

pub use crate::limits::UPLOAD_PART_BYTES;
use crate::limits::{DEFAULT_MAX_UPLOAD_BYTES, DEFAULT_UPLOAD_CONCURRENCY};
use error::UploadError;

/// The caps and locks of the upload routes. Cloning is cheap.
#[derive(Debug, Clone)]
pub struct Uploads {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    max_bytes: u64,
    concurrency: usize,
    permits: Arc<Semaphore>,
    locks: Mutex<HashMap<Uuid, Arc<Slot>>>,
}

/// The lock of one upload, and the signal asking its holder to let go.
#[derive(Debug)]
struct Slot {
    lock: Arc<tokio::sync::Mutex<()>>,
    /// Bumped by every request that wants the upload: the newest wins, as in tusd.
    wanted: watch::Sender<u64>,
}

impl Default for Uploads {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_UPLOAD_BYTES, DEFAULT_UPLOAD_CONCURRENCY)
    }
}

impl Uploads {
    /// Uploads of at most `max_bytes`, at most `concurrency` streaming at once (at least one).
    #[must_use]
    pub fn new(max_bytes: u64, concurrency: usize) -> Self {
        let concurrency = concurrency.max(1);
        Self {
            inner: Arc::new(Inner {
                max_bytes,
                concurrency,
                permits: Arc::new(Semaphore::new(concurrency)),
                locks: Mutex::new(HashMap::new()),
            }),
        }
    }

    /// The largest upload accepted, in bytes.
    #[must_use]
    pub fn max_bytes(&self) -> u64 {
        self.inner.max_bytes
    }

    /// How many requests hold an upload slot now.
    #[must_use]
    pub fn streaming(&self) -> usize {
        self.inner.concurrency - self.inner.permits.available_permits()
    }

    /// A slot for one streaming request, or 503 when all are taken.
    fn permit(&self) -> Result<OwnedSemaphorePermit, UploadError> {
        self.inner
            .permits
            .clone()
            .try_acquire_owned()
            .map_err(|_| UploadError::Busy {
                limit: self.inner.concurrency,
            })
    }

    /// The upload `id` for this request alone. A request holding it is asked to stop first (it
    /// keeps what it received and lets go), so a client that reconnects after its connection
    /// dropped finds the bytes of the broken request counted, whether or not the server had
    /// noticed the drop yet. Only within this process; across processes the store's
    /// conditional offset update keeps two writers from both appending.
    async fn lock(&self, id: Uuid) -> Held {
        let (slot, wanted) = {
            let mut locks = self
                .inner
                .locks
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let slot = locks
                .entry(id)
                .or_insert_with(|| {
                    Arc::new(Slot {
                        lock: Arc::new(tokio::sync::Mutex::new(())),
                        wanted: watch::channel(0).0,
                    })
                })
                .clone();
            // Under the map's lock: nobody can ask between our own ask and our subscribing.
            slot.wanted.send_modify(|n| *n += 1);
            let wanted = slot.wanted.subscribe();
            (slot, wanted)
        };
        let guard = slot.lock.clone().lock_owned().await;
        Held {
            uploads: self.clone(),
            id,
            slot: Some(slot),
            guard: Some(guard),
            wanted,
        }
    }
}

/// An upload locked by one request; dropping it lets the next one in.
#[derive(Debug)]
pub(crate) struct Held {
    uploads: Uploads,
    id: Uuid,
    slot: Option<Arc<Slot>>,
    guard: Option<OwnedMutexGuard<()>>,
    wanted: watch::Receiver<u64>,
}

impl Held {
    /// Resolves when another request wants the upload.
    pub(crate) async fn wanted_elsewhere(&mut self) {
        if self.wanted.changed().await.is_err() {
            // The slot is never dropped while held; wait for ever rather than spin.
            std::future::pending::<()>().await;
        }
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        drop(self.guard.take());
        if let Some(slot) = self.slot.take() {
            let mut locks = self
                .uploads
                .inner
                .locks
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            // Only the map's reference and ours: nobody is waiting, forget the upload.
            if Arc::strong_count(&slot) == 2 {
                locks.remove(&self.id);
            }
        }
    }
}

/// A client's file name made a display name: the last path segment (after `/` or `\`),
/// without control characters, trimmed, at most 255 characters; `fallback` when nothing is
/// left. It is stored and shown, never used as a path or key (keys come from
/// `roadtruth_ingest::recording_key`).
#[must_use]
pub fn display_name(raw: &str, fallback: &str) -> String {
    let last = raw.rsplit(['/', '\\']).next().unwrap_or("");
    let cleaned: String = last.chars().filter(|c| !c.is_control()).take(255).collect();
    let trimmed = cleaned.trim();
    if trimmed.is_empty() || trimmed.chars().all(|c| c == '.') {
        fallback.to_owned()
    } else {
        trimmed.to_owned()
    }
}

/// The longest magic: how many first bytes [`sniff`] needs to decide.
pub const MAGIC_BYTES: usize = 16;

/// What the first bytes of a file say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sniffed {
    /// A format the readers open.
    Recording(&'static str),
    /// Too few bytes to tell, but they start some magic.
    Undecided,
    /// No reader opens this.
    NotARecording,
}

/// Whether `head` (a file's first bytes) starts a recording.
#[must_use]
pub fn sniff(head: &[u8]) -> Sniffed {
    let mut undecided = false;
    for (name, magic) in MAGICS {
        if head.starts_with(magic) {
            return Sniffed::Recording(name);
        }
        undecided |= magic.starts_with(head);
    }
    if undecided {
        Sniffed::Undecided
    } else {
        Sniffed::NotARecording
    }
}

/// The refusal of a file whose first bytes are `head`.
fn not_a_recording(head: &[u8]) -> String {
    format!(
        "the file is not a recording: its first bytes {} start no ROS1 bag \
         (`#ROSBAG V2.0`), MCAP or SQLite (.db3) file (a zipped rosbag2 folder is not read; \
         upload its .db3 or .mcap)",
        show_bytes(head)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_keep_only_the_last_segment_and_never_a_path() {
        assert_eq!(display_name("drive.mcap", "x"), "drive.mcap");
        assert_eq!(display_name("../../etc/passwd", "x"), "passwd");
        assert_eq!(display_name("C:\\runs\\a b.bag", "x"), "a b.bag");
        assert_eq!(display_name("..", "x"), "x");
        assert_eq!(display_name("dir/", "x"), "x");
        assert_eq!(display_name(" \u{7}bell.db3\n", "x"), "bell.db3");
        assert_eq!(display_name(&"é".repeat(300), "x").chars().count(), 255);
    }

    #[test]
    fn sniffing_tells_recordings_from_other_files_by_their_first_bytes() {
        assert_eq!(sniff(b"\x89MCAP0\r\n\x01"), Sniffed::Recording("MCAP"));
        assert_eq!(sniff(b"#ROSBAG V2.0\nxyz"), Sniffed::Recording("ROS1 bag"));
        assert_eq!(
            sniff(b"SQLite format 3\0..."),
            Sniffed::Recording("SQLite (rosbag2 .db3)")
        );
        assert_eq!(sniff(b"\x89MC"), Sniffed::Undecided);
        assert_eq!(sniff(b""), Sniffed::Undecided);
        assert_eq!(sniff(b"PK\x03\x04"), Sniffed::NotARecording);
        assert_eq!(sniff(b"#ROSBAG V1.2\n"), Sniffed::NotARecording);
    }

    #[tokio::test]
    async fn a_second_request_for_an_upload_asks_the_first_to_let_go() {
        let uploads = Uploads::default();
        let id = Uuid::new_v4();
        let mut first = uploads.lock(id).await;
        let second = {
            let uploads = uploads.clone();
            tokio::spawn(async move { uploads.lock(id).await })
        };
        // The first holder is told, then lets go; the second gets the upload.
        first.wanted_elsewhere().await;
        drop(first);
        let second = second.await.expect("second lock");
        assert_eq!(second.id, id);
        drop(second);
        assert!(uploads.inner.locks.lock().expect("map").is_empty());
    }
}
