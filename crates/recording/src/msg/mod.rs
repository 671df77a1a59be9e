//! Typed decoders of the ROS messages roadtruth reads, for both wire formats.
//!
//! Each message type lives in its own file and is written once, generic over [`wire::Wire`]
//! (ROS1 serialization or CDR), so the two encodings cannot drift apart.

mod camera_info;
mod compressed_image;
pub mod definition;
mod geometry;
mod image;
mod imu;
mod nav_sat_fix;
mod odometry;
mod point_cloud2;
mod tf;
mod velodyne_scan;
pub mod wire;

use std::sync::Arc;

use roadtruth_types::Header;

use crate::source::Encoding;
use crate::stream::Payload;
use crate::velodyne::Calibration;
use crate::velodyne::vlp16::Vlp16Options;
use wire::{Cdr, Ros1, Wire};

/// Why one message payload did not decode. Offsets are inside the payload.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The payload ends before a field.
    #[error(
        "payload truncated: {field} at payload offset {offset} needs {needed} bytes, {available} remain"
    )]
    Truncated {
        field: &'static str,
        offset: usize,
        needed: usize,
        available: usize,
    },
    /// A length or count is over its cap.
    #[error("{field} at payload offset {offset} declares {declared}, over the cap of {limit}")]
    TooLarge {
        field: &'static str,
        offset: usize,
        declared: u64,
        limit: u64,
    },
    /// A field holds a value that makes the message inconsistent.
    #[error("{field}: {what}")]
    Invalid { field: &'static str, what: String },
    /// roadtruth has no decoder for this type.
    #[error("no decoder for message type {0}")]
    UnsupportedType(String),
    /// The channel's encoding cannot carry this type.
    #[error("message type {message_type} cannot be decoded from {encoding:?}")]
    UnsupportedEncoding {
        message_type: String,
        encoding: Encoding,
    },
}

/// Settings decoders need beyond the bytes.
#[derive(Debug, Clone)]
pub struct DecodeOptions {
    /// Laser calibration for `velodyne_msgs/VelodyneScan`.
    pub velodyne: Arc<Calibration>,
}

/// The message types roadtruth decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    PointCloud2,
    Image,
    CompressedImage,
    CameraInfo,
    NavSatFix,
    Odometry,
    TfMessage,
    Imu,
    VelodyneScan,
}

impl Kind {
    /// From `pkg/Type` or `pkg/msg/Type`.
    pub(crate) fn from_type_name(message_type: &str) -> Option<Self> {
        let (package, rest) = message_type.split_once('/')?;
        let name = rest.strip_prefix("msg/").unwrap_or(rest);
        Some(match (package, name) {
            ("sensor_msgs", "PointCloud2") => Self::PointCloud2,
            ("sensor_msgs", "Image") => Self::Image,
            ("sensor_msgs", "CompressedImage") => Self::CompressedImage,
            ("sensor_msgs", "CameraInfo") => Self::CameraInfo,
            ("sensor_msgs", "NavSatFix") => Self::NavSatFix,
            ("sensor_msgs", "Imu") => Self::Imu,
            ("nav_msgs", "Odometry") => Self::Odometry,
            ("tf2_msgs", "TFMessage") => Self::TfMessage,
            ("velodyne_msgs", "VelodyneScan") => Self::VelodyneScan,
            _ => return None,
        })
    }
}

/// True when roadtruth has a decoder for `message_type` (either naming style).
#[must_use]
pub fn is_supported(message_type: &str) -> bool {
    Kind::from_type_name(message_type).is_some()
}

/// Decodes one payload of `message_type` in `encoding`. `topic` decides `/tf_static`.
pub fn decode(
    message_type: &str,
    encoding: Encoding,
    topic: &str,
    bytes: &[u8],
    options: &DecodeOptions,
) -> Result<Payload, DecodeError> {
    let kind = Kind::from_type_name(message_type)
        .ok_or_else(|| DecodeError::UnsupportedType(message_type.to_owned()))?;
    let is_static = topic == "/tf_static";
    match encoding {
        Encoding::Ros1 => decode_kind(kind, &mut Ros1::new(bytes), is_static, options),
        Encoding::Cdr => decode_kind(kind, &mut Cdr::new(bytes)?, is_static, options),
        Encoding::Native => Err(DecodeError::UnsupportedEncoding {
            message_type: message_type.to_owned(),
            encoding,
        }),
    }
}

fn decode_kind<'a, W: Wire<'a>>(
    kind: Kind,
    w: &mut W,
    is_static: bool,
    options: &DecodeOptions,
) -> Result<Payload, DecodeError> {
    Ok(match kind {
        Kind::PointCloud2 => Payload::PointCloud(point_cloud2::read(w)?),
        Kind::Image => Payload::Image(image::read(w)?),
        Kind::CompressedImage => Payload::CompressedImage(compressed_image::read(w)?),
        Kind::CameraInfo => Payload::CameraInfo(camera_info::read(w)?),
        Kind::NavSatFix => Payload::Gnss(nav_sat_fix::read(w)?),
        Kind::Odometry => Payload::Odometry(odometry::read(w)?),
        Kind::TfMessage => Payload::Transforms(tf::read(w, is_static)?),
        Kind::Imu => Payload::Imu(imu::read(w)?),
        Kind::VelodyneScan => Payload::PointCloud(velodyne_scan::read(
            w,
            &options.velodyne,
            &Vlp16Options::default(),
        )?),
    })
}

/// The header of a payload, read without decoding the rest (for TF: the first transform's).
/// `None` for types roadtruth does not decode, a TF message without transforms, or a payload
/// too short to hold a header.
#[must_use]
pub fn header(message_type: &str, encoding: Encoding, bytes: &[u8]) -> Option<Header> {
    fn read<'a, W: Wire<'a>>(kind: Kind, w: &mut W) -> Option<Header> {
        if kind == Kind::TfMessage && w.seq_len("transforms", 72).ok()? == 0 {
            return None;
        }
        w.header().ok()
    }
    let kind = Kind::from_type_name(message_type)?;
    match encoding {
        Encoding::Ros1 => read(kind, &mut Ros1::new(bytes)),
        Encoding::Cdr => read(kind, &mut Cdr::new(bytes).ok()?),
        Encoding::Native => None,
    }
}
