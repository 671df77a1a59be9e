//! The independent Python readers (`mcap` + `mcap-ros2-support`, and `rosbags`) decode every
//! message of a simulated drive, with the expected counts. Skips, saying why, when python3 or
//! the packages are absent. The interpreter is `ROADTRUTH_PYTHON`, else the project's `.venv`
//! (`make setup` and `.ci/run` create it from `scripts/requirements.txt`), else `python3`.

use std::path::Path;
use std::process::Command;

#[path = "../../../tests/support/skip.rs"]
mod skip;

use roadtruth_simulator::drive::{Params, write_drive};
use roadtruth_simulator::output::Format;

/// The Python with the pinned reference readers.
fn python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("ROADTRUTH_PYTHON") {
        return p.into();
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    if venv.is_file() {
        venv
    } else {
        "python3".into()
    }
}

fn python_has_readers() -> bool {
    let ok = Command::new(python())
        .args(["-c", "import mcap, mcap_ros2, rosbags"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        skip::skip_or_fail(format_args!(
            "{} lacks mcap, mcap-ros2-support or rosbags (run `make setup`)",
            python().display()
        ));
    }
    ok
}

fn read_with_python(path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/read_drive.py");
    let out = Command::new(python())
        .arg(script)
        .arg(path)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "the Python reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON document")
}

#[test]
fn python_readers_decode_every_message_of_an_mcap_and_a_bag_drive() {
    if !python_has_readers() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, format) in [("drive.mcap", Format::Mcap), ("drive.bag", Format::Bag)] {
        let path = dir.path().join(name);
        let params = Params {
            seconds: 2.0,
            width: 64,
            height: 40,
            ..Params::default()
        };
        let summary = write_drive(&params, &path, format, &mut |_| {}).expect("written");
        let v = read_with_python(&path);
        for (topic, count) in &summary.topics {
            assert_eq!(v["counts"][topic].as_u64(), Some(*count), "{name} {topic}");
        }
        assert_eq!(v["counts"]["/lidar/points"], 20, "{name}");
        assert_eq!(v["counts"]["/imu/data"], 200, "{name}");
        assert_eq!(
            v["fields"]["/lidar/points"],
            serde_json::json!(["x", "y", "z", "intensity", "ring", "time"]),
            "{name}"
        );
    }
}
