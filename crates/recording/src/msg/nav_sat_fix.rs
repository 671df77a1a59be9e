//! `sensor_msgs/NavSatFix` into a [`GnssFix`].

use roadtruth_types::{FixStatus, GnssFix};

use super::DecodeError;
use super::wire::Wire;

/// Decodes a `sensor_msgs/NavSatFix`.
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<GnssFix, DecodeError> {
    let header = w.header()?;
    let status = FixStatus::from_ros(w.i8("status.status")?);
    let _service = w.u16("status.service")?;
    let latitude_deg = w.f64("latitude")?;
    let longitude_deg = w.f64("longitude")?;
    let altitude_m = w.f64("altitude")?;
    let position_covariance = w.f64_array::<9>("position_covariance")?;
    let covariance_type = w.u8("position_covariance_type")?;
    Ok(GnssFix {
        stamp: header.stamp,
        frame_id: header.frame_id,
        status,
        latitude_deg,
        longitude_deg,
        altitude_m,
        position_covariance,
        covariance_type,
    })
}
