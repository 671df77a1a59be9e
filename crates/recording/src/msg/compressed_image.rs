//! `sensor_msgs/CompressedImage` into a [`CompressedImage`] (decoded later, on demand).

use roadtruth_types::{CompressedFormat, CompressedImage};

use super::DecodeError;
use super::wire::Wire;

/// Decodes a `sensor_msgs/CompressedImage`.
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<CompressedImage, DecodeError> {
    let header = w.header()?;
    let format = w.string("format")?;
    let data = w.byte_seq("data")?;
    Ok(CompressedImage {
        stamp: header.stamp,
        frame_id: header.frame_id,
        format: format_from_ros(format),
        data: data.to_vec(),
    })
}

/// The container named by a `format` string such as `jpeg`, `png` or `rgb8; jpeg compressed bgr8`.
fn format_from_ros(format: &str) -> CompressedFormat {
    let lower = format.to_ascii_lowercase();
    if lower.contains("jpeg") || lower.contains("jpg") {
        CompressedFormat::Jpeg
    } else if lower.contains("png") {
        CompressedFormat::Png
    } else {
        CompressedFormat::Other(format.to_owned())
    }
}
