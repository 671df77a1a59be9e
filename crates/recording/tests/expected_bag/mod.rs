//! Checks a recording against its `bags/<name>.expected.json` (written by the independent
//! Python `rosbags` library, see shared/data/README.md).
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

use roadtruth_recording::{Source, WarningSink};
use sha2::{Digest, Sha256};

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The PNG carried as the last field (u32 length + bytes) of a CDR `CompressedImage`.
fn png_of(payload: &[u8]) -> &[u8] {
    let start = payload
        .windows(8)
        .position(|w| w == b"\x89PNG\r\n\x1a\n")
        .expect("payload holds a PNG");
    let len = u32::from_le_bytes(payload[start - 4..start].try_into().expect("4 bytes"));
    assert_eq!(len as usize, payload.len() - start, "PNG is the last field");
    &payload[start..]
}

/// Asserts topics, types, counts, the ordered (topic, log time) list and the payload hashes.
pub fn check(source: &dyn Source, expected_json: &Path) {
    let text = std::fs::read_to_string(expected_json).expect("expected.json readable");
    let exp: serde_json::Value = serde_json::from_str(&text).expect("expected.json parses");

    let mut exp_topics: Vec<(String, String, u64)> = exp["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .map(|t| {
            (
                t["name"].as_str().expect("name").to_owned(),
                t["type"].as_str().expect("type").to_owned(),
                t["count"].as_u64().expect("count"),
            )
        })
        .collect();
    exp_topics.sort();

    let channels = &source.info().channels;
    let selected = vec![true; channels.len()];
    let warnings = WarningSink::default();
    let mut counts: BTreeMap<&str, u64> = BTreeMap::new();
    let mut seen: Vec<(i64, String)> = Vec::new();
    let mut last_time = i64::MIN;
    let mut hashes: BTreeMap<(String, i64), String> = BTreeMap::new();
    let types: BTreeMap<&str, &str> = channels
        .iter()
        .map(|c| (c.topic.as_str(), c.message_type.as_str()))
        .collect();
    let point_counts: BTreeMap<(String, i64), usize> = exp["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .filter_map(|m| {
            Some((
                (m["topic"].as_str()?.to_owned(), m["log_time_ns"].as_i64()?),
                m["point_count"].as_u64()? as usize,
            ))
        })
        .collect();
    for m in source.messages(&selected, &warnings) {
        let m = m.expect("message reads");
        let channel = &channels[m.channel as usize];
        let t = m.log_time.ns();
        assert!(t >= last_time, "log-time order: {t} after {last_time}");
        last_time = t;
        *counts.entry(channel.topic.as_str()).or_default() += 1;
        seen.push((t, channel.topic.clone()));
        let roadtruth_recording::Body::Raw(bytes) = &m.body else {
            panic!("raw payload expected");
        };
        let key = (channel.topic.clone(), t);
        if channel.message_type.ends_with("PointCloud2") {
            // `data` (u32 length + point_count·16 bytes) is followed by `bool is_dense`.
            let n = point_counts[&key] * 16;
            let end = bytes.len() - 1;
            let len = u32::from_le_bytes(bytes[end - n - 4..end - n].try_into().expect("4"));
            assert_eq!(len as usize, n, "data length of {key:?}");
            hashes.insert(key, hex(&Sha256::digest(&bytes[end - n..end])));
        } else if channel.message_type.ends_with("CompressedImage") {
            hashes.insert(key, hex(&Sha256::digest(png_of(bytes))));
        }
    }
    let got_topics: Vec<(String, String, u64)> = counts
        .iter()
        .map(|(t, n)| ((*t).to_owned(), types[t].to_owned(), *n))
        .collect();
    assert_eq!(got_topics, exp_topics);
    assert_eq!(channels.len(), exp_topics.len());

    // expected.json lists equal log times by topic name; the reader keeps file order, so
    // compare the order of times and the set at each time.
    let mut exp_seen: Vec<(i64, String)> = exp["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .map(|m| {
            (
                m["log_time_ns"].as_i64().expect("log time"),
                m["topic"].as_str().expect("topic").to_owned(),
            )
        })
        .collect();
    let got_times: Vec<i64> = seen.iter().map(|s| s.0).collect();
    let exp_times: Vec<i64> = exp_seen.iter().map(|s| s.0).collect();
    assert_eq!(got_times, exp_times);
    seen.sort();
    exp_seen.sort();
    assert_eq!(seen, exp_seen);

    let mut checked = 0;
    for m in exp["messages"].as_array().expect("messages") {
        let key = (
            m["topic"].as_str().expect("topic").to_owned(),
            m["log_time_ns"].as_i64().expect("time"),
        );
        for field in ["sha256_bin", "sha256_png"] {
            if let Some(want) = m[field].as_str() {
                assert_eq!(hashes[&key], want, "{field} of {key:?}");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 6, "3 clouds and 3 PNGs hashed");
    assert!(warnings.snapshot().is_empty(), "{:?}", warnings.snapshot());
}
