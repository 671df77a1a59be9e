//! `sensor_msgs/Image` into an [`Image`], with its geometry checked against its data.

use roadtruth_types::{Image, PixelEncoding};

use super::DecodeError;
use super::wire::Wire;
use crate::limits::MAX_IMAGE_DIMENSION;

/// Decodes a `sensor_msgs/Image`.
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<Image, DecodeError> {
    let header = w.header()?;
    let height = w.u32("height")?;
    let width = w.u32("width")?;
    let encoding_name = w.string("encoding")?;
    let is_bigendian = w.u8("is_bigendian")? != 0;
    let step = w.u32("step")?;
    let data = w.byte_seq("data")?;
    let encoding = PixelEncoding::from_ros(encoding_name).ok_or_else(|| DecodeError::Invalid {
        field: "encoding",
        what: format!("unsupported pixel encoding {encoding_name:?}"),
    })?;
    for (field, v) in [("width", width), ("height", height)] {
        if v > MAX_IMAGE_DIMENSION {
            return Err(DecodeError::TooLarge {
                field,
                offset: 0,
                declared: u64::from(v),
                limit: u64::from(MAX_IMAGE_DIMENSION),
            });
        }
    }
    let row_bytes = u64::from(width) * u64::from(encoding.bytes_per_pixel());
    if u64::from(step) < row_bytes {
        return Err(DecodeError::Invalid {
            field: "step",
            what: format!(
                "step {step} is smaller than width {width} × {} bytes per pixel = {row_bytes}",
                encoding.bytes_per_pixel()
            ),
        });
    }
    let needed = u64::from(step) * u64::from(height);
    if (data.len() as u64) < needed {
        return Err(DecodeError::Invalid {
            field: "data",
            what: format!(
                "data holds {} bytes, fewer than height {height} × step {step} = {needed}",
                data.len()
            ),
        });
    }
    Ok(Image {
        stamp: header.stamp,
        frame_id: header.frame_id,
        width,
        height,
        encoding,
        is_bigendian,
        step,
        data: data[..needed as usize].to_vec(),
    })
}
