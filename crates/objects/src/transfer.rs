//! Files and folders in and out of the store: uploads streamed in parts, downloads written
//! beside their destination and renamed into place, so no half-written file is ever left.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use futures::{StreamExt, TryStreamExt};
use object_store::ObjectStoreExt;
use sha2::{Digest, Sha256};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::error::ObjectsError;
use crate::key::ObjectKey;
use crate::store::Objects;
use crate::writer::{ObjectWriter, Stored, hex};

/// How many files of a folder move at once.
pub const FILES_IN_FLIGHT: usize = 4;

/// The suffix of a download in progress (`drive.mcap.partial`, `drive.partial/`).
pub const PARTIAL_SUFFIX: &str = ".partial";

impl Objects {
    /// Uploads the file at `path` to `key`, streamed in parts of
    /// [`PART_SIZE_BYTES`](crate::PART_SIZE_BYTES) (the file is never read whole into memory),
    /// and reports its size and SHA-256. Nothing is stored under `key` unless the whole file was.
    pub async fn put_file(&self, key: &ObjectKey, path: &Path) -> Result<Stored, ObjectsError> {
        let mut file = tokio::fs::File::open(path)
            .await
            .map_err(|e| self.local_error("open", path, key, e))?;
        let len = file
            .metadata()
            .await
            .map_err(|e| self.local_error("read the size of", path, key, e))?
            .len();
        let mut writer = ObjectWriter::new(
            self.clone(),
            key.clone(),
            usize::try_from(len).unwrap_or(usize::MAX),
        );
        loop {
            let room = writer.room();
            writer.buffer.reserve(room);
            match (&mut file)
                .take(room as u64)
                .read_buf(&mut writer.buffer)
                .await
            {
                Ok(0) => break,
                Ok(_) => {
                    if writer.room() == 0 {
                        writer.send_part().await?;
                    }
                }
                Err(e) => {
                    // The read error is the one to report; the abort is best effort.
                    let _ = writer.abort().await;
                    return Err(self.local_error("read", path, key, e));
                }
            }
        }
        writer.finish().await
    }

    /// Uploads every regular file below `dir` to `prefix/<relative path>` (a rosbag2 or KITTI
    /// folder), [`FILES_IN_FLIGHT`] files at a time.
    ///
    /// Relative paths must be valid key segments ([`ObjectKey`]); symbolic links and other
    /// special files are refused rather than followed or skipped. `prefix` should be a fresh
    /// key: on any failure every object below it is deleted again.
    ///
    /// `Stored.size` is the total of the file sizes. `Stored.sha256` is the SHA-256 of the
    /// `sha256sum`-style listing of the folder: one line `<file sha256 hex>  <relative path>\n`
    /// per file (two spaces, `/` separators), sorted by relative path bytewise, so
    /// `cd dir && find . -type f | cut -c3- | LC_ALL=C sort | xargs sha256sum | sha256sum`
    /// prints the same hash.
    pub async fn put_dir(&self, prefix: &ObjectKey, dir: &Path) -> Result<Stored, ObjectsError> {
        let files = self.files_below(prefix, dir).await?;
        let uploaded: Result<Vec<(String, Stored)>, ObjectsError> =
            futures::stream::iter(files.into_iter().map(|(relative, key, path)| async move {
                let stored = self.put_file(&key, &path).await?;
                Ok((relative, stored))
            }))
            .buffered(FILES_IN_FLIGHT)
            .try_collect()
            .await;
        let uploaded = match uploaded {
            Ok(uploaded) => uploaded,
            Err(e) => {
                if let Err(cleanup) = self.delete_prefix(prefix).await {
                    tracing::warn!(%prefix, error = %cleanup,
                        "cannot delete the objects of a failed folder upload");
                }
                return Err(e);
            }
        };
        let mut listing = Sha256::new();
        let mut size = 0;
        for (relative, stored) in &uploaded {
            listing.update(format!("{}  {relative}\n", stored.sha256).as_bytes());
            size += stored.size;
        }
        Ok(Stored {
            size,
            sha256: hex(&listing.finalize()),
        })
    }

    /// The regular files below `dir` as (relative path, key, path), sorted by relative path.
    async fn files_below(
        &self,
        prefix: &ObjectKey,
        dir: &Path,
    ) -> Result<Vec<(String, ObjectKey, PathBuf)>, ObjectsError> {
        let objects = self.clone();
        let prefix = prefix.clone();
        let dir = dir.to_path_buf();
        let key = prefix.clone();
        tokio::task::spawn_blocking(move || objects.walk(&prefix, &dir))
            .await
            .map_err(|source| ObjectsError::Task {
                op: "list the files to upload to",
                key,
                store: self.redacted_url(),
                source,
            })?
    }

    fn walk(
        &self,
        prefix: &ObjectKey,
        dir: &Path,
    ) -> Result<Vec<(String, ObjectKey, PathBuf)>, ObjectsError> {
        let mut files = Vec::new();
        let mut pending = vec![dir.to_path_buf()];
        while let Some(current) = pending.pop() {
            let entries = std::fs::read_dir(&current)
                .map_err(|e| self.local_error("read the directory", &current, prefix, e))?;
            for entry in entries {
                let entry = entry
                    .map_err(|e| self.local_error("read the directory", &current, prefix, e))?;
                let path = entry.path();
                let kind = entry
                    .file_type()
                    .map_err(|e| self.local_error("read the type of", &path, prefix, e))?;
                if kind.is_dir() {
                    pending.push(path);
                } else if kind.is_file() {
                    let (relative, key) = self.key_below(prefix, dir, &path)?;
                    files.push((relative, key, path));
                } else {
                    return Err(ObjectsError::NotARegularFile {
                        path,
                        key: prefix.clone(),
                        store: self.redacted_url(),
                    });
                }
            }
        }
        if files.is_empty() {
            return Err(ObjectsError::EmptyDir {
                dir: dir.to_path_buf(),
                key: prefix.clone(),
                store: self.redacted_url(),
            });
        }
        files.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(files)
    }

    /// The relative path of `path` below `dir` with `/` separators, and its key below `prefix`.
    fn key_below(
        &self,
        prefix: &ObjectKey,
        dir: &Path,
        path: &Path,
    ) -> Result<(String, ObjectKey), ObjectsError> {
        let unstorable = |reason: String| ObjectsError::UnstorableName {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
            key: prefix.clone(),
            store: self.redacted_url(),
            reason,
        };
        let relative = path
            .strip_prefix(dir)
            .map_err(|_| unstorable("is not below the directory".to_string()))?;
        let mut segments = Vec::new();
        for component in relative.components() {
            let segment = component
                .as_os_str()
                .to_str()
                .ok_or_else(|| unstorable("is not UTF-8".to_string()))?;
            segments.push(segment);
        }
        let relative = segments.join("/");
        let key = prefix.join(&relative).map_err(|e| match e {
            ObjectsError::InvalidKey { reason, .. } => unstorable(reason.replacen("it ", "", 1)),
            other => unstorable(other.to_string()),
        })?;
        Ok((relative, key))
    }

    /// Downloads the object `key` to the file `dest` (whose directory must exist), replacing
    /// it. The bytes are streamed to `dest.partial`, synced and renamed, so `dest` is either
    /// complete or untouched; on failure nothing is left behind. Returns the bytes written.
    pub async fn download(&self, key: &ObjectKey, dest: &Path) -> Result<u64, ObjectsError> {
        let written = self.fetch(key, dest).await?;
        self.sync_parent(key, dest).await?;
        Ok(written)
    }

    /// Downloads every object below `prefix` into the directory `dest_dir` (which must be
    /// absent or empty), keeping relative names: a folder recording comes back as a folder.
    /// Files land in `dest_dir.partial/`, which is renamed to `dest_dir` when all are complete
    /// and removed on failure. Returns the total bytes written;
    /// [`ObjectsError::NotFound`] when no object lies below `prefix`.
    pub async fn download_prefix(
        &self,
        prefix: &ObjectKey,
        dest_dir: &Path,
    ) -> Result<u64, ObjectsError> {
        match std::fs::read_dir(dest_dir) {
            Ok(mut entries) => {
                if entries.next().is_some() {
                    return Err(ObjectsError::DestinationNotEmpty {
                        path: dest_dir.to_path_buf(),
                        key: prefix.clone(),
                        store: self.redacted_url(),
                    });
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(self.local_error("read the directory", dest_dir, prefix, e)),
        }
        let objects = self.list(prefix).await?;
        if objects.is_empty() {
            return Err(ObjectsError::NotFound {
                key: prefix.clone(),
                store: self.redacted_url(),
            });
        }
        let staging = with_suffix(dest_dir, PARTIAL_SUFFIX);
        // A staging folder left by a killed process is ours to replace.
        match tokio::fs::remove_dir_all(&staging).await {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(self.local_error("remove", &staging, prefix, e)),
        }
        let result = self.fetch_all(prefix, &objects, &staging, dest_dir).await;
        if result.is_err() {
            let _ = tokio::fs::remove_dir_all(&staging).await;
        }
        result
    }

    async fn fetch_all(
        &self,
        prefix: &ObjectKey,
        objects: &[(ObjectKey, u64)],
        staging: &Path,
        dest_dir: &Path,
    ) -> Result<u64, ObjectsError> {
        tokio::fs::create_dir_all(staging)
            .await
            .map_err(|e| self.local_error("create", staging, prefix, e))?;
        // Owned per-file work: futures borrowing the list trip rustc's higher-ranked `Send`
        // check when a caller spawns the download.
        let files: Vec<(ObjectKey, std::path::PathBuf)> = objects
            .iter()
            .map(|(key, _)| {
                let relative = key
                    .strip_prefix(prefix)
                    .expect("list returns keys below the prefix");
                (key.clone(), staging.join(relative))
            })
            .collect();
        let sizes: Vec<u64> = futures::stream::iter(files.into_iter().map(|(key, target)| {
            let this = self.clone();
            async move {
                if let Some(parent) = target.parent() {
                    tokio::fs::create_dir_all(parent)
                        .await
                        .map_err(|e| this.local_error("create", parent, &key, e))?;
                }
                this.fetch(&key, &target).await
            }
        }))
        .buffer_unordered(FILES_IN_FLIGHT)
        .try_collect()
        .await?;
        tokio::fs::rename(staging, dest_dir)
            .await
            .map_err(|e| self.local_error("rename into place", dest_dir, prefix, e))?;
        self.sync_parent(prefix, dest_dir).await?;
        Ok(sizes.iter().sum())
    }

    /// Streams `key` to `dest.partial`, syncs it and renames it to `dest`.
    async fn fetch(&self, key: &ObjectKey, dest: &Path) -> Result<u64, ObjectsError> {
        // Ask first, so a missing object creates no file at all.
        let result = self
            .store()
            .get(&key.to_path())
            .await
            .map_err(|e| self.error("download", key, e))?;
        let partial = with_suffix(dest, PARTIAL_SUFFIX);
        let written = async {
            let mut file = tokio::fs::File::create(&partial)
                .await
                .map_err(|e| self.local_error("create", &partial, key, e))?;
            let mut stream = result.into_stream();
            let mut written = 0u64;
            while let Some(chunk) = stream.next().await {
                let chunk = chunk.map_err(|e| self.error("download", key, e))?;
                file.write_all(&chunk)
                    .await
                    .map_err(|e| self.local_error("write", &partial, key, e))?;
                written += chunk.len() as u64;
            }
            file.sync_all()
                .await
                .map_err(|e| self.local_error("sync", &partial, key, e))?;
            tokio::fs::rename(&partial, dest)
                .await
                .map_err(|e| self.local_error("rename into place", dest, key, e))?;
            Ok(written)
        }
        .await;
        if written.is_err() {
            let _ = tokio::fs::remove_file(&partial).await;
        }
        written
    }

    /// Makes a rename into `path`'s directory durable.
    async fn sync_parent(&self, key: &ObjectKey, path: &Path) -> Result<(), ObjectsError> {
        let parent = match path.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent,
            _ => Path::new("."),
        };
        let dir = tokio::fs::File::open(parent)
            .await
            .map_err(|e| self.local_error("open", parent, key, e))?;
        dir.sync_all()
            .await
            .map_err(|e| self.local_error("sync", parent, key, e))
    }
}

/// `path` with `suffix` appended to its last component.
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    // `with_file_name` also copes with a trailing '/' (`dir/` → `dir.partial`).
    if let Some(name) = path.file_name() {
        let mut name = name.to_os_string();
        name.push(suffix);
        path.with_file_name(name)
    } else {
        let mut name = OsString::from(path.as_os_str());
        name.push(suffix);
        PathBuf::from(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_names_sit_beside_their_destination() {
        assert_eq!(
            with_suffix(Path::new("/d/a.mcap"), ".partial"),
            Path::new("/d/a.mcap.partial")
        );
        assert_eq!(
            with_suffix(Path::new("/d/rec/"), ".partial"),
            Path::new("/d/rec.partial")
        );
        assert_eq!(
            with_suffix(Path::new("rec"), ".partial"),
            Path::new("rec.partial")
        );
    }
}
