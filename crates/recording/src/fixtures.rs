//! Small recordings and payloads built in memory: one sample of every message type roadtruth
//! decodes, and writers that put them into each container. Shared by the tests, the fuzz seeds
//! and the benchmarks so they exercise the same bytes.

use std::io::Cursor;

use roadtruth_types::{
    CameraInfo, CompressedFormat, CompressedImage, DistortionModel, FixStatus, GnssFix, Image, Imu,
    Isometry3, Odometry, PixelEncoding, PointCloud, PointXyzi, Stamp, StampedTransform,
    Translation3, UnitQuaternion, Vector3,
};

use crate::encode::{self, WireWriter};
use crate::ros1::{BagWriter, BagWriterOptions, Compression};
use crate::source::Encoding;
use crate::stream::Payload;

/// The message types the `messages` fuzz target picks from by its first byte (the seeds write
/// that byte from a type's index here): every decoded type, then one roadtruth does not know.
pub const FUZZ_MESSAGE_TYPES: [&str; 10] = [
    "sensor_msgs/msg/PointCloud2",
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/NavSatFix",
    "sensor_msgs/msg/Imu",
    "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage",
    "velodyne_msgs/msg/VelodyneScan",
    "std_msgs/msg/String",
];

/// The first log time of the samples.
pub const T0: i64 = 1_700_000_000_000_000_000;

/// One of every payload roadtruth decodes, as (topic, ROS1 type, ROS2 type, value).
#[must_use]
pub fn sample_payloads() -> Vec<(&'static str, &'static str, &'static str, Payload)> {
    let stamp = Stamp(T0 + 5_000_000);
    let points: Vec<PointXyzi> = (0..100)
        .map(|i| {
            let a = f32::from(i as u8) * 0.063;
            PointXyzi {
                x: 10.0 * a.cos(),
                y: 10.0 * a.sin(),
                z: -1.7 + 0.01 * a,
                intensity: f32::from(i as u8),
            }
        })
        .collect();
    let rotation = UnitQuaternion::from_euler_angles(0.01, -0.02, 1.2);
    vec![
        (
            "/lidar",
            "sensor_msgs/PointCloud2",
            "sensor_msgs/msg/PointCloud2",
            Payload::PointCloud(PointCloud {
                stamp,
                frame_id: "lidar".into(),
                ring: Some((0..100).map(|i| (i % 16) as u16).collect()),
                time_offset_s: Some((0..100).map(|i| i as f32 * 1e-3).collect()),
                points,
            }),
        ),
        (
            "/cam/image_raw",
            "sensor_msgs/Image",
            "sensor_msgs/msg/Image",
            Payload::Image(Image {
                stamp,
                frame_id: "cam".into(),
                width: 4,
                height: 2,
                encoding: PixelEncoding::Bgr8,
                is_bigendian: false,
                step: 12,
                data: (0..24).collect(),
            }),
        ),
        (
            "/cam/image_raw/compressed",
            "sensor_msgs/CompressedImage",
            "sensor_msgs/msg/CompressedImage",
            Payload::CompressedImage(CompressedImage {
                stamp,
                frame_id: "cam".into(),
                format: CompressedFormat::Jpeg,
                data: vec![0xff, 0xd8, 0xff, 0xd9],
            }),
        ),
        (
            "/cam/camera_info",
            "sensor_msgs/CameraInfo",
            "sensor_msgs/msg/CameraInfo",
            Payload::CameraInfo(CameraInfo {
                stamp,
                frame_id: "cam".into(),
                width: 960,
                height: 604,
                distortion_model: DistortionModel::PlumbBob,
                d: vec![-0.1, 0.01, 0.0, 0.0, 0.0],
                k: [500.0, 0.0, 480.0, 0.0, 500.0, 302.0, 0.0, 0.0, 1.0],
                r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: [
                    500.0, 0.0, 480.0, 0.0, 0.0, 500.0, 302.0, 0.0, 0.0, 0.0, 1.0, 0.0,
                ],
            }),
        ),
        (
            "/gnss/fix",
            "sensor_msgs/NavSatFix",
            "sensor_msgs/msg/NavSatFix",
            Payload::Gnss(GnssFix {
                stamp,
                frame_id: "gnss".into(),
                status: FixStatus::Fix,
                latitude_deg: -33.888,
                longitude_deg: 151.187,
                altitude_m: 42.5,
                position_covariance: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 4.0],
                covariance_type: 2,
            }),
        ),
        (
            "/imu",
            "sensor_msgs/Imu",
            "sensor_msgs/msg/Imu",
            Payload::Imu(Imu {
                stamp,
                frame_id: "imu".into(),
                orientation: Some(rotation),
                angular_velocity_rad_s: Vector3::new(0.01, 0.02, 0.3),
                linear_acceleration_m_s2: Vector3::new(0.1, 0.0, 9.81),
            }),
        ),
        (
            "/odom",
            "nav_msgs/Odometry",
            "nav_msgs/msg/Odometry",
            Payload::Odometry(Odometry {
                stamp,
                frame_id: "odom".into(),
                child_frame_id: "base_link".into(),
                pose: Isometry3::from_parts(Translation3::new(1.0, 2.0, 0.1), rotation),
                linear_velocity_m_s: Vector3::new(5.0, 0.0, 0.0),
                angular_velocity_rad_s: Vector3::new(0.0, 0.0, 0.2),
            }),
        ),
        (
            "/tf_static",
            "tf2_msgs/TFMessage",
            "tf2_msgs/msg/TFMessage",
            Payload::Transforms(vec![StampedTransform {
                stamp,
                parent_frame: "base_link".into(),
                child_frame: "lidar".into(),
                parent_from_child: Isometry3::from_parts(
                    Translation3::new(0.5, 0.0, 1.8),
                    rotation,
                ),
                is_static: true,
            }]),
        ),
    ]
}

/// Serializes a payload in `encoding` (ROS1 or CDR).
#[must_use]
pub fn encode_payload(encoding: Encoding, payload: &Payload) -> Vec<u8> {
    encode::to_bytes(encoding, |w: &mut dyn WireWriter| match payload {
        Payload::PointCloud(c) => encode::point_cloud2(w, c),
        Payload::Image(i) => encode::image(w, i),
        Payload::CompressedImage(i) => encode::compressed_image(w, i),
        Payload::CameraInfo(c) => encode::camera_info(w, c),
        Payload::Gnss(g) => encode::nav_sat_fix(w, g),
        Payload::Imu(m) => encode::imu(w, m),
        Payload::Odometry(o) => encode::odometry(w, o),
        Payload::Transforms(t) => encode::tf_message(w, t),
    })
}

/// A ROS1 bag holding every sample (one message each, 1 ms apart) plus `extra` connections of
/// (topic, type, definition) with a 4-byte payload each.
#[must_use]
pub fn sample_bag(compression: Compression, extra: &[(&str, &str, &str)]) -> Vec<u8> {
    let mut bag = BagWriter::new(
        Cursor::new(Vec::new()),
        BagWriterOptions {
            compression,
            chunk_threshold: 4096,
        },
    )
    .expect("writing to memory cannot fail");
    for (i, (topic, ros1_type, _, payload)) in sample_payloads().into_iter().enumerate() {
        let conn = bag.add_connection(topic, ros1_type, "*", "");
        let bytes = encode_payload(Encoding::Ros1, &payload);
        bag.write(conn, Stamp(T0 + i as i64 * 1_000_000), &bytes)
            .expect("sample stamps are in range");
    }
    for (topic, message_type, definition) in extra {
        let conn = bag.add_connection(topic, message_type, "*", definition);
        bag.write(conn, Stamp(T0 + 99_000_000), &[1, 2, 3, 4])
            .expect("sample stamps are in range");
    }
    bag.finish()
        .expect("writing to memory cannot fail")
        .into_inner()
}

/// An MCAP (CDR, ros2msg schemas left empty) holding every sample, with `options`.
#[must_use]
pub fn sample_mcap(options: mcap::WriteOptions) -> Vec<u8> {
    let mut w = options
        .create(Cursor::new(Vec::new()))
        .expect("writing to memory cannot fail");
    for (i, (topic, _, ros2_type, payload)) in sample_payloads().into_iter().enumerate() {
        let schema = w.add_schema(ros2_type, "ros2msg", b"").expect("in memory");
        let channel = w
            .add_channel(schema, topic, "cdr", &std::collections::BTreeMap::default())
            .expect("in memory");
        let data = encode_payload(Encoding::Cdr, &payload);
        let t = (T0 + i as i64 * 1_000_000) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 0,
                log_time: t,
                publish_time: t,
            },
            &data,
        )
        .expect("sample stamps are in range");
    }
    w.finish().expect("writing to memory cannot fail");
    w.into_inner().into_inner()
}
