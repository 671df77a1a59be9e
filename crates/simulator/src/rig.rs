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
/// Camera pitch (°, nose down).
pub const CAMERA_PITCH_DEG: f64 = 15.0;
/// Camera horizontal field of view (°).
pub const CAMERA_HFOV_DEG: f64 = 100.0;

impl Rig {
    /// The paper's rig with a camera of `width` × `height` pixels.
    #[must_use]
    pub fn paper(width: u32, height: u32) -> Self {
        // A positive rotation about y turns the forward axis downwards.
        let pitch = |deg: f64| UnitQuaternion::from_euler_angles(0.0, f64::to_radians(deg), 0.0);
        // Columns: the optical x, y, z axes in body axes.
        let optical = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
        ));
        Self {
            base_from_lidar: Isometry3::from_parts(
                Translation3::new(0.4, 0.0, 1.9),
                pitch(LIDAR_PITCH_DEG),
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
}
