//! The typed stream end to end on recordings written here: every message type survives
//! encode → container → decode in both wire formats, carried definitions are honoured, and
//! unknown types are reported by name.

use std::io::Cursor;
use std::path::Path;

use roadtruth_recording::encode::{self, WireWriter};
use roadtruth_recording::ros1::{BagWriter, BagWriterOptions, Compression};
use roadtruth_recording::summary::{Summary, SummaryParams};
use roadtruth_recording::{Encoding, Payload, Recording};
use roadtruth_types::{
    CameraInfo, CompressedFormat, CompressedImage, DistortionModel, FixStatus, GnssFix, Image, Imu,
    Isometry3, Odometry, PixelEncoding, PointCloud, PointXyzi, Stamp, StampedTransform,
    Translation3, UnitQuaternion, Vector3,
};

const T0: i64 = 1_700_000_000_000_000_000;

/// One of every payload roadtruth decodes, as (topic, ROS1 type, ROS2 type, value).
fn sample_payloads() -> Vec<(&'static str, &'static str, &'static str, Payload)> {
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

fn encode_payload(encoding: Encoding, payload: &Payload) -> Vec<u8> {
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

fn write_bag(path: &Path, compression: Compression, extra: &[(&str, &str, &str)]) {
    let mut bag = BagWriter::new(
        Cursor::new(Vec::new()),
        BagWriterOptions {
            compression,
            chunk_threshold: 4096,
        },
    )
    .expect("writer");
    for (i, (topic, ros1_type, _, payload)) in sample_payloads().into_iter().enumerate() {
        let conn = bag.add_connection(topic, ros1_type, "*", "");
        let bytes = encode_payload(Encoding::Ros1, &payload);
        bag.write(conn, Stamp(T0 + i as i64 * 1_000_000), &bytes)
            .expect("write");
    }
    for (topic, message_type, definition) in extra {
        let conn = bag.add_connection(topic, message_type, "*", definition);
        bag.write(conn, Stamp(T0 + 99_000_000), &[1, 2, 3, 4])
            .expect("write");
    }
    std::fs::write(path, bag.finish().expect("finish").into_inner()).expect("save");
}

fn write_mcap(path: &Path) {
    let file = std::fs::File::create(path).expect("create");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).expect("mcap writer");
    for (i, (topic, _, ros2_type, payload)) in sample_payloads().into_iter().enumerate() {
        let schema = w.add_schema(ros2_type, "ros2msg", b"").expect("schema");
        let channel = w
            .add_channel(schema, topic, "cdr", &std::collections::BTreeMap::default())
            .expect("channel");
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
        .expect("write");
    }
    w.finish().expect("finish");
}

fn read_typed(path: &Path) -> Vec<(String, Payload)> {
    let rec = Recording::open(path).expect("open");
    let all = vec![true; rec.channels().len()];
    rec.messages(&all)
        .map(|m| {
            let m = m.expect("decodes");
            (m.topic.to_string(), m.payload)
        })
        .collect()
}

#[test]
fn every_message_type_round_trips_through_a_ros1_bag_in_each_compression() {
    let dir = tempfile::tempdir().expect("tempdir");
    let want: Vec<(String, Payload)> = sample_payloads()
        .into_iter()
        .map(|(t, _, _, p)| (t.to_owned(), p))
        .collect();
    for compression in [Compression::None, Compression::Bz2, Compression::Lz4] {
        let path = dir.path().join(format!("all-{}.bag", compression.name()));
        write_bag(&path, compression, &[]);
        assert_eq!(read_typed(&path), want, "{compression:?}");
    }
}

#[test]
fn every_message_type_round_trips_through_a_cdr_mcap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("all.mcap");
    write_mcap(&path);
    let want: Vec<(String, Payload)> = sample_payloads()
        .into_iter()
        .map(|(t, _, _, p)| (t.to_owned(), p))
        .collect();
    assert_eq!(read_typed(&path), want);
}

#[test]
fn a_carried_definition_that_differs_from_the_decoder_refuses_the_topic_instead_of_guessing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("odd.bag");
    // A PointCloud2 whose definition has no row_step: its bytes would misdecode as ours.
    let odd = "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n\
               bool is_bigendian\nuint32 point_step\nuint8[] data\nbool is_dense\n\
               ================================================================================\n\
               MSG: sensor_msgs/PointField\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n\
               ================================================================================\n\
               MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";
    write_bag(
        &path,
        Compression::None,
        &[("/odd_cloud", "sensor_msgs/PointCloud2", odd)],
    );
    let rec = Recording::open(&path).expect("open");
    let codes: Vec<String> = rec.warnings().into_iter().map(|w| w.code).collect();
    assert!(
        codes.contains(&"definition_mismatch".to_owned()),
        "{codes:?}"
    );
    let odd_id = rec
        .channels()
        .iter()
        .find(|c| c.topic == "/odd_cloud")
        .expect("channel")
        .id;
    assert!(!rec.is_decodable(odd_id));
    let only_odd = rec.select(&["/odd_cloud"]);
    let err = rec
        .messages(&only_odd)
        .next()
        .expect("one message")
        .expect_err("refused");
    assert!(format!("{err:#}").contains("/odd_cloud"), "{err:#}");
    // The other topics still decode.
    let lidar = rec.select(&["/lidar"]);
    assert_eq!(rec.messages(&lidar).flatten().count(), 1);
}

#[test]
fn an_unknown_type_is_reported_by_name_and_skipped() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("unknown.bag");
    write_bag(
        &path,
        Compression::Lz4,
        &[("/thing", "my_msgs/Thing", "int32 a\n")],
    );
    let rec = Recording::open(&path).expect("open");
    let summary = Summary::of(&rec, SummaryParams::default()).expect("summary");
    let thing = summary
        .topics
        .iter()
        .find(|t| t.name == "/thing")
        .expect("listed");
    assert_eq!((thing.count, thing.decodable), (1, false));
    let w = summary
        .warnings
        .iter()
        .find(|w| w.code == "unknown_type")
        .expect("warned");
    assert!(w.message.contains("my_msgs/Thing"), "{}", w.message);
    // Roles and health of the rest are intact.
    assert_eq!(summary.roles.lidar.as_deref(), Some("/lidar"));
    assert_eq!(
        summary.roles.camera.as_ref().map(|c| c.camera_info.clone()),
        Some(Some("/cam/camera_info".into()))
    );
    assert_eq!(summary.gnss_fixes, 1);
}
