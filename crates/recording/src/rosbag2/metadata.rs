//! `metadata.yaml` of a rosbag2 folder (`rosbag2_bagfile_information`, versions 4–9).
//!
//! Only what the reader needs is parsed: storage plugin, file list, compression and the
//! topic list. Fields that changed shape across versions (`offered_qos_profiles`: a YAML
//! string before v9, a list from v9) are accepted in both shapes and not interpreted.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{RecordingError, Result};
use crate::limits::MAX_TEXT_FILE_BYTES;
use crate::source::Rosbag2Storage;

/// Metadata versions this reader understands.
pub const SUPPORTED_VERSIONS: std::ops::RangeInclusive<u32> = 4..=9;

/// How the recorder compressed the bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    None,
    /// Every storage file is one zstd stream (`*.db3.zstd`, `*.mcap.zstd`).
    FileZstd,
    /// Every message payload is its own zstd frame.
    MessageZstd,
}

/// One topic as `metadata.yaml` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic {
    pub name: String,
    pub message_type: String,
    pub serialization_format: String,
    pub message_count: u64,
    /// `RIHS01_…` (metadata v8+), when written.
    pub type_description_hash: Option<String>,
}

/// The parts of `metadata.yaml` the reader uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Metadata {
    pub version: u32,
    pub storage: Rosbag2Storage,
    /// Storage files, resolved against the folder, in recording order.
    pub files: Vec<PathBuf>,
    pub compression: Compression,
    pub topics: Vec<Topic>,
    pub starting_time_ns: Option<i64>,
    pub duration_ns: Option<i64>,
    pub message_count: Option<u64>,
}

#[derive(Deserialize)]
struct File {
    rosbag2_bagfile_information: Info,
}

#[derive(Deserialize)]
struct Info {
    version: u32,
    #[serde(default)]
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    duration: Option<Nanoseconds>,
    #[serde(default)]
    starting_time: Option<SinceEpoch>,
    #[serde(default)]
    message_count: Option<u64>,
    #[serde(default)]
    topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    compression_format: Option<String>,
    #[serde(default)]
    compression_mode: Option<String>,
}

#[derive(Deserialize)]
struct Nanoseconds {
    nanoseconds: i64,
}

#[derive(Deserialize)]
struct SinceEpoch {
    nanoseconds_since_epoch: i64,
}

#[derive(Deserialize)]
struct TopicWithCount {
    topic_metadata: TopicMetadata,
    #[serde(default)]
    message_count: u64,
}

#[derive(Deserialize)]
struct TopicMetadata {
    name: String,
    #[serde(rename = "type")]
    message_type: String,
    #[serde(default)]
    serialization_format: String,
    #[serde(default)]
    #[allow(dead_code)] // accepted in both shapes so that parsing does not fail; unused
    offered_qos_profiles: Option<QosProfiles>,
    #[serde(default)]
    type_description_hash: Option<String>,
}

/// A YAML document in a string (metadata v4–v8) or a list (v9).
#[derive(Deserialize)]
#[serde(untagged)]
#[allow(dead_code)]
enum QosProfiles {
    Text(String),
    List(Vec<serde_yaml_ng::Value>),
}

impl Metadata {
    /// Reads `folder/metadata.yaml`.
    pub fn read(folder: &Path) -> Result<Self> {
        let path = folder.join("metadata.yaml");
        let size = std::fs::metadata(&path)
            .map_err(|e| RecordingError::io(&path, e))?
            .len();
        if size > MAX_TEXT_FILE_BYTES {
            return Err(RecordingError::TooLarge {
                path,
                what: "metadata.yaml",
                offset: 0,
                declared: size,
                limit: MAX_TEXT_FILE_BYTES,
            });
        }
        let text = std::fs::read_to_string(&path).map_err(|e| RecordingError::io(&path, e))?;
        Self::parse(&text, folder, &path)
    }

    /// Parses the text of `metadata.yaml`; `folder` resolves the file paths, `path` names it
    /// in errors.
    pub fn parse(text: &str, folder: &Path, path: &Path) -> Result<Self> {
        let bad = |line: usize, what: String| RecordingError::BadTextFile {
            path: path.to_owned(),
            line,
            what,
        };
        // The version decides everything else, so it is checked before the full shape.
        let probe: serde_yaml_ng::Value = serde_yaml_ng::from_str(text).map_err(|e| {
            bad(
                e.location().map_or(0, |l| l.line()),
                format!("not YAML: {e}"),
            )
        })?;
        let version = probe
            .get("rosbag2_bagfile_information")
            .ok_or_else(|| bad(1, "no `rosbag2_bagfile_information` mapping".into()))?
            .get("version")
            .and_then(serde_yaml_ng::Value::as_u64)
            .ok_or_else(|| {
                bad(
                    1,
                    "no integer `version` in rosbag2_bagfile_information".into(),
                )
            })?;
        if !u32::try_from(version).is_ok_and(|v| SUPPORTED_VERSIONS.contains(&v)) {
            return Err(bad(
                1,
                format!(
                    "rosbag2 metadata version {version} is not supported (versions {}–{} are)",
                    SUPPORTED_VERSIONS.start(),
                    SUPPORTED_VERSIONS.end()
                ),
            ));
        }
        let info = serde_yaml_ng::from_str::<File>(text)
            .map_err(|e| bad(e.location().map_or(0, |l| l.line()), e.to_string()))?
            .rosbag2_bagfile_information;
        let storage = match info.storage_identifier.as_str() {
            "sqlite3" => Rosbag2Storage::Sqlite3,
            "mcap" => Rosbag2Storage::Mcap,
            other => {
                return Err(bad(
                    1,
                    format!("storage_identifier {other:?} is not supported (sqlite3 or mcap)"),
                ));
            }
        };
        let mode = info
            .compression_mode
            .unwrap_or_default()
            .to_ascii_uppercase();
        let format = info.compression_format.unwrap_or_default();
        let compression = match (mode.as_str(), format.as_str()) {
            ("" | "NONE", _) => Compression::None,
            ("FILE", "zstd") => Compression::FileZstd,
            ("MESSAGE", "zstd") => Compression::MessageZstd,
            ("FILE" | "MESSAGE", other) => {
                return Err(bad(
                    1,
                    format!("compression_format {other:?} is not supported (only zstd)"),
                ));
            }
            (other, _) => {
                return Err(bad(
                    1,
                    format!("compression_mode {other:?} is not one of NONE, FILE, MESSAGE"),
                ));
            }
        };
        if info.relative_file_paths.is_empty() {
            return Err(bad(1, "relative_file_paths lists no storage file".into()));
        }
        let files = info
            .relative_file_paths
            .iter()
            .map(|rel| resolve(folder, rel))
            .collect();
        let topics = info
            .topics_with_message_count
            .into_iter()
            .map(|t| Topic {
                name: t.topic_metadata.name,
                message_type: t.topic_metadata.message_type,
                serialization_format: t.topic_metadata.serialization_format,
                message_count: t.message_count,
                type_description_hash: t.topic_metadata.type_description_hash,
            })
            .collect();
        Ok(Self {
            version: info.version,
            storage,
            files,
            compression,
            topics,
            starting_time_ns: info.starting_time.map(|t| t.nanoseconds_since_epoch),
            duration_ns: info.duration.map(|d| d.nanoseconds),
            message_count: info.message_count,
        })
    }
}

/// Storage paths are relative to the folder; early writers included the folder's own name,
/// making them relative to its parent.
fn resolve(folder: &Path, rel: &str) -> PathBuf {
    let direct = folder.join(rel);
    if direct.exists() {
        return direct;
    }
    match folder.parent() {
        Some(parent) if parent.join(rel).exists() => parent.join(rel),
        _ => direct,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const V5: &str = "rosbag2_bagfile_information:
  version: 5
  storage_identifier: sqlite3
  duration:
    nanoseconds: 300143486
  starting_time:
    nanoseconds_since_epoch: 1673400471837873222
  message_count: 4
  topics_with_message_count:
    - topic_metadata:
        name: /velodyne_packets
        type: velodyne_msgs/msg/VelodyneScan
        serialization_format: cdr
        offered_qos_profiles: \"- history: 3\\n  depth: 0\\n\"
      message_count: 4
  compression_format: \"\"
  compression_mode: \"\"
  relative_file_paths:
    - bag_0.db3
  files:
    - path: bag_0.db3
      starting_time:
        nanoseconds_since_epoch: 1673400471837873222
      duration:
        nanoseconds: 300143486
      message_count: 4
";

    #[test]
    fn a_v5_file_with_qos_as_a_string_parses() {
        let m =
            Metadata::parse(V5, Path::new("/b"), Path::new("/b/metadata.yaml")).expect("v5 parses");
        assert_eq!(m.version, 5);
        assert_eq!(m.storage, Rosbag2Storage::Sqlite3);
        assert_eq!(m.files, vec![PathBuf::from("/b/bag_0.db3")]);
        assert_eq!(m.compression, Compression::None);
        assert_eq!(m.topics.len(), 1);
        assert_eq!(m.topics[0].message_type, "velodyne_msgs/msg/VelodyneScan");
        assert_eq!(m.topics[0].message_count, 4);
        assert_eq!(m.starting_time_ns, Some(1_673_400_471_837_873_222));
        assert_eq!(m.duration_ns, Some(300_143_486));
    }

    #[test]
    fn message_compression_is_recognised_and_lz4_is_refused() {
        let zstd = V5
            .replace("compression_format: \"\"", "compression_format: zstd")
            .replace("compression_mode: \"\"", "compression_mode: MESSAGE");
        let m = Metadata::parse(&zstd, Path::new("/b"), Path::new("/b/m.yaml")).expect("parses");
        assert_eq!(m.compression, Compression::MessageZstd);
        let lz4 = zstd.replace("compression_format: zstd", "compression_format: lz4");
        let err = Metadata::parse(&lz4, Path::new("/b"), Path::new("/b/m.yaml"))
            .expect_err("lz4 refused")
            .to_string();
        assert!(err.contains("\"lz4\""), "{err}");
    }

    #[test]
    fn garbage_is_an_error_with_a_line() {
        let err = Metadata::parse("a: [b\n", Path::new("/b"), Path::new("/b/m.yaml"))
            .expect_err("not yaml");
        assert!(matches!(err, RecordingError::BadTextFile { .. }), "{err}");
    }
}
