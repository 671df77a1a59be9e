//! Real data: the KITTI raw excerpt (drive 0052, HDL-64E, a multi-lane road under an overpass
//! with traffic ahead) and the bags of its first three frames written by `rosbags`.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

#[path = "../../pipeline/tests/support/patchwork.rs"]
mod patchwork;
#[path = "../../../tests/support/skip.rs"]
mod skip;
use skip::skip_or_fail;

use std::path::{Path, PathBuf};

use roadtruth_evaluate::{EvalOptions, EvalSummary, Event, FrameRecord, evaluate};
use roadtruth_pipeline::Params;

const DRIVE: &str = "kitti/raw/2011_09_26_drive_0052_sync";

/// A "model" by a trivial rule, as label PNGs: road is the lower 45 % of the image between
/// two slanted lines (roughly where the lane ahead is), everything else class 1.
fn trivial_labels(dir: &Path, frames: usize, width: u32, height: u32) {
    std::fs::create_dir_all(dir).expect("label dir");
    for i in 0..frames {
        let img = image::GrayImage::from_fn(width, height, |u, v| {
            let y = f64::from(v) / f64::from(height);
            let x = f64::from(u) / f64::from(width);
            let half = 0.08 + (y - 0.55).max(0.0) * 0.9;
            image::Luma([u8::from(!(y > 0.55 && (x - 0.5).abs() < half))])
        });
        img.save(dir.join(format!("{i:010}.png")))
            .expect("label png");
    }
}

fn run(recording: &Path, labels: &Path, params: Params) -> (EvalSummary, Vec<FrameRecord>) {
    let model = format!("label-dir:{}", labels.display())
        .parse()
        .expect("model");
    let options = EvalOptions {
        params,
        ..EvalOptions::new(model)
    };
    let mut records = Vec::new();
    let summary = evaluate(recording, &options, &mut |e| {
        if let Event::Frame { record, .. } = e {
            records.push(record.clone());
        }
    })
    .expect("evaluated");
    (summary, records)
}

#[test]
fn the_kitti_drive_is_scored_frame_by_frame() {
    let Some(drive) = skip::shared_data(DRIVE) else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tmp");
    trivial_labels(tmp.path(), 9, 1242, 375);
    let (summary, records) = run(&drive, tmp.path(), Params::default());
    for r in &records {
        println!(
            "frame {}: {:?} % ({:?}), lidar road px {}, non-road px {}, rings {}, scans {}, at {:?} via {}",
            r.index,
            r.validation_pct(),
            r.unscored.map(roadtruth_pipeline::Unscored::as_str),
            r.quality.lidar_road_pixels,
            r.quality.lidar_non_road_pixels,
            r.quality.rings_used,
            r.quality.scans_accumulated,
            r.position
                .as_ref()
                .map(|p| (p.latitude_deg, p.longitude_deg)),
            r.position_source
        );
    }
    assert_eq!(summary.frames_total, 9);
    assert_eq!(summary.frames_scored, 9, "{:?}", summary.unscored_by_reason);
    assert!(
        records
            .iter()
            .all(|r| r.quality.lidar_road_pixels >= 2000 && r.quality.rings_used >= 15)
    );
    assert!(records.iter().all(|r| r.position_source == "gnss"));
}

/// The bags hold frames 0–2: compare them with a KITTI folder of the same three frames.
fn three_frame_folder(drive: &Path, to: &Path) {
    for sub in ["image_02/data", "velodyne_points/data", "oxts/data"] {
        std::fs::create_dir_all(to.join(sub)).expect("dirs");
    }
    for f in [
        "calib_cam_to_cam.txt",
        "calib_imu_to_velo.txt",
        "calib_velo_to_cam.txt",
        "oxts/dataformat.txt",
    ] {
        std::fs::copy(drive.join(f), to.join(f)).expect("copy");
    }
    let stamps = std::fs::read_to_string(drive.join("oxts/timestamps.txt")).expect("stamps");
    let three: Vec<&str> = stamps.lines().take(3).collect();
    std::fs::write(to.join("oxts/timestamps.txt"), three.join("\n") + "\n").expect("write");
    for i in 0..3 {
        for (sub, ext) in [
            ("image_02/data", "png"),
            ("velodyne_points/data", "bin"),
            ("oxts/data", "txt"),
        ] {
            let name = format!("{i:010}.{ext}");
            std::fs::copy(drive.join(sub).join(&name), to.join(sub).join(&name)).expect("copy");
        }
    }
}

#[test]
fn the_bags_and_the_kitti_folder_of_the_same_frames_give_the_same_scores() {
    let Some(drive) = skip::shared_data(DRIVE) else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tmp");
    let folder = tmp.path().join("2011_09_26_drive_0052_sync");
    three_frame_folder(&drive, &folder);
    let labels = tmp.path().join("labels");
    trivial_labels(&labels, 3, 1242, 375);
    let (_, reference) = run(&folder, &labels, Params::default());
    assert_eq!(reference.iter().filter(|r| r.scores.is_some()).count(), 3);
    // All three bags or none: a missing one skips the whole test (fails it under CI) before any
    // comparison, rather than passing on the bags that happened to be there.
    let mut bags = Vec::new();
    for bag in [
        "bags/kitti_2011_09_26_0052_ros1_bz2.bag",
        "bags/kitti_2011_09_26_0052_mcap",
        "bags/kitti_2011_09_26_0052_sqlite3",
    ] {
        let Some(path) = skip::shared_data(bag) else {
            return;
        };
        bags.push((bag, path));
    }
    assert_eq!(bags.len(), 3);
    for (bag, path) in &bags {
        let (_, records) = run(path, &labels, Params::default());
        assert_eq!(records.len(), 3, "{bag}");
        for (a, b) in reference.iter().zip(&records) {
            println!(
                "{bag} frame {}: folder {:?} bag {:?}",
                a.index,
                a.validation_pct(),
                b.validation_pct()
            );
            assert_eq!(a.stamp_ns, b.stamp_ns, "{bag}");
            assert_eq!(
                a.quality.lidar_road_pixels, b.quality.lidar_road_pixels,
                "{bag} frame {}",
                a.index
            );
            let (pa, pb) = (
                a.validation_pct().expect("scored"),
                b.validation_pct().expect("scored"),
            );
            assert!(
                (pa - pb).abs() < 1e-9,
                "{bag} frame {}: {pa} vs {pb}",
                a.index
            );
        }
    }
}

#[test]
fn road_points_of_the_walk_are_patchwork_ground() {
    use roadtruth_pipeline::poses::{PoseTrack, StaticTransforms};
    use roadtruth_pipeline::walk::label;
    use roadtruth_recording::{Payload, Recording};

    let Some(drive) = skip::shared_data(DRIVE) else {
        return;
    };
    let Some(py) = patchwork::python() else {
        skip_or_fail("no Python venv (.venv or ROADTRUTH_PYTHON)");
        return;
    };
    if !patchwork::has_patchwork(&py) {
        skip_or_fail(format_args!(
            "pypatchworkpp is not installed in {}",
            py.display()
        ));
        return;
    }
    let scans: Vec<PathBuf> = (0..9)
        .map(|i| drive.join(format!("velodyne_points/data/{i:010}.bin")))
        .collect();
    let tmp = tempfile::tempdir().expect("tmp");
    let ground = patchwork::ground_labels(&scans, tmp.path()).expect("patchwork ran");

    let recording = Recording::open(&drive).expect("opens");
    let mut poses = PoseTrack::new();
    let mut tf = StaticTransforms::new();
    let mut clouds = Vec::new();
    for m in recording.messages(&recording.select(&[])) {
        match m.expect("message").payload {
            Payload::PointCloud(c) => clouds.push(c),
            Payload::Odometry(o) => {
                poses.push(o.stamp, o.pose);
            }
            Payload::Transforms(t) => t.iter().for_each(|t| tf.insert(t)),
            _ => {}
        }
    }
    let params = Params::default();
    let mut worst: f64 = 1.0;
    for (i, cloud) in clouds.iter().enumerate() {
        let base_from_lidar = tf.lookup("imu_link", &cloud.frame_id).expect("calibrated");
        let s = roadtruth_pipeline::scan::process(cloud, &base_from_lidar, Some(&poses), &params)
            .expect("rings");
        assert_eq!(s.labels.len(), ground[i].len(), "point order");
        let road: Vec<usize> = (0..s.labels.len())
            .filter(|&k| s.labels[k] == label::ROAD)
            .collect();
        let on_ground = road.iter().filter(|&&k| ground[i][k] == 1).count();
        let f = on_ground as f64 / road.len().max(1) as f64;
        println!(
            "frame {i}: {} road points, {on_ground} Patchwork++ ground: {:.4}",
            road.len(),
            f
        );
        assert!(road.len() > 1000, "frame {i}: {}", road.len());
        worst = worst.min(f);
    }
    assert!(worst >= 0.97, "{worst}");
}
