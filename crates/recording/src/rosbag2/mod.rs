//! rosbag2 folders (`metadata.yaml` over sqlite3 or MCAP storage) and bare `.db3` files.

use std::path::Path;

use crate::error::{RecordingError, Result};
use crate::source::{Source, WarningSink};

/// Opens a rosbag2 folder.
pub fn open_folder(path: &Path, warnings: &WarningSink) -> Result<Box<dyn Source>> {
    let _ = warnings;
    Err(RecordingError::UnknownFormat {
        path: path.to_owned(),
        why: "rosbag2 reader not yet built".into(),
    })
}

/// Opens a bare `.db3` without `metadata.yaml`.
pub fn open_bare_db3(path: &Path, warnings: &WarningSink) -> Result<Box<dyn Source>> {
    open_folder(path, warnings)
}
