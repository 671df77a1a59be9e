//! Shared lookups for the integration tests: the shared data, the ESPNet manifests, the ONNX
//! Runtime library and the Python reference. Each returns `None` after printing `SKIP: reason`.
#![allow(
    dead_code,
    clippy::print_stdout,
    reason = "test helpers; SKIP lines are the report"
)]

use std::path::{Path, PathBuf};

use roadtruth_segmentation::{Manifest, RuntimeOptions};

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn shared_data() -> Option<PathBuf> {
    let dir = std::env::var_os("ROADTRUTH_SHARED_DATA")
        .map_or_else(|| repo().join("../shared/data"), PathBuf::from);
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIP: no shared data at {} (set ROADTRUTH_SHARED_DATA)",
            dir.display()
        );
        None
    }
}

/// `models/espnet_<variant>.toml`, its ONNX path re-pointed into ROADTRUTH_SHARED_DATA if needed.
pub fn espnet(variant: &str) -> Option<Manifest> {
    let mut m = Manifest::load(&repo().join(format!("models/espnet_{variant}.toml")))
        .expect("repo manifest parses");
    if !m.onnx.is_file() {
        let name = m.onnx.file_name().expect("file name").to_owned();
        m.onnx = shared_data()?.join("models/espnet_cityscapes").join(name);
        if !m.onnx.is_file() {
            println!("SKIP: {} is absent", m.onnx.display());
            return None;
        }
    }
    Some(m)
}

/// Runtime options when the ONNX Runtime library can be found, else SKIP.
pub fn runtime() -> Option<RuntimeOptions> {
    match roadtruth_segmentation::runtime::resolve_library(None) {
        Ok(_) => Some(RuntimeOptions {
            intra_threads: 2,
            ..RuntimeOptions::default()
        }),
        Err(e) => {
            println!("SKIP: {e}");
            None
        }
    }
}

pub fn kitti_images() -> Option<Vec<PathBuf>> {
    let dir = shared_data()?.join("kitti/raw/2011_09_26_drive_0052_sync/image_02/data");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    v.sort();
    if v.is_empty() {
        println!("SKIP: no KITTI images in {}", dir.display());
        return None;
    }
    Some(v)
}

/// `<repo>/.venv/bin/python` (or ROADTRUTH_PYTHON) when it imports onnxruntime, numpy and PIL.
pub fn python() -> Option<PathBuf> {
    let py = std::env::var_os("ROADTRUTH_PYTHON")
        .map_or_else(|| repo().join(".venv/bin/python"), PathBuf::from);
    let ok = std::process::Command::new(&py)
        .args(["-c", "import onnxruntime, numpy, PIL"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(py)
    } else {
        println!(
            "SKIP: {} cannot import onnxruntime, numpy and PIL (run `make setup`)",
            py.display()
        );
        None
    }
}
