//! `roadtruth model check` end to end: the real binary on the ESPNet manifest and a KITTI image.
#![allow(
    clippy::print_stdout,
    reason = "measured numbers are the test's report"
)]

use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "support/skip.rs"]
mod skip;
use skip::skip_or_fail;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The shared data, the ONNX file and the runtime library, or `skip_or_fail`.
fn inputs() -> Option<(PathBuf, PathBuf)> {
    let shared = std::env::var_os("ROADTRUTH_SHARED_DATA")
        .map_or_else(|| repo().join("../shared/data"), PathBuf::from);
    let onnx = shared.join("models/espnet_cityscapes/espnet_p2_q8.onnx");
    let image = shared.join("kitti/raw/2011_09_26_drive_0052_sync/image_02/data/0000000000.png");
    if !onnx.is_file() || !image.is_file() {
        skip_or_fail(format_args!(
            "no ESPNet model or KITTI image under {}",
            shared.display()
        ));
        return None;
    }
    if let Err(e) = roadtruth_segmentation::runtime::resolve_library(None) {
        skip_or_fail(e);
        return None;
    }
    Some((onnx, image))
}

fn check(
    manifest: &Path,
    onnx: &Path,
    image: &Path,
    out: &Path,
) -> (i32, serde_json::Value, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_roadtruth"))
        .args(["model", "check", "--json", "--runs", "1"])
        .arg(manifest)
        .arg("--onnx")
        .arg(onnx)
        .arg("--image")
        .arg(image)
        .arg("--overlay")
        .arg(out.join("overlay.png"))
        .current_dir(repo())
        .output()
        .expect("binary runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    let json = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), json, stderr)
}

#[test]
fn model_check_reports_shapes_road_fraction_and_timings_as_json_and_writes_the_overlay() {
    let Some((onnx, image)) = inputs() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let (code, j, stderr) = check(
        &repo().join("models/espnet_p2_q8.toml"),
        &onnx,
        &image,
        dir.path(),
    );
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(j["input_shape"], serde_json::json!([1, 3, 512, 1024]));
    assert_eq!(j["output_shape"], serde_json::json!([1, 20, 512, 1024]));
    // ESPNet's 20 PRelu nodes run on roadtruth's kernel (crates/segmentation/src/kernels.rs).
    assert_eq!(j["own_kernel_nodes"], 22, "{j}");
    let road = j["road_fraction"].as_f64().expect("road_fraction");
    println!(
        "road fraction {road:.4}, {} ms per image",
        j["ms_per_image"]
    );
    assert!(road > 0.05 && road < 0.5, "{road}");
    // The timings (figures, never bounded here): one run was timed, the per-image time is a
    // measured duration and its three stages are parts of it.
    let t = &j["timing"];
    assert_eq!(t["runs"], 1, "{t}");
    let ms = |v: &serde_json::Value, name: &str| {
        let x = v[name].as_f64().unwrap_or(f64::NAN);
        assert!(x.is_finite() && x > 0.0, "{name} is not a duration: {v}");
        x
    };
    let per_image = ms(&j, "ms_per_image");
    let stages: f64 = ["preprocess_ms", "inference_ms", "postprocess_ms"]
        .iter()
        .map(|name| ms(t, name))
        .sum();
    assert!(
        stages <= per_image,
        "the stages ({stages} ms) fit in the image's {per_image} ms: {t}"
    );
    ms(t, "session_ms");
    // Every golden case of the manifest was run, and passed.
    let manifest =
        std::fs::read_to_string(repo().join("models/espnet_p2_q8.toml")).expect("manifest");
    let cases = manifest
        .lines()
        .filter(|l| l.trim() == "[[golden]]")
        .count();
    let golden = j["golden"].as_array().expect("golden");
    assert!(cases >= 1, "the manifest has golden cases");
    assert_eq!(golden.len(), cases, "{golden:?}");
    assert!(golden.iter().all(|g| g["passed"] == true), "{golden:?}");
    assert_eq!(j["ok"], true);
    let overlay = image::open(dir.path().join("overlay.png")).expect("overlay written");
    assert_eq!((overlay.width(), overlay.height()), (1242, 375));
}

#[test]
fn model_check_without_overlay_writes_no_file_in_the_working_folder() {
    let Some((onnx, image)) = inputs() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let o = Command::new(env!("CARGO_BIN_EXE_roadtruth"))
        .args(["model", "check", "--json", "--runs", "1"])
        .arg(repo().join("models/espnet_p2_q8.toml"))
        .arg("--onnx")
        .arg(&onnx)
        .arg("--image")
        .arg(&image)
        .current_dir(dir.path())
        .output()
        .expect("binary runs");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json report");
    assert_eq!(j["overlay"], serde_json::Value::Null, "{j}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .expect("read the working folder")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert!(left.is_empty(), "model check left {left:?} behind");
}

#[test]
fn a_missing_divide_by_255_warns_about_the_near_zero_road_fraction() {
    let Some((onnx, image)) = inputs() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let text = std::fs::read_to_string(repo().join("models/espnet_p2_q8.toml")).expect("manifest");
    // Without the golden cases, only the road fraction can show the scale error.
    let head = text
        .split("[[golden]]")
        .next()
        .expect("head")
        .replace("  { divide = 255 },\n", "");
    let manifest = dir.path().join("no255.toml");
    std::fs::write(&manifest, head).expect("write");
    let (code, j, stderr) = check(&manifest, &onnx, &image, dir.path());
    assert_eq!(code, 0, "a warning, not a failure: {stderr}");
    let road = j["road_fraction"].as_f64().expect("road_fraction");
    let warnings = j["warnings"].to_string();
    println!("road fraction without /255: {road:.5}; warnings {warnings}");
    assert!(road < 0.005, "{road}");
    assert!(warnings.contains("divide = 255"), "{warnings}");
}

#[test]
fn a_wrong_manifest_exits_2_naming_the_field_and_rgb_for_bgr_exits_1_naming_the_step() {
    let Some((onnx, image)) = inputs() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let text = std::fs::read_to_string(repo().join("models/espnet_p2_q8.toml")).expect("manifest");
    let wrong = dir.path().join("wrong.toml");
    std::fs::write(&wrong, text.replace("height = 512", "height = 384")).expect("write");
    let (code, _, stderr) = check(&wrong, &onnx, &image, dir.path());
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("`input.height`") && stderr.contains("H = 512"),
        "{stderr}"
    );
    std::fs::write(
        &wrong,
        text.replace("channel_order = \"BGR\"", "channel_order = \"RGB\""),
    )
    .expect("write");
    let (code, j, stderr) = check(&wrong, &onnx, &image, dir.path());
    assert_eq!(code, 1, "{stderr}");
    assert_eq!(
        j["golden"][1]["findings"][0]["field"],
        "input.channel_order"
    );
    println!(
        "RGB-for-BGR road fraction {} (plausible; only the golden case shows it)",
        j["road_fraction"]
    );
}
