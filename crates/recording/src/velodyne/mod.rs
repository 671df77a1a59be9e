//! Raw Velodyne VLP-16 packets (`velodyne_msgs/VelodyneScan`) into point clouds: the laser
//! calibration ([`Calibration`], from nebula / `velodyne_pointcloud` YAML) and the packet
//! decoder ([`vlp16`]).

pub mod vlp16;

use std::path::Path;

use serde::Deserialize;

use crate::error::{RecordingError, Result};
use crate::limits::MAX_TEXT_FILE_BYTES;

/// Most lasers a calibration may list (the HDL-64E has 64; anything more is not a Velodyne).
const MAX_LASERS: usize = 128;

/// Correction of one laser, as `velodyne_pointcloud` / nebula calibration files give it.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserCorrection {
    /// Horizontal angle added by the laser's mounting, subtracted from the azimuth (radians).
    pub rot_correction_rad: f64,
    /// Elevation of the beam (radians, positive up).
    pub vert_correction_rad: f64,
    /// Added to every measured distance (metres).
    pub dist_correction_m: f64,
    /// Vertical offset of the laser from the sensor origin (metres).
    pub vert_offset_correction_m: f64,
    /// Horizontal offset of the laser from the sensor origin (metres).
    pub horiz_offset_correction_m: f64,
}

impl LaserCorrection {
    fn at_elevation_deg(deg: f64) -> Self {
        Self {
            rot_correction_rad: 0.0,
            vert_correction_rad: deg.to_radians(),
            dist_correction_m: 0.0,
            vert_offset_correction_m: 0.0,
            horiz_offset_correction_m: 0.0,
        }
    }
}

/// Per-laser calibration of a Velodyne sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Corrections indexed by the sensor's laser id.
    pub lasers: Vec<LaserCorrection>,
    /// Metres per distance count (0.002 for the VLP-16).
    pub distance_resolution_m: f64,
    /// Ring of each laser id: 0 is the lowest beam.
    rings: Vec<u16>,
}

impl Calibration {
    /// The VLP-16's published factory angles.
    #[must_use]
    pub fn vlp16() -> Self {
        let deg = [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15];
        Self::new(
            deg.iter()
                .map(|d| LaserCorrection::at_elevation_deg(f64::from(*d)))
                .collect(),
            0.002,
        )
    }

    /// A calibration from corrections indexed by laser id; rings follow the elevations.
    #[must_use]
    pub fn new(lasers: Vec<LaserCorrection>, distance_resolution_m: f64) -> Self {
        let mut order: Vec<usize> = (0..lasers.len()).collect();
        order.sort_by(|&a, &b| {
            lasers[a]
                .vert_correction_rad
                .total_cmp(&lasers[b].vert_correction_rad)
        });
        let mut rings = vec![0u16; lasers.len()];
        for (ring, &laser) in order.iter().enumerate() {
            rings[laser] = ring as u16;
        }
        Self {
            lasers,
            distance_resolution_m,
            rings,
        }
    }

    /// Ring (0 = lowest beam) of a laser id.
    #[must_use]
    pub fn ring(&self, laser_id: usize) -> Option<u16> {
        self.rings.get(laser_id).copied()
    }

    /// Reads a nebula / `velodyne_pointcloud` calibration YAML (`lasers:` with `laser_id`,
    /// `rot_correction`, `vert_correction`, `dist_correction`, offsets; `num_lasers`;
    /// `distance_resolution`).
    #[allow(clippy::result_large_err)] // the crate's one error type, as every reader returns
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(|e| RecordingError::io(path, e))?;
        if meta.len() > MAX_TEXT_FILE_BYTES {
            return Err(RecordingError::TooLarge {
                path: path.to_owned(),
                what: "calibration file",
                offset: 0,
                declared: meta.len(),
                limit: MAX_TEXT_FILE_BYTES,
            });
        }
        let text = std::fs::read_to_string(path).map_err(|e| RecordingError::io(path, e))?;
        Self::from_yaml_str(&text).map_err(|(line, what)| RecordingError::BadTextFile {
            path: path.to_owned(),
            line,
            what,
        })
    }

    /// Parses calibration YAML text; errors carry the line (0 when unknown) and what is wrong.
    pub fn from_yaml_str(text: &str) -> std::result::Result<Self, (usize, String)> {
        let file: YamlFile = serde_yaml_ng::from_str(text).map_err(|e| {
            (
                e.location().map_or(0, |l| l.line()),
                format!("not a Velodyne calibration: {e}"),
            )
        })?;
        let n = file.lasers.len();
        if n == 0 || n > MAX_LASERS {
            return Err((0, format!("{n} lasers listed, expected 1..={MAX_LASERS}")));
        }
        if let Some(declared) = file.num_lasers
            && declared != n
        {
            return Err((
                0,
                format!("num_lasers is {declared} but {n} lasers are listed"),
            ));
        }
        let mut lasers: Vec<Option<LaserCorrection>> = vec![None; n];
        for l in &file.lasers {
            let slot = lasers
                .get_mut(l.laser_id)
                .ok_or_else(|| (0, format!("laser_id {} is outside 0..{n}", l.laser_id)))?;
            if slot.is_some() {
                return Err((0, format!("laser_id {} is listed twice", l.laser_id)));
            }
            let values = [
                l.rot_correction,
                l.vert_correction,
                l.dist_correction,
                l.vert_offset_correction,
                l.horiz_offset_correction,
            ];
            if values.iter().any(|v| !v.is_finite()) {
                return Err((
                    0,
                    format!("laser_id {} has a non-finite correction", l.laser_id),
                ));
            }
            *slot = Some(LaserCorrection {
                rot_correction_rad: l.rot_correction,
                vert_correction_rad: l.vert_correction,
                dist_correction_m: l.dist_correction,
                vert_offset_correction_m: l.vert_offset_correction,
                horiz_offset_correction_m: l.horiz_offset_correction,
            });
        }
        let lasers: Vec<LaserCorrection> = lasers.into_iter().flatten().collect();
        let resolution = file.distance_resolution.unwrap_or(0.002);
        if !(resolution.is_finite() && resolution > 0.0 && resolution < 1.0) {
            return Err((
                0,
                format!("distance_resolution {resolution} is not a length in metres"),
            ));
        }
        Ok(Self::new(lasers, resolution))
    }
}

#[derive(Debug, Deserialize)]
struct YamlFile {
    lasers: Vec<YamlLaser>,
    num_lasers: Option<usize>,
    distance_resolution: Option<f64>,
}

#[derive(Debug, Deserialize)]
struct YamlLaser {
    laser_id: usize,
    #[serde(default)]
    rot_correction: f64,
    vert_correction: f64,
    #[serde(default)]
    dist_correction: f64,
    #[serde(default)]
    vert_offset_correction: f64,
    #[serde(default)]
    horiz_offset_correction: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vlp16_rings_run_from_the_lowest_beam_up() {
        let c = Calibration::vlp16();
        assert_eq!(c.ring(0), Some(0)); // −15°
        assert_eq!(c.ring(15), Some(15)); // +15°
        assert_eq!(c.ring(1), Some(8)); // +1°
        assert_eq!(c.ring(14), Some(7)); // −1°
        assert_eq!(c.ring(16), None);
    }

    #[test]
    fn yaml_with_a_duplicate_laser_id_is_refused() {
        let text = "lasers:\n - {laser_id: 0, vert_correction: 0.1}\n - {laser_id: 0, vert_correction: 0.2}\n";
        let err = Calibration::from_yaml_str(text).expect_err("duplicate id");
        assert!(err.1.contains("listed twice"), "{}", err.1);
    }
}
