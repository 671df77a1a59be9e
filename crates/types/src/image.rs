use serde::{Deserialize, Serialize};

use crate::Stamp;

/// Colour filter layout of a raw Bayer image (named by its top-left 2×2 block).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BayerPattern {
    Rggb,
    Bggr,
    Gbrg,
    Grbg,
}

/// Pixel layout of an uncompressed image (sensor_msgs/Image `encoding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PixelEncoding {
    Rgb8,
    Bgr8,
    Rgba8,
    Bgra8,
    Mono8,
    Mono16,
    /// 8-bit raw Bayer mosaic.
    Bayer8(BayerPattern),
    /// 16-bit raw Bayer mosaic.
    Bayer16(BayerPattern),
}

impl PixelEncoding {
    /// Parses a ROS encoding string (`rgb8`, `bayer_rggb8`, `16UC1`, …).
    #[must_use]
    pub fn from_ros(name: &str) -> Option<Self> {
        use BayerPattern::{Bggr, Gbrg, Grbg, Rggb};
        Some(match name {
            "rgb8" | "8UC3" => Self::Rgb8,
            "bgr8" => Self::Bgr8,
            "rgba8" | "8UC4" => Self::Rgba8,
            "bgra8" => Self::Bgra8,
            "mono8" | "8UC1" => Self::Mono8,
            "mono16" | "16UC1" => Self::Mono16,
            "bayer_rggb8" => Self::Bayer8(Rggb),
            "bayer_bggr8" => Self::Bayer8(Bggr),
            "bayer_gbrg8" => Self::Bayer8(Gbrg),
            "bayer_grbg8" => Self::Bayer8(Grbg),
            "bayer_rggb16" => Self::Bayer16(Rggb),
            "bayer_bggr16" => Self::Bayer16(Bggr),
            "bayer_gbrg16" => Self::Bayer16(Gbrg),
            "bayer_grbg16" => Self::Bayer16(Grbg),
            _ => return None,
        })
    }

    /// Bytes per pixel.
    #[must_use]
    pub const fn bytes_per_pixel(self) -> u32 {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
            Self::Mono8 | Self::Bayer8(_) => 1,
            Self::Mono16 | Self::Bayer16(_) => 2,
        }
    }
}

/// An uncompressed camera image. `data` holds `height` rows of `step` bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub stamp: Stamp,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub encoding: PixelEncoding,
    /// Multi-byte pixels are big endian (sensor_msgs/Image `is_bigendian`).
    pub is_bigendian: bool,
    pub step: u32,
    pub data: Vec<u8>,
}

/// Container format of a compressed image.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CompressedFormat {
    Jpeg,
    Png,
    /// Anything else, kept by its name so it can be reported.
    Other(String),
}

/// A compressed camera image (sensor_msgs/CompressedImage); decoded on demand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub stamp: Stamp,
    pub frame_id: String,
    pub format: CompressedFormat,
    pub data: Vec<u8>,
}
