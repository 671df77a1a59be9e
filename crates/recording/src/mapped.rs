//! A recording file mapped into memory, read-only, with pages handed back once read.
//!
//! Mapping lets uncompressed payloads reach decoders without a copy. But every page a reader
//! touches stays in the process's resident set until it is unmapped, so reading a 10 GB file
//! front to back would show 10 GB resident. Readers therefore [`release`](MappedFile::release)
//! each chunk once its messages have been handed out: the kernel drops those pages from this
//! process (they stay in the page cache), and touching them again simply faults them back in.

use std::ops::{Deref, Range};
use std::path::Path;

use memmap2::Mmap;

use crate::error::{RecordingError, Result};

/// A read-only memory map of one file.
#[derive(Debug)]
pub(crate) struct MappedFile {
    map: Mmap,
}

impl MappedFile {
    /// Maps `path` read-only.
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| RecordingError::io(path, e))?;
        // SAFETY: the map is read-only. Its bytes change only if another process rewrites or
        // truncates the file while it is open (truncation can raise SIGBUS); like rosbag and
        // mcap readers we accept that a recording is not modified while it is read.
        #[allow(unsafe_code)]
        let map = unsafe { Mmap::map(&file) }.map_err(|e| RecordingError::io(path, e))?;
        Ok(Self { map })
    }

    /// Drops the pages of `range` from the resident set. Contents stay valid: a later read of
    /// them re-faults the same file bytes.
    ///
    /// The range is widened backwards by [`MAX_FOLIO_BYTES`]: a fault maps the whole page-cache
    /// folio it lands in (up to 2 MiB on current kernels), so reading the start of this range
    /// may have re-mapped the tail of the range released before it.
    pub(crate) fn release(&self, range: Range<usize>) {
        self.release_pages(range.start.saturating_sub(MAX_FOLIO_BYTES)..range.end);
    }

    /// Drops the folio-sized neighbourhood of one touched offset (a record header checked
    /// while indexing).
    pub(crate) fn release_around(&self, offset: usize) {
        self.release_pages(
            offset.saturating_sub(MAX_FOLIO_BYTES)..offset.saturating_add(MAX_FOLIO_BYTES),
        );
    }

    fn release_pages(&self, range: Range<usize>) {
        let page = page_size();
        let start = range.start / page * page;
        let end = range.end.min(self.map.len()) / page * page;
        if end <= start {
            return;
        }
        // SAFETY: MADV_DONTNEED on a read-only shared file mapping only discards this process's
        // page-table entries; the next access reads the unchanged file contents again, so every
        // outstanding `&[u8]` into the map keeps seeing the same bytes. The range lies inside
        // the map.
        #[allow(unsafe_code)]
        let result = unsafe {
            self.map
                .unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, end - start)
        };
        if let Err(e) = result {
            tracing::debug!("madvise(DONTNEED) failed, pages stay resident: {e}");
        }
    }
}

impl Deref for MappedFile {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.map
    }
}

/// The largest page-cache folio a fault can map at once (a PMD on x86-64 and arm64 with 4 KiB
/// pages).
const MAX_FOLIO_BYTES: usize = 2 << 20;

fn page_size() -> usize {
    // Every platform roadtruth targets uses 4 KiB pages or a multiple; aligning inward to 64 KiB
    // would also be correct, only less thorough.
    4096
}
