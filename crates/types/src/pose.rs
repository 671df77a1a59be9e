use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::Stamp;

/// The std_msgs/Header fields roadtruth uses.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Stamp,
    pub frame_id: String,
}

/// A transform between two named frames: `parent_from_child` maps points in `child_frame`
/// into `parent_frame` (the ROS TF convention: the pose of the child in the parent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StampedTransform {
    pub stamp: Stamp,
    pub parent_frame: String,
    pub child_frame: String,
    pub parent_from_child: Isometry3<f64>,
    /// True for `/tf_static` (valid at all times).
    pub is_static: bool,
}

/// nav_msgs/Odometry: the pose of `child_frame` in `frame_id`, and the twist in the child frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub stamp: Stamp,
    pub frame_id: String,
    pub child_frame_id: String,
    pub pose: Isometry3<f64>,
    pub linear_velocity_m_s: Vector3<f64>,
    pub angular_velocity_rad_s: Vector3<f64>,
}

/// sensor_msgs/NavSatStatus `status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FixStatus {
    NoFix,
    Fix,
    SbasFix,
    GbasFix,
    /// A value outside the message definition, kept.
    Unknown(i8),
}

impl FixStatus {
    /// From the ROS integer.
    #[must_use]
    pub fn from_ros(v: i8) -> Self {
        match v {
            -1 => Self::NoFix,
            0 => Self::Fix,
            1 => Self::SbasFix,
            2 => Self::GbasFix,
            other => Self::Unknown(other),
        }
    }

    /// True when the receiver reports a position.
    #[must_use]
    pub fn has_fix(self) -> bool {
        matches!(self, Self::Fix | Self::SbasFix | Self::GbasFix)
    }
}

/// A GNSS position (sensor_msgs/NavSatFix), WGS84.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GnssFix {
    pub stamp: Stamp,
    pub frame_id: String,
    pub status: FixStatus,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub altitude_m: f64,
    /// ENU covariance in m², row-major.
    pub position_covariance: [f64; 9],
    pub covariance_type: u8,
}

/// An inertial measurement (sensor_msgs/Imu).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    pub stamp: Stamp,
    pub frame_id: String,
    /// `None` when the message says orientation is unknown (covariance[0] == −1).
    pub orientation: Option<UnitQuaternion<f64>>,
    pub angular_velocity_rad_s: Vector3<f64>,
    pub linear_acceleration_m_s2: Vector3<f64>,
}
