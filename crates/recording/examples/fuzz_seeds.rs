//! Writes small seed inputs for every fuzz target into `DIR/<target>/`: valid recordings of
//! each container and compression, and one payload of every message type in both encodings.
//! Used by `scripts/fuzz.sh`; the fuzzers mutate from here.
//!
//! `cargo run --release -p roadtruth-recording --example fuzz_seeds -- fuzz/corpus`

use std::path::{Path, PathBuf};

use roadtruth_recording::Encoding;
use roadtruth_recording::fixtures::{
    FUZZ_MESSAGE_TYPES, encode_payload, sample_bag, sample_mcap, sample_payloads,
};
use roadtruth_recording::ros1::Compression;

fn put(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join(name), bytes)
}

/// The fuzz targets prepend the format's magic themselves, so seeds leave it out.
fn without<'a>(magic: &[u8], bytes: &'a [u8]) -> &'a [u8] {
    bytes.strip_prefix(magic).unwrap_or(bytes)
}

fn db3(path: &Path) -> rusqlite::Result<()> {
    let _ = std::fs::remove_file(path);
    let conn = rusqlite::Connection::open(path)?;
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                               timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
    )?;
    for (i, (topic, _, ros2_type, payload)) in sample_payloads().into_iter().enumerate() {
        let id = i as i64 + 1;
        conn.execute(
            "INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
            rusqlite::params![id, topic, ros2_type],
        )?;
        conn.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![
                id,
                1_700_000_000_000_000_000_i64 + id,
                encode_payload(Encoding::Cdr, &payload)
            ],
        )?;
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "fuzz/corpus".into()),
    );

    let ros1 = root.join("ros1_bag");
    for c in [Compression::None, Compression::Bz2, Compression::Lz4] {
        let bag = sample_bag(c, &[("/thing", "my_msgs/Thing", "int32 a\n")]);
        put(
            &ros1,
            &format!("sample-{}", c.name()),
            without(b"#ROSBAG V2.0\n", &bag),
        )?;
    }

    let mcap_dir = root.join("mcap");
    let magic = b"\x89MCAP0\r\n";
    for (name, options) in [
        (
            "zstd",
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)),
        ),
        (
            "lz4",
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)),
        ),
        ("none", mcap::WriteOptions::new().compression(None)),
        ("unchunked", mcap::WriteOptions::new().use_chunks(false)),
        (
            "no-summary",
            mcap::WriteOptions::new()
                .emit_summary_records(false)
                .emit_summary_offsets(false),
        ),
    ] {
        put(
            &mcap_dir,
            &format!("sample-{name}"),
            without(magic, &sample_mcap(options)),
        )?;
    }

    let db3_dir = root.join("db3");
    std::fs::create_dir_all(&db3_dir)?;
    db3(&db3_dir.join("sample"))?;

    let meta = root.join("rosbag2_metadata");
    for version in [4, 5, 9] {
        let yaml = format!(
            "rosbag2_bagfile_information:\n  version: {version}\n  storage_identifier: sqlite3\n  \
             relative_file_paths:\n    - a.db3\n  duration:\n    nanoseconds: 1\n  starting_time:\n    \
             nanoseconds_since_epoch: 1\n  message_count: 1\n  topics_with_message_count:\n    - \
             topic_metadata:\n        name: /imu\n        type: sensor_msgs/msg/Imu\n        \
             serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: 1\n  \
             compression_format: \"\"\n  compression_mode: \"\"\n"
        );
        put(&meta, &format!("v{version}"), yaml.as_bytes())?;
    }

    // KITTI: the files of one frame, NUL-separated in the order the target splits them.
    let kitti = root.join("kitti");
    let oxts = "49.015003823272 8.4342971002335 116.43032836914 0.035752 0.00903 -1.2080102 \
                -2.0133789 8.5042047 -0.0048694 0.16779 -0.0046262 0.037318 -0.035011 9.8048046 \
                0.0014627 -0.0047627 9.7956829 0.0041071 0.0054214 -0.0041479 0.0038932 0.0059981 \
                -0.0041456 0.53427669629376 0.1224 4 11 6 6 0";
    let velo = [1.0f32, 2.0, -1.5, 0.3, 5.0, -2.0, -1.4, 0.5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect::<Vec<u8>>();
    let parts: Vec<Vec<u8>> = vec![
        oxts.into(),
        b"2011-09-26 13:02:25.964389445\n".to_vec(),
        b"S_rect_02: 1.242000e+03 3.750000e+02\nK_02: 1 0 0 0 1 0 0 0 1\nD_02: 0 0 0 0 0\n\
          R_rect_02: 1 0 0 0 1 0 0 0 1\nP_rect_02: 721.5 0 609.5 44.8 0 721.5 172.8 0.2 0 0 1 0.0027\n\
          R_rect_00: 1 0 0 0 1 0 0 0 1\n"
            .to_vec(),
        b"R: 0 -1 0 0 0 -1 1 0 0\nT: -0.004 -0.076 -0.271\n".to_vec(),
        b"R: 1 0 0 0 1 0 0 0 1\nT: -0.81 0.32 -0.80\n".to_vec(),
        velo,
    ];
    put(&kitti, "frame", &parts.join(&0u8))?;

    // Messages: selector byte (type index << 1 | ros1) then the payload.
    let messages = root.join("messages");
    for (_, _, ros2_type, payload) in sample_payloads() {
        let index = FUZZ_MESSAGE_TYPES
            .iter()
            .position(|t| *t == ros2_type)
            .unwrap_or(0) as u8;
        for (bit, encoding) in [(0u8, Encoding::Cdr), (1, Encoding::Ros1)] {
            let mut seed = vec![index << 1 | bit];
            seed.extend(encode_payload(encoding, &payload));
            put(
                &messages,
                &format!("{}-{bit}", ros2_type.replace('/', "_")),
                &seed,
            )?;
        }
    }
    Ok(())
}
