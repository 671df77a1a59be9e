//! Patchwork++ ground labels for KITTI scans, as an independent reference in tests.
//!
//! Runs `scripts/reference/patchwork_ground.py` (Python `pypatchworkpp`, a published ground
//! segmenter; see docs/reference-patchwork.md) and reads its `<stem>.ground.u8` files back: one
//! byte per point of the `.bin`, in file order, 1 = ground, 0 = not ground. Include it with
//! `#[path = "support/patchwork.rs"] mod patchwork;`. Nothing here prints: when `python()` or
//! `has_patchwork()` says no, the caller calls `skip_or_fail` (tests/support/skip.rs) and returns.
#![allow(dead_code)] // each including test uses a subset

use std::path::{Path, PathBuf};
use std::process::Command;

/// Bytes per KITTI Velodyne point: x, y, z, reflectance as little-endian f32.
const KITTI_POINT_BYTES: u64 = 16;

/// The repository root (this crate is `crates/pipeline`).
fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python interpreter for reference scripts: `ROADTRUTH_PYTHON`, else `<repo>/.venv/bin/python`,
/// if that file exists.
#[must_use]
pub fn python() -> Option<PathBuf> {
    let py = std::env::var_os("ROADTRUTH_PYTHON")
        .map_or_else(|| repo().join(".venv/bin/python"), PathBuf::from);
    py.is_file().then_some(py)
}

/// Whether `py` can import `pypatchworkpp`.
#[must_use]
pub fn has_patchwork(py: &Path) -> bool {
    Command::new(py)
        .args(["-c", "import pypatchworkpp"])
        .output()
        .is_ok_and(|out| out.status.success())
}

/// Patchwork++ labels of each scan (one byte per point, in point order), run as one sequence in
/// the order given, with the reference parameters of the script.
pub fn ground_labels(scans: &[PathBuf], tmp: &Path) -> Result<Vec<Vec<u8>>, String> {
    ground_labels_with_args(scans, tmp, &[])
}

/// As [`ground_labels`], passing `extra` to the script (e.g. `--package-defaults`,
/// `--independent`).
pub fn ground_labels_with_args(
    scans: &[PathBuf],
    tmp: &Path,
    extra: &[&str],
) -> Result<Vec<Vec<u8>>, String> {
    let py = python().ok_or("no Python interpreter (set ROADTRUTH_PYTHON or create .venv)")?;
    let script = repo().join("scripts/reference/patchwork_ground.py");
    let mut cmd = Command::new(&py);
    cmd.arg(&script).arg("--out").arg(tmp).args(extra);
    for scan in scans {
        cmd.arg("--in").arg(scan);
    }
    let out = cmd
        .output()
        .map_err(|e| format!("running {} {}: {e}", py.display(), script.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    scans.iter().map(|scan| read_labels(scan, tmp)).collect()
}

/// The `.ground.u8` written for `scan`, checked against the scan's point count.
fn read_labels(scan: &Path, tmp: &Path) -> Result<Vec<u8>, String> {
    let bin_len = std::fs::metadata(scan)
        .map_err(|e| format!("{}: {e}", scan.display()))?
        .len();
    if bin_len % KITTI_POINT_BYTES != 0 {
        return Err(format!(
            "{}: {bin_len} bytes is not a multiple of {KITTI_POINT_BYTES}",
            scan.display()
        ));
    }
    let stem = scan
        .file_stem()
        .ok_or_else(|| format!("{}: no file stem", scan.display()))?;
    let mut name = stem.to_os_string();
    name.push(".ground.u8");
    let path = tmp.join(name);
    let labels = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let points = bin_len / KITTI_POINT_BYTES;
    if labels.len() as u64 != points {
        return Err(format!(
            "{}: {} labels for the {points} points of {}",
            path.display(),
            labels.len(),
            scan.display()
        ));
    }
    if let Some(i) = labels.iter().position(|&b| b > 1) {
        return Err(format!(
            "{}: label {} at point {i} is neither 0 nor 1",
            path.display(),
            labels[i]
        ));
    }
    Ok(labels)
}
