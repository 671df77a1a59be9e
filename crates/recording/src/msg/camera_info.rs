//! `sensor_msgs/CameraInfo` into a [`CameraInfo`] (ROS1 names the matrices D K R P, ROS2 d k r p;
//! the layout is the same).

use roadtruth_types::{CameraInfo, DistortionModel};

use super::DecodeError;
use super::wire::Wire;

/// Decodes a `sensor_msgs/CameraInfo` (binning and ROI are checked, not kept).
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<CameraInfo, DecodeError> {
    let header = w.header()?;
    let height = w.u32("height")?;
    let width = w.u32("width")?;
    let distortion_model = DistortionModel::from_ros(w.string("distortion_model")?);
    let d = w.f64_seq("D")?;
    let k = w.f64_array::<9>("K")?;
    let r = w.f64_array::<9>("R")?;
    let p = w.f64_array::<12>("P")?;
    // Read so a payload cut short anywhere is reported, not half-decoded.
    let _binning = (w.u32("binning_x")?, w.u32("binning_y")?);
    let _roi = (
        w.u32("roi.x_offset")?,
        w.u32("roi.y_offset")?,
        w.u32("roi.height")?,
        w.u32("roi.width")?,
        w.bool("roi.do_rectify")?,
    );
    Ok(CameraInfo {
        stamp: header.stamp,
        frame_id: header.frame_id,
        width,
        height,
        distortion_model,
        d,
        k,
        r,
        p,
    })
}
