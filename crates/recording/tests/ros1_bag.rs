//! ROS1 bag v2.0 reader: a real bag written by Python rosbags, writer round trips, the linear
//! fallback for bags without an index, truncation at every offset and malformed input.

// `RecordingError` is large; boxing it is error.rs's concern.
#![allow(clippy::result_large_err)]

mod common;

use std::fmt::Write as _;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use roadtruth_recording::ros1::{BagWriter, BagWriterOptions, Compression, Ros1Bag};
use roadtruth_recording::{Body, Bytes, RecordingError, Source, WarningSink};
use roadtruth_types::Stamp;
use sha2::{Digest, Sha256};

/// One message as read back: (channel, log time ns, payload, file offset).
type Read = (u32, i64, Vec<u8>, u64);

struct Opened {
    _dir: tempfile::TempDir,
    path: PathBuf,
    bag: Result<Ros1Bag, RecordingError>,
    warnings: WarningSink,
}

fn open_bytes(bytes: &[u8]) -> Opened {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("test.bag");
    std::fs::write(&path, bytes).expect("write fixture");
    let warnings = WarningSink::default();
    let bag = Ros1Bag::open(&path, &warnings);
    Opened {
        _dir: dir,
        path,
        bag,
        warnings,
    }
}

fn read_all(bag: &Ros1Bag) -> Result<Vec<Read>, RecordingError> {
    let all = vec![true; bag.info().channels.len()];
    read_selected(bag, &all)
}

fn read_selected(bag: &Ros1Bag, selected: &[bool]) -> Result<Vec<Read>, RecordingError> {
    bag.messages(selected, &WarningSink::default())
        .map(|m| {
            let m = m?;
            let Body::Raw(bytes) = m.body else {
                panic!("a bag yields raw payloads")
            };
            Ok((m.channel, m.log_time.ns(), bytes.to_vec(), m.offset))
        })
        .collect()
}

fn codes(warnings: &WarningSink) -> Vec<String> {
    warnings.snapshot().into_iter().map(|w| w.code).collect()
}

const TOPICS: [(&str, &str); 3] = [
    ("/a", "std_msgs/String"),
    ("/b", "sensor_msgs/Imu"),
    ("/c", "nav_msgs/Odometry"),
];

/// A deterministic payload for message `i`.
fn payload(i: usize) -> Vec<u8> {
    (0..(20 + i % 37)).map(|k| (i * 31 + k) as u8).collect()
}

/// `n` messages over the three topics, interleaved, with stamps that run backwards now and
/// then (so chunks overlap in time), all distinct.
fn plan(n: usize) -> Vec<(u32, i64, Vec<u8>)> {
    (0..n)
        .map(|i| {
            let jitter = if i % 5 == 3 { -3_500_000_000 } else { 0 };
            let t = 1_600_000_000_000_000_000 + (i as i64) * 1_000_000_007 + jitter;
            ((i % 3) as u32, t, payload(i))
        })
        .collect()
}

fn write_bag(options: BagWriterOptions, plan: &[(u32, i64, Vec<u8>)]) -> Vec<u8> {
    let mut w = BagWriter::new(Cursor::new(Vec::new()), options).expect("in-memory writer");
    for (topic, ty) in TOPICS {
        w.add_connection(topic, ty, "0123456789abcdef0123456789abcdef", "# def\n");
    }
    for (conn, t, data) in plan {
        w.write(*conn, Stamp(*t), data).expect("write");
    }
    w.finish().expect("finish").into_inner()
}

fn options(compression: Compression, chunk_threshold: usize) -> BagWriterOptions {
    BagWriterOptions {
        compression,
        chunk_threshold,
    }
}

/// The plan as the reader must return it: by log time (all stamps are distinct).
fn expected(plan: &[(u32, i64, Vec<u8>)]) -> Vec<(u32, i64, Vec<u8>)> {
    let mut sorted = plan.to_vec();
    sorted.sort_by_key(|m| m.1);
    sorted
}

fn without_offsets(read: Vec<Read>) -> Vec<(u32, i64, Vec<u8>)> {
    read.into_iter().map(|(c, t, d, _)| (c, t, d)).collect()
}

/// `index_pos` as the writer stores it: the first field of the bag header record.
fn index_pos(bytes: &[u8]) -> usize {
    // magic (13) + header_len (4) + field len (4) + "index_pos=" (10)
    let b: [u8; 8] = bytes[31..39].try_into().expect("8 bytes");
    u64::from_le_bytes(b) as usize
}

const ALL: [Compression; 3] = [Compression::None, Compression::Bz2, Compression::Lz4];

// ----------------------------------------------------------------------------- the real bag

#[test]
fn the_kitti_bag_written_by_rosbags_matches_its_expected_json() {
    let Some(path) = common::shared_path("bags/kitti_2011_09_26_0052_ros1_bz2.bag") else {
        return;
    };
    let expected_path = PathBuf::from(format!("{}.expected.json", path.display()));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&expected_path).expect("expected.json"))
            .expect("valid json");
    let recording = roadtruth_recording::Recording::open(&path).expect("detected as a ROS1 bag");
    assert_eq!(recording.format(), &roadtruth_recording::Format::Ros1Bag);
    assert_eq!(recording.channels().len(), 7);
    let warnings = WarningSink::default();
    let bag = Ros1Bag::open(&path, &warnings).expect("opens");
    assert!(warnings.snapshot().is_empty(), "{:?}", warnings.snapshot());
    let info = bag.info();
    assert_eq!(info.format.name(), "ros1_bag");
    assert_eq!(info.size_bytes, 4_392_757);

    let mut channels: Vec<(String, String)> = info
        .channels
        .iter()
        .map(|c| (c.topic.clone(), c.message_type.clone()))
        .collect();
    channels.sort();
    let topics = doc["topics"].as_array().expect("topics");
    let want: Vec<(String, String)> = topics
        .iter()
        .map(|t| {
            (
                t["name"].as_str().expect("name").to_owned(),
                t["type"].as_str().expect("type").to_owned(),
            )
        })
        .collect();
    assert_eq!(channels, want);
    for (i, c) in info.channels.iter().enumerate() {
        assert_eq!(c.id as usize, i);
        assert!(
            c.definition.as_deref().is_some_and(|d| !d.is_empty()),
            "{}",
            c.topic
        );
    }

    let read = read_all(&bag).expect("every message reads");
    let topic = |ch: u32| info.channels[ch as usize].topic.clone();
    for t in topics {
        let name = t["name"].as_str().expect("name");
        let n = read.iter().filter(|m| topic(m.0) == name).count();
        assert_eq!(n as u64, t["count"].as_u64().expect("count"), "{name}");
    }
    let messages = doc["messages"].as_array().expect("messages");
    assert_eq!(read.len(), 19);
    assert_eq!(read.len(), messages.len());
    // The stream is in log-time order; expected.json breaks ties by topic name, the stream by
    // file order, so compare times in order and (time, topic) as sorted lists.
    let times: Vec<i64> = read.iter().map(|m| m.1).collect();
    let want_times: Vec<i64> = messages
        .iter()
        .map(|m| m["log_time_ns"].as_i64().expect("log_time_ns"))
        .collect();
    assert_eq!(times, want_times);
    let mut got: Vec<(i64, String)> = read.iter().map(|m| (m.1, topic(m.0))).collect();
    got.sort();
    let want: Vec<(i64, String)> = messages
        .iter()
        .map(|m| {
            (
                m["log_time_ns"].as_i64().expect("time"),
                m["topic"].as_str().expect("topic").to_owned(),
            )
        })
        .collect();
    assert_eq!(got, want);
    for pair in read.windows(2) {
        if pair[0].1 == pair[1].1 {
            assert!(pair[0].3 <= pair[1].3, "ties come in file order");
        }
    }

    let clouds: Vec<&Read> = read
        .iter()
        .filter(|m| topic(m.0) == "/kitti/velo/pointcloud")
        .collect();
    let want_clouds: Vec<&serde_json::Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/kitti/velo/pointcloud")
        .collect();
    assert_eq!(clouds.len(), 3);
    for (cloud, want) in clouds.iter().zip(want_clouds) {
        // PointCloud2 ends with `uint8[] data` then `bool is_dense`.
        let n = want["point_count"].as_u64().expect("point_count") as usize;
        let (payload, bytes) = (&cloud.2, n * 16);
        let end = payload.len() - 1;
        assert_eq!(payload[end], 1, "is_dense");
        assert_eq!(
            payload[end - bytes - 4..end - bytes],
            (bytes as u32).to_le_bytes()
        );
        let data = &payload[end - bytes..end];
        let hex = Sha256::digest(data).iter().fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        });
        assert_eq!(hex, want["sha256_bin"].as_str().expect("sha256_bin"));
    }
}

#[test]
fn reading_one_topic_of_the_kitti_bag_yields_only_its_three_messages() {
    let Some(path) = common::shared_path("bags/kitti_2011_09_26_0052_ros1_bz2.bag") else {
        return;
    };
    let bag = Ros1Bag::open(&path, &WarningSink::default()).expect("opens");
    let selected: Vec<bool> = bag
        .info()
        .channels
        .iter()
        .map(|c| c.topic == "/odom")
        .collect();
    let read = read_selected(&bag, &selected).expect("reads");
    assert_eq!(
        read.iter().map(|m| m.1).collect::<Vec<_>>(),
        vec![
            1_317_046_775_668_269_525,
            1_317_046_775_768_277_195,
            1_317_046_775_868_353_650
        ]
    );
}

// ----------------------------------------------------------------------------- round trips

#[test]
fn written_bags_read_back_every_message_in_time_order_for_none_bz2_and_lz4() {
    let plan = plan(60);
    for compression in ALL {
        let bytes = write_bag(options(compression, 300), &plan);
        let opened = open_bytes(&bytes);
        let bag = opened.bag.expect("opens");
        assert!(opened.warnings.snapshot().is_empty());
        let topics: Vec<&str> = bag
            .info()
            .channels
            .iter()
            .map(|c| c.topic.as_str())
            .collect();
        assert_eq!(topics, vec!["/a", "/b", "/c"]);
        let read = read_all(&bag).expect("reads");
        assert_eq!(without_offsets(read), expected(&plan), "{compression:?}");
    }
}

#[test]
fn uncompressed_chunks_are_borrowed_from_the_map_and_compressed_ones_shared() {
    let plan = plan(12);
    for compression in ALL {
        let opened = open_bytes(&write_bag(options(compression, 200), &plan));
        let bag = opened.bag.expect("opens");
        for m in bag.messages(&[true, true, true], &WarningSink::default()) {
            let Body::Raw(bytes) = m.expect("reads").body else {
                panic!("raw")
            };
            let borrowed = matches!(bytes, Bytes::Borrowed(_));
            let shared = matches!(bytes, Bytes::Shared { .. });
            assert_eq!(
                (borrowed, shared),
                (
                    compression == Compression::None,
                    compression != Compression::None
                )
            );
        }
    }
}

#[test]
fn selecting_one_topic_skips_the_others_and_keeps_time_order() {
    let plan = plan(45);
    let opened = open_bytes(&write_bag(options(Compression::Lz4, 250), &plan));
    let bag = opened.bag.expect("opens");
    let read = read_selected(&bag, &[false, true, false]).expect("reads");
    let want: Vec<_> = expected(&plan).into_iter().filter(|m| m.0 == 1).collect();
    assert_eq!(want.len(), 15);
    assert_eq!(without_offsets(read), want);
}

#[test]
fn chunks_without_a_selected_connection_are_never_decompressed() {
    // One message per chunk; break the bz2 stream of the chunk holding message 2 (topic /c).
    let plan = plan(6);
    let mut bytes = write_bag(options(Compression::Bz2, 0), &plan);
    let chunk_starts: Vec<usize> = bytes
        .windows(12)
        .enumerate()
        .filter(|(_, w)| *w == b"compression=")
        .map(|(i, _)| i)
        .collect();
    assert_eq!(chunk_starts.len(), 6);
    let bz_magic = chunk_starts[2]
        + bytes[chunk_starts[2]..]
            .windows(4)
            .position(|w| w == b"BZh9")
            .expect("a bz2 stream");
    bytes[bz_magic + 20] ^= 0x55;
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("the index is intact");
    let only_a = read_selected(&bag, &[true, false, false]).expect("/a never touches /c's chunk");
    assert_eq!(only_a.len(), 2);
    let err = read_all(&bag).expect_err("reading /c hits the broken chunk");
    assert!(matches!(err, RecordingError::Decompress { .. }), "{err}");
}

#[test]
fn connections_sharing_topic_and_type_become_one_channel() {
    let mut w =
        BagWriter::new(Cursor::new(Vec::new()), options(Compression::None, 100)).expect("writer");
    let first = w.add_connection("/tf", "tf2_msgs/TFMessage", "m", "");
    let second = w.add_connection("/tf", "tf2_msgs/TFMessage", "m", "");
    let other = w.add_connection("/imu", "sensor_msgs/Imu", "m", "");
    w.write(second, Stamp(2_000_000_000), b"second")
        .expect("write");
    w.write(first, Stamp(1_000_000_000), b"first")
        .expect("write");
    w.write(other, Stamp(3_000_000_000), b"imu").expect("write");
    let bytes = w.finish().expect("finish").into_inner();
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("opens");
    let channels: Vec<(u32, &str)> = bag
        .info()
        .channels
        .iter()
        .map(|c| (c.id, c.topic.as_str()))
        .collect();
    assert_eq!(channels, vec![(0, "/tf"), (1, "/imu")]);
    let read = without_offsets(read_all(&bag).expect("reads"));
    assert_eq!(
        read,
        vec![
            (0, 1_000_000_000, b"first".to_vec()),
            (0, 2_000_000_000, b"second".to_vec()),
            (1, 3_000_000_000, b"imu".to_vec())
        ]
    );
}

// ----------------------------------------------------------------------------- no index

#[test]
fn a_bag_cut_at_its_index_reads_every_message_through_the_linear_scan() {
    let plan = plan(40);
    for compression in ALL {
        let bytes = write_bag(options(compression, 300), &plan);
        let cut = &bytes[..index_pos(&bytes)];
        let opened = open_bytes(cut);
        let bag = opened.bag.expect("opens without its index");
        assert_eq!(codes(&opened.warnings), vec!["ros1_truncated"]);
        let message = &opened.warnings.snapshot()[0].message;
        assert!(
            message.contains(&format!("byte offset {}", cut.len())),
            "{message}"
        );
        let read = read_all(&bag).expect("reads");
        assert_eq!(without_offsets(read), expected(&plan), "{compression:?}");
    }
}

#[test]
fn a_bag_whose_recorder_never_wrote_index_pos_is_scanned_with_a_warning() {
    let plan = plan(30);
    for compression in ALL {
        let mut bytes = write_bag(options(compression, 300), &plan);
        bytes[31..39].fill(0);
        let opened = open_bytes(&bytes);
        let bag = opened.bag.expect("opens");
        assert_eq!(codes(&opened.warnings), vec!["ros1_index_missing"]);
        let read = read_all(&bag).expect("reads");
        assert_eq!(without_offsets(read), expected(&plan), "{compression:?}");
    }
}

#[test]
fn a_garbled_chunk_info_falls_back_to_the_scan() {
    let plan = plan(30);
    let mut bytes = write_bag(options(Compression::Bz2, 300), &plan);
    let pos = index_pos(&bytes);
    let at = pos
        + bytes[pos..]
            .windows(9)
            .position(|w| w == b"chunk_pos")
            .expect("a chunk info");
    // Point the first chunk info 1 byte past its chunk.
    bytes[at + 10] = bytes[at + 10].wrapping_add(1);
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("opens");
    assert_eq!(codes(&opened.warnings), vec!["ros1_index_missing"]);
    assert_eq!(
        without_offsets(read_all(&bag).expect("reads")),
        expected(&plan)
    );
}

#[test]
fn a_bag_truncated_at_every_offset_errors_with_an_offset_or_recovers_a_prefix() {
    // Three chunks of a few hundred bytes each.
    let plan = plan(10);
    for compression in ALL {
        let bytes = write_bag(options(compression, 300), &plan);
        let end_of_data = index_pos(&bytes);
        let chunks = bytes[..end_of_data]
            .windows(12)
            .filter(|w| w == b"compression=")
            .count();
        let want = expected(&plan);
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cut.bag");
        let mut recovered_before = 0;
        for cut in 0..=bytes.len() {
            std::fs::write(&path, &bytes[..cut]).expect("write");
            let warnings = WarningSink::default();
            let bag = match Ros1Bag::open(&path, &warnings) {
                Ok(bag) => bag,
                Err(e) => {
                    assert!(e.to_string().contains("byte offset"), "cut {cut}: {e}");
                    assert!(cut < 4096 + 13, "cut {cut} after the header: {e}");
                    continue;
                }
            };
            let read = without_offsets(read_all(&bag).expect("recovered chunks read whole"));
            assert!(read.iter().all(|m| want.contains(m)), "cut {cut}");
            assert!(
                read.len() >= recovered_before,
                "{compression:?} cut {cut} of {} (index at {end_of_data}) lost messages: {} < {recovered_before}; {:?}",
                bytes.len(),
                read.len(),
                warnings.snapshot()
            );
            recovered_before = read.len();
            if cut == bytes.len() {
                assert!(warnings.snapshot().is_empty());
                assert_eq!(read, want);
            } else {
                assert!(!warnings.snapshot().is_empty(), "cut {cut} warns");
            }
            if cut >= end_of_data {
                assert_eq!(read.len(), want.len(), "cut {cut} inside the index");
            }
        }
        assert_eq!(recovered_before, want.len());
        assert_eq!(chunks, 3, "{compression:?}");
    }
}

// ----------------------------------------------------------------------------- bad input

fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut out = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
    out
}

fn record(header: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
    let header = header.concat();
    let mut out = (header.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out
}

fn bag_header(index_pos: u64, conns: u32, chunks: u32) -> Vec<u8> {
    record(
        &[
            field("index_pos", &index_pos.to_le_bytes()),
            field("conn_count", &conns.to_le_bytes()),
            field("chunk_count", &chunks.to_le_bytes()),
            field("op", &[3]),
        ],
        b"",
    )
}

fn time(sec: u32) -> Vec<u8> {
    [sec.to_le_bytes(), 0u32.to_le_bytes()].concat()
}

fn connection(conn: u32, topic: &str) -> Vec<u8> {
    record(
        &[
            field("op", &[7]),
            field("conn", &conn.to_le_bytes()),
            field("topic", topic.as_bytes()),
        ],
        &[
            field("topic", topic.as_bytes()),
            field("type", b"std_msgs/String"),
            field("md5sum", b"992ce8a1687cec8c8bd883ec73ca41d1"),
        ]
        .concat(),
    )
}

fn message(conn: u32, sec: u32, data: &[u8]) -> Vec<u8> {
    record(
        &[
            field("op", &[2]),
            field("conn", &conn.to_le_bytes()),
            field("time", &time(sec)),
        ],
        data,
    )
}

fn chunk(compression: &str, size: u32, data: &[u8]) -> Vec<u8> {
    record(
        &[
            field("op", &[5]),
            field("compression", compression.as_bytes()),
            field("size", &size.to_le_bytes()),
        ],
        data,
    )
}

fn chunk_info(chunk_pos: u64, conn: u32, count: u32, start: u32, end: u32) -> Vec<u8> {
    record(
        &[
            field("op", &[6]),
            field("ver", &1u32.to_le_bytes()),
            field("chunk_pos", &chunk_pos.to_le_bytes()),
            field("start_time", &time(start)),
            field("end_time", &time(end)),
            field("count", &1u32.to_le_bytes()),
        ],
        &[conn.to_le_bytes(), count.to_le_bytes()].concat(),
    )
}

/// magic + bag header + `data` records + an index of one connection and the given chunk
/// infos (their `chunk_pos` relative to the start of `data`).
fn hand_bag(data: &[u8], infos: &[(u64, u32, u32, u32, u32)]) -> Vec<u8> {
    let header_len = bag_header(0, 0, 0).len() as u64;
    let data_start = 13 + header_len;
    let index_pos = data_start + data.len() as u64;
    let mut out = b"#ROSBAG V2.0\n".to_vec();
    out.extend(bag_header(index_pos, 1, infos.len() as u32));
    out.extend_from_slice(data);
    out.extend(connection(0, "/s"));
    for &(pos, conn, count, start, end) in infos {
        out.extend(chunk_info(data_start + pos, conn, count, start, end));
    }
    out
}

#[test]
fn an_unchunked_bag_reads_its_top_level_messages_with_and_without_an_index() {
    let data = [
        connection(0, "/s"),
        message(0, 20, b"late"),
        message(0, 10, b"early"),
        message(0, 30, b"last"),
    ]
    .concat();
    let bytes = hand_bag(&data, &[]);
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("opens");
    assert!(opened.warnings.snapshot().is_empty());
    let read = read_all(&bag).expect("reads");
    let payloads: Vec<&[u8]> = read.iter().map(|m| m.2.as_slice()).collect();
    assert_eq!(payloads, vec![&b"early"[..], b"late", b"last"]);
    assert_eq!(read[0].1, 10_000_000_000);
    // Offsets are those of the message records in the file.
    let early_at =
        13 + bag_header(0, 0, 0).len() + connection(0, "/s").len() + message(0, 20, b"late").len();
    assert_eq!(read[0].3, early_at as u64);

    let mut no_index = bytes.clone();
    no_index[31..39].fill(0);
    let opened = open_bytes(&no_index);
    let bag = opened.bag.expect("opens");
    assert_eq!(codes(&opened.warnings), vec!["ros1_index_missing"]);
    assert_eq!(read_all(&bag).expect("reads"), read);
}

#[test]
fn an_empty_file_is_a_truncated_magic() {
    let opened = open_bytes(b"");
    let err = opened.bag.expect_err("empty");
    assert!(
        matches!(
            err,
            RecordingError::Truncated {
                offset: 0,
                needed: 13,
                available: 0,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_wrong_magic_is_malformed_at_offset_0() {
    let opened = open_bytes(b"#ROSBAG V1.2\nwhatever");
    let err = opened.bag.expect_err("wrong magic");
    assert!(
        matches!(err, RecordingError::Malformed { offset: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains(&opened.path.display().to_string()));
}

#[test]
fn garbage_after_the_magic_is_an_error_at_offset_13() {
    let mut bytes = b"#ROSBAG V2.0\n".to_vec();
    bytes.extend_from_slice(&[0xff; 64]);
    let err = open_bytes(&bytes).bag.expect_err("garbage");
    assert!(
        matches!(err, RecordingError::TooLarge { offset: 13, .. }),
        "{err}"
    );
}

#[test]
fn a_bag_header_overrunning_the_file_is_a_truncation_error() {
    let mut bytes = b"#ROSBAG V2.0\n".to_vec();
    let header = bag_header(0, 0, 0);
    bytes.extend_from_slice(&header[..header.len() - 10]);
    let err = open_bytes(&bytes).bag.expect_err("overrun");
    assert!(
        matches!(
            err,
            RecordingError::Truncated {
                offset: 13,
                needed,
                ..
            } if needed == header.len() as u64
        ),
        "{err}"
    );
}

#[test]
fn a_message_record_overrunning_the_file_leaves_the_messages_before_it_with_a_warning() {
    let mut data = [connection(0, "/s"), message(0, 1, b"whole")].concat();
    let mut overrun = message(0, 2, b"0123456789");
    overrun.truncate(overrun.len() - 4);
    data.extend(overrun);
    let mut bytes = b"#ROSBAG V2.0\n".to_vec();
    bytes.extend(bag_header(0, 0, 0));
    let overrun_at = bytes.len() + connection(0, "/s").len() + message(0, 1, b"whole").len();
    bytes.extend(data);
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("opens");
    let warnings = opened.warnings.snapshot();
    assert_eq!(
        warnings.iter().map(|w| w.code.as_str()).collect::<Vec<_>>(),
        vec!["ros1_index_missing", "ros1_truncated"]
    );
    assert!(
        warnings[1]
            .message
            .contains(&format!("byte offset {overrun_at}")),
        "{}",
        warnings[1].message
    );
    let read = read_all(&bag).expect("reads");
    assert_eq!(read.len(), 1);
    assert_eq!(read[0].2, b"whole");
}

#[test]
fn a_chunk_compressed_with_zip_is_refused_naming_its_offset() {
    let inner = [connection(0, "/s"), message(0, 1, b"x")].concat();
    let data = chunk("zip", inner.len() as u32, &inner);
    let bytes = hand_bag(&data, &[(0, 0, 1, 1, 1)]);
    let chunk_at = 13 + bag_header(0, 0, 0).len() as u64;
    let err = open_bytes(&bytes).bag.expect_err("zip");
    assert!(
        matches!(
            &err,
            RecordingError::UnknownCompression { offset, compression, .. }
                if *offset == chunk_at && compression == "zip"
        ),
        "{err}"
    );
}

#[test]
fn a_chunk_declaring_an_absurd_size_is_refused_before_allocating() {
    let data = chunk("bz2", u32::MAX, b"BZh9 not really");
    let bytes = hand_bag(&data, &[(0, 0, 1, 1, 1)]);
    let err = open_bytes(&bytes).bag.expect_err("absurd");
    assert!(
        matches!(
            err,
            RecordingError::TooLarge {
                declared: 4_294_967_295,
                limit: 2_147_483_648,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_chunk_that_decompresses_past_its_declared_size_fails_to_read() {
    let inner = [connection(0, "/s"), message(0, 1, &[7; 100])].concat();
    let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
    std::io::Write::write_all(&mut enc, &inner).expect("compress");
    let compressed = enc.finish().expect("compress");
    let data = chunk("bz2", 50, &compressed);
    let bytes = hand_bag(&data, &[(0, 0, 1, 1, 1)]);
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("the index is fine");
    let err = read_all(&bag).expect_err("lying size");
    assert!(
        matches!(&err, RecordingError::Decompress { compression: "bz2", why, .. } if why.contains("50")),
        "{err}"
    );
}

#[test]
fn a_corrupt_bz2_chunk_fails_with_a_decompress_error() {
    let data = chunk("bz2", 64, b"BZh91AY&SY this is not bzip2 data at all");
    let bytes = hand_bag(&data, &[(0, 0, 1, 1, 1)]);
    let opened = open_bytes(&bytes);
    let bag = opened.bag.expect("the index is fine");
    let err = read_all(&bag).expect_err("corrupt");
    assert!(matches!(err, RecordingError::Decompress { .. }), "{err}");
}

fn read_everything_without_panicking(path: &Path) {
    let warnings = WarningSink::default();
    if let Ok(bag) = Ros1Bag::open(path, &warnings) {
        let all = vec![true; bag.info().channels.len()];
        for m in bag.messages(&all, &warnings) {
            if m.is_err() {
                break;
            }
        }
    }
}

/// The bag header is padded to 4096 bytes; flips in the padding prove nothing.
fn flip_position(bytes: &[u8], raw: usize) -> usize {
    let header_fields_end = 13 + 4 + 69 + 4;
    let padding = 4096 - 69 - 8;
    let p = raw % (bytes.len() - padding);
    if p >= header_fields_end {
        p + padding
    } else {
        p
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(192))]

    #[test]
    fn random_byte_flips_in_a_valid_bag_never_panic(
        compression in prop::sample::select(ALL.to_vec()),
        flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
    ) {
        let mut bytes = write_bag(options(compression, 200), &plan(15));
        for (raw, value) in flips {
            let at = flip_position(&bytes, raw);
            bytes[at] ^= value | 1;
        }
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("flipped.bag");
        std::fs::write(&path, &bytes).expect("write");
        read_everything_without_panicking(&path);
    }
}
