//! The typed, time-ordered stream: open any recording, choose topics, get [`Message`]s.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use roadtruth_types::{
    CameraInfo, CompressedImage, GnssFix, Image, Imu, Odometry, PointCloud, Stamp, StampedTransform,
};
use serde::Serialize;

use crate::error::{RecordingError, Result};
use crate::msg::{self, DecodeOptions};
use crate::source::{
    Body, Channel, Format, Source, SourceInfo, SourceMessage, Warning, WarningSink,
};
use crate::velodyne::Calibration;
use crate::{kitti, magic, mcap_source, ros1, rosbag2};

/// A decoded message value.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Payload {
    /// A lidar sweep (from PointCloud2, a KITTI `.bin`, or decoded VelodyneScan packets).
    PointCloud(PointCloud),
    Image(Image),
    CompressedImage(CompressedImage),
    CameraInfo(CameraInfo),
    /// tf2_msgs/TFMessage (`/tf` or `/tf_static`).
    Transforms(Vec<StampedTransform>),
    Odometry(Odometry),
    Gnss(GnssFix),
    Imu(Imu),
}

impl Payload {
    /// The header stamp the message carries (for TF: the first transform's).
    #[must_use]
    pub fn header_stamp(&self) -> Option<Stamp> {
        Some(match self {
            Self::PointCloud(c) => c.stamp,
            Self::Image(i) => i.stamp,
            Self::CompressedImage(i) => i.stamp,
            Self::CameraInfo(c) => c.stamp,
            Self::Transforms(t) => t.first()?.stamp,
            Self::Odometry(o) => o.stamp,
            Self::Gnss(g) => g.stamp,
            Self::Imu(i) => i.stamp,
        })
    }
}

/// One decoded message of the stream.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub topic: Arc<str>,
    pub message_type: Arc<str>,
    /// When the recorder logged it (the stream's order).
    pub log_time: Stamp,
    pub payload: Payload,
}

/// How to open a recording.
#[derive(Debug, Clone)]
pub struct OpenOptions {
    /// Laser calibration for raw Velodyne packets (nebula/velodyne_pointcloud YAML). Without it
    /// the VLP-16's published factory angles are used.
    pub velodyne_calibration: Option<PathBuf>,
    /// Give clouds that arrive without a `ring` field ring ids from their geometry
    /// ([`crate::rings::derive_rings`]). On by default; off for raw throughput measurements.
    pub derive_missing_rings: bool,
}

impl Default for OpenOptions {
    fn default() -> Self {
        Self {
            velodyne_calibration: None,
            derive_missing_rings: true,
        }
    }
}

/// An open recording of any supported format.
#[derive(Debug)]
pub struct Recording {
    source: Box<dyn Source>,
    warnings: WarningSink,
    decode: DecodeOptions,
    topics: Vec<Arc<str>>,
    types: Vec<Arc<str>>,
    /// Per channel: why its messages are refused (a carried definition that does not match the
    /// layout our decoder reads), so they are never misdecoded.
    refused: Vec<Option<String>>,
    derive_missing_rings: bool,
}

impl Recording {
    /// Opens a file or folder, detecting its format.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path, &OpenOptions::default())
    }

    /// Opens with explicit options.
    pub fn open_with(path: impl AsRef<Path>, options: &OpenOptions) -> Result<Self> {
        let path = path.as_ref();
        let warnings = WarningSink::default();
        let source = open_source(path, &warnings)?;
        let velodyne = match &options.velodyne_calibration {
            Some(p) => Calibration::from_yaml_file(p)?,
            None => Calibration::vlp16(),
        };
        let channels = &source.info().channels;
        let topics = channels
            .iter()
            .map(|c| Arc::from(c.topic.as_str()))
            .collect();
        let types = channels
            .iter()
            .map(|c| Arc::from(c.message_type.as_str()))
            .collect();
        let refused = channels
            .iter()
            .map(|c| {
                let definition = c.definition.as_deref().filter(|d| !d.trim().is_empty())?;
                if !msg::is_supported(&c.message_type) {
                    return None;
                }
                let why = msg::definition::check_known(&c.message_type, definition).err()?;
                warnings.push(Warning::new(
                    "definition_mismatch",
                    format!(
                        "{} ({}): the recording's message definition differs from the one \
                         roadtruth decodes ({why}); its messages are refused, not guessed",
                        c.topic, c.message_type
                    ),
                ));
                Some(why)
            })
            .collect();
        Ok(Self {
            source,
            warnings,
            decode: DecodeOptions {
                velodyne: Arc::new(velodyne),
            },
            topics,
            types,
            refused,
            derive_missing_rings: options.derive_missing_rings,
        })
    }

    /// Format, path, size and channels.
    #[must_use]
    pub fn info(&self) -> &SourceInfo {
        self.source.info()
    }

    /// The container format.
    #[must_use]
    pub fn format(&self) -> &Format {
        &self.info().format
    }

    /// Every channel, in id order.
    #[must_use]
    pub fn channels(&self) -> &[Channel] {
        &self.info().channels
    }

    /// A channel selection by topic name; an empty list selects everything.
    #[must_use]
    pub fn select(&self, topics: &[&str]) -> Vec<bool> {
        self.channels()
            .iter()
            .map(|c| topics.is_empty() || topics.contains(&c.topic.as_str()))
            .collect()
    }

    /// Whether roadtruth decodes the channel's messages: a supported type whose carried
    /// definition (if any) matches the decoder's.
    #[must_use]
    pub fn is_decodable(&self, channel: u32) -> bool {
        let ch = channel as usize;
        self.channels()
            .get(ch)
            .is_some_and(|c| msg::is_supported(&c.message_type))
            && self.refused.get(ch).is_some_and(Option::is_none)
    }

    /// Warnings found so far (at open and while reading).
    #[must_use]
    pub fn warnings(&self) -> Vec<Warning> {
        self.warnings.snapshot()
    }

    /// The sink readers report to; the summary adds its own findings here.
    #[must_use]
    pub fn warning_sink(&self) -> &WarningSink {
        &self.warnings
    }

    /// Serialized messages of the selected channels, in log-time order.
    pub fn raw_messages<'s>(
        &'s self,
        selected: &[bool],
    ) -> impl Iterator<Item = Result<SourceMessage<'s>>> + Send + 's {
        self.source.messages(selected, &self.warnings)
    }

    /// Decoded messages of the selected channels, in log-time order. A message that fails to
    /// decode is an error item naming its topic and time; the stream goes on after it.
    pub fn messages<'s>(
        &'s self,
        selected: &[bool],
    ) -> impl Iterator<Item = Result<Message>> + Send + 's {
        self.raw_messages(selected).map(move |m| self.decode(m?))
    }

    /// Decodes one source message into its typed value (deriving missing rings if asked to
    /// at open).
    pub fn decode(&self, m: SourceMessage<'_>) -> Result<Message> {
        let mut message = self.decode_as_recorded(m)?;
        if let Payload::PointCloud(cloud) = &mut message.payload
            && cloud.ring.is_none()
            && self.derive_missing_rings
        {
            cloud.ring = crate::rings::derive_rings(&cloud.points);
        }
        Ok(message)
    }

    /// Decodes one source message exactly as the recording holds it, deriving nothing.
    pub fn decode_as_recorded(&self, m: SourceMessage<'_>) -> Result<Message> {
        let ch = m.channel as usize;
        let (Some(topic), Some(message_type), Some(channel)) = (
            self.topics.get(ch),
            self.types.get(ch),
            self.channels().get(ch),
        ) else {
            return Err(RecordingError::Malformed {
                path: self.info().path.clone(),
                format: self.format().name(),
                offset: m.offset,
                what: format!("message refers to unknown channel {ch}"),
            });
        };
        if let Some(Some(why)) = self.refused.get(ch) {
            return Err(RecordingError::Message {
                path: self.info().path.clone(),
                topic: channel.topic.clone(),
                message_type: channel.message_type.clone(),
                log_time_ns: m.log_time.ns(),
                offset: m.offset,
                source: msg::DecodeError::Invalid {
                    field: "message definition",
                    what: why.clone(),
                },
            });
        }
        let payload = match m.body {
            Body::Decoded(p) => *p,
            Body::Raw(bytes) => msg::decode(
                &channel.message_type,
                channel.encoding,
                channel.topic.as_str(),
                &bytes,
                &self.decode,
            )
            .map_err(|source| RecordingError::Message {
                path: self.info().path.clone(),
                topic: channel.topic.clone(),
                message_type: channel.message_type.clone(),
                log_time_ns: m.log_time.ns(),
                offset: m.offset,
                source,
            })?,
        };
        Ok(Message {
            topic: Arc::clone(topic),
            message_type: Arc::clone(message_type),
            log_time: m.log_time,
            payload,
        })
    }
}

/// Picks the reader from the path: folders by their layout, files by their magic bytes.
fn open_source(path: &Path, warnings: &WarningSink) -> Result<Box<dyn Source>> {
    let meta = std::fs::metadata(path).map_err(|e| RecordingError::io(path, e))?;
    if meta.is_dir() {
        if path.join("metadata.yaml").is_file() {
            return rosbag2::open_folder(path, warnings);
        }
        if let Some(source) = kitti::open_folder(path, warnings)? {
            return Ok(source);
        }
        return Err(RecordingError::UnknownFormat {
            path: path.to_owned(),
            why: "a folder without metadata.yaml (rosbag2) or a KITTI raw/odometry layout \
                  (velodyne_points/ or velodyne/ with calib files)"
                .into(),
        });
    }
    let mut head = [0u8; 16];
    let n = read_prefix(path, &mut head)?;
    let head = &head[..n];
    if n == 0 {
        return Err(RecordingError::UnknownFormat {
            path: path.to_owned(),
            why: "the file is empty".into(),
        });
    }
    if head.starts_with(magic::ROS1) {
        return Ok(Box::new(ros1::Ros1Bag::open(path, warnings)?));
    }
    if head.starts_with(magic::MCAP) {
        return Ok(Box::new(mcap_source::McapSource::open(path, warnings)?));
    }
    if head.starts_with(magic::SQLITE) {
        return rosbag2::open_bare_db3(path, warnings);
    }
    if head.starts_with(b"#ROSBAG V") {
        let version = String::from_utf8_lossy(&head[9..n.min(13)])
            .trim()
            .to_owned();
        return Err(RecordingError::UnknownFormat {
            path: path.to_owned(),
            why: format!("ROS bag version {version} (only 2.0 is supported)"),
        });
    }
    Err(RecordingError::UnknownFormat {
        path: path.to_owned(),
        why: format!(
            "the first bytes {} match no magic (ROS1 bag `#ROSBAG V2.0`, MCAP, SQLite)",
            magic::show_bytes(head)
        ),
    })
}

fn read_prefix(path: &Path, buf: &mut [u8]) -> Result<usize> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| RecordingError::io(path, e))?;
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(RecordingError::io(path, e)),
        }
    }
    Ok(n)
}
