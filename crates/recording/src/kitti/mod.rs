//! KITTI raw drive folders and KITTI odometry sequences as recordings with synthesized topics.

use std::path::Path;

use crate::error::Result;
use crate::source::{Source, WarningSink};

/// Opens `path` if it has a KITTI layout; `Ok(None)` when it does not look like KITTI at all.
pub fn open_folder(path: &Path, warnings: &WarningSink) -> Result<Option<Box<dyn Source>>> {
    let _ = (path, warnings);
    Ok(None)
}
