//! The tiles of finished evaluations, kept in memory. A succeeded evaluation's frames no longer
//! change, so its tile is the same bytes until the evaluation runs again; the key is the tile's
//! ETag, which names the evaluation's status, frame count and run times besides the tile, so a
//! re-run never meets an old entry. Bounded by bytes; the oldest entries leave first. The
//! region statistics over finished evaluations are kept in a second one, keyed alike.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use bytes::Bytes;

/// The memory the cache may hold when the server is told nothing else.
pub const DEFAULT_TILE_CACHE_BYTES: usize = 64 * 1024 * 1024;

/// The memory for kept region statistics (an answer is 1–50 evaluations of ~2 KB).
pub const DEFAULT_STATS_CACHE_BYTES: usize = 8 * 1024 * 1024;

/// A byte-bounded FIFO of tiles, shared by every request (cheap to clone).
#[derive(Debug, Clone)]
pub struct TileCache {
    inner: Arc<Mutex<Inner>>,
    budget: usize,
}

#[derive(Debug, Default)]
struct Inner {
    tiles: HashMap<String, Bytes>,
    order: VecDeque<String>,
    bytes: usize,
}

impl Default for TileCache {
    fn default() -> Self {
        Self::new(DEFAULT_TILE_CACHE_BYTES)
    }
}

impl TileCache {
    /// A cache of at most `budget` bytes of tiles (0: keeps nothing).
    #[must_use]
    pub fn new(budget: usize) -> Self {
        Self {
            inner: Arc::new(Mutex::new(Inner::default())),
            budget,
        }
    }

    /// The tile stored under `key`.
    #[must_use]
    pub fn get(&self, key: &str) -> Option<Bytes> {
        let inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        inner.tiles.get(key).cloned()
    }

    /// Keeps `tile` under `key`, making room by dropping the oldest tiles. A tile larger than
    /// an eighth of the budget is not kept: it would push out many others.
    pub fn put(&self, key: String, tile: Bytes) {
        if tile.len() > self.budget / 8 {
            return;
        }
        let mut inner = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if inner.tiles.contains_key(&key) {
            return;
        }
        while inner.bytes + tile.len() > self.budget {
            let Some(oldest) = inner.order.pop_front() else {
                break;
            };
            if let Some(gone) = inner.tiles.remove(&oldest) {
                inner.bytes -= gone.len();
            }
        }
        inner.bytes += tile.len();
        inner.order.push_back(key.clone());
        inner.tiles.insert(key, tile);
    }

    /// Entries held now.
    #[must_use]
    pub fn len(&self) -> usize {
        self.inner
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .tiles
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
        let cache = TileCache::new(800);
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
        let cache = TileCache::new(800);
        cache.put("big".into(), tile(101, 1));
        assert_eq!(cache.get("big"), None);
        let none = TileCache::new(0);
        none.put("t".into(), tile(1, 1));
        assert_eq!(none.get("t"), None);
        assert_eq!(none.bytes(), 0);
    }
}
