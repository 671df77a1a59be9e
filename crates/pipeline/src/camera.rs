//! The camera model (SPEC §4 step 6): a CameraInfo's intrinsics with its lens distortion
//! (plumb_bob, rational_polynomial, equidistant), or its rectified projection P.

use roadtruth_types::{CameraInfo, DistortionModel};

use crate::params::Intrinsics;

/// A camera that maps optical-frame points (x right, y down, z forward) to pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: Distortion,
}

#[derive(Debug, Clone, PartialEq)]
enum Distortion {
    None,
    /// k1 k2 p1 p2 k3 [k4 k5 k6]
    Radial([f64; 8]),
    /// k1 k2 k3 k4
    Fisheye([f64; 4]),
}

/// Why a CameraInfo cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("camera_info has a zero image size")]
    NoSize,
    #[error("camera_info has no focal length in {0}")]
    NoFocal(&'static str),
    #[error("camera_info distortion model {0:?} is not supported")]
    Model(String),
}

impl CameraModel {
    /// From a CameraInfo, with K + D (`raw`) or P (`rectified`). `Auto` is resolved by the
    /// caller (it knows the recording); here it means `raw`.
    pub fn from_info(info: &CameraInfo, intrinsics: Intrinsics) -> Result<Self, CameraError> {
        if info.width == 0 || info.height == 0 {
            return Err(CameraError::NoSize);
        }
        let (fx, fy, cx, cy, distortion) = if intrinsics == Intrinsics::Rectified {
            let p = &info.p;
            (p[0], p[5], p[2], p[6], Distortion::None)
        } else {
            let k = &info.k;
            let d = |i: usize| info.d.get(i).copied().unwrap_or(0.0);
            let distortion = match &info.distortion_model {
                _ if info.d.iter().all(|&v| v == 0.0) => Distortion::None,
                DistortionModel::PlumbBob | DistortionModel::RationalPolynomial => {
                    Distortion::Radial([d(0), d(1), d(2), d(3), d(4), d(5), d(6), d(7)])
                }
                DistortionModel::Equidistant => Distortion::Fisheye([d(0), d(1), d(2), d(3)]),
                DistortionModel::None => Distortion::None,
                DistortionModel::Other(name) => return Err(CameraError::Model(name.clone())),
            };
            (k[0], k[4], k[2], k[5], distortion)
        };
        if !(fx.abs() > 1e-9 && fy.abs() > 1e-9) {
            return Err(CameraError::NoFocal(
                if intrinsics == Intrinsics::Rectified {
                    "P"
                } else {
                    "K"
                },
            ));
        }
        Ok(Self {
            width: info.width,
            height: info.height,
            fx,
            fy,
            cx,
            cy,
            distortion,
        })
    }

    /// A distortion-free pinhole camera.
    #[must_use]
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            distortion: Distortion::None,
        }
    }

    /// Focal length in x (px), for sizes in the image.
    #[must_use]
    pub fn fx(&self) -> f64 {
        self.fx
    }

    /// Horizontal and vertical field of view (°), from the undistorted pinhole.
    #[must_use]
    pub fn fov_deg(&self) -> (f64, f64) {
        let h = 2.0 * (f64::from(self.width) / 2.0 / self.fx).atan();
        let v = 2.0 * (f64::from(self.height) / 2.0 / self.fy).atan();
        (h.to_degrees(), v.to_degrees())
    }

    /// Pixel of an optical-frame point, `None` behind the camera or outside the image.
    #[must_use]
    pub fn project(&self, p: [f64; 3]) -> Option<(u32, u32)> {
        let (u, v) = self.project_f(p)?;
        (u >= 0.0 && v >= 0.0 && u < f64::from(self.width) && v < f64::from(self.height))
            .then_some((u as u32, v as u32))
    }

    /// Sub-pixel coordinates (the centre of pixel (0, 0) is (0.5, 0.5)); not clipped.
    #[must_use]
    pub fn project_f(&self, p: [f64; 3]) -> Option<(f64, f64)> {
        if p[2] <= 1e-6 {
            return None;
        }
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        let (xd, yd) = match &self.distortion {
            Distortion::None => (x, y),
            Distortion::Radial([k1, k2, p1, p2, k3, k4, k5, k6]) => {
                let r2 = x * x + y * y;
                // Far outside the calibrated field the polynomial folds back into the image;
                // points that far off-axis are not in view.
                if r2 > 4.0 {
                    return None;
                }
                let radial = (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
                    / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)));
                (
                    x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                )
            }
            Distortion::Fisheye([k1, k2, k3, k4]) => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-12 {
                    (x, y)
                } else {
                    let t = r.atan();
                    let t2 = t * t;
                    let td = t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))));
                    (x * td / r, y * td / r)
                }
            }
        };
        // ROS/OpenCV put the centre of pixel (0, 0) at (0, 0); shift so truncation picks the
        // pixel a point falls in.
        Some((self.fx * xd + self.cx + 0.5, self.fy * yd + self.cy + 0.5))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roadtruth_types::Stamp;

    fn info(model: DistortionModel, d: Vec<f64>) -> CameraInfo {
        CameraInfo {
            stamp: Stamp(0),
            frame_id: "cam".into(),
            width: 640,
            height: 480,
            distortion_model: model,
            d,
            k: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                400.0, 0.0, 300.0, 0.0, 0.0, 400.0, 200.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
        }
    }

    #[test]
    fn the_principal_point_projects_to_its_pixel_and_behind_is_none() {
        let cam = CameraModel::from_info(
            &info(DistortionModel::PlumbBob, vec![0.0; 5]),
            Intrinsics::Raw,
        )
        .expect("valid");
        assert_eq!(cam.project([0.0, 0.0, 5.0]), Some((320, 240)));
        assert_eq!(cam.project([0.0, 0.0, -5.0]), None);
        let rect = CameraModel::from_info(
            &info(DistortionModel::PlumbBob, vec![0.1; 5]),
            Intrinsics::Rectified,
        )
        .expect("valid");
        assert_eq!(rect.project([0.0, 0.0, 5.0]), Some((300, 200)));
    }

    #[test]
    fn barrel_distortion_pulls_off_axis_points_inwards() {
        let cam = CameraModel::from_info(
            &info(DistortionModel::PlumbBob, vec![-0.2, 0.0, 0.0, 0.0, 0.0]),
            Intrinsics::Raw,
        )
        .expect("valid");
        let (u, _) = cam.project_f([0.5, 0.0, 1.0]).expect("in front");
        // x = 0.5 → 0.5·(1 − 0.2·0.25) = 0.475
        assert!((u - (320.5 + 500.0 * 0.475)).abs() < 1e-9, "{u}");
        let fish = CameraModel::from_info(
            &info(DistortionModel::Equidistant, vec![0.0; 4]),
            Intrinsics::Raw,
        )
        .expect("valid");
        assert!(fish.project([0.3, 0.0, 1.0]).is_some());
        assert!(matches!(
            CameraModel::from_info(
                &info(DistortionModel::Other("x".into()), vec![1.0]),
                Intrinsics::Raw
            ),
            Err(CameraError::Model(name)) if name == "x"
        ));
    }
}
