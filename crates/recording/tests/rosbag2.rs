//! rosbag2 folders and bare `.db3` files: the real KITTI excerpts and nebula's v5 bag, and
//! fixtures built with rusqlite and hand-written `metadata.yaml` files.

mod common;
mod expected_bag;

use std::path::{Path, PathBuf};

use roadtruth_recording::source::Rosbag2Storage;
use roadtruth_recording::{Body, Format, RecordingError, Source, WarningSink, rosbag2};
use rusqlite::Connection;

const KITTI_MCAP: &str = "bags/kitti_2011_09_26_0052_mcap";
const KITTI_SQLITE: &str = "bags/kitti_2011_09_26_0052_sqlite3";

#[test]
fn the_kitti_mcap_folder_matches_its_expected_json() {
    let (Some(dir), Some(expected)) = (
        common::shared_path(KITTI_MCAP),
        common::shared_path(&format!("{KITTI_MCAP}.expected.json")),
    ) else {
        return;
    };
    let source = rosbag2::open_folder(&dir, &WarningSink::default()).expect("opens");
    assert_eq!(
        source.info().format,
        Format::Rosbag2 {
            storage: Rosbag2Storage::Mcap,
            metadata_version: 9
        }
    );
    expected_bag::check(source.as_ref(), &expected);
}

#[test]
fn the_kitti_sqlite3_folder_matches_its_expected_json_with_definitions() {
    let (Some(dir), Some(expected)) = (
        common::shared_path(KITTI_SQLITE),
        common::shared_path(&format!("{KITTI_SQLITE}.expected.json")),
    ) else {
        return;
    };
    let source = rosbag2::open_folder(&dir, &WarningSink::default()).expect("opens");
    assert_eq!(source.info().format.name(), "rosbag2_sqlite3");
    let imu = source
        .info()
        .channels
        .iter()
        .find(|c| c.topic == "/kitti/oxts/imu")
        .expect("imu");
    assert!(
        imu.definition
            .as_deref()
            .is_some_and(|d| d.contains("linear_acceleration")),
        "message_definitions table read"
    );
    expected_bag::check(source.as_ref(), &expected);
}

#[test]
fn the_kitti_db3_opened_bare_matches_its_expected_json() {
    let (Some(file), Some(expected)) = (
        common::shared_path(&format!("{KITTI_SQLITE}/kitti_2011_09_26_0052_sqlite3.db3")),
        common::shared_path(&format!("{KITTI_SQLITE}.expected.json")),
    ) else {
        return;
    };
    let source = rosbag2::open_bare_db3(&file, &WarningSink::default()).expect("opens");
    assert_eq!(source.info().format, Format::Db3);
    expected_bag::check(source.as_ref(), &expected);
}

#[test]
fn nebulas_v5_bag_has_one_velodyne_channel_without_definition_and_four_scans() {
    let Some(dir) = common::shared_path("thirdparty/nebula_vlp16/1673400471837873222") else {
        return;
    };
    let warnings = WarningSink::default();
    let source = rosbag2::open_folder(&dir, &warnings).expect("opens");
    assert_eq!(
        source.info().format,
        Format::Rosbag2 {
            storage: Rosbag2Storage::Sqlite3,
            metadata_version: 5
        }
    );
    let channels = &source.info().channels;
    assert_eq!(channels.len(), 1);
    assert_eq!(channels[0].topic, "/velodyne_packets");
    assert_eq!(channels[0].message_type, "velodyne_msgs/msg/VelodyneScan");
    assert_eq!(channels[0].definition, None);
    let messages: Vec<(i64, usize, u64)> = source
        .messages(&[true], &warnings)
        .map(|m| {
            let m = m.expect("message");
            let Body::Raw(b) = &m.body else { panic!("raw") };
            (m.log_time.ns(), b.len(), m.offset)
        })
        .collect();
    assert_eq!(
        messages,
        vec![
            (1_673_400_471_837_873_222, 183_648, 1),
            (1_673_400_471_937_957_440, 183_648, 2),
            (1_673_400_472_038_371_929, 183_648, 3),
            (1_673_400_472_138_016_708, 182_432, 4),
        ]
    );
    assert!(warnings.snapshot().is_empty(), "{:?}", warnings.snapshot());
}

/// A rosbag2 sqlite3 file. `humble` leaves out `message_definitions` and the hash column.
fn write_db3(path: &Path, iron: bool, rows: &[(i64, i64, &[u8])]) {
    let conn = Connection::open(path).expect("create db3");
    let hash_column = if iron {
        ", type_description_hash TEXT NOT NULL"
    } else {
        ""
    };
    conn.execute_batch(&format!(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
                               metadata TEXT NOT NULL);
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                             serialization_format TEXT NOT NULL,
                             offered_qos_profiles TEXT NOT NULL{hash_column});
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                               timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
    ))
    .expect("schema");
    let topics = [
        (1, "/imu", "sensor_msgs/msg/Imu", "cdr"),
        (2, "/fix", "sensor_msgs/msg/NavSatFix", "cdr"),
        (3, "/weird", "std_msgs/msg/String", "json"),
    ];
    for (id, name, ty, format) in topics {
        if iron {
            conn.execute(
                "INSERT INTO topics VALUES (?1, ?2, ?3, ?4, '[]', 'RIHS01_00')",
                rusqlite::params![id, name, ty, format],
            )
        } else {
            conn.execute(
                "INSERT INTO topics VALUES (?1, ?2, ?3, ?4, '')",
                rusqlite::params![id, name, ty, format],
            )
        }
        .expect("topic");
    }
    if iron {
        conn.execute_batch(
            "CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
                 encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
                 type_description_hash TEXT NOT NULL);
             INSERT INTO message_definitions VALUES
                 (1, 'sensor_msgs/msg/Imu', 'ros2msg', 'std_msgs/Header header', 'RIHS01_00'),
                 (2, 'sensor_msgs/msg/NavSatFix', 'unknown', '', '');",
        )
        .expect("definitions");
    }
    for (topic_id, timestamp, data) in rows {
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![topic_id, timestamp, data],
        )
        .expect("row");
    }
}

fn metadata_yaml(version: u32, storage: &str, files: &[&str], extra: &str) -> String {
    let qos = if version >= 9 {
        "offered_qos_profiles: []"
    } else {
        "offered_qos_profiles: \"\""
    };
    let hash = if version >= 8 {
        "\n        type_description_hash: RIHS01_00"
    } else {
        ""
    };
    let files_list = files.join("\n    - ");
    format!(
        "rosbag2_bagfile_information:
  version: {version}
  storage_identifier: {storage}
  duration:
    nanoseconds: 100
  starting_time:
    nanoseconds_since_epoch: 10
  message_count: 5
  topics_with_message_count:
    - topic_metadata:
        name: /imu
        type: sensor_msgs/msg/Imu
        serialization_format: cdr
        {qos}{hash}
      message_count: 3
  compression_format: \"\"
  compression_mode: \"\"
  relative_file_paths:
    - {files_list}
{extra}"
    )
}

fn times(source: &dyn Source) -> Vec<(String, i64, Vec<u8>)> {
    let selected = vec![true; source.info().channels.len()];
    source
        .messages(&selected, &WarningSink::default())
        .map(|m| {
            let m = m.expect("message");
            let Body::Raw(b) = &m.body else { panic!("raw") };
            (
                source.info().channels[m.channel as usize].topic.clone(),
                m.log_time.ns(),
                b.to_vec(),
            )
        })
        .collect()
}

fn folder(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::create_dir(&p).expect("mkdir");
    p
}

#[test]
fn a_bare_db3_reads_topics_in_id_order_and_messages_by_timestamp_then_id() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bag.db3");
    write_db3(
        &path,
        true,
        &[
            (1, 30, b"c"),
            (2, 10, b"a"),
            (1, 10, b"b"),
            (3, 5, b"j"),
            (2, 20, b"d"),
        ],
    );
    let warnings = WarningSink::default();
    let source = rosbag2::open_bare_db3(&path, &warnings).expect("opens");
    let channels = &source.info().channels;
    assert_eq!(channels.len(), 2, "the json topic is skipped");
    assert_eq!(channels[0].topic, "/imu");
    assert_eq!(
        channels[0].definition.as_deref(),
        Some("std_msgs/Header header")
    );
    assert_eq!(
        channels[1].definition, None,
        "encoding `unknown` means no definition"
    );
    let codes: Vec<String> = warnings.snapshot().into_iter().map(|w| w.code).collect();
    assert_eq!(codes, vec!["rosbag2_unknown_serialization".to_owned()]);
    assert_eq!(
        times(source.as_ref()),
        vec![
            ("/fix".to_owned(), 10, b"a".to_vec()),
            ("/imu".to_owned(), 10, b"b".to_vec()),
            ("/fix".to_owned(), 20, b"d".to_vec()),
            ("/imu".to_owned(), 30, b"c".to_vec()),
        ]
    );
    // Selection: only /fix.
    let fix: Vec<i64> = source
        .messages(&[false, true], &warnings)
        .map(|m| m.expect("message").log_time.ns())
        .collect();
    assert_eq!(fix, vec![10, 20]);
    // Stopping early ends the worker without trouble.
    assert_eq!(source.messages(&[true, true], &warnings).take(1).count(), 1);
}

#[test]
fn a_garbage_file_named_db3_is_an_sqlite_error_naming_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("garbage.db3");
    std::fs::write(&path, vec![0x5a; 4096]).expect("write");
    let err = rosbag2::open_bare_db3(&path, &WarningSink::default()).expect_err("garbage");
    assert!(matches!(err, RecordingError::Sqlite { .. }), "{err}");
    assert!(err.to_string().contains("garbage.db3"), "{err}");
}

#[test]
fn a_db3_without_a_messages_table_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("nomsg.db3");
    let conn = Connection::open(&path).expect("create");
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT,
                             serialization_format TEXT, offered_qos_profiles TEXT);",
    )
    .expect("schema");
    drop(conn);
    let err = rosbag2::open_bare_db3(&path, &WarningSink::default()).expect_err("no messages");
    assert!(err.to_string().contains("no `messages` table"), "{err}");
}

#[test]
fn v4_v5_and_v9_folders_open_with_their_version() {
    let dir = tempfile::tempdir().expect("tempdir");
    for version in [4, 5, 9] {
        let bag = folder(dir.path(), &format!("v{version}"));
        write_db3(&bag.join("bag_0.db3"), version >= 8, &[(1, 7, b"x")]);
        std::fs::write(
            bag.join("metadata.yaml"),
            metadata_yaml(version, "sqlite3", &["bag_0.db3"], ""),
        )
        .expect("yaml");
        let source = rosbag2::open_folder(&bag, &WarningSink::default()).expect("opens");
        assert_eq!(
            source.info().format,
            Format::Rosbag2 {
                storage: Rosbag2Storage::Sqlite3,
                metadata_version: version
            },
            "v{version}"
        );
        assert_eq!(
            times(source.as_ref()),
            vec![("/imu".to_owned(), 7, b"x".to_vec())]
        );
    }
}

#[test]
fn an_unknown_metadata_version_is_an_error_naming_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = folder(dir.path(), "v42");
    std::fs::write(
        bag.join("metadata.yaml"),
        metadata_yaml(42, "sqlite3", &["bag_0.db3"], ""),
    )
    .expect("yaml");
    let err = rosbag2::open_folder(&bag, &WarningSink::default()).expect_err("v42");
    let text = err.to_string();
    assert!(text.contains("version 42"), "{text}");
    assert!(text.contains("metadata.yaml"), "{text}");
}

#[test]
fn several_storage_files_merge_into_one_time_ordered_stream() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = folder(dir.path(), "split");
    write_db3(
        &bag.join("bag_0.db3"),
        true,
        &[(1, 10, b"a"), (1, 40, b"d")],
    );
    write_db3(
        &bag.join("bag_1.db3"),
        true,
        &[(2, 20, b"b"), (1, 30, b"c")],
    );
    std::fs::write(
        bag.join("metadata.yaml"),
        metadata_yaml(9, "sqlite3", &["bag_0.db3", "bag_1.db3"], ""),
    )
    .expect("yaml");
    let source = rosbag2::open_folder(&bag, &WarningSink::default()).expect("opens");
    assert_eq!(
        source.info().channels.len(),
        2,
        "same topics across files merge"
    );
    assert_eq!(
        times(source.as_ref()),
        vec![
            ("/imu".to_owned(), 10, b"a".to_vec()),
            ("/fix".to_owned(), 20, b"b".to_vec()),
            ("/imu".to_owned(), 30, b"c".to_vec()),
            ("/imu".to_owned(), 40, b"d".to_vec()),
        ]
    );
}

#[test]
fn message_compression_with_zstd_is_undone_and_file_compression_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = folder(dir.path(), "zstd");
    let packed = zstd::bulk::compress(b"hello cdr", 3).expect("compress");
    write_db3(&bag.join("bag_0.db3"), true, &[(1, 5, &packed)]);
    let yaml = metadata_yaml(9, "sqlite3", &["bag_0.db3"], "")
        .replace("compression_format: \"\"", "compression_format: zstd")
        .replace("compression_mode: \"\"", "compression_mode: MESSAGE");
    std::fs::write(bag.join("metadata.yaml"), &yaml).expect("yaml");
    let source = rosbag2::open_folder(&bag, &WarningSink::default()).expect("opens");
    assert_eq!(
        times(source.as_ref()),
        vec![("/imu".to_owned(), 5, b"hello cdr".to_vec())]
    );

    std::fs::write(
        bag.join("metadata.yaml"),
        yaml.replace("compression_mode: MESSAGE", "compression_mode: FILE"),
    )
    .expect("yaml");
    let err = rosbag2::open_folder(&bag, &WarningSink::default()).expect_err("FILE mode");
    assert!(err.to_string().contains("compression_mode FILE"), "{err}");
}

#[test]
fn an_mcap_storage_folder_reads_through_the_mcap_reader() {
    use std::collections::BTreeMap;
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = folder(dir.path(), "mcap");
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).expect("writer");
    let schema = w
        .add_schema("sensor_msgs/msg/Imu", "ros2msg", b"std_msgs/Header header")
        .expect("schema");
    let ch = w
        .add_channel(schema, "/imu", "cdr", &BTreeMap::new())
        .expect("channel");
    for t in [3u64, 1, 2] {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: t as u32,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, &[t as u8])
            .expect("write");
    }
    w.finish().expect("finish");
    std::fs::write(bag.join("bag_0.mcap"), w.into_inner().into_inner()).expect("write");
    std::fs::write(
        bag.join("metadata.yaml"),
        metadata_yaml(9, "mcap", &["bag_0.mcap"], ""),
    )
    .expect("yaml");
    let source = rosbag2::open_folder(&bag, &WarningSink::default()).expect("opens");
    assert_eq!(source.info().format.name(), "rosbag2_mcap");
    assert_eq!(
        source.info().channels[0].definition.as_deref(),
        Some("std_msgs/Header header")
    );
    let got: Vec<i64> = times(source.as_ref()).iter().map(|m| m.1).collect();
    assert_eq!(got, vec![1, 2, 3]);
}
