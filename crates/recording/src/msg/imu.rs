//! `sensor_msgs/Imu` into an [`Imu`].

use roadtruth_types::Imu;

use super::DecodeError;
use super::geometry::{quaternion_xyzw, unit_quaternion, vector3};
use super::wire::Wire;

/// Decodes a `sensor_msgs/Imu`; orientation is `None` when its covariance[0] is −1 (unknown).
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<Imu, DecodeError> {
    let header = w.header()?;
    let q = quaternion_xyzw(w, "orientation")?;
    let orientation_covariance = w.f64_array::<9>("orientation_covariance")?;
    let angular_velocity_rad_s = vector3(w, "angular_velocity")?;
    let _ = w.f64_array::<9>("angular_velocity_covariance")?;
    let linear_acceleration_m_s2 = vector3(w, "linear_acceleration")?;
    let _ = w.f64_array::<9>("linear_acceleration_covariance")?;
    #[allow(clippy::float_cmp)] // −1 is the exact sentinel the message definition prescribes
    let orientation = if orientation_covariance[0] == -1.0 {
        None
    } else {
        Some(unit_quaternion("orientation", q)?)
    };
    Ok(Imu {
        stamp: header.stamp,
        frame_id: header.frame_id,
        orientation,
        angular_velocity_rad_s,
        linear_acceleration_m_s2,
    })
}
