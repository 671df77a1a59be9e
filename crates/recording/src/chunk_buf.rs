//! Buffers of decompressed chunks, handed back for reuse once no message refers to them.
//!
//! A chunk decompresses to a few MB. A fresh buffer of that size is fresh pages each time: the
//! kernel faults every page in, zeroes it, and takes it back when the buffer is freed, which cost
//! about a tenth of an evaluation's time (page faults during zstd's writes, then `madvise` on
//! free). A buffer whose last [`SharedBuf`] is dropped goes back to a small pool instead, and the
//! next chunk is decompressed into pages that are already mapped.
//!
//! The pool is bounded: it keeps at most [`POOLED_BUFFERS`] buffers and [`POOLED_BYTES`] of
//! capacity, and never a buffer larger than [`MAX_POOLED_BUFFER`]; anything beyond is freed as
//! before. A taken buffer is always empty (`len() == 0`): no byte of an earlier chunk can be read
//! through it.

use std::ops::Deref;
use std::sync::Mutex;

use crate::limits::MAX_CHUNKS_IN_FLIGHT;

/// Buffers kept: those in flight while merging, and a few being parsed or decoded.
pub const POOLED_BUFFERS: usize = MAX_CHUNKS_IN_FLIGHT + 4;
/// Capacity kept in all.
pub const POOLED_BYTES: usize = 256 << 20;
/// Largest buffer kept.
pub const MAX_POOLED_BUFFER: usize = 64 << 20;

static POOL: Pool = Pool::new();

/// An empty buffer with room for at least `capacity` bytes: a pooled one when one is big
/// enough (the smallest such), otherwise a new allocation.
pub(crate) fn take(capacity: usize) -> Vec<u8> {
    POOL.take(capacity)
}

/// `n` rounded up: to a whole MiB above 1 MiB, to a power of two below.
fn rounded(n: usize) -> usize {
    if n > 1 << 20 {
        n.next_multiple_of(1 << 20)
    } else {
        n.next_power_of_two()
    }
}

/// Kept buffers, all empty.
#[derive(Debug)]
struct Pool(Mutex<Vec<Vec<u8>>>);

impl Pool {
    const fn new() -> Self {
        Self(Mutex::new(Vec::new()))
    }

    /// The smallest kept buffer that fits; else the largest kept one, grown; else a new one.
    /// New room is rounded up ([`rounded`]) so that chunks of nearly equal size (a recorder's
    /// chunks differ by a few percent) fit the buffers their predecessors left.
    fn take(&self, capacity: usize) -> Vec<u8> {
        let kept = self.0.lock().ok().and_then(|mut pool| {
            let fits = pool
                .iter()
                .enumerate()
                .filter(|(_, b)| b.capacity() >= capacity)
                .min_by_key(|(_, b)| b.capacity());
            let pick = match fits {
                Some((i, _)) => i,
                None => pool.iter().enumerate().max_by_key(|(_, b)| b.capacity())?.0,
            };
            Some(pool.swap_remove(pick))
        });
        match kept {
            Some(buf) if buf.capacity() >= capacity => buf,
            // Empty: growing it moves nothing.
            Some(mut buf) => {
                buf.reserve_exact(rounded(capacity));
                buf
            }
            None => Vec::with_capacity(rounded(capacity)),
        }
    }

    /// Keeps `buf`, or frees it when the pool is full or it is too large.
    fn give_back(&self, mut buf: Vec<u8>) {
        if buf.capacity() == 0 || buf.capacity() > MAX_POOLED_BUFFER {
            return;
        }
        buf.clear();
        let Ok(mut pool) = self.0.lock() else {
            return;
        };
        let held: usize = pool.iter().map(Vec::capacity).sum();
        if pool.len() < POOLED_BUFFERS && held + buf.capacity() <= POOLED_BYTES {
            pool.push(buf);
        }
    }
}

/// The bytes of one decompressed chunk, shared (behind an `Arc`) by the messages cut from it.
/// Dropping the last reference gives the buffer back to the pool.
pub struct SharedBuf {
    bytes: Vec<u8>,
    pool: &'static Pool,
}

impl std::fmt::Debug for SharedBuf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SharedBuf")
            .field("len", &self.bytes.len())
            .finish_non_exhaustive()
    }
}

impl From<Vec<u8>> for SharedBuf {
    fn from(bytes: Vec<u8>) -> Self {
        Self { bytes, pool: &POOL }
    }
}

impl Deref for SharedBuf {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.bytes
    }
}

impl Drop for SharedBuf {
    fn drop(&mut self) {
        self.pool.give_back(std::mem::take(&mut self.bytes));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Pool {
        fn kept(&self) -> std::sync::MutexGuard<'_, Vec<Vec<u8>>> {
            self.0.lock().expect("the pool's lock is not poisoned")
        }
    }

    #[test]
    fn a_given_back_buffer_is_taken_again_empty() {
        let pool = Pool::new();
        let mut v = pool.take(1 << 20);
        v.extend_from_slice(&[7u8; 1000]);
        let ptr = v.as_ptr();
        pool.give_back(v);
        let again = pool.take(1 << 20);
        assert!(again.is_empty(), "a reused buffer holds no earlier bytes");
        assert!(again.capacity() >= 1 << 20);
        assert_eq!(again.as_ptr(), ptr, "the same memory is taken again");
        pool.give_back(again);
        // The smallest that fits is taken.
        pool.give_back(Vec::with_capacity(4 << 20));
        assert!(pool.take(1 << 20).capacity() < 4 << 20);
        assert_eq!(pool.kept().len(), 1, "the 4 MiB buffer is still kept");
        // A request larger than any grows the largest: nothing smaller is left behind.
        let big = pool.take((8 << 20) + 1);
        assert_eq!(big.capacity(), 9 << 20, "rounded up to a whole MiB");
        assert!(pool.kept().is_empty());
    }

    #[test]
    fn the_pool_stays_bounded() {
        let pool = Pool::new();
        pool.give_back(Vec::with_capacity(MAX_POOLED_BUFFER + 1));
        assert!(pool.kept().is_empty(), "too large to keep");
        for _ in 0..POOLED_BUFFERS + 5 {
            pool.give_back(Vec::with_capacity(1 << 16));
        }
        assert_eq!(pool.kept().len(), POOLED_BUFFERS);
        let pool = Pool::new();
        for _ in 0..POOLED_BUFFERS {
            pool.give_back(Vec::with_capacity(MAX_POOLED_BUFFER));
        }
        let held: usize = pool.kept().iter().map(Vec::capacity).sum();
        assert!(held <= POOLED_BYTES, "{held} bytes kept");
    }

    #[test]
    fn dropping_the_last_shared_reference_gives_the_buffer_back() {
        let pool: &'static Pool = Box::leak(Box::new(Pool::new()));
        let mut bytes = pool.take(3 << 20);
        bytes.extend_from_slice(b"chunk");
        let ptr = bytes.as_ptr();
        let shared = std::sync::Arc::new(SharedBuf { bytes, pool });
        let other = std::sync::Arc::clone(&shared);
        assert_eq!(&other[..], b"chunk");
        drop(shared);
        assert!(pool.kept().is_empty(), "still referred to");
        drop(other);
        let kept = pool.kept();
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].as_ptr(), ptr);
        assert!(kept[0].is_empty());
    }
}
