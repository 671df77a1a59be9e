//! KITTI raw drive folders and KITTI odometry sequences as recordings with synthesized topics.
//!
//! The topics, frame ids, stamps and message contents follow the convention the bags in
//! `shared/data/bags` were written with (see that folder's README, sections 1 and 2), so a KITTI
//! folder and a bag made from it read the same. Files are read lazily: a scan, image or oxts
//! packet is opened only when its message is reached.

mod calib;
mod clock;
mod odometry;
mod oxts;
mod raw;

use std::io::Read;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector3};
use roadtruth_types::{
    CameraInfo, CompressedFormat, CompressedImage, Odometry, PointCloud, PointXyzi, Stamp,
    StampedTransform,
};

use crate::error::{RecordingError, Result};
use crate::limits::{
    MAX_IMAGE_DIMENSION, MAX_MESSAGE_BYTES, MAX_POINTS_PER_CLOUD, MAX_TEXT_FILE_BYTES,
};
use crate::rings::rings_from_azimuth_wraps;
use crate::source::{
    Body, Channel, Encoding, Format, Source, SourceInfo, SourceMessage, WarningSink, size_on_disk,
};
use crate::stream::Payload;
use oxts::{Oxts, OxtsOrigin};

/// Topics, as the bags name them.
const TOPIC_TF_STATIC: &str = "/tf_static";
const TOPIC_CLOUD: &str = "/kitti/velo/pointcloud";
const TOPIC_IMAGE: &str = "/kitti/camera_color_left/image_raw/compressed";
const TOPIC_CAMERA_INFO: &str = "/kitti/camera_color_left/camera_info";
const TOPIC_FIX: &str = "/kitti/oxts/gps/fix";
const TOPIC_IMU: &str = "/kitti/oxts/imu";
const TOPIC_ODOM: &str = "/odom";

/// Frame ids, as the bags name them.
const FRAME_BASE: &str = "base_link";
const FRAME_IMU: &str = "imu_link";
const FRAME_VELO: &str = "velo_link";
const FRAME_CAMERA: &str = "camera_color_left";
const FRAME_WORLD: &str = "world";

/// What a folder's layout says it is, without reading any file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    Raw,
    Odometry,
}

fn layout(path: &Path) -> Option<Layout> {
    if path.join("velodyne_points/data").is_dir() || path.join("image_02/data").is_dir() {
        return Some(Layout::Raw);
    }
    let has_side_file = path.join("calib.txt").is_file() || path.join("times.txt").is_file();
    if path.join("velodyne").is_dir() || (path.join("image_2").is_dir() && has_side_file) {
        return Some(Layout::Odometry);
    }
    None
}

/// Opens `path` if it has a KITTI layout; `Ok(None)` when it does not look like KITTI at all.
///
/// A raw drive has `velodyne_points/data/*.bin` and/or `image_02/data/*.png` (optionally
/// `oxts/data/*.txt`, calibration files in the folder or one level up); an odometry sequence
/// has `velodyne/*.bin` (optionally `image_2/*.png`, `calib.txt`, `times.txt`, `poses.txt`).
pub fn open_folder(path: &Path, warnings: &WarningSink) -> Result<Option<Box<dyn Source>>> {
    let source = match layout(path) {
        None => return Ok(None),
        Some(Layout::Raw) => raw::open(path, warnings)?,
        Some(Layout::Odometry) => odometry::open(path, warnings)?,
    };
    Ok(Some(Box::new(source)))
}

/// What one message is made from; paths and values live in [`KittiSource`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Item {
    TfStatic,
    /// Index into `clouds`.
    Cloud(usize),
    /// Index into `images`.
    Image(usize),
    CameraInfo,
    /// Index into `oxts` (the same packet gives a fix, an imu message and a pose).
    Fix(usize),
    Imu(usize),
    OxtsPose(usize),
    /// Index into `poses` (odometry `poses.txt`, already in the lidar frame).
    Pose(usize),
}

#[derive(Debug, Clone, Copy)]
struct Event {
    stamp: Stamp,
    channel: u32,
    item: Item,
}

/// A KITTI folder: its channels and the time-ordered list of messages to synthesize.
#[derive(Debug)]
struct KittiSource {
    info: SourceInfo,
    events: Vec<Event>,
    clouds: Vec<PathBuf>,
    images: Vec<PathBuf>,
    oxts: Vec<PathBuf>,
    oxts_origin: Option<OxtsOrigin>,
    camera_info: Option<CameraInfo>,
    tf_static: Vec<StampedTransform>,
    poses: Vec<Isometry3<f64>>,
    pose_child_frame: &'static str,
}

/// Collects channels and events; channels are added in the bags' write order (`/tf_static`,
/// cloud, image, `camera_info`, fix, imu, odom) and that order breaks ties between equal stamps.
#[derive(Debug, Default)]
struct Builder {
    channels: Vec<Channel>,
    events: Vec<Event>,
    clouds: Vec<PathBuf>,
    images: Vec<PathBuf>,
    oxts: Vec<PathBuf>,
    oxts_origin: Option<OxtsOrigin>,
    camera_info: Option<CameraInfo>,
    tf_static: Vec<StampedTransform>,
    poses: Vec<Isometry3<f64>>,
    tf_channel: Option<u32>,
}

impl Builder {
    fn channel(&mut self, topic: &str, message_type: &str) -> u32 {
        let id = u32::try_from(self.channels.len()).unwrap_or(u32::MAX);
        self.channels.push(Channel {
            id,
            topic: topic.to_owned(),
            message_type: message_type.to_owned(),
            encoding: Encoding::Native,
            definition: None,
        });
        id
    }

    fn event(&mut self, stamp: Stamp, channel: u32, item: Item) {
        self.events.push(Event {
            stamp,
            channel,
            item,
        });
    }

    /// Reserves `/tf_static` (first channel) when there are transforms to publish.
    fn tf_static(&mut self, transforms: Vec<StampedTransform>) {
        if transforms.is_empty() {
            return;
        }
        self.tf_channel = Some(self.channel(TOPIC_TF_STATIC, "tf2_msgs/TFMessage"));
        self.tf_static = transforms;
    }

    fn finish(
        mut self,
        path: &Path,
        format: Format,
        pose_child_frame: &'static str,
    ) -> Result<KittiSource> {
        if self.channels.iter().all(|c| c.topic == TOPIC_TF_STATIC) {
            return Err(RecordingError::UnknownFormat {
                path: path.to_owned(),
                why: format!("a {} layout without any frame file", format.name()),
            });
        }
        // /tf_static once, at the first frame's stamp.
        if let Some(channel) = self.tf_channel {
            let first = self
                .events
                .iter()
                .map(|e| e.stamp)
                .min()
                .unwrap_or_default();
            for t in &mut self.tf_static {
                t.stamp = first;
            }
            self.event(first, channel, Item::TfStatic);
        }
        // Stable: one channel's frames stay in file order when stamps repeat.
        self.events.sort_by_key(|e| (e.stamp, e.channel));
        Ok(KittiSource {
            info: SourceInfo {
                format,
                path: path.to_owned(),
                size_bytes: size_on_disk(path),
                channels: self.channels,
            },
            events: self.events,
            clouds: self.clouds,
            images: self.images,
            oxts: self.oxts,
            oxts_origin: self.oxts_origin,
            camera_info: self.camera_info,
            tf_static: self.tf_static,
            poses: self.poses,
            pose_child_frame,
        })
    }
}

impl Source for KittiSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn messages<'s>(
        &'s self,
        selected: &[bool],
        _warnings: &WarningSink,
    ) -> Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's> {
        Box::new(Messages {
            source: self,
            selected: selected.to_vec(),
            next: 0,
            failed: false,
            oxts_cache: None,
        })
    }
}

impl KittiSource {
    /// Builds the value of one message, reading its file now.
    fn payload(&self, event: &Event, oxts_cache: &mut Option<(usize, Oxts)>) -> Result<Payload> {
        let stamp = event.stamp;
        Ok(match event.item {
            Item::TfStatic => Payload::Transforms(self.tf_static.clone()),
            Item::Cloud(i) => {
                let points = read_cloud(&self.clouds[i])?;
                Payload::PointCloud(PointCloud {
                    stamp,
                    frame_id: FRAME_VELO.to_owned(),
                    ring: rings_from_azimuth_wraps(&points),
                    points,
                    time_offset_s: None,
                })
            }
            Item::Image(i) => Payload::CompressedImage(CompressedImage {
                stamp,
                frame_id: FRAME_CAMERA.to_owned(),
                format: CompressedFormat::Png,
                data: read_capped(&self.images[i], MAX_MESSAGE_BYTES, "KITTI PNG image")?,
            }),
            Item::CameraInfo => {
                let mut info = self
                    .camera_info
                    .clone()
                    .expect("camera_info events are planned only with a template");
                info.stamp = stamp;
                Payload::CameraInfo(info)
            }
            Item::Fix(i) => Payload::Gnss(self.oxts_at(i, oxts_cache)?.gnss(stamp)),
            Item::Imu(i) => Payload::Imu(self.oxts_at(i, oxts_cache)?.imu(stamp)),
            Item::OxtsPose(i) => {
                let packet = self.oxts_at(i, oxts_cache)?;
                let origin = self
                    .oxts_origin
                    .expect("oxts poses are planned only with an origin");
                Payload::Odometry(packet.odometry(&origin, stamp))
            }
            Item::Pose(i) => Payload::Odometry(Odometry {
                stamp,
                frame_id: FRAME_WORLD.to_owned(),
                child_frame_id: self.pose_child_frame.to_owned(),
                pose: self.poses[i],
                linear_velocity_m_s: Vector3::zeros(),
                angular_velocity_rad_s: Vector3::zeros(),
            }),
        })
    }

    /// The packet of oxts frame `i`, read once for its fix, imu and pose messages.
    fn oxts_at(&self, i: usize, cache: &mut Option<(usize, Oxts)>) -> Result<Oxts> {
        if let Some((cached, packet)) = cache
            && *cached == i
        {
            return Ok(*packet);
        }
        let packet = Oxts::read(&self.oxts[i])?;
        *cache = Some((i, packet));
        Ok(packet)
    }
}

/// The time-ordered messages of the selected channels; stops after the first error.
struct Messages<'s> {
    source: &'s KittiSource,
    selected: Vec<bool>,
    next: usize,
    failed: bool,
    oxts_cache: Option<(usize, Oxts)>,
}

impl<'s> Iterator for Messages<'s> {
    type Item = Result<SourceMessage<'s>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            let event = *self.source.events.get(self.next)?;
            self.next += 1;
            if !self
                .selected
                .get(event.channel as usize)
                .copied()
                .unwrap_or(false)
            {
                continue;
            }
            return Some(match self.source.payload(&event, &mut self.oxts_cache) {
                Ok(payload) => Ok(SourceMessage {
                    channel: event.channel,
                    log_time: event.stamp,
                    offset: 0,
                    body: Body::Decoded(Box::new(payload)),
                }),
                Err(e) => {
                    self.failed = true;
                    Err(e)
                }
            });
        }
    }
}

/// A text-file error at a 1-based line.
fn bad_line(path: &Path, line: usize, what: impl Into<String>) -> RecordingError {
    RecordingError::BadTextFile {
        path: path.to_owned(),
        line,
        what: what.into(),
    }
}

/// Reads a whole file of at most `cap` bytes.
fn read_capped(path: &Path, cap: u64, what: &'static str) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| RecordingError::io(path, e))?;
    let len = file
        .metadata()
        .map_err(|e| RecordingError::io(path, e))?
        .len();
    if len > cap {
        return Err(RecordingError::TooLarge {
            path: path.to_owned(),
            what,
            offset: 0,
            declared: len,
            limit: cap,
        });
    }
    let mut buf = Vec::with_capacity(len as usize);
    // `take` keeps a file that grows after the size check within the cap.
    file.take(cap)
        .read_to_end(&mut buf)
        .map_err(|e| RecordingError::io(path, e))?;
    Ok(buf)
}

/// Reads a KITTI text file (calibration, timestamps, oxts, poses) within
/// [`MAX_TEXT_FILE_BYTES`]; invalid UTF-8 is an error naming its line.
fn read_text(path: &Path) -> Result<String> {
    let bytes = read_capped(path, MAX_TEXT_FILE_BYTES, "KITTI text file")?;
    String::from_utf8(bytes).map_err(|e| {
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = valid.split(|&b| b == b'\n').count();
        bad_line(path, line, "not UTF-8 text")
    })
}

/// A velodyne `.bin`: N×4 little-endian f32 (x, y, z, reflectance), copied as one block.
fn read_cloud(path: &Path) -> Result<Vec<PointXyzi>> {
    const POINT_BYTES: u64 = 16;
    let mut file = std::fs::File::open(path).map_err(|e| RecordingError::io(path, e))?;
    let len = file
        .metadata()
        .map_err(|e| RecordingError::io(path, e))?
        .len();
    if len % POINT_BYTES != 0 {
        return Err(RecordingError::Malformed {
            path: path.to_owned(),
            format: "KITTI velodyne scan",
            offset: len - len % POINT_BYTES,
            what: format!(
                "{len} bytes is not a whole number of 16-byte points (x, y, z, reflectance as f32)"
            ),
        });
    }
    let count = len / POINT_BYTES;
    if count > MAX_POINTS_PER_CLOUD {
        return Err(RecordingError::TooLarge {
            path: path.to_owned(),
            what: "KITTI velodyne scan",
            offset: 0,
            declared: len,
            limit: MAX_POINTS_PER_CLOUD * POINT_BYTES,
        });
    }
    let mut points = vec![PointXyzi::default(); count as usize];
    file.read_exact(bytemuck::cast_slice_mut(&mut points))
        .map_err(|e| RecordingError::io(path, e))?;
    // The file is little endian; on a little-endian host this compiles to nothing.
    for p in &mut points {
        for v in [&mut p.x, &mut p.y, &mut p.z, &mut p.intensity] {
            *v = f32::from_bits(u32::from_le(v.to_bits()));
        }
    }
    Ok(points)
}

/// Width and height from a PNG's IHDR chunk (the first 24 bytes), without decoding it.
fn png_dimensions(path: &Path) -> Result<(u32, u32)> {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    let mut head = [0u8; 24];
    let mut file = std::fs::File::open(path).map_err(|e| RecordingError::io(path, e))?;
    let malformed = |offset: u64, what: String| RecordingError::Malformed {
        path: path.to_owned(),
        format: "PNG",
        offset,
        what,
    };
    file.read_exact(&mut head)
        .map_err(|_| malformed(0, "shorter than a PNG signature and IHDR header".into()))?;
    if &head[..8] != SIGNATURE || &head[12..16] != b"IHDR" {
        return Err(malformed(
            0,
            "no PNG signature followed by an IHDR chunk".into(),
        ));
    }
    let be = |at: usize| u32::from_be_bytes([head[at], head[at + 1], head[at + 2], head[at + 3]]);
    let (width, height) = (be(16), be(20));
    for (offset, v) in [(16, width), (20, height)] {
        if v == 0 || v > MAX_IMAGE_DIMENSION {
            return Err(malformed(
                offset,
                format!("image dimension {v} outside 1..={MAX_IMAGE_DIMENSION}"),
            ));
        }
    }
    Ok((width, height))
}

/// Frame files of `dir` named `<digits>.<ext>`, sorted by their number. Other files are
/// ignored; a missing folder has no frames.
fn list_frames(dir: &Path, ext: &str) -> Result<Vec<(u64, PathBuf)>> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let entries = std::fs::read_dir(dir).map_err(|e| RecordingError::io(dir, e))?;
    let mut frames = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| RecordingError::io(dir, e))?;
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some(ext) {
            continue;
        }
        let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if let Ok(index) = stem.parse::<u64>() {
            frames.push((index, path));
        }
    }
    frames.sort();
    Ok(frames)
}
