//! The recordings in `../shared/data/bags` were written by the independent Python `rosbags`
//! library from real KITTI frames; each has an `.expected.json` written by that library. These
//! tests read them through the typed stream and compare every field the file lists, exactly.

mod common;

use std::path::Path;

use roadtruth_recording::summary::{Summary, SummaryParams};
use roadtruth_recording::{Payload, Recording};
use serde_json::Value;
use sha2::{Digest, Sha256};

fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().fold(String::new(), |mut s, b| {
        use std::fmt::Write as _;
        let _ = write!(s, "{b:02x}");
        s
    })
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array of numbers")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn expected(name: &str) -> Option<(Value, std::path::PathBuf)> {
    let json_path = common::shared_path(&format!("bags/{name}.expected.json"))?;
    let text = std::fs::read_to_string(&json_path).expect("readable expected.json");
    let v: Value = serde_json::from_str(&text).expect("valid expected.json");
    let data = json_path.parent()?.parent()?.to_path_buf();
    let rel = v
        .get("bag_dir")
        .and_then(Value::as_str)
        .or_else(|| v["path"].as_str())
        .expect("path in expected.json")
        .to_owned();
    Some((v, data.join(rel)))
}

/// Opens `path`, reads every message typed, and checks it against `exp`.
fn check_recording(exp: &Value, path: &Path) {
    let rec = Recording::open(path).unwrap_or_else(|e| panic!("open {}: {e:#?}", path.display()));

    // Topics, types, counts and stamps, through the summary.
    let summary = Summary::of(&rec, SummaryParams::default()).expect("summary");
    // The service stores the summary as JSON and hands it back to the evaluation: it must
    // read back as the same value.
    let stored = serde_json::to_value(&summary).expect("summary as JSON");
    let back: Summary = serde_json::from_value(stored).expect("summary from JSON");
    assert_eq!(back, summary, "the summary survives a JSON round trip");
    assert_eq!(
        summary.message_count,
        exp["message_count"].as_u64().expect("count")
    );
    let want_topics = exp["topics"].as_array().expect("topics");
    assert_eq!(summary.topics.len(), want_topics.len(), "topic count");
    for (got, want) in summary.topics.iter().zip(want_topics) {
        assert_eq!(got.name, want["name"].as_str().expect("name"));
        assert_eq!(got.message_type, want["type"].as_str().expect("type"));
        assert_eq!(Some(got.count), want["count"].as_u64());
        assert_eq!(got.first_stamp_ns, want["first_stamp_ns"].as_i64());
        assert_eq!(got.last_stamp_ns, want["last_stamp_ns"].as_i64());
    }

    // Every message, in log-time order, field by field.
    let all = vec![true; rec.channels().len()];
    let got: Vec<_> = rec
        .messages(&all)
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("decode {}: {e:#?}", path.display()));
    // The stream is in log-time order. Among equal log times the reader keeps file order while
    // expected.json sorts by topic name, so compare in (log time, topic) order.
    assert!(
        got.windows(2).all(|w| w[0].log_time <= w[1].log_time),
        "time order"
    );
    let mut got = got;
    got.sort_by(|a, b| (a.log_time, &*a.topic).cmp(&(b.log_time, &*b.topic)));
    let mut want = exp["messages"].as_array().expect("messages").clone();
    want.sort_by(|a, b| {
        (a["log_time_ns"].as_i64(), a["topic"].as_str())
            .cmp(&(b["log_time_ns"].as_i64(), b["topic"].as_str()))
    });
    assert_eq!(got.len(), want.len(), "message count");
    for (i, (m, w)) in got.iter().zip(&want).enumerate() {
        let ctx = format!("{} message {i} ({})", path.display(), m.topic);
        assert_eq!(&*m.topic, w["topic"].as_str().expect("topic"), "{ctx}");
        assert_eq!(Some(m.log_time.ns()), w["log_time_ns"].as_i64(), "{ctx}");
        assert_eq!(
            m.payload.header_stamp().map(roadtruth_types::Stamp::ns),
            w["stamp_ns"].as_i64(),
            "{ctx}"
        );
        check_payload(&m.payload, w, &ctx);
    }
}

fn check_payload(p: &Payload, w: &Value, ctx: &str) {
    match p {
        Payload::PointCloud(c) => {
            assert_eq!(c.frame_id, w["frame_id"].as_str().expect("frame"), "{ctx}");
            assert_eq!(
                Some(c.points.len() as u64),
                w["point_count"].as_u64(),
                "{ctx}"
            );
            // The cloud's bytes are the source `.bin` byte for byte: every float bit-exact.
            let bytes: &[u8] = bytemuck::cast_slice(&c.points);
            assert_eq!(
                sha256_hex(bytes),
                w["sha256_bin"].as_str().expect("sha"),
                "{ctx}"
            );
            for (p, want) in c
                .points
                .iter()
                .zip(w["first_points_xyzi"].as_array().expect("pts"))
            {
                let want: Vec<f32> = f64s(want).iter().map(|&v| v as f32).collect();
                assert_eq!(
                    [p.x, p.y, p.z, p.intensity].map(f32::to_bits).to_vec(),
                    want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "{ctx}"
                );
            }
        }
        Payload::Image(img) => {
            assert_eq!(Some(u64::from(img.width)), w["width"].as_u64(), "{ctx}");
            assert_eq!(Some(u64::from(img.height)), w["height"].as_u64(), "{ctx}");
            assert_eq!(w["encoding"].as_str(), Some("rgb8"), "{ctx}");
            assert_eq!(img.encoding, roadtruth_types::PixelEncoding::Rgb8, "{ctx}");
            assert_eq!(img.step, img.width * 3, "{ctx}");
            assert_eq!(
                sha256_hex(&img.data),
                w["sha256_rgb"].as_str().expect("sha"),
                "{ctx}"
            );
        }
        Payload::CompressedImage(img) => {
            assert_eq!(img.format, roadtruth_types::CompressedFormat::Png, "{ctx}");
            assert_eq!(
                sha256_hex(&img.data),
                w["sha256_png"].as_str().expect("sha"),
                "{ctx}"
            );
            let rgb = image::load_from_memory(&img.data)
                .expect("png decodes")
                .to_rgb8();
            assert_eq!(Some(u64::from(rgb.width())), w["width"].as_u64(), "{ctx}");
            assert_eq!(Some(u64::from(rgb.height())), w["height"].as_u64(), "{ctx}");
            assert_eq!(
                sha256_hex(rgb.as_raw()),
                w["sha256_rgb"].as_str().expect("sha"),
                "{ctx}"
            );
        }
        Payload::CameraInfo(c) => {
            assert_eq!(Some(u64::from(c.width)), w["width"].as_u64(), "{ctx}");
            assert_eq!(Some(u64::from(c.height)), w["height"].as_u64(), "{ctx}");
            assert_eq!(c.p.to_vec(), f64s(&w["P"]), "{ctx}");
        }
        Payload::Gnss(g) => {
            assert_eq!(Some(g.latitude_deg), w["latitude"].as_f64(), "{ctx}");
            assert_eq!(Some(g.longitude_deg), w["longitude"].as_f64(), "{ctx}");
            assert_eq!(Some(g.altitude_m), w["altitude"].as_f64(), "{ctx}");
            assert!(g.status.has_fix(), "{ctx}");
        }
        Payload::Imu(m) => {
            let q = m.orientation.expect("orientation given");
            assert_eq!(
                vec![q.i, q.j, q.k, q.w],
                f64s(&w["orientation_xyzw"]),
                "{ctx}"
            );
        }
        Payload::Odometry(o) => {
            assert_eq!(
                o.child_frame_id,
                w["child_frame_id"].as_str().expect("child"),
                "{ctx}"
            );
            assert_eq!(
                o.pose.translation.vector.as_slice().to_vec(),
                f64s(&w["position"]),
                "{ctx}"
            );
            let q = o.pose.rotation;
            assert_eq!(
                vec![q.i, q.j, q.k, q.w],
                f64s(&w["orientation_xyzw"]),
                "{ctx}"
            );
        }
        Payload::Transforms(ts) => {
            let want = w["transforms"].as_array().expect("transforms");
            assert_eq!(ts.len(), want.len(), "{ctx}");
            for (t, wt) in ts.iter().zip(want) {
                assert_eq!(
                    t.parent_frame,
                    wt["parent"].as_str().expect("parent"),
                    "{ctx}"
                );
                assert_eq!(t.child_frame, wt["child"].as_str().expect("child"), "{ctx}");
                assert!(t.is_static, "{ctx}: /tf_static transforms are static");
                let v = t.parent_from_child.translation.vector;
                assert_eq!(vec![v.x, v.y, v.z], f64s(&wt["translation"]), "{ctx}");
                let q = t.parent_from_child.rotation;
                assert_eq!(
                    vec![q.i, q.j, q.k, q.w],
                    f64s(&wt["rotation_xyzw"]),
                    "{ctx}"
                );
            }
        }
    }
}

#[test]
fn the_rosbags_ros1_bz2_bag_reads_exactly_as_its_expected_file() {
    let Some((exp, path)) = expected("kitti_2011_09_26_0052_ros1_bz2.bag") else {
        return;
    };
    check_recording(&exp, &path);
}

#[test]
fn the_rosbags_mcap_bag_reads_exactly_as_its_expected_file() {
    let Some((exp, dir)) = expected("kitti_2011_09_26_0052_mcap") else {
        return;
    };
    check_recording(&exp, &dir);
    // The same file opened directly as a plain MCAP.
    check_recording(&exp, &storage_file(&exp));
}

#[test]
fn the_rosbags_sqlite3_bag_reads_exactly_as_its_expected_file() {
    let Some((exp, dir)) = expected("kitti_2011_09_26_0052_sqlite3") else {
        return;
    };
    check_recording(&exp, &dir);
    // The same .db3 opened bare, without metadata.yaml.
    check_recording(&exp, &storage_file(&exp));
}

/// The storage file inside a rosbag2 folder, as expected.json names it.
fn storage_file(exp: &Value) -> std::path::PathBuf {
    common::shared_data()
        .expect("present")
        .join(exp["path"].as_str().expect("path"))
}
