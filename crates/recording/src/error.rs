//! The one error type of the readers. Every variant names the file and, where it applies, the
//! byte offset, so a user can find the bad spot with a hex viewer.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = RecordingError> = std::result::Result<T, E>;

/// Why a recording or one of its messages could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file or folder could not be opened or read.
    #[error("cannot read {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Nothing about the path looks like a recording roadtruth reads.
    #[error("{path}: not a recognised recording ({why})")]
    UnknownFormat { path: PathBuf, why: String },
    /// The container is malformed at a given offset.
    #[error("{path}: malformed {format} at byte offset {offset}: {what}")]
    Malformed {
        path: PathBuf,
        format: &'static str,
        offset: u64,
        what: String,
    },
    /// A length field asks for more than its named cap allows.
    #[error(
        "{path}: {what} at byte offset {offset} declares {declared} bytes, over the {limit}-byte cap"
    )]
    TooLarge {
        path: PathBuf,
        what: &'static str,
        offset: u64,
        declared: u64,
        limit: u64,
    },
    /// The file ends inside a record.
    #[error(
        "{path}: truncated {format}: {what} at byte offset {offset} needs {needed} bytes, only {available} remain"
    )]
    Truncated {
        path: PathBuf,
        format: &'static str,
        what: &'static str,
        offset: u64,
        needed: u64,
        available: u64,
    },
    /// A compressed chunk uses a compression roadtruth does not know.
    #[error("{path}: chunk at byte offset {offset} uses unknown compression {compression:?}")]
    UnknownCompression {
        path: PathBuf,
        offset: u64,
        compression: String,
    },
    /// A chunk's checksum does not match its contents.
    #[error(
        "{path}: chunk at byte offset {offset}: CRC failed (expected {expected:08X}, got {actual:08X})"
    )]
    CrcMismatch {
        path: PathBuf,
        offset: u64,
        expected: u32,
        actual: u32,
    },
    /// A compressed chunk failed to decompress.
    #[error("{path}: chunk at byte offset {offset} ({compression}) failed to decompress: {why}")]
    Decompress {
        path: PathBuf,
        offset: u64,
        compression: &'static str,
        why: String,
    },
    /// One message's payload did not decode as its type.
    #[error(
        "{path}: message on {topic} ({message_type}) at log time {log_time_ns} ns, stored at byte offset {offset}"
    )]
    Message {
        path: PathBuf,
        topic: String,
        message_type: String,
        log_time_ns: i64,
        /// Where the message (or, when compressed, its chunk) starts in the file; for sqlite3
        /// storage, the row id.
        offset: u64,
        #[source]
        source: crate::msg::DecodeError,
    },
    /// A side file (metadata.yaml, calibration, KITTI text file) is malformed.
    #[error("{path}: line {line}: {what}")]
    BadTextFile {
        path: PathBuf,
        line: usize,
        what: String,
    },
    /// The sqlite3 storage of a rosbag2 failed.
    #[error("{path}: sqlite3 storage failed")]
    Sqlite {
        path: PathBuf,
        #[source]
        source: rusqlite::Error,
    },
    /// The MCAP library reported an error.
    #[error("{path}: MCAP: {what}")]
    Mcap { path: PathBuf, what: String },
}

impl RecordingError {
    /// Wraps an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
