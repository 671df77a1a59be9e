//! Synthetic drives with exact ground truth, for measuring the pipeline where real drives
//! have no labels.
//!
//! A drive is an ego vehicle going around a campus loop ([`scene::Scene`]) with a VLP-16
//! ([`lidar`]), a front camera ([`camera`]), GNSS, IMU and wheel odometry
//! ([`trajectory`]), written as MCAP or a ROS1 bag by [`drive::write_drive`]. Every lidar
//! point and every pixel carries its true class. It is not a physics simulator: the vehicle
//! follows its path exactly and the sensors see an ideal geometric world plus documented noise.
//!
//! Start reading at [`drive::Params`], [`scene::Scene`] and [`drive::write_drive`].

pub mod camera;
pub mod classes;
pub mod definitions;
pub mod drive;
pub mod error;
pub mod geo;
pub mod lidar;
pub mod output;
pub mod raycast;
pub mod rig;
pub mod rng;
pub mod scene;
pub mod trajectory;

pub use error::{Result, SimError};
