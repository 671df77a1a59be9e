//! Shared lookups for the integration tests: the shared data, the ESPNet manifests, the ONNX
//! Runtime library and the Python reference. Each returns `None` after `skip_or_fail` (a `SKIP:`
//! line; a failure under CI).
#![allow(dead_code, reason = "test helpers; each binary uses a part")]

use std::path::{Path, PathBuf};

#[path = "../../../../tests/support/skip.rs"]
mod skip;
pub use skip::skip_or_fail;

use roadtruth_segmentation::{Manifest, RuntimeOptions};

/// Hardware or a provider this machine lacks: `NOT HERE: <why>`, never a failure.
pub fn not_here(why: impl std::fmt::Display) {
    skip::not_here(why);
}

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn shared_data() -> Option<PathBuf> {
    let dir = std::env::var_os("ROADTRUTH_SHARED_DATA")
        .map_or_else(|| repo().join("../shared/data"), PathBuf::from);
    if dir.is_dir() {
        Some(dir)
    } else {
        skip_or_fail(format_args!(
            "no shared data at {} (set ROADTRUTH_SHARED_DATA)",
            dir.display()
        ));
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
            skip_or_fail(format_args!("{} is absent", m.onnx.display()));
            return None;
        }
    }
    Some(m)
}

/// Runtime options when the ONNX Runtime library can be found, else `skip_or_fail`.
pub fn runtime() -> Option<RuntimeOptions> {
    match roadtruth_segmentation::runtime::resolve_library(None) {
        Ok(_) => Some(RuntimeOptions {
            intra_threads: 2,
            ..RuntimeOptions::default()
        }),
        Err(e) => {
            skip_or_fail(e);
            None
        }
    }
}

pub fn kitti_images() -> Option<Vec<PathBuf>> {
    let dir = shared_data()?.join("kitti/raw/2011_09_26_drive_0052_sync/image_02/data");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        skip_or_fail(format_args!("{} is absent", dir.display()));
        return None;
    };
    let mut v: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    v.sort();
    if v.is_empty() {
        skip_or_fail(format_args!("no KITTI images in {}", dir.display()));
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
        skip_or_fail(format_args!(
            "{} cannot import onnxruntime, numpy and PIL (run `make setup`)",
            py.display()
        ));
        None
    }
}
