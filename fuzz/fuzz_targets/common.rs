//! Shared by the container targets: put the input where a reader expects a file, open it as a
//! recording and read (and decode) every message. Errors are fine; panics, hangs, leaks and
//! oversized allocations (`-malloc_limit_mb`) are findings.
#![allow(dead_code, reason = "each target uses a subset")]

use std::path::PathBuf;

use roadtruth_recording::Recording;

/// A per-process scratch path in memory-backed storage.
pub fn scratch(name: &str) -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    base.join(format!("roadtruth-fuzz-{}-{name}", std::process::id()))
}

/// Opens `path` and drains every message through the typed decoder.
pub fn read_all(path: &std::path::Path) {
    let Ok(rec) = Recording::open(path) else { return };
    let all = vec![true; rec.channels().len()];
    for m in rec.messages(&all).take(100_000) {
        let _ = std::hint::black_box(m);
    }
    let _ = rec.warnings();
}

/// Writes `data` to a scratch file with extension `ext` and reads it as a recording.
pub fn read_file(data: &[u8], ext: &str) {
    let path = scratch(&format!("input.{ext}"));
    if std::fs::write(&path, data).is_ok() {
        read_all(&path);
    }
}
