//! Readers of robot recordings as one typed, time-ordered stream.
//!
//! `roadtruth-recording` opens ROS1 bags, MCAP files, rosbag2 folders (sqlite3 or MCAP storage),
//! bare `.db3` files and KITTI raw/odometry folders, and presents each as the same stream of
//! typed [`Message`]s (point clouds, images, camera calibration, transforms, odometry, GNSS,
//! IMU) in log-time order, in bounded memory. It also summarises a recording for
//! `roadtruth inspect`. It is not for processing the data: that is `roadtruth-pipeline`.
//!
//! Start reading at [`Recording`] (open + iterate), [`Source`] (what each container
//! implements) and [`Summary`].
//!
//! Bad input never panics: every length read from a file is checked against a named cap in
//! [`limits`] and against the bytes that remain before anything is allocated, and errors name
//! the file and byte offset.

pub mod chunk_buf;
pub mod encode;
pub mod error;
pub mod fixtures;
pub mod image_decode;
pub mod kitti;
pub mod limits;
pub mod magic;
mod mapped;
pub mod mcap_source;
mod merge;
pub mod msg;
pub mod rings;
pub mod ros1;
pub mod rosbag2;
pub mod source;
pub mod stream;
pub mod summary;
pub mod velodyne;

pub use error::{RecordingError, Result};
pub use source::{
    Body, Bytes, Channel, Encoding, Format, Source, SourceInfo, SourceMessage, Warning, WarningSink,
};
pub use stream::{Message, OpenOptions, Payload, Recording};
pub use summary::Summary;
