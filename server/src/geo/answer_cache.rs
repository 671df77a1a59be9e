//! Answers computed from finished evaluations, kept in memory: their tiles and region
//! statistics. A succeeded evaluation's frames no longer change, so such an answer is the same
//! bytes until the evaluation runs again; every key names the evaluations' run state
//! ([`super::run_state`]: status, frame count, run times) besides the question, so a re-run
//! never meets an old entry. Bounded by bytes; the oldest entries leave first.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use bytes::Bytes;

/// The memory the cache may hold when the server is told nothing else.
pub const DEFAULT_TILE_CACHE_BYTES: usize = 64 * 1024 * 1024;

/// The memory for kept region statistics (an answer is 1–50 evaluations of ~2 KB).
pub const DEFAULT_STATS_CACHE_BYTES: usize = 8 * 1024 * 1024;

/// A byte-bounded FIFO of answers, shared by every request (cheap to clone).
#[derive(Debug, Clone)]
pub struct AnswerCache {
    inner: Arc<Mutex<Inner>>,
    budget: usize,
}

#[derive(Debug, Default)]
struct Inner {
    answers: HashMap<String, Bytes>,
    order: VecDeque<String>,
    bytes: usize,
}

impl Default for AnswerCache {
    fn default() -> Self {
        Self::new(DEFAULT_TILE_CACHE_BYTES)
    }
}

impl AnswerCache {
    /// A cache of at most `budget` bytes of answers (0: keeps nothing).
    #[must_use]
    pub fn new(budget: usize) -> Self {
        Self {
            inner: Arc::new(Mutex::new(Inner::default())),
            budget,
        }
    }

    /// The answer stored under `key`.
    #[must_use]
    pub fn get(&self, key: &str) -> Option<Bytes> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner.answers.get(key).cloned()
    }

    /// Keeps `answer` under `key`, making room by dropping the oldest answers. One larger than
    /// an eighth of the budget is not kept: it would push out many others.
    pub fn put(&self, key: String, answer: Bytes) {
        if answer.len() > self.budget / 8 {
            return;
        }
        let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if inner.answers.contains_key(&key) {
            return;
        }
        while inner.bytes + answer.len() > self.budget {
            let Some(oldest) = inner.order.pop_front() else {
                break;
            };
            if let Some(gone) = inner.answers.remove(&oldest) {
                inner.bytes -= gone.len();
            }
        }
        inner.bytes += answer.len();
        inner.order.push_back(key.clone());
        inner.answers.insert(key, answer);
    }

    /// Forgets every answer (after a deletion: nothing kept may outlive what it was made of).
    pub fn clear(&self) {
        let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        *inner = Inner::default();
    }

    /// Entries held now.
    #[must_use]
    pub fn len(&self) -> usize {
        self.inner
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .answers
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

#[cfg(test)]
mod tests {
    use super::*;

    fn tile(n: usize, fill: u8) -> Bytes {
        Bytes::from(vec![fill; n])
    }

    #[test]
    fn a_kept_tile_comes_back_and_the_oldest_leave_first_within_the_budget() {
        let cache = AnswerCache::new(800);
        cache.put("a".into(), tile(100, 1));
        cache.put("b".into(), tile(100, 2));
        assert_eq!(cache.get("a"), Some(tile(100, 1)));
        assert_eq!(cache.bytes(), 200);
        for (i, key) in ["c", "d", "e", "f", "g", "h"].iter().enumerate() {
            cache.put((*key).into(), tile(100, i as u8));
        }
        assert_eq!(cache.bytes(), 800);
        // One more: "a", the oldest, leaves; "b" stays.
        cache.put("i".into(), tile(100, 9));
        assert_eq!(cache.get("a"), None);
        assert_eq!(cache.get("b"), Some(tile(100, 2)));
        assert_eq!(cache.bytes(), 800);
        // A second put under a kept key changes nothing.
        cache.put("b".into(), tile(50, 7));
        assert_eq!(cache.get("b"), Some(tile(100, 2)));
        assert_eq!(cache.bytes(), 800);
    }

    #[test]
    fn a_tile_over_an_eighth_of_the_budget_and_any_tile_of_an_empty_budget_are_not_kept() {
        let cache = AnswerCache::new(800);
        cache.put("big".into(), tile(101, 1));
        assert_eq!(cache.get("big"), None);
        let none = AnswerCache::new(0);
        none.put("t".into(), tile(1, 1));
        assert_eq!(none.get("t"), None);
        assert_eq!(none.bytes(), 0);
    }
}
