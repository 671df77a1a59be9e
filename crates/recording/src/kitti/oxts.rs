//! OXTS RT3003 packets of KITTI raw drives (`oxts/data/*.txt`, 30 values a line) and the
//! messages the bags derive from them: `NavSatFix`, `Imu` and the devkit's `/odom` pose.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use roadtruth_types::{FixStatus, GnssFix, Imu, Odometry, Stamp};

use super::calib::canonical;
use super::{FRAME_IMU, FRAME_WORLD, bad_line, read_text};
use crate::error::Result;

/// Values on one oxts line (see KITTI's `oxts/dataformat.txt`).
const OXTS_VALUES: usize = 30;
/// WGS84 equatorial radius the devkit's Mercator projection uses.
const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// The oxts fields roadtruth uses (angles in radians, velocities in m/s, rates in rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Oxts {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    /// Forward, leftward, upward velocity (vf, vl, vu).
    pub velocity_flu: Vector3<f64>,
    /// Forward, leftward, upward acceleration (af, al, au).
    pub acceleration_flu: Vector3<f64>,
    /// Angular rate about the forward, leftward, upward axes (wf, wl, wu).
    pub angular_rate_flu: Vector3<f64>,
}

impl Oxts {
    /// Reads one packet file: its first non-blank line must hold exactly 30 numbers.
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        let Some((i, line)) = text.lines().enumerate().find(|(_, l)| !l.trim().is_empty()) else {
            return Err(bad_line(path, 1, "empty oxts file (expected 30 numbers)"));
        };
        let line_no = i + 1;
        let mut v = [0.0; OXTS_VALUES];
        let mut count = 0;
        for word in line.split_whitespace() {
            let Some(x) = word.parse::<f64>().ok().filter(|x| x.is_finite()) else {
                return Err(bad_line(
                    path,
                    line_no,
                    format!(
                        "oxts value {} {:?} is not a finite number",
                        count + 1,
                        super::calib::clip(word)
                    ),
                ));
            };
            if let Some(slot) = v.get_mut(count) {
                *slot = x;
            }
            count += 1;
        }
        if count != OXTS_VALUES {
            return Err(bad_line(
                path,
                line_no,
                format!("expected {OXTS_VALUES} oxts values, found {count}"),
            ));
        }
        Ok(Self {
            lat_deg: v[0],
            lon_deg: v[1],
            alt_m: v[2],
            roll: v[3],
            pitch: v[4],
            yaw: v[5],
            velocity_flu: Vector3::new(v[8], v[9], v[10]),
            acceleration_flu: Vector3::new(v[14], v[15], v[16]),
            angular_rate_flu: Vector3::new(v[20], v[21], v[22]),
        })
    }

    /// Absolute ENU attitude R = Rz(yaw)·Ry(pitch)·Rx(roll).
    pub(crate) fn attitude(&self) -> UnitQuaternion<f64> {
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw);
        let ry = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.pitch);
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.roll);
        canonical(rz * ry * rx)
    }

    /// The devkit's Mercator position (tx, ty, alt) with scale `s = cos(lat₀)`.
    fn mercator(&self, scale: f64) -> Vector3<f64> {
        let tx = scale * EARTH_RADIUS_M * self.lon_deg.to_radians();
        let ty = scale
            * EARTH_RADIUS_M
            * ((90.0 + self.lat_deg) * std::f64::consts::PI / 360.0)
                .tan()
                .ln();
        Vector3::new(tx, ty, self.alt_m)
    }

    /// `sensor_msgs/NavSatFix` as the bags write it: `STATUS_FIX`, zero covariance of unknown type.
    pub(crate) fn gnss(&self, stamp: Stamp) -> GnssFix {
        GnssFix {
            stamp,
            frame_id: FRAME_IMU.to_owned(),
            status: FixStatus::Fix,
            latitude_deg: self.lat_deg,
            longitude_deg: self.lon_deg,
            altitude_m: self.alt_m,
            position_covariance: [0.0; 9],
            covariance_type: 0,
        }
    }

    /// `sensor_msgs/Imu` as the bags write it: absolute attitude, (wf, wl, wu), (af, al, au).
    pub(crate) fn imu(&self, stamp: Stamp) -> Imu {
        Imu {
            stamp,
            frame_id: FRAME_IMU.to_owned(),
            orientation: Some(self.attitude()),
            angular_velocity_rad_s: self.angular_rate_flu,
            linear_acceleration_m_s2: self.acceleration_flu,
        }
    }

    /// `nav_msgs/Odometry`: the pose of `imu_link` in `world` relative to `origin` (frame 0), with
    /// the twist in the child frame.
    pub(crate) fn odometry(&self, origin: &OxtsOrigin, stamp: Stamp) -> Odometry {
        let q0_inv = origin.attitude.inverse();
        // T₀⁻¹·Tᵢ written out so the ~1e6 m Mercator coordinates are subtracted before
        // rotating (the same order as the bags' writer, avoiding cancellation error).
        let t = q0_inv * (self.mercator(origin.scale) - origin.position);
        let q = canonical(q0_inv * self.attitude());
        Odometry {
            stamp,
            frame_id: FRAME_WORLD.to_owned(),
            child_frame_id: FRAME_IMU.to_owned(),
            pose: Isometry3::from_parts(Translation3::from(t), q),
            linear_velocity_m_s: self.velocity_flu,
            angular_velocity_rad_s: self.angular_rate_flu,
        }
    }
}

/// The first packet of a drive, which every `/odom` pose is relative to (KITTI devkit
/// `convertOxtsToPose`: Mercator scale from frame 0's latitude, `Tᵢ ← T₀⁻¹·Tᵢ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OxtsOrigin {
    scale: f64,
    position: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
}

impl OxtsOrigin {
    /// The origin frame 0's packet defines.
    pub(crate) fn new(first: &Oxts) -> Self {
        let scale = first.lat_deg.to_radians().cos();
        Self {
            scale,
            position: first.mercator(scale),
            attitude: first.attitude(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(values: &[f64]) -> String {
        values
            .iter()
            .map(f64::to_string)
            .collect::<Vec<_>>()
            .join(" ")
    }

    fn read(text: &str) -> Result<Oxts> {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("0000000000.txt");
        std::fs::write(&path, text).expect("write");
        Oxts::read(&path)
    }

    #[test]
    fn a_packet_with_29_values_names_the_line() {
        let err = read(&format!("\n{}\n", packet(&[1.0; 29]))).expect_err("29 values");
        let msg = err.to_string();
        assert!(msg.contains("line 2") && msg.contains("found 29"), "{msg}");
    }

    #[test]
    fn the_first_frame_is_the_identity_pose_and_moving_east_is_plus_x() {
        let mut v = [0.0; 30];
        v[0] = 49.0;
        v[1] = 8.0;
        let first = read(&packet(&v)).expect("reads");
        v[1] = 8.0 + 1e-5;
        let east = read(&packet(&v)).expect("reads");
        let origin = OxtsOrigin::new(&first);
        let o0 = first.odometry(&origin, Stamp(0));
        assert!(o0.pose.translation.vector.norm() < 1e-9);
        assert!(o0.pose.rotation.angle() < 1e-12);
        let t = east.odometry(&origin, Stamp(1)).pose.translation.vector;
        // 1e-5° of longitude at 49° N is 0.7303 m (Mercator scale cos 49°).
        assert!((t.x - 0.730_32).abs() < 1e-4 && t.y.abs() < 1e-6, "{t:?}");
    }

    #[test]
    fn attitude_is_yaw_pitch_roll_applied_roll_first() {
        let mut v = [0.0; 30];
        v[3] = 0.1;
        v[4] = -0.2;
        v[5] = 1.5;
        let o = read(&packet(&v)).expect("reads");
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 1.5);
        assert!(o.attitude().angle_to(&q) < 1e-12);
    }
}
