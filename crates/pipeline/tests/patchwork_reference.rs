//! The Patchwork++ reference itself, on the 9 KITTI scans of ../shared/data: its ground labels
//! are plausible (share of points, height below the sensor) and reproducible, so a later test
//! can hold roadtruth's road labels against them. Skips when Python, `pypatchworkpp` or the
//! data is absent.
#![allow(clippy::print_stderr)] // per-scan numbers go to the test log

#[path = "support/patchwork.rs"]
mod patchwork;
#[path = "../../../tests/support/skip.rs"]
mod skip;
use skip::skip_or_fail;

use std::path::{Path, PathBuf};

/// KITTI's HDL-64E is mounted 1.73 m above the road (Geiger et al. 2013, Fig. 3).
const KITTI_SENSOR_HEIGHT_M: f32 = 1.73;

const KITTI_VELODYNE: &str = "kitti/raw/2011_09_26_drive_0052_sync/velodyne_points/data";

/// The KITTI scans in frame order and a temp dir, or `None` after printing why the test skips.
fn setup() -> Option<(Vec<PathBuf>, tempfile::TempDir)> {
    let Some(py) = patchwork::python() else {
        skip_or_fail("no Python (set ROADTRUTH_PYTHON or run scripts/setup.sh)");
        return None;
    };
    if !patchwork::has_patchwork(&py) {
        skip_or_fail(format_args!(
            "{} cannot import pypatchworkpp (pip install -r scripts/requirements.txt)",
            py.display()
        ));
        return None;
    }
    let data = std::env::var_os("ROADTRUTH_SHARED_DATA").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    );
    let dir = data.join(KITTI_VELODYNE);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        skip_or_fail(format_args!(
            "{} is absent (set ROADTRUTH_SHARED_DATA)",
            dir.display()
        ));
        return None;
    };
    let mut scans: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    scans.sort();
    let tmp = match tempfile::tempdir() {
        Ok(t) => t,
        Err(e) => panic!("creating a temp dir: {e}"),
    };
    Some((scans, tmp))
}

fn labels_of(scans: &[PathBuf], tmp: &Path) -> Vec<Vec<u8>> {
    match patchwork::ground_labels(scans, tmp) {
        Ok(l) => l,
        Err(e) => panic!("Patchwork++ reference failed: {e}"),
    }
}

/// The z coordinates (velodyne frame) of a KITTI scan.
fn z_of(scan: &Path) -> Vec<f32> {
    let bytes = match std::fs::read(scan) {
        Ok(b) => b,
        Err(e) => panic!("{}: {e}", scan.display()),
    };
    bytes
        .chunks_exact(16)
        .map(|p| f32::from_le_bytes([p[8], p[9], p[10], p[11]]))
        .collect()
}

fn stem(scan: &Path) -> String {
    scan.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

#[test]
fn patchwork_calls_a_plausible_share_of_every_kitti_scan_ground() {
    let Some((scans, tmp)) = setup() else { return };
    assert_eq!(scans.len(), 9, "the shared KITTI excerpt has 9 scans");
    for (scan, labels) in scans.iter().zip(labels_of(&scans, tmp.path())) {
        let ground: usize = labels.iter().map(|&b| usize::from(b)).sum();
        let share = ground as f64 / labels.len() as f64;
        eprintln!(
            "{}: {ground} of {} points ground ({share:.4})",
            stem(scan),
            labels.len()
        );
        // An urban KITTI street is about a third road and pavement; cars, walls and the
        // overpass are the rest.
        assert!(
            (0.25..=0.6).contains(&share),
            "{}: ground share {share:.4} outside 0.25..0.6",
            stem(scan)
        );
    }
}

#[test]
fn patchwork_ground_lies_a_sensor_height_below_the_kitti_lidar() {
    let Some((scans, tmp)) = setup() else { return };
    for (scan, labels) in scans.iter().zip(labels_of(&scans, tmp.path())) {
        let z = z_of(scan);
        assert_eq!(z.len(), labels.len(), "{}: points vs labels", stem(scan));
        let mut ground_z: Vec<f32> = z
            .iter()
            .zip(&labels)
            .filter(|&(_, &l)| l == 1)
            .map(|(&z, _)| z)
            .collect();
        assert!(!ground_z.is_empty(), "{}: no ground points", stem(scan));
        ground_z.sort_by(f32::total_cmp);
        let median = ground_z[ground_z.len() / 2];
        let near = ground_z
            .iter()
            .filter(|&&z| (z + KITTI_SENSOR_HEIGHT_M).abs() <= 0.3)
            .count() as f64
            / ground_z.len() as f64;
        eprintln!(
            "{}: ground median z {median:.3} m, {near:.4} of ground within 0.3 m of -{KITTI_SENSOR_HEIGHT_M} m",
            stem(scan)
        );
        assert!(
            (median + KITTI_SENSOR_HEIGHT_M).abs() <= 0.3,
            "{}: ground median z {median} m is not within 0.3 m of -{KITTI_SENSOR_HEIGHT_M} m",
            stem(scan)
        );
        // Not only the middle: most of the ground lies there (0.85–0.89 on these scans; kerbs,
        // ramps and the road's camber make the rest).
        assert!(
            near >= 0.8,
            "{}: only {near:.4} of the ground lies within 0.3 m of -{KITTI_SENSOR_HEIGHT_M} m",
            stem(scan)
        );
    }
}

#[test]
fn patchwork_gives_identical_labels_on_a_second_run() {
    let Some((scans, first_dir)) = setup() else {
        return;
    };
    let second_dir = match tempfile::tempdir() {
        Ok(t) => t,
        Err(e) => panic!("creating a temp dir: {e}"),
    };
    let first = labels_of(&scans, first_dir.path());
    let second = labels_of(&scans, second_dir.path());
    for ((scan, a), b) in scans.iter().zip(&first).zip(&second) {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "{}: labels differ between runs", stem(scan));
    }
    assert_eq!(first.len(), scans.len());
}
