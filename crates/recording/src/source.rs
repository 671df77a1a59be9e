//! The container abstraction every format implements: channels plus a time-ordered iterator of
//! raw (still serialized) or reader-decoded messages. Formats differ only behind [`Source`].

use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use roadtruth_types::Stamp;
use serde::{Deserialize, Serialize};

use crate::chunk_buf::SharedBuf;
use crate::error::Result;
use crate::stream::Payload;

/// The container format of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Format {
    /// ROS1 bag v2.0.
    Ros1Bag,
    /// A plain MCAP file.
    Mcap,
    /// A rosbag2 folder with `metadata.yaml`.
    Rosbag2 {
        storage: Rosbag2Storage,
        metadata_version: u32,
    },
    /// A bare rosbag2 sqlite3 file without `metadata.yaml`.
    Db3,
    /// A KITTI raw drive folder (`image_02/`, `velodyne_points/`, `oxts/`).
    KittiRaw,
    /// A KITTI odometry sequence (`velodyne/`, `calib.txt`, `times.txt`).
    KittiOdometry,
}

impl Format {
    /// Short stable name, as `roadtruth inspect --json` writes it.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Ros1Bag => "ros1_bag",
            Self::Mcap => "mcap",
            Self::Rosbag2 {
                storage: Rosbag2Storage::Sqlite3,
                ..
            } => "rosbag2_sqlite3",
            Self::Rosbag2 {
                storage: Rosbag2Storage::Mcap,
                ..
            } => "rosbag2_mcap",
            Self::Db3 => "db3",
            Self::KittiRaw => "kitti_raw",
            Self::KittiOdometry => "kitti_odometry",
        }
    }
}

/// The storage plugin of a rosbag2 folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rosbag2Storage {
    Sqlite3,
    Mcap,
}

/// How a channel's payloads are serialized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// ROS1 serialization (little endian, packed, u32-length strings).
    Ros1,
    /// ROS2 CDR with its 4-byte encapsulation header.
    Cdr,
    /// The reader produces typed values itself (KITTI text and binary files).
    Native,
}

/// One topic of a recording as its container declares it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Channel {
    /// Index of this channel in [`SourceInfo::channels`].
    pub id: u32,
    pub topic: String,
    /// The type name as the file writes it (`sensor_msgs/PointCloud2`, `sensor_msgs/msg/Imu`).
    pub message_type: String,
    pub encoding: Encoding,
    /// The message definition text the file carries, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub definition: Option<String>,
}

/// Payload bytes of one message: borrowed from the file's mmap when stored uncompressed, or a
/// range of a shared decompressed chunk. Never copied on the way to a decoder.
#[derive(Debug, Clone)]
pub enum Bytes<'a> {
    Borrowed(&'a [u8]),
    Shared {
        buf: Arc<SharedBuf>,
        start: usize,
        end: usize,
    },
    Owned(Vec<u8>),
}

impl Deref for Bytes<'_> {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Self::Borrowed(b) => b,
            Self::Shared { buf, start, end } => &buf[*start..*end],
            Self::Owned(v) => v,
        }
    }
}

/// What a source yields for one message.
#[derive(Debug)]
pub enum Body<'a> {
    /// Serialized bytes in the channel's [`Encoding`].
    Raw(Bytes<'a>),
    /// A value the reader built itself (KITTI).
    Decoded(Box<Payload>),
}

/// One message from a source, before typed decoding.
#[derive(Debug)]
pub struct SourceMessage<'a> {
    pub channel: u32,
    /// When the recorder logged the message.
    pub log_time: Stamp,
    /// Where the message lives in the file (0 where a position means nothing).
    pub offset: u64,
    pub body: Body<'a>,
}

/// A health finding about a recording: a stable `code` for scripts and a message for people.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Warning {
    pub code: String,
    pub message: String,
}

impl Warning {
    /// A warning with a stable code.
    pub fn new(code: &str, message: impl Into<String>) -> Self {
        Self {
            code: code.to_owned(),
            message: message.into(),
        }
    }
}

/// Collects warnings found while reading (a truncation found half-way through, say). Cloning
/// shares the same list.
#[derive(Debug, Clone, Default)]
pub struct WarningSink(Arc<Mutex<Vec<Warning>>>);

impl WarningSink {
    /// Adds a warning (kept once; the caller decides how to show it, so it is only debug-logged).
    pub fn push(&self, warning: Warning) {
        tracing::debug!(code = %warning.code, "{}", warning.message);
        if let Ok(mut list) = self.0.lock()
            && !list.contains(&warning)
        {
            list.push(warning);
        }
    }

    /// Everything collected so far, sorted.
    #[must_use]
    pub fn snapshot(&self) -> Vec<Warning> {
        let mut list = self.0.lock().map(|l| l.clone()).unwrap_or_default();
        list.sort();
        list
    }
}

/// What a source knows about itself without reading every message.
#[derive(Debug, Clone)]
pub struct SourceInfo {
    pub format: Format,
    /// The path the user gave (file or folder).
    pub path: PathBuf,
    /// Bytes on disk, all files together.
    pub size_bytes: u64,
    pub channels: Vec<Channel>,
}

/// A recording container. Implementations yield messages of the selected channels in log-time
/// order (ties in file order), holding a bounded number of chunks in memory.
pub trait Source: Send + Sync + std::fmt::Debug {
    /// Format, path, size and channels.
    fn info(&self) -> &SourceInfo;

    /// Messages whose channel id is set in `selected` (indexed by channel id), in log-time
    /// order. Problems that leave the rest readable (a truncated tail) go to `warnings`; an
    /// error item means reading cannot go on past it.
    fn messages<'s>(
        &'s self,
        selected: &[bool],
        warnings: &WarningSink,
    ) -> Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's>;
}

/// Size of a file or of every file in a folder (one level deep is enough for our formats).
pub(crate) fn size_on_disk(path: &Path) -> u64 {
    let Ok(meta) = std::fs::metadata(path) else {
        return 0;
    };
    if meta.is_file() {
        return meta.len();
    }
    let mut total = 0;
    let mut stack = vec![path.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            match entry.metadata() {
                Ok(m) if m.is_dir() => stack.push(entry.path()),
                Ok(m) => total += m.len(),
                Err(_) => {}
            }
        }
    }
    total
}
