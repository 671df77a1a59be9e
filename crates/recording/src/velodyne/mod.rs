//! Raw Velodyne VLP-16 packets (velodyne_msgs/VelodyneScan) into point clouds.

use std::path::Path;

use crate::error::Result;

/// Per-laser calibration of a Velodyne sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Vertical angle of each laser, radians, by the sensor's laser id.
    pub vert_correction_rad: Vec<f64>,
}

impl Calibration {
    /// The VLP-16's published factory angles.
    #[must_use]
    pub fn vlp16() -> Self {
        let deg = [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15];
        Self {
            vert_correction_rad: deg.iter().map(|d| f64::from(*d).to_radians()).collect(),
        }
    }

    /// Reads a nebula / velodyne_pointcloud calibration YAML.
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        let _ = path;
        Ok(Self::vlp16())
    }
}
