//! Finished evaluations' frames, kept in memory for the region statistics
//! ([`roadtruth_store::kept_frames`]): a polygon moved over the map is answered from them in
//! the server, and PostgreSQL only checks the token, the polygon and the evaluations' run
//! state. An entry is an evaluation's frames read in one snapshot with its row; it is used only
//! for a request that found the evaluation `succeeded` in the same run state
//! ([`super::run_state`]: status, frame count, run times), so a re-run, which moves that state,
//! is never answered from the frames of the run before. Bounded by bytes; the least recently
//! used leave first. One evaluation is read at a time: requests that need frames not held wait
//! for the read in progress instead of starting their own.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use roadtruth_store::kept_frames::KeptFrames;
use uuid::Uuid;

/// The memory for kept frames when the server is told nothing else: about 2.5 M frames.
pub const DEFAULT_FRAME_CACHE_BYTES: usize = 128 * 1024 * 1024;

/// A byte-bounded LRU of evaluations' frames, shared by every request (cheap to clone).
#[derive(Debug, Clone)]
pub struct FrameCache {
    inner: Arc<Mutex<Inner>>,
    budget: usize,
    /// Held while an evaluation's frames are read from the store.
    reading: Arc<tokio::sync::Mutex<()>>,
}

#[derive(Debug, Default)]
struct Inner {
    /// Per evaluation: the run state its frames were read in, and the frames.
    kept: HashMap<Uuid, (String, Arc<KeptFrames>)>,
    /// Least recently used first.
    order: VecDeque<Uuid>,
    bytes: usize,
}

impl Default for FrameCache {
    fn default() -> Self {
        Self::new(DEFAULT_FRAME_CACHE_BYTES)
    }
}

impl FrameCache {
    /// A cache of at most `budget` bytes of frames (0: keeps nothing, every request goes to
    /// the statement).
    #[must_use]
    pub fn new(budget: usize) -> Self {
        Self {
            inner: Arc::new(Mutex::new(Inner::default())),
            budget,
            reading: Arc::new(tokio::sync::Mutex::new(())),
        }
    }

    /// Whether anything can be kept.
    #[must_use]
    pub fn enabled(&self) -> bool {
        self.budget > 0
    }

    /// The frames of `evaluation` read in run state `state`, if held.
    #[must_use]
    pub fn get(&self, evaluation: Uuid, state: &str) -> Option<Arc<KeptFrames>> {
        let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        let frames = match inner.kept.get(&evaluation) {
            Some((kept_state, frames)) if kept_state == state => Arc::clone(frames),
            _ => return None,
        };
        if let Some(at) = inner.order.iter().position(|e| *e == evaluation) {
            inner.order.remove(at);
        }
        inner.order.push_back(evaluation);
        Some(frames)
    }

    /// Keeps `frames` of `evaluation`, read in run state `state`, in place of any older ones,
    /// making room by dropping the least recently used. Frames larger than half the budget
    /// are not kept (they would push out everything else).
    pub fn put(&self, evaluation: Uuid, state: String, frames: Arc<KeptFrames>) {
        let size = frames.bytes();
        if size > self.budget / 2 {
            return;
        }
        let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((_, old)) = inner.kept.remove(&evaluation) {
            inner.bytes -= old.bytes();
            inner.order.retain(|e| *e != evaluation);
        }
        while inner.bytes + size > self.budget {
            let Some(oldest) = inner.order.pop_front() else {
                break;
            };
            if let Some((_, gone)) = inner.kept.remove(&oldest) {
                inner.bytes -= gone.bytes();
            }
        }
        inner.bytes += size;
        inner.order.push_back(evaluation);
        inner.kept.insert(evaluation, (state, frames));
    }

    /// Waits for any read of frames in progress; holding the guard, the caller is the only
    /// one reading.
    pub async fn reading(&self) -> tokio::sync::MutexGuard<'_, ()> {
        self.reading.lock().await
    }

    /// Forgets everything (after a deletion).
    pub fn clear(&self) {
        let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        *inner = Inner::default();
    }

    /// Evaluations held now.
    #[must_use]
    pub fn len(&self) -> usize {
        self.inner
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .kept
            .len()
    }

    /// Whether nothing is held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes held now.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.inner
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .bytes
    }
}
