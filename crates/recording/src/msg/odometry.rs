//! `nav_msgs/Odometry` into an [`Odometry`] (covariances are read past, not kept).

use roadtruth_types::Odometry;

use super::DecodeError;
use super::geometry::{pose, vector3};
use super::wire::Wire;

/// Decodes a `nav_msgs/Odometry`.
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<Odometry, DecodeError> {
    let header = w.header()?;
    let child_frame_id = w.string("child_frame_id")?.to_owned();
    let pose = pose(w, "pose.pose")?;
    let _ = w.f64_array::<36>("pose.covariance")?;
    let linear_velocity_m_s = vector3(w, "twist.twist.linear")?;
    let angular_velocity_rad_s = vector3(w, "twist.twist.angular")?;
    let _ = w.f64_array::<36>("twist.covariance")?;
    Ok(Odometry {
        stamp: header.stamp,
        frame_id: header.frame_id,
        child_frame_id,
        pose,
        linear_velocity_m_s,
        angular_velocity_rad_s,
    })
}
