//! Shared plain types of roadtruth.
//!
//! Every crate speaks these: the readers in `roadtruth-recording` produce them, the pipeline
//! consumes them. They carry units and frames of reference in their names and hold no I/O.
//! Start with [`Stamp`], [`PointCloud`], [`Image`], [`CameraInfo`] and [`StampedTransform`].

mod camera;
mod cloud;
mod image;
mod mask;
mod pose;
mod quantile;
mod stamp;

pub use camera::{CameraInfo, DistortionModel};
pub use cloud::{PointCloud, PointXyzi};
pub use image::{BayerPattern, CompressedFormat, CompressedImage, Image, PixelEncoding};
pub use mask::RoadMask;
pub use pose::{FixStatus, GnssFix, Header, Imu, Odometry, StampedTransform};
pub use quantile::quantile;
pub use stamp::Stamp;

/// Re-exported so downstream crates name the same nalgebra types.
pub use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
