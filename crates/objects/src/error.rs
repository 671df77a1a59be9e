//! The error of every object storage operation.

use std::path::PathBuf;

use crate::key::ObjectKey;

/// What went wrong, naming the key and the store (its redacted URL, never a credential).
#[derive(Debug, thiserror::Error)]
pub enum ObjectsError {
    /// A key (or a prefix, or a stored object's name) is not a valid [`ObjectKey`].
    #[error("invalid object key {key:?}: {reason}")]
    InvalidKey {
        /// The offending text.
        key: String,
        /// Why it is refused.
        reason: &'static str,
    },

    /// The store URL cannot be used.
    #[error("cannot use object store {url}: {reason}")]
    InvalidUrl {
        /// The URL, redacted.
        url: String,
        /// What is wrong with it.
        reason: String,
    },

    /// The store could not be configured (a bad option, an unreadable directory).
    #[error("cannot open object store {url}: {source}")]
    Open {
        /// The URL, redacted.
        url: String,
        /// The underlying error.
        source: object_store::Error,
    },

    /// No object has this key (or no object lies under this prefix).
    #[error("object {key} not found in {store}")]
    NotFound {
        /// The key asked for.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
    },

    /// The store failed an operation.
    #[error("cannot {op} {key} in {store}: {source}")]
    Store {
        /// The operation (`get`, `put`, `list`, ...).
        op: &'static str,
        /// The key or prefix operated on.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
        /// The underlying error.
        source: object_store::Error,
    },

    /// A local file (the source of an upload or the destination of a download) failed.
    #[error("cannot {op} {} (object {key} in {store}): {source}", path.display())]
    Local {
        /// What was being done to the file (`read`, `write`, `rename`, ...).
        op: &'static str,
        /// The local file or directory.
        path: PathBuf,
        /// The key being uploaded or downloaded.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
        /// The underlying error.
        source: std::io::Error,
    },

    /// A file under a directory being uploaded has a name that cannot be a key.
    #[error("cannot upload {} as part of {key} to {store}: its path below {} {reason}", path.display(), dir.display())]
    UnstorableName {
        /// The file.
        path: PathBuf,
        /// The directory being uploaded.
        dir: PathBuf,
        /// The prefix it was uploaded to.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
        /// Why the name cannot be stored.
        reason: String,
    },

    /// A directory being uploaded holds something other than regular files and directories
    /// (a symbolic link, a socket): uploading it would store data from outside the directory or
    /// lose it.
    #[error("cannot upload {} as part of {key} to {store}: it is not a regular file or directory", path.display())]
    NotARegularFile {
        /// The offending entry.
        path: PathBuf,
        /// The prefix it was uploaded to.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
    },

    /// A directory being uploaded holds no file.
    #[error("cannot upload {} to {key} in {store}: it holds no file", dir.display())]
    EmptyDir {
        /// The directory.
        dir: PathBuf,
        /// The prefix it was uploaded to.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
    },

    /// A download destination directory already holds files.
    #[error("cannot download {key} from {store} into {}: the directory is not empty", path.display())]
    DestinationNotEmpty {
        /// The destination directory.
        path: PathBuf,
        /// The prefix being downloaded.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
    },

    /// A streaming upload failed earlier (and was aborted); it cannot go on.
    #[error("cannot write to {key} in {store}: an earlier write failed and the upload was aborted")]
    WriterFailed {
        /// The key being written.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
    },

    /// A background task (hashing) was cancelled or panicked.
    #[error("cannot {op} {key} in {store}: a background task failed: {source}")]
    Task {
        /// The operation.
        op: &'static str,
        /// The key.
        key: ObjectKey,
        /// The store, redacted.
        store: String,
        /// The underlying error.
        source: tokio::task::JoinError,
    },
}

impl ObjectsError {
    /// Whether trying again later may succeed: network failures and server errors are
    /// transient; a missing object, a bad key, refused credentials or a local file problem are
    /// not.
    ///
    /// object_store has already retried transient HTTP failures (with backoff) before it
    /// reports one, and it maps 404, 401, 403, 409 and 412 answers to their own kinds; every
    /// other failure of a remote store (connection errors, timeouts, 5xx, other 4xx) arrives as
    /// a generic error and is counted as transient, so a caller that retries must bound its
    /// attempts.
    #[must_use]
    pub fn is_transient(&self) -> bool {
        if self.is_storage_full() {
            return false;
        }
        match self {
            Self::Store { source, .. } => matches!(
                source,
                object_store::Error::Generic { .. } | object_store::Error::JoinError { .. }
            ),
            Self::Task { .. } => true,
            Self::InvalidKey { .. }
            | Self::InvalidUrl { .. }
            | Self::Open { .. }
            | Self::NotFound { .. }
            | Self::Local { .. }
            | Self::UnstorableName { .. }
            | Self::NotARegularFile { .. }
            | Self::EmptyDir { .. }
            | Self::DestinationNotEmpty { .. }
            | Self::WriterFailed { .. } => false,
        }
    }

    /// Whether the store (a local directory's file system) has no room left: `ENOSPC` or
    /// `EDQUOT` anywhere in the error's chain. Not transient: it lasts until someone frees
    /// space, so a caller says so instead of asking for a retry.
    #[must_use]
    pub fn is_storage_full(&self) -> bool {
        let mut next: Option<&(dyn std::error::Error + 'static)> = Some(self);
        while let Some(e) = next {
            if let Some(io) = e.downcast_ref::<std::io::Error>()
                && is_full(io)
            {
                return true;
            }
            next = e.source();
        }
        false
    }

    /// Whether this is [`ObjectsError::NotFound`].
    #[must_use]
    pub fn is_not_found(&self) -> bool {
        matches!(self, Self::NotFound { .. })
    }
}

/// `ENOSPC` (no space left on device) or `EDQUOT` (disk quota exceeded).
fn is_full(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store_error(source: object_store::Error) -> ObjectsError {
        ObjectsError::Store {
            op: "put",
            key: ObjectKey::new("recordings/a.mcap").expect("key"),
            store: "file:///data".to_owned(),
            source,
        }
    }

    #[test]
    fn a_full_disk_under_a_generic_error_is_storage_full_and_not_transient() {
        let io = std::io::Error::from(std::io::ErrorKind::StorageFull);
        let e = store_error(object_store::Error::Generic {
            store: "LocalFileSystem",
            source: Box::new(io),
        });
        assert!(e.is_storage_full(), "{e}");
        assert!(!e.is_transient(), "{e}");

        let refused = std::io::Error::from(std::io::ErrorKind::ConnectionRefused);
        let e = store_error(object_store::Error::Generic {
            store: "S3",
            source: Box::new(refused),
        });
        assert!(!e.is_storage_full(), "{e}");
        assert!(e.is_transient(), "{e}");
    }
}
