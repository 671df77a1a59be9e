use serde::{Deserialize, Serialize};

use crate::Stamp;

/// Lens distortion model of a camera (sensor_msgs/CameraInfo `distortion_model`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DistortionModel {
    /// Brown–Conrady k1 k2 p1 p2 k3.
    PlumbBob,
    /// k1 k2 p1 p2 k3 k4 k5 k6.
    RationalPolynomial,
    /// Fisheye k1 k2 k3 k4.
    Equidistant,
    /// No distortion coefficients given.
    None,
    /// A model roadtruth does not know, kept by name.
    Other(String),
}

impl DistortionModel {
    /// Parses the ROS name (`plumb_bob`, `rational_polynomial`, `equidistant`, `fisheye`).
    #[must_use]
    pub fn from_ros(name: &str) -> Self {
        match name {
            "plumb_bob" => Self::PlumbBob,
            "rational_polynomial" => Self::RationalPolynomial,
            "equidistant" | "fisheye" => Self::Equidistant,
            "" => Self::None,
            other => Self::Other(other.to_owned()),
        }
    }
}

/// Intrinsics of one camera, as sensor_msgs/CameraInfo carries them (row-major matrices).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub stamp: Stamp,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub distortion_model: DistortionModel,
    pub d: Vec<f64>,
    /// Intrinsic matrix of the raw image.
    pub k: [f64; 9],
    /// Rectification rotation.
    pub r: [f64; 9],
    /// Projection matrix of the rectified image.
    pub p: [f64; 12],
}
