//! End-to-end tests of `roadtruth simulate`: a real process writes a drive that `roadtruth
//! inspect` then reads.

use std::process::Command;

use serde_json::Value;

fn roadtruth() -> Command {
    Command::new(env!("CARGO_BIN_EXE_roadtruth"))
}

#[test]
fn simulate_writes_a_drive_that_inspect_reads_and_prints_a_json_summary() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out_path = dir.path().join("drive.bag");
    let out = roadtruth()
        .args([
            "simulate",
            "--seconds",
            "1",
            "--width",
            "64",
            "--height",
            "40",
            "--json",
        ])
        .args([
            "--start",
            "2026-06-15T09:00:00+10:00",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&out_path)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "simulate failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    assert_eq!(v["format"], "bag");
    assert_eq!(v["scans"], 10);
    // The default camera rate is 5 Hz.
    assert_eq!(v["frames"], 5);
    assert_eq!(v["topics"]["/imu/data"], 100);
    assert_eq!(v["topics"]["/gnss/fix"], 1);
    let elevation = v["sun_at_start"]["elevation_deg"].as_f64().expect("sun");
    assert!(elevation > 10.0 && elevation < 25.0, "{elevation}");
    assert_eq!(
        v["bytes"].as_u64(),
        Some(std::fs::metadata(&out_path).expect("written").len())
    );

    let out = roadtruth()
        .arg("inspect")
        .arg(&out_path)
        .arg("--json")
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    assert_eq!(s["format"], "ros1_bag");
    assert_eq!(s["topics"].as_array().expect("topics").len(), 14);
    assert_eq!(s["roles"]["lidar"], "/lidar/points");
}

#[test]
fn a_start_time_without_a_zone_is_bad_usage() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = roadtruth()
        .args([
            "simulate",
            "--seconds",
            "1",
            "--start",
            "2026-06-15T09:00:00",
            "--out",
        ])
        .arg(dir.path().join("x.mcap"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("needs a zone"), "{err}");
}
