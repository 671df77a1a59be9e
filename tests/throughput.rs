//! End-to-end tests of `roadtruth eval`'s throughput options: frame sampling (`--every-m`),
//! and `--device` (a provider asked for by name that the ONNX Runtime library lacks is exit 3
//! naming what to install; `auto` falls back to the CPU and says so).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod support;

use roadtruth_segmentation::{Device, Manifest, OnnxSegmenter, RuntimeOptions};
use serde_json::Value;

fn roadtruth() -> Command {
    Command::new(env!("CARGO_BIN_EXE_roadtruth"))
}

fn succeed(command: &mut Command) -> Output {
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

/// The tiny ONNX model's manifest, when the ONNX Runtime library is here (else `skip_or_fail`), with
/// the library loaded in this process so that it can be asked what it has.
fn tiny_model(dir: &Path) -> Option<PathBuf> {
    if let Err(e) = roadtruth_segmentation::runtime::resolve_library(None) {
        support::skip::skip_or_fail(e);
        return None;
    }
    let path = roadtruth_segmentation::fixtures::write_tiny_model(dir).expect("tiny model");
    let manifest = Manifest::load(&path).expect("manifest");
    OnnxSegmenter::new(&manifest, &RuntimeOptions::default()).expect("cpu session");
    Some(path)
}

#[test]
fn eval_every_m_writes_only_the_kept_frames_and_records_the_sampling() {
    let dir = tempfile::tempdir().expect("tempdir");
    let drive = simulate(dir.path());
    let out = dir.path().join("results");
    succeed(
        roadtruth()
            .arg("eval")
            .arg(&drive)
            .args([
                "--model",
                "label-topic:/segmentation/truth",
                "--every-m",
                "2",
            ])
            .args(["--overlay-every", "0", "--out"])
            .arg(&out),
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    let s = &summary["sampling"];
    assert_eq!(s["rule"], "every_m", "{s}");
    let kept = s["frames_kept"].as_u64().expect("kept");
    let seen = s["frames_seen"].as_u64().expect("seen");
    let distance = s["distance_m"].as_f64().expect("distance");
    assert!(kept < seen, "{s}");
    // The first frame, one per 2 m cell entered, one per stop (the drive starts standing).
    let stops = s["frames_kept_at_stops"].as_u64().expect("stops");
    assert_eq!(kept, 1 + (distance / 2.0).floor() as u64 + stops, "{s}");
    assert_eq!(summary["frames_total"].as_u64(), Some(kept));
    assert_eq!(summary["provenance"]["sample"]["every_m"], 2.0);
    let csv = std::fs::read_to_string(out.join("frames.csv")).expect("csv");
    assert_eq!(
        csv.lines().count() as u64,
        kept + 1,
        "one row per kept frame"
    );

    // Two rules at once are refused, naming them.
    let both = roadtruth()
        .arg("eval")
        .arg(&drive)
        .args([
            "--model",
            "label-topic:/segmentation/truth",
            "--every-m",
            "2",
            "--every",
            "3",
        ])
        .arg("--out")
        .arg(dir.path().join("both"))
        .output()
        .expect("runs");
    assert_eq!(both.status.code(), Some(2));
    let err = String::from_utf8_lossy(&both.stderr);
    assert!(
        err.contains("--every-m") && err.contains("--every"),
        "{err}"
    );
}

#[test]
fn eval_on_a_gpu_device_the_library_lacks_exits_3_naming_what_to_install() {
    let dir = tempfile::tempdir().expect("tempdir");
    let Some(manifest) = tiny_model(dir.path()) else {
        return;
    };
    if Device::Cuda.compiled_in().expect("providers") {
        support::skip::not_here("this ONNX Runtime library has CUDA");
        return;
    }
    let drive = simulate(dir.path());
    let out = roadtruth()
        .arg("eval")
        .arg(&drive)
        .arg("--model")
        .arg(format!("onnx:{}", manifest.display()))
        .args(["--device", "cuda", "--out"])
        .arg(dir.path().join("results"))
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(
        err.contains("--device cuda")
            && err.contains("CUDAExecutionProvider")
            && err.contains("pip install onnxruntime-gpu"),
        "{err}"
    );
    // The environment variable asks the same.
    let out = roadtruth()
        .args(["model", "check"])
        .arg(&manifest)
        .env("ROADTRUTH_DEVICE", "cuda")
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("onnxruntime-gpu"));
}

#[test]
fn eval_on_auto_without_a_gpu_runs_on_the_cpu_with_a_warning() {
    let dir = tempfile::tempdir().expect("tempdir");
    let Some(manifest) = tiny_model(dir.path()) else {
        return;
    };
    if [Device::Cuda, Device::OpenVino]
        .into_iter()
        .any(|d| d.compiled_in().expect("providers"))
    {
        support::skip::not_here("this ONNX Runtime library has a GPU provider");
        return;
    }
    let drive = simulate(dir.path());
    let results = dir.path().join("results");
    let out = succeed(
        roadtruth()
            .arg("eval")
            .arg(&drive)
            .arg("--model")
            .arg(format!("onnx:{}", manifest.display()))
            .args([
                "--device",
                "auto",
                "--batch",
                "4",
                "--overlay-every",
                "0",
                "--out",
            ])
            .arg(&results),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("WARN") && err.contains("--device auto") && err.contains("running on the CPU"),
        "{err}"
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(results.join("summary.json")).expect("summary"),
    )
    .expect("json");
    assert_eq!(summary["provenance"]["device"], "cpu");
    let sent = summary["frames_sent_to_model"].as_u64().expect("sent");
    assert!(sent > 0, "{summary}");
    assert!(err.contains("peak resident memory"), "{err}");
}
