//! The one way a recording enters the service, whoever brings it: `roadtruth add` (a local
//! file or folder, `roadtruth-worker`'s `submit`) and the HTTP uploads (`roadtruth-server`).
//!
//! Both generate the object key with [`recording_key`] (a fresh id, then the file name reduced
//! to safe characters; never a client path), store the bytes their own way, then call
//! [`register`]: the recording row and its `index` job, or, when the same content (sha256) is
//! stored already, the existing recording, with the bytes just written removed again.
//!
//! Not here: how the bytes get into the object store (`roadtruth-objects`) or what the index
//! job does (`roadtruth-worker`).

use roadtruth_objects::{ObjectKey, Objects, ObjectsError, Stored};
use roadtruth_store::{NewRecording, Recording, Store, StoreError};
use uuid::Uuid;

/// Why a recording could not be registered.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Objects(#[from] ObjectsError),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// A file or folder name reduced to `[A-Za-z0-9._-]` (others become `_`, a leading `.` too),
/// never empty: what the last segment of a recording's key is made of.
#[must_use]
pub fn safe_name(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    while s.starts_with('.') {
        s.replace_range(0..1, "_");
    }
    if s.is_empty() { "recording".into() } else { s }
}

/// A fresh key for a recording called `file_name`: `recordings/<uuid v7>/<safe name>`.
pub fn recording_key(file_name: &str) -> Result<ObjectKey, ObjectsError> {
    // The safe name has only key characters and no `.` start, so it is one valid segment;
    // a very long name is cut to stay within the key length S3 allows.
    let mut name = safe_name(file_name);
    name.truncate(200);
    ObjectKey::new(format!("recordings/{}/{name}", Uuid::now_v7()))
}

/// What is known of a recording whose bytes are stored under its key.
#[derive(Debug, Clone)]
pub struct StoredRecording<'a> {
    /// Where the bytes are (from [`recording_key`]).
    pub key: &'a ObjectKey,
    /// Their size and hash, as the object store computed them while writing.
    pub stored: &'a Stored,
    /// Its name in the service (a display name).
    pub name: String,
    /// A folder (rosbag2, KITTI) rather than one file.
    pub is_folder: bool,
    pub tags: Vec<String>,
    pub owner: Option<String>,
}

/// Stores the recording's row and queues its `index` job; when its content is stored already,
/// returns the existing recording (and `false`) and deletes the bytes under `key`.
pub async fn register(
    store: &Store,
    objects: &Objects,
    recording: StoredRecording<'_>,
) -> Result<(Recording, bool), IngestError> {
    let StoredRecording {
        key,
        stored,
        name,
        is_folder,
        tags,
        owner,
    } = recording;
    let (recording, created) = store
        .add_recording(&NewRecording {
            name,
            size_bytes: stored.size,
            sha256: stored.sha256.clone(),
            object_key: key.to_string(),
            is_folder,
            tags,
            owner,
        })
        .await?;
    if !created && recording.object_key != key.as_str() {
        objects.delete_prefix(key).await?;
    }
    Ok((recording, created))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_one_safe_key_segment() {
        assert_eq!(safe_name("drive 1.mcap"), "drive_1.mcap");
        assert_eq!(safe_name("../../etc/passwd"), "_._.._etc_passwd");
        assert_eq!(safe_name(".hidden"), "_hidden");
        assert_eq!(safe_name(""), "recording");
        assert_eq!(safe_name("é.bag"), "_.bag");
        let key = recording_key(&"x".repeat(2000)).expect("a valid key");
        assert!(key.as_str().len() < 300, "{key}");
        assert!(recording_key("../a/..").is_ok());
    }
}
