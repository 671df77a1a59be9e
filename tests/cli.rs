//! End-to-end tests of the `roadtruth` binary: real processes, real files, exit codes.

use std::process::Command;

#[path = "support/skip.rs"]
mod skip;

use serde_json::Value;

fn roadtruth() -> Command {
    Command::new(env!("CARGO_BIN_EXE_roadtruth"))
}

fn inspect_json(path: &std::path::Path) -> Value {
    let out = roadtruth()
        .arg("inspect")
        .arg(path)
        .arg("--json")
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "inspect {} failed: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON document")
}

#[test]
fn inspect_json_of_the_ros1_bag_lists_topics_roles_and_warnings() {
    let Some(bag) = skip::shared_data("bags/kitti_2011_09_26_0052_ros1_bz2.bag") else {
        return;
    };
    let v = inspect_json(&bag);
    assert_eq!(v["format"], "ros1_bag");
    assert!((v["duration_s"].as_f64().expect("duration") - 0.200_084_125).abs() < 1e-9);
    let topics = v["topics"].as_array().expect("topics");
    assert_eq!(topics.len(), 7);
    let cloud = topics
        .iter()
        .find(|t| t["name"] == "/kitti/velo/pointcloud")
        .expect("cloud topic");
    assert_eq!(cloud["type"], "sensor_msgs/PointCloud2");
    assert_eq!(cloud["count"], 3);
    assert_eq!(cloud["first_stamp_ns"], 1_317_046_775_668_269_525_i64);
    assert_eq!(cloud["last_stamp_ns"], 1_317_046_775_868_353_650_i64);
    assert!((cloud["rate_hz"].as_f64().expect("rate") - 9.996).abs() < 0.01);
    assert_eq!(v["roles"]["lidar"], "/kitti/velo/pointcloud");
    assert_eq!(
        v["roles"]["camera"]["image"],
        "/kitti/camera_color_left/image_raw"
    );
    assert_eq!(
        v["roles"]["camera"]["camera_info"],
        "/kitti/camera_color_left/camera_info"
    );
    assert_eq!(v["roles"]["gnss"], "/kitti/oxts/gps/fix");
    assert_eq!(v["roles"]["odometry"], "/odom");
    let codes: Vec<&str> = v["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .map(|w| w["code"].as_str().expect("code"))
        .collect();
    // KITTI-derived clouds carry neither ring nor per-point time; everything else is healthy.
    assert_eq!(codes, vec!["cloud_without_ring", "cloud_without_time"]);
}

#[test]
fn inspect_of_a_kitti_folder_reports_its_synthesized_topics_the_same_way() {
    let Some(dir) = skip::shared_data("kitti/raw/2011_09_26_drive_0052_sync") else {
        return;
    };
    let v = inspect_json(&dir);
    assert_eq!(v["format"], "kitti_raw");
    let cloud = v["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .find(|t| t["name"] == "/kitti/velo/pointcloud")
        .expect("cloud topic")
        .clone();
    assert_eq!(cloud["count"], 9);
    assert_eq!(cloud["first_stamp_ns"], 1_317_046_775_668_269_525_i64);
    let codes: Vec<&str> = v["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .map(|w| w["code"].as_str().expect("code"))
        .collect();
    assert!(codes.contains(&"kitti_frame_clock_from_oxts"), "{codes:?}");
}

#[test]
fn inspect_of_bad_input_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases: [(&str, &[u8]); 3] = [
        ("empty.bag", b""),
        ("garbage.bag", b"this is not a recording at all"),
        ("cut.bag", b"#ROSBAG V2.0\n\x10\x00\x00\x00op=\x03"),
    ];
    for (name, bytes) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).expect("write");
        let out = roadtruth().arg("inspect").arg(&p).output().expect("runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains(name),
            "{name}: the error names the file: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    }
    let out = roadtruth()
        .arg("inspect")
        .arg(dir.path().join("missing.mcap"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn inspect_of_a_zip_file_shows_its_first_bytes_as_0x_hex_and_as_ascii() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("drive.zip");
    std::fs::write(&p, b"PK\x03\x04hello, a zipped rosbag2 folder").expect("write");
    let out = roadtruth().arg("inspect").arg(&p).output().expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("0x50 0x4b 0x03 0x04 0x68 0x65 0x6c 0x6c (\"PK..hell\")"),
        "{stderr}"
    );
    assert!(!stderr.contains("[50, 4b"), "no Rust debug list: {stderr}");
}

#[test]
fn usage_errors_exit_2_and_help_exits_0() {
    assert_eq!(
        roadtruth()
            .arg("inspect")
            .output()
            .expect("runs")
            .status
            .code(),
        Some(2)
    );
    assert_eq!(
        roadtruth()
            .arg("frobnicate")
            .output()
            .expect("runs")
            .status
            .code(),
        Some(2)
    );
    let help = roadtruth().arg("--help").output().expect("runs");
    assert_eq!(help.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&help.stdout).contains("inspect"));
}
