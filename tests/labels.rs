//! End-to-end tests of `roadtruth labels`: a simulated drive exported by the binary, its files
//! read back by numpy and Pillow as other tools would, and bad input refused with a clear error.

use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "support/skip.rs"]
mod skip;

use serde_json::Value;

fn roadtruth() -> Command {
    Command::new(env!("CARGO_BIN_EXE_roadtruth"))
}

fn succeed(command: &mut Command) -> std::process::Output {
    let out = command.output().expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn simulate(dir: &Path) -> PathBuf {
    let drive = dir.join("drive.mcap");
    succeed(
        roadtruth()
            .args([
                "simulate",
                "--seconds",
                "6",
                "--width",
                "480",
                "--height",
                "302",
                "--out",
            ])
            .arg(&drive),
    );
    drive
}

/// The venv's Python, found as the other tests find it (`ROADTRUTH_PYTHON`, else `.venv`).
fn python() -> Option<PathBuf> {
    let py = std::env::var_os("ROADTRUTH_PYTHON").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"),
        PathBuf::from,
    );
    py.is_file().then_some(py)
}

/// Reads a dataset as a SemanticKITTI user would: `.bin` N×4 float32, `.label` uint32 with the
/// class in the lower 16 bits; label PNGs with Pillow, checking only documented values appear.
const READER: &str = r#"
import json, sys
from pathlib import Path
import numpy as np
from PIL import Image

root = Path(sys.argv[1])
card = json.loads((root / "dataset.json").read_text())
fmt = card["label_format"]
report = {"frames": 0, "points": 0, "classes": set(), "values": set()}
for label_png in sorted((root / "labels").glob("*.png")):
    image = Image.open(root / "images" / label_png.name)
    label = Image.open(label_png)
    assert image.size == label.size, (label_png, image.size, label.size)
    a = np.asarray(label)
    if fmt == "cityscapes":
        assert label.mode == "L", label.mode
        values = set(np.unique(a).tolist())
        assert values <= {0, 1, 255}, values
    else:
        assert label.mode == "RGB", label.mode
        values = {tuple(v) for v in np.unique(a.reshape(-1, 3), axis=0).tolist()}
        assert values <= {(255, 0, 255), (255, 0, 0), (0, 0, 0)}, values
    report["values"] |= {str(v) for v in values}
    report["frames"] += 1
    for kind in ("camera", "lidar"):
        stem = root / "points" / kind / label_png.stem
        if not stem.with_suffix(".bin").exists():
            continue
        scan = np.fromfile(stem.with_suffix(".bin"), dtype=np.float32).reshape((-1, 4))
        labels = np.fromfile(stem.with_suffix(".label"), dtype=np.uint32)
        assert labels.shape[0] == scan.shape[0], (stem, labels.shape, scan.shape)
        sem = labels & 0xFFFF
        inst = labels >> 16
        assert (inst == 0).all()
        report["classes"] |= set(np.unique(sem).tolist())
        report["points"] += int(scan.shape[0])
        if kind == "camera":
            # In the camera's optical frame: every point is in front of it.
            assert (scan[:, 2] > 0).all(), stem
assert report["frames"] == card["frames_written"], (report["frames"], card["frames_written"])
assert report["classes"] <= {0, 40, 48}, report["classes"]
print(json.dumps({k: sorted(v) if isinstance(v, set) else v for k, v in report.items()}))
"#;

fn has_numpy_and_pillow(py: &Path) -> bool {
    Command::new(py)
        .args(["-c", "import numpy, PIL"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn labels_writes_images_labels_points_and_a_card_that_numpy_and_pillow_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let drive = simulate(dir.path());
    for format in ["cityscapes", "kitti-road"] {
        let out = dir.path().join(format!("ds-{format}"));
        let printed = succeed(
            roadtruth()
                .arg("labels")
                .arg(&drive)
                .args(["--format", format, "--points", "--json", "--out"])
                .arg(&out),
        );
        let printed: Value = serde_json::from_slice(&printed.stdout).expect("json card");
        let card: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).expect("card"))
                .expect("json");
        assert_eq!(card, printed);
        for key in [
            "format_version",
            "roadtruth_version",
            "label_format",
            "params_hash",
            "calibration",
            "frames_written",
            "frames_skipped",
            "label_pixels",
        ] {
            assert!(card.get(key).is_some(), "dataset.json lacks {key}");
        }
        assert_eq!(card["label_format"], format);
        assert_eq!(card["source"]["sha256"].as_str().map(str::len), Some(64));
        let written = card["frames_written"].as_u64().expect("count");
        assert!(written > 10, "{card}");
        // No staging folder left beside the dataset.
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .expect("list")
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().contains(".partial-"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");

        let Some(py) = python() else {
            skip::skip_or_fail("the Python check (no .venv/bin/python; set ROADTRUTH_PYTHON)");
            continue;
        };
        if !has_numpy_and_pillow(&py) {
            skip::skip_or_fail(format_args!(
                "the Python check ({} lacks numpy or Pillow; pip install -r scripts/requirements.txt)",
                py.display()
            ));
            continue;
        }
        let read = succeed(Command::new(&py).args(["-c", READER]).arg(&out));
        let report: Value = serde_json::from_slice(&read.stdout).expect("reader json");
        assert_eq!(report["frames"].as_u64(), Some(written));
        assert!(report["points"].as_u64().is_some_and(|n| n > 0));
        let classes = report["classes"].as_array().expect("classes");
        assert!(classes.contains(&Value::from(40)), "{report}");
    }
}

#[test]
fn labels_refuses_a_missing_recording_and_a_full_folder_with_exit_2_naming_them() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("nope.mcap");
    let out = roadtruth()
        .arg("labels")
        .arg(&missing)
        .arg("--out")
        .arg(dir.path().join("ds"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("nope.mcap"), "{stderr}");
    assert!(
        !dir.path().join("ds").exists(),
        "nothing written for a failed run"
    );

    let full = dir.path().join("full");
    std::fs::create_dir_all(&full).expect("dir");
    std::fs::write(full.join("keep.txt"), "x").expect("file");
    let out = roadtruth()
        .arg("labels")
        .arg(&missing)
        .arg("--out")
        .arg(&full)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("full") && stderr.contains("not empty"),
        "{stderr}"
    );

    let out = roadtruth()
        .args(["labels", "x.mcap", "--format", "voc", "--out"])
        .arg(dir.path().join("ds2"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cityscapes or kitti-road"));
}
