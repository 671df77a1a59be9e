//! Synthetic drives with exact ground truth, so the lidar road extraction and the scores can
//! be measured where real drives have no labels (and so the demo has data).
//!
//! A drive is an ego vehicle going anticlockwise around a campus loop ([`scene::Scene`]:
//! road, curbs, sidewalks, grass, buildings, trees, poles, parked cars, a roofed car park, a car
//! driving ahead, a car cutting in from the outer lane at 11 s) with the paper's rig ([`rig::Rig`]): a VLP-16 pitched 7° down
//! ([`lidar`]), a front camera pitched 15° down ([`camera`]), GNSS, IMU and drifting wheel
//! odometry ([`trajectory`]). The sun is where it really is for the place and time
//! ([`geo`]). [`drive::write_drive`] streams it all into MCAP or a ROS1 bag ([`output`]);
//! the topics are listed in [`drive`]. Every lidar point and every pixel carries its true
//! class ([`classes`]: Cityscapes train ids), and three "model" label images fail in documented
//! ways (road missed in strong shadow, saturated road missed, ragged road edges).
//!
//! It is not a physics or photometric simulator: the vehicle follows its path exactly, the
//! road is flat, surfaces are Lambertian, and the sensors see an ideal geometric world plus
//! the documented noise. Everything random is a pure function of `(seed, stream, index)`
//! ([`rng`]), so the same parameters give the same bytes whatever the thread count.
//!
//! Start reading at [`drive::Params`], [`drive::Simulator`] and [`scene::Scene::cast`].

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
