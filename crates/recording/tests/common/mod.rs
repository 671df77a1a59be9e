//! Helpers shared by the integration tests of `roadtruth-recording`.
#![allow(dead_code)] // each test binary uses a subset

use std::path::PathBuf;

#[path = "../../../../tests/support/skip.rs"]
mod skip;
pub use skip::skip_or_fail;

/// `../shared/data` beside the repository (or `ROADTRUTH_SHARED_DATA`), if present.
pub fn shared_data() -> Option<PathBuf> {
    let dir = std::env::var_os("ROADTRUTH_SHARED_DATA").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    );
    dir.join("README.md").is_file().then_some(dir)
}

/// A file or folder under `../shared/data`, or `None` after printing why the test skips.
pub fn shared_path(rel: &str) -> Option<PathBuf> {
    let Some(dir) = shared_data() else {
        skip_or_fail("../shared/data is absent (set ROADTRUTH_SHARED_DATA to run this test)");
        return None;
    };
    let p = dir.join(rel);
    if p.exists() {
        Some(p)
    } else {
        skip_or_fail(format_args!("{} is absent", p.display()));
        None
    }
}
