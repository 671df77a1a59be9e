//! MCAP files: the real KITTI excerpt, and fixtures written with the `mcap` crate's writer
//! (compressions, ordering, no summary, truncation at every byte, corruption).

mod common;
mod expected_bag;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use roadtruth_recording::mcap_source::McapSource;
use roadtruth_recording::{Body, Bytes, RecordingError, Source, WarningSink};

/// (channel index, log time, payload)
type Msg = (usize, u64, Vec<u8>);

const TOPICS: [&str; 2] = ["/a", "/b"];

/// Writes one chunk per inner list (the writer is flushed between them).
fn write_mcap(options: WriteOptions, chunks: &[Vec<Msg>]) -> Vec<u8> {
    let mut w = Writer::with_options(Cursor::new(Vec::new()), options).expect("writer");
    let schema = w
        .add_schema("std_msgs/msg/String", "ros2msg", b"string data")
        .expect("schema");
    let ids: Vec<u16> = TOPICS
        .iter()
        .map(|t| {
            w.add_channel(schema, t, "cdr", &BTreeMap::new())
                .expect("channel")
        })
        .collect();
    let mut sequence = 0;
    for chunk in chunks {
        for (ch, t, data) in chunk {
            sequence += 1;
            let header = MessageHeader {
                channel_id: ids[*ch],
                sequence,
                log_time: *t,
                publish_time: *t,
            };
            w.write_to_known_channel(&header, data).expect("write");
        }
        w.flush().expect("flush ends the chunk");
    }
    w.finish().expect("finish");
    w.into_inner().into_inner()
}

/// A payload that is recognisably its own and does not compress (xorshift bytes seeded by
/// `t`), so zstd stores it as raw literals.
fn payload(t: u64) -> Vec<u8> {
    let mut x = t.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..40)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

fn three_chunks() -> Vec<Vec<Msg>> {
    vec![
        vec![
            (0, 100, payload(100)),
            (1, 150, payload(150)),
            (0, 300, payload(300)),
        ],
        vec![(1, 200, payload(200)), (0, 400, payload(400))],
        vec![
            (0, 50, payload(50)),
            (1, 600, payload(600)),
            (1, 650, payload(650)),
        ],
    ]
}

fn save(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write fixture");
    p
}

/// (topic, log time, payload, whether the payload borrows the file)
fn read_all(source: &McapSource) -> Vec<(String, i64, Vec<u8>, bool)> {
    let selected = vec![true; source.info().channels.len()];
    source
        .messages(&selected, &WarningSink::default())
        .map(|m| {
            let m = m.expect("message");
            let Body::Raw(bytes) = m.body else {
                panic!("raw body")
            };
            let borrowed = matches!(bytes, Bytes::Borrowed(_));
            (
                source.info().channels[m.channel as usize].topic.clone(),
                m.log_time.ns(),
                bytes.to_vec(),
                borrowed,
            )
        })
        .collect()
}

fn sorted_expectation(chunks: &[Vec<Msg>]) -> Vec<(String, i64, Vec<u8>)> {
    let mut all: Vec<(String, i64, Vec<u8>)> = chunks
        .iter()
        .flatten()
        .map(|(c, t, d)| (TOPICS[*c].to_owned(), *t as i64, d.clone()))
        .collect();
    all.sort_by_key(|m| m.1);
    all
}

#[test]
fn the_kitti_mcap_file_matches_its_expected_json() {
    let Some(file) =
        common::shared_path("bags/kitti_2011_09_26_0052_mcap/kitti_2011_09_26_0052_mcap.mcap")
    else {
        return;
    };
    let Some(expected) = common::shared_path("bags/kitti_2011_09_26_0052_mcap.expected.json")
    else {
        return;
    };
    let warnings = WarningSink::default();
    let source = McapSource::open(&file, &warnings).expect("opens");
    assert_eq!(source.info().format.name(), "mcap");
    let cloud = source
        .info()
        .channels
        .iter()
        .find(|c| c.topic == "/kitti/velo/pointcloud")
        .expect("cloud channel");
    assert_eq!(cloud.message_type, "sensor_msgs/msg/PointCloud2");
    assert!(
        cloud
            .definition
            .as_deref()
            .is_some_and(|d| d.contains("PointField[] fields")),
        "ros2msg definition carried"
    );
    expected_bag::check(&source, &expected);
    assert!(warnings.snapshot().is_empty());
}

#[test]
fn zstd_lz4_and_uncompressed_chunks_read_back_every_message_in_time_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, compression) in [
        ("zstd", Some(Compression::Zstd)),
        ("lz4", Some(Compression::Lz4)),
        ("none", None),
    ] {
        let bytes = write_mcap(
            WriteOptions::new().compression(compression),
            &three_chunks(),
        );
        let path = save(dir.path(), &format!("{name}.mcap"), &bytes);
        let warnings = WarningSink::default();
        let source = McapSource::open(&path, &warnings).expect("opens");
        let channels: Vec<(&str, &str)> = source
            .info()
            .channels
            .iter()
            .map(|c| (c.topic.as_str(), c.message_type.as_str()))
            .collect();
        assert_eq!(
            channels,
            vec![("/a", "std_msgs/msg/String"), ("/b", "std_msgs/msg/String")]
        );
        let got = read_all(&source);
        let want = sorted_expectation(&three_chunks());
        assert_eq!(got.len(), 8, "{name}");
        for (g, w) in got.iter().zip(&want) {
            assert_eq!((&g.0, g.1, &g.2), (&w.0, w.1, &w.2), "{name}");
            // Uncompressed chunks are served straight from the map.
            assert_eq!(
                g.3,
                compression.is_none(),
                "{name}: zero-copy iff uncompressed"
            );
        }
        assert!(warnings.snapshot().is_empty(), "{name}");
    }
}

#[test]
fn out_of_order_log_times_across_chunks_come_out_sorted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let chunks = vec![
        vec![(0, 900, payload(900)), (0, 100, payload(100))],
        vec![(1, 500, payload(500)), (1, 50, payload(50))],
        vec![(0, 700, payload(700)), (1, 300, payload(300))],
    ];
    let path = save(
        dir.path(),
        "ooo.mcap",
        &write_mcap(WriteOptions::new(), &chunks),
    );
    let source = McapSource::open(&path, &WarningSink::default()).expect("opens");
    let times: Vec<i64> = read_all(&source).iter().map(|m| m.1).collect();
    assert_eq!(times, vec![50, 100, 300, 500, 700, 900]);
}

#[test]
fn selecting_one_channel_yields_only_its_messages() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = save(
        dir.path(),
        "sel.mcap",
        &write_mcap(WriteOptions::new(), &three_chunks()),
    );
    let source = McapSource::open(&path, &WarningSink::default()).expect("opens");
    let times: Vec<i64> = source
        .messages(&[false, true], &WarningSink::default())
        .map(|m| {
            let m = m.expect("message");
            assert_eq!(m.channel, 1);
            m.log_time.ns()
        })
        .collect();
    assert_eq!(times, vec![150, 200, 600, 650]);
}

fn no_summary() -> WriteOptions {
    WriteOptions::new()
        .emit_summary_records(false)
        .emit_summary_offsets(false)
        .emit_statistics(false)
        .emit_chunk_indexes(false)
        .emit_attachment_indexes(false)
        .emit_metadata_indexes(false)
        .repeat_channels(false)
        .repeat_schemas(false)
}

#[test]
fn a_file_without_summary_reads_linearly_without_warnings() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, options) in [
        ("chunked", no_summary()),
        ("unchunked", no_summary().use_chunks(false)),
    ] {
        let path = save(
            dir.path(),
            &format!("{name}.mcap"),
            &write_mcap(options, &three_chunks()),
        );
        let warnings = WarningSink::default();
        let source = McapSource::open(&path, &warnings).expect("opens");
        let got: Vec<(String, i64, Vec<u8>)> = read_all(&source)
            .into_iter()
            .map(|m| (m.0, m.1, m.2))
            .collect();
        assert_eq!(got, sorted_expectation(&three_chunks()), "{name}");
        assert!(
            warnings.snapshot().is_empty(),
            "{name}: {:?}",
            warnings.snapshot()
        );
    }
}

#[test]
fn a_truncated_mcap_recovers_every_complete_message_at_every_cut() {
    let dir = tempfile::tempdir().expect("tempdir");
    let full = write_mcap(WriteOptions::new(), &three_chunks());
    // Chunk extents and message counts, read by the mcap crate (an independent reader).
    let summary = mcap::Summary::read(&full)
        .expect("summary")
        .expect("has one");
    let chunk_ends: Vec<(u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|ci| {
            let n = summary.stream_chunk(&full, ci).expect("chunk").count();
            (ci.chunk_start_offset + ci.chunk_length, n)
        })
        .collect();
    assert_eq!(chunk_ends.len(), 3);
    let header_end = 8 + 9 + u64::from_le_bytes(full[9..17].try_into().expect("8")) as usize;
    let path = dir.path().join("cut.mcap");
    for cut in 0..full.len() {
        std::fs::write(&path, &full[..cut]).expect("write");
        let warnings = WarningSink::default();
        match McapSource::open(&path, &warnings) {
            Err(e) => {
                assert!(cut < header_end, "cut {cut}: unexpected error {e}");
                assert!(
                    matches!(e, RecordingError::Truncated { .. }),
                    "cut {cut}: {e}"
                );
                assert!(e.to_string().contains("byte offset"), "{e}");
            }
            Ok(source) => {
                assert!(cut >= header_end, "cut {cut} inside the header opened");
                let expected: usize = chunk_ends
                    .iter()
                    .filter(|(end, _)| *end <= cut as u64)
                    .map(|(_, n)| n)
                    .sum();
                let got = read_all(&source);
                assert_eq!(got.len(), expected, "cut {cut}");
                assert!(got.windows(2).all(|w| w[0].1 <= w[1].1), "cut {cut}: order");
                let codes: Vec<String> = warnings.snapshot().into_iter().map(|w| w.code).collect();
                assert_eq!(codes, vec!["mcap_truncated".to_owned()], "cut {cut}");
                let message = &warnings.snapshot()[0].message;
                assert!(
                    message.contains(&format!("{expected} complete messages")),
                    "{message}"
                );
            }
        }
    }
}

/// Flips one byte in the middle of the first chunk's (compressed) data; returns the chunk's
/// offset.
fn corrupt_first_chunk(bytes: &mut [u8]) -> u64 {
    let summary = mcap::Summary::read(bytes)
        .expect("summary")
        .expect("has one");
    let ci = &summary.chunk_indexes[0];
    // The payloads are random, so the middle of zstd data is raw literals: a flipped byte
    // changes the output without breaking the frame, and only the CRC can tell.
    let start = ci.compressed_data_offset().expect("offset");
    let flip = (start + ci.compressed_size / 2) as usize;
    bytes[flip] ^= 0x20;
    ci.chunk_start_offset
}

#[test]
fn a_corrupted_byte_inside_a_chunk_fails_its_crc_naming_the_chunk_offset() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, compression) in [("none", None), ("zstd", Some(Compression::Zstd))] {
        let mut bytes = write_mcap(
            WriteOptions::new().compression(compression),
            &three_chunks(),
        );
        let offset = corrupt_first_chunk(&mut bytes);
        let path = save(dir.path(), &format!("crc-{name}.mcap"), &bytes);
        let source = McapSource::open(&path, &WarningSink::default()).expect("opens");
        let first_error = source
            .messages(&[true, true], &WarningSink::default())
            .find_map(Result::err)
            .expect("an error");
        match first_error {
            RecordingError::CrcMismatch {
                offset: o,
                expected,
                actual,
                ..
            } => {
                assert_eq!(o, offset, "{name}");
                assert_ne!(expected, actual);
            }
            other => panic!("{name}: expected a CRC mismatch, got {other}"),
        }
    }
}

#[test]
fn an_unknown_compression_name_is_reported_with_the_chunk_offset() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut bytes = write_mcap(WriteOptions::new(), &three_chunks());
    let first = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has one")
        .chunk_indexes[0]
        .chunk_start_offset;
    // Same length, so every record stays in place (the summary CRC then fails: linear path).
    let needle = b"\x04\0\0\0zstd";
    let mut i = 0;
    while let Some(p) = bytes[i..].windows(needle.len()).position(|w| w == needle) {
        bytes[i + p + 4..i + p + 8].copy_from_slice(b"brot");
        i += p + needle.len();
    }
    let path = save(dir.path(), "brot.mcap", &bytes);
    let err = McapSource::open(&path, &WarningSink::default()).map_or_else(
        |e| e,
        |s| {
            s.messages(&[true, true], &WarningSink::default())
                .find_map(Result::err)
                .expect("an error")
        },
    );
    match err {
        RecordingError::UnknownCompression {
            offset,
            compression,
            ..
        } => {
            assert_eq!(compression, "brot");
            assert_eq!(offset, first);
        }
        other => panic!("expected UnknownCompression, got {other}"),
    }
}

#[test]
fn an_empty_file_and_a_wrong_magic_are_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let empty = save(dir.path(), "empty.mcap", b"");
    let err = McapSource::open(&empty, &WarningSink::default()).expect_err("empty");
    assert!(
        matches!(err, RecordingError::Truncated { offset: 0, .. }),
        "{err}"
    );
    let wrong = save(dir.path(), "wrong.mcap", b"\x89MCAP1\r\nxxxxxxxxxxxxxxxx");
    let err = McapSource::open(&wrong, &WarningSink::default()).expect_err("magic");
    assert!(
        matches!(err, RecordingError::Malformed { offset: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("wrong.mcap"), "{err}");
}

#[test]
fn a_channel_with_an_unknown_encoding_is_skipped_with_a_warning() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut w = Writer::new(Cursor::new(Vec::new())).expect("writer");
    let json = w
        .add_channel(0, "/json", "json", &BTreeMap::new())
        .expect("channel");
    let schema = w
        .add_schema("std_msgs/msg/String", "ros2msg", b"string data")
        .expect("s");
    let cdr = w
        .add_channel(schema, "/cdr", "cdr", &BTreeMap::new())
        .expect("channel");
    for (i, ch) in [json, cdr, json].into_iter().enumerate() {
        let header = MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: i as u64,
            publish_time: i as u64,
        };
        w.write_to_known_channel(&header, b"{}").expect("write");
    }
    w.finish().expect("finish");
    let path = save(dir.path(), "json.mcap", &w.into_inner().into_inner());
    let warnings = WarningSink::default();
    let source = McapSource::open(&path, &warnings).expect("opens");
    assert_eq!(source.info().channels.len(), 1);
    assert_eq!(source.info().channels[0].topic, "/cdr");
    assert_eq!(read_all(&source).len(), 1);
    let codes: Vec<String> = warnings.snapshot().into_iter().map(|w| w.code).collect();
    assert_eq!(codes, vec!["mcap_unknown_encoding".to_owned()]);
}
