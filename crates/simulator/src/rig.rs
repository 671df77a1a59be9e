//! Where the sensors sit on the vehicle and the camera's intrinsics (the paper's §III-A):
//! a VLP-16 on the roof pitched 7° down, a front camera pitched 15° down with ~100° of
//! horizontal field of view.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

/// A pinhole camera without distortion. Pixel (u, v) is the ray through
/// `((u − cx)/fx, (v − cy)/fy, 1)` in the optical frame (OpenCV convention: the centre of the
/// top-left pixel is (0, 0)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pinhole {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Pinhole {
    /// Square pixels with `hfov_deg` across the width, principal point at the centre.
    #[must_use]
    pub fn with_hfov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let f = f64::from(width) / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: (f64::from(width) - 1.0) / 2.0,
            cy: (f64::from(height) - 1.0) / 2.0,
        }
    }

    /// The (unnormalised) optical-frame ray of a pixel.
    #[must_use]
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Projects an optical-frame point; `None` behind the camera. Not clipped to the image.
    #[must_use]
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-9).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
}

/// The sensor mounting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rig {
    pub base_from_lidar: Isometry3<f64>,
    /// base_link ← camera optical frame (x right, y down, z forward).
    pub base_from_camera: Isometry3<f64>,
    pub base_from_gnss: Isometry3<f64>,
    pub camera: Pinhole,
}

/// Lidar pitch (°, nose down).
pub const LIDAR_PITCH_DEG: f64 = 7.0;
/// Lidar height above the road (m).
pub const LIDAR_HEIGHT_M: f64 = 1.9;
/// Heights the rig supports (m).
pub const LIDAR_HEIGHTS_M: (f64, f64) = (1.5, 2.5);
/// The lidar yaw that gives a nuScenes-style lidar frame (x right, y forward) (°).
pub const NUSCENES_LIDAR_YAW_DEG: f64 = -90.0;

/// How the lidar sits on the vehicle, 0.4 m ahead of `base_link`.
///
/// The sensor is first turned by `yaw_deg` about its vertical axis, counter-clockwise seen
/// from above (right-handed about z up: at +90° the lidar's +x points to the vehicle's left,
/// at −90° to its right), then the whole mount is pitched `pitch_deg` nose down about the
/// vehicle's lateral axis, so the tilt is always towards the vehicle's front. nuScenes' lidar
/// frame (x right, y forward) is `yaw_deg` = −90 ([`NUSCENES_LIDAR_YAW_DEG`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct LidarMount {
    /// Yaw of the sensor on the vehicle (°, counter-clockwise seen from above).
    pub yaw_deg: f64,
    /// Pitch of the mount (°, positive tilts the front down).
    pub pitch_deg: f64,
    /// Height of the sensor's origin above the road (m, 1.5–2.5).
    pub height_m: f64,
}

impl Default for LidarMount {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            pitch_deg: LIDAR_PITCH_DEG,
            height_m: LIDAR_HEIGHT_M,
        }
    }
}
/// Camera pitch (°, nose down).
pub const CAMERA_PITCH_DEG: f64 = 15.0;
/// Camera horizontal field of view (°).
pub const CAMERA_HFOV_DEG: f64 = 100.0;

impl Rig {
    /// The paper's rig with a camera of `width` × `height` pixels.
    #[must_use]
    pub fn paper(width: u32, height: u32) -> Self {
        Self::with_lidar(width, height, &LidarMount::default())
    }

    /// The paper's rig with the lidar mounted as `mount` says.
    #[must_use]
    pub fn with_lidar(width: u32, height: u32, mount: &LidarMount) -> Self {
        // A positive rotation about y turns the forward axis downwards.
        let pitch = |deg: f64| UnitQuaternion::from_euler_angles(0.0, f64::to_radians(deg), 0.0);
        // Columns: the optical x, y, z axes in body axes.
        let optical = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
        ));
        Self {
            base_from_lidar: Isometry3::from_parts(
                Translation3::new(0.4, 0.0, mount.height_m),
                if mount.yaw_deg == 0.0 {
                    pitch(mount.pitch_deg)
                } else {
                    pitch(mount.pitch_deg)
                        * UnitQuaternion::from_euler_angles(0.0, 0.0, mount.yaw_deg.to_radians())
                },
            ),
            base_from_camera: Isometry3::from_parts(
                Translation3::new(1.6, 0.0, 1.45),
                pitch(CAMERA_PITCH_DEG) * optical,
            ),
            base_from_gnss: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 1.95),
                UnitQuaternion::identity(),
            ),
            camera: Pinhole::with_hfov(width, height, CAMERA_HFOV_DEG),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_camera_looks_forward_and_15_degrees_down() {
        let rig = Rig::paper(960, 604);
        let centre = rig.base_from_camera.rotation * Vector3::z();
        assert!((centre.z + CAMERA_PITCH_DEG.to_radians().sin()).abs() < 1e-12);
        assert!(centre.x > 0.96);
        let right = rig.base_from_camera.rotation * Vector3::x();
        assert!((right - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let lidar_x = rig.base_from_lidar.rotation * Vector3::x();
        assert!((lidar_x.z + LIDAR_PITCH_DEG.to_radians().sin()).abs() < 1e-12);
        let c = rig.camera;
        let (u, v) = c.project(&c.ray(100.0, 50.0)).expect("in front");
        assert!((u - 100.0).abs() < 1e-9 && (v - 50.0).abs() < 1e-9);
        assert!((c.fx - 402.77).abs() < 0.01);
    }

    #[test]
    fn the_nuscenes_yaw_puts_lidar_x_to_the_right_and_y_forward() {
        let mount = LidarMount {
            yaw_deg: NUSCENES_LIDAR_YAW_DEG,
            pitch_deg: 0.0,
            height_m: 2.1,
        };
        let rig = Rig::with_lidar(960, 604, &mount);
        let x = rig.base_from_lidar.rotation * Vector3::x();
        let y = rig.base_from_lidar.rotation * Vector3::y();
        assert!((x - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12, "{x}");
        assert!((y - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{y}");
        assert!((rig.base_from_lidar.translation.z - 2.1).abs() < 1e-12);
        // Pitched, the tilt stays towards the vehicle's front whatever the yaw.
        let pitched = Rig::with_lidar(
            960,
            604,
            &LidarMount {
                pitch_deg: 7.0,
                ..mount
            },
        );
        let forward = pitched.base_from_lidar.rotation * Vector3::y();
        assert!(
            (forward.z + 7f64.to_radians().sin()).abs() < 1e-12,
            "{forward}"
        );
    }
}
