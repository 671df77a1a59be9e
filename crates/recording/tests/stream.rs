//! The typed stream end to end on recordings written here: every message type survives
//! encode → container → decode in both wire formats, carried definitions are honoured, and
//! unknown types are reported by name.

use std::path::Path;

use roadtruth_recording::fixtures::{sample_bag, sample_mcap, sample_payloads};
use roadtruth_recording::ros1::Compression;
use roadtruth_recording::summary::{Summary, SummaryParams};
use roadtruth_recording::{Payload, Recording};

fn write_bag(path: &Path, compression: Compression, extra: &[(&str, &str, &str)]) {
    std::fs::write(path, sample_bag(compression, extra)).expect("save");
}

fn write_mcap(path: &Path) {
    std::fs::write(path, sample_mcap(mcap::WriteOptions::new())).expect("save");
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

#[test]
fn a_message_that_fails_to_decode_names_the_file_topic_offset_and_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("cut-cloud.bag");
    let cloud = sample_payloads().into_iter().next().expect("a cloud").3;
    let mut bytes =
        roadtruth_recording::fixtures::encode_payload(roadtruth_recording::Encoding::Ros1, &cloud);
    bytes.truncate(bytes.len() - 100);
    let mut bag = roadtruth_recording::ros1::BagWriter::new(
        std::io::Cursor::new(Vec::new()),
        roadtruth_recording::ros1::BagWriterOptions::default(),
    )
    .expect("writer");
    let conn = bag.add_connection("/lidar", "sensor_msgs/PointCloud2", "*", "");
    bag.write(conn, roadtruth_types::Stamp(1_000_000_000), &bytes)
        .expect("write");
    std::fs::write(&path, bag.finish().expect("finish").into_inner()).expect("save");

    let rec = Recording::open(&path).expect("open");
    let all = rec.select(&[]);
    let err = rec
        .messages(&all)
        .next()
        .expect("one item")
        .expect_err("cut payload");
    let mut text = err.to_string();
    let mut cause = std::error::Error::source(&err);
    while let Some(c) = cause {
        text = format!("{text}: {c}");
        cause = c.source();
    }
    for needle in [
        "cut-cloud.bag",
        "/lidar",
        "byte offset 4",
        "truncated",
        "data",
    ] {
        assert!(text.contains(needle), "{needle:?} missing from: {text}");
    }
}

#[test]
fn a_sampled_summary_finds_roles_from_the_first_seconds_and_keeps_late_topics() {
    use roadtruth_recording::Encoding;
    use roadtruth_recording::fixtures::{T0, encode_payload};
    use roadtruth_recording::ros1::{BagWriter, BagWriterOptions};
    use roadtruth_types::Stamp;

    let payload = |topic: &str| {
        sample_payloads()
            .into_iter()
            .find(|(t, ..)| *t == topic)
            .map(|(_, ros1_type, _, p)| (ros1_type, encode_payload(Encoding::Ros1, &p)))
            .expect("a sample of that topic")
    };
    let mut bag = BagWriter::new(
        std::io::Cursor::new(Vec::new()),
        BagWriterOptions {
            compression: Compression::Lz4,
            chunk_threshold: 4096,
        },
    )
    .expect("in memory");
    let (lidar_type, lidar) = payload("/lidar");
    let (image_type, image) = payload("/cam/image_raw");
    let (gnss_type, gnss) = payload("/gnss/fix");
    let lidar_conn = bag.add_connection("/lidar", lidar_type, "*", "");
    let cam = bag.add_connection("/cam/image_raw", image_type, "*", "");
    // A second camera that is busier over the whole drive but silent in its first seconds, and
    // a GNSS receiver that gets its first fix after 30 s.
    let late_cam = bag.add_connection("/late/image_raw", image_type, "*", "");
    let gnss_conn = bag.add_connection("/gnss/fix", gnss_type, "*", "");
    let second = 1_000_000_000i64;
    for s in 0..60 {
        bag.write(lidar_conn, Stamp(T0 + s * second), &lidar)
            .expect("in range");
        bag.write(cam, Stamp(T0 + s * second + 1), &image)
            .expect("in range");
        if s >= 30 {
            for k in 0..3 {
                bag.write(late_cam, Stamp(T0 + s * second + 2 + k), &image)
                    .expect("in range");
            }
            bag.write(gnss_conn, Stamp(T0 + s * second + 5), &gnss)
                .expect("in range");
        }
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("late.bag");
    std::fs::write(&path, bag.finish().expect("in memory").into_inner()).expect("save");

    let rec = Recording::open(&path).expect("open");
    let full = Summary::of(&rec, SummaryParams::default()).expect("summary");
    let sampled = Summary::sampled(&rec, 10.0).expect("sampled summary");
    let count =
        |s: &Summary, topic: &str| s.topics.iter().find(|t| t.name == topic).map(|t| t.count);
    // The sample read the first 10 s only, and still lists every declared topic.
    assert_eq!(count(&full, "/lidar"), Some(60));
    assert_eq!(count(&sampled, "/lidar"), Some(11));
    assert_eq!(count(&sampled, "/gnss/fix"), Some(0));
    // The late GNSS topic keeps its role; the camera is the one busy in the sample (the full
    // summary picks the busiest over the whole drive).
    assert_eq!(sampled.roles.gnss.as_deref(), Some("/gnss/fix"));
    assert_eq!(full.roles.gnss.as_deref(), Some("/gnss/fix"));
    assert_eq!(sampled.roles.lidar.as_deref(), Some("/lidar"));
    assert_eq!(
        sampled.roles.camera.as_ref().map(|c| c.image.as_str()),
        Some("/cam/image_raw")
    );
    assert_eq!(
        full.roles.camera.as_ref().map(|c| c.image.as_str()),
        Some("/late/image_raw")
    );
}
