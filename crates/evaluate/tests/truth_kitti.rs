//! The lidar truth on the real KITTI excerpts (issue "lidar truth that holds on real drives"):
//! the drive stopped in traffic, the drive without odometry, the same scans from a lidar yawed
//! 90° with only a lidar → camera transform (nuScenes-style), and Patchwork++ as an
//! independent ground reference for the ego-lane check.

#![allow(
    clippy::print_stdout,
    clippy::print_stderr,
    reason = "reports its measurements and skips"
)]

#[path = "../../pipeline/tests/support/patchwork.rs"]
mod patchwork;
#[path = "../../../tests/support/skip.rs"]
mod skip;
use skip::skip_or_fail;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use roadtruth_evaluate::drive::Source;
use roadtruth_evaluate::{EvalOptions, Event, FrameRecord, Topics, evaluate};
use roadtruth_pipeline::Params;
use roadtruth_pipeline::engine::{FrameInput, FrameTruth};
use roadtruth_pipeline::frame::PointClass;
use roadtruth_pipeline::poses::StaticTransforms;
use roadtruth_pipeline::scan::{ForwardSource, PathSource};
use roadtruth_recording::Payload;
use roadtruth_types::StampedTransform;

const MOVING: &str = "kitti/raw/2011_09_26_drive_0052_sync";
const STOPPED: &str = "kitti/raw/2011_09_26_drive_0052_stopped";

/// Label PNGs that call the whole image road: every frame with lidar truth is then scored,
/// and the test is about the truth, not the model.
fn all_road_labels(dir: &Path, frames: usize) {
    std::fs::create_dir_all(dir).expect("label dir");
    for i in 0..frames {
        image::GrayImage::from_pixel(1242, 375, image::Luma([0]))
            .save(dir.join(format!("{i:010}.png")))
            .expect("label png");
    }
}

fn eval(drive: &Path, frames: usize, use_odometry: bool) -> Vec<FrameRecord> {
    let tmp = tempfile::tempdir().expect("tmp");
    all_road_labels(tmp.path(), frames);
    let model = format!("label-dir:{}", tmp.path().display())
        .parse()
        .expect("model");
    let options = EvalOptions {
        use_odometry,
        ..EvalOptions::new(model)
    };
    let mut records = Vec::new();
    evaluate(drive, &options, &mut |e| {
        if let Event::Frame { record, .. } = e {
            records.push(record.clone());
        }
    })
    .expect("evaluated");
    for r in &records {
        println!(
            "frame {}: {:?} lidar road px {}, rings {}, scans {}, path {:?}, forward {:?}, ego lane {:?}, unscored {:?}",
            r.index,
            r.validation_pct(),
            r.quality.lidar_road_pixels,
            r.quality.rings_used,
            r.quality.scans_accumulated,
            r.quality.path_source,
            r.quality.forward_source,
            r.quality.ego_lane_coverage,
            r.unscored
        );
    }
    records
}

#[test]
fn every_frame_of_the_drive_stopped_in_traffic_is_scored_from_its_own_ground() {
    let Some(drive) = skip::shared_data(STOPPED) else {
        return;
    };
    let records = eval(&drive, 8, true);
    assert_eq!(records.len(), 8);
    for r in &records {
        assert!(
            r.scores.is_some(),
            "frame {} unscored: {:?}",
            r.index,
            r.unscored
        );
        // The road between the car ahead and the truck beside, up to the cars further ahead:
        // over a thousand pixels of it (the nearer road is hidden under the car ahead). The
        // last frame's own sweep is cut short and gives no truth (see the next test): its road
        // comes from the sweeps before it, part of it hidden behind the cut sweep's returns.
        let floor = if r.index == 7 { 500 } else { 1000 };
        assert!(
            r.quality.lidar_road_pixels >= floor,
            "frame {}: {} lidar road pixels",
            r.index,
            r.quality.lidar_road_pixels
        );
        // Standing still: the recorded path is a point, the seeds come from the heading.
        assert_eq!(
            r.quality.path_source,
            Some(PathSource::Heading),
            "frame {}",
            r.index
        );
        assert_eq!(r.quality.forward_source, Some(ForwardSource::BaseLink));
    }
}

#[test]
fn no_road_point_stands_above_the_road_not_even_in_the_cut_last_sweep() {
    let Some(drive) = skip::shared_data(STOPPED) else {
        return;
    };
    // Each frame from its own sweep (no odometry): the excerpt's last sweep is cut short
    // (69,719 points, its lowest lasers missing), it has no ground plane, and a walk on the
    // lowest surface the path met labelled the car ahead's boot lid, 1 m up, road.
    let frames = frames_of(&drive, &Params::default(), |p| match p {
        Payload::Odometry(_) => None,
        other => Some(other),
    });
    assert_eq!(frames.len(), 8);
    let mut road = 0;
    for frame in &frames {
        let points = frame.points.as_ref().expect("points kept");
        for (p, c) in points.reference.xyz.iter().zip(&points.reference.class) {
            if *c != PointClass::Road {
                continue;
            }
            road += 1;
            // The HDL-64E is 1.73 m over the street: road returns lie at z ≈ −1.73 m.
            assert!(
                p[2] < -1.2,
                "frame {}: a road point at {p:?}, {:.2} m over the street",
                frame.index,
                p[2] + 1.73
            );
        }
    }
    assert!(road > 4000, "{road} road points in the 8 sweeps");
}

#[test]
fn without_odometry_every_frame_of_both_excerpts_is_scored() {
    for (rel, frames) in [(MOVING, 9), (STOPPED, 8)] {
        let Some(drive) = skip::shared_data(rel) else {
            return;
        };
        let records = eval(&drive, frames, false);
        assert_eq!(records.len(), frames, "{rel}");
        for r in &records {
            if rel == STOPPED && r.index == 7 {
                // That sweep is cut short in the shared data (69,719 points, its 20 lowest
                // lasers missing): alone it holds ~100 road pixels; with odometry the frame is
                // scored from its neighbours' scans (the test above).
                println!("{rel} frame 7: an incomplete sweep, {:?}", r.unscored);
                continue;
            }
            assert!(
                r.scores.is_some(),
                "{rel} frame {} unscored: {:?}",
                r.index,
                r.unscored
            );
            assert_eq!(r.quality.path_source, Some(PathSource::Heading));
            assert_eq!(r.quality.scans_accumulated, 1);
        }
    }
}

/// Runs the engine over a recording, with its messages passed through `edit` first (`None`
/// drops one), keeping each frame's labelled points.
fn frames_of(
    drive: &Path,
    params: &Params,
    mut edit: impl FnMut(Payload) -> Option<Payload>,
) -> Vec<FrameTruth> {
    let source = Source::open(drive, &Topics::default(), None, params, None).expect("opens");
    let mut engine = source.engine(params, false, true);
    let recording = &source.recording;
    let mut out = Vec::new();
    let mut index = 0;
    for m in recording.messages(&recording.select(&[])) {
        let m = m.expect("message");
        let Some(payload) = edit(m.payload) else {
            continue;
        };
        match payload {
            Payload::PointCloud(c) if *m.topic == *source.roles.lidar => {
                engine.push_scan(c, &mut out);
            }
            Payload::Image(_) | Payload::CompressedImage(_) if *m.topic == *source.roles.camera => {
                let (stamp, frame_id) = match &payload {
                    Payload::Image(i) => (i.stamp, i.frame_id.clone()),
                    Payload::CompressedImage(i) => (i.stamp, i.frame_id.clone()),
                    _ => unreachable!("matched above"),
                };
                engine.push_frame(
                    FrameInput {
                        index,
                        stamp,
                        frame_id,
                    },
                    &mut out,
                );
                index += 1;
            }
            Payload::CameraInfo(info) => engine.push_camera_info(&info),
            Payload::Transforms(t) => engine.push_transforms(&t, &mut out),
            _ => engine.push_clock(m.log_time, &mut out),
        }
    }
    engine.finish(&mut out);
    out
}

/// The recording's fixed transforms, all of them.
fn transforms_of(drive: &Path) -> (StaticTransforms, String, String) {
    let source =
        Source::open(drive, &Topics::default(), None, &Params::default(), None).expect("opens");
    let recording = &source.recording;
    let mut tf = StaticTransforms::new();
    let (mut lidar, mut camera) = (String::new(), String::new());
    for m in recording.messages(&recording.select(&[])) {
        match m.expect("message").payload {
            Payload::Transforms(t) => t.iter().for_each(|t| tf.insert(t)),
            Payload::PointCloud(c) if lidar.is_empty() => lidar.clone_from(&c.frame_id),
            Payload::CameraInfo(i) if camera.is_empty() => camera.clone_from(&i.frame_id),
            _ => {}
        }
    }
    (tf, lidar, camera)
}

/// Frame 0 of the KITTI drive as a nuScenes-style rig would record it: the lidar turned by
/// `yaw_deg` about its z axis (its points turned the other way), `/tf_static` holding only
/// lidar → camera (turned to match), no odometry, no vehicle frame.
fn rotated_rig_frames(drive: &Path, yaw_deg: f64) -> Vec<FrameTruth> {
    let (tf, lidar, camera) = transforms_of(drive);
    let lidar_from_camera = tf.lookup(&lidar, &camera).expect("lidar → camera");
    // The new lidar frame L' is the old one turned by yaw: p' = R⁻¹ p.
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians());
    let new_from_old = Isometry3::from_parts(nalgebra::Translation3::identity(), turn.inverse());
    let mut sent_tf = false;
    frames_of(drive, &Params::default(), |payload| match payload {
        Payload::PointCloud(mut c) => {
            for p in &mut c.points {
                let q = new_from_old * Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                (p.x, p.y, p.z) = (q.x as f32, q.y as f32, q.z as f32);
            }
            Some(Payload::PointCloud(c))
        }
        Payload::Transforms(t) => {
            if sent_tf {
                return None;
            }
            sent_tf = true;
            let stamp = t.first().map_or(roadtruth_types::Stamp(0), |t| t.stamp);
            Some(Payload::Transforms(vec![StampedTransform {
                stamp,
                parent_frame: lidar.clone(),
                child_frame: camera.clone(),
                parent_from_child: new_from_old * lidar_from_camera,
                is_static: true,
            }]))
        }
        Payload::Odometry(_) | Payload::Gnss(_) => None,
        other => Some(other),
    })
}

fn road_points(frame: &FrameTruth) -> Vec<bool> {
    let points = frame.points.as_ref().expect("points kept");
    points
        .reference
        .class
        .iter()
        .map(|c| *c == PointClass::Road)
        .collect()
}

#[test]
fn a_lidar_yawed_90_degrees_with_only_a_camera_transform_finds_the_same_road() {
    let Some(drive) = skip::shared_data(MOVING) else {
        return;
    };
    let straight = rotated_rig_frames(&drive, 0.0);
    for yaw in [90.0, -90.0, 180.0] {
        let turned = rotated_rig_frames(&drive, yaw);
        assert_eq!(straight.len(), turned.len());
        for (a, b) in straight.iter().zip(&turned) {
            assert_eq!(
                b.quality.forward_source,
                Some(ForwardSource::Camera),
                "yaw {yaw}"
            );
            let (ra, rb) = (road_points(a), road_points(b));
            let (na, nb) = (
                ra.iter().filter(|&&r| r).count(),
                rb.iter().filter(|&&r| r).count(),
            );
            let both = ra.iter().zip(&rb).filter(|(x, y)| **x && **y).count();
            println!(
                "yaw {yaw} frame {}: road points {na} unturned, {nb} turned, {both} in both; pixels {} vs {}",
                a.index, a.quality.lidar_road_pixels, b.quality.lidar_road_pixels
            );
            assert!(na > 2000, "frame {}: {na}", a.index);
            assert!(
                (nb as f64 - na as f64).abs() <= 0.01 * na as f64,
                "yaw {yaw} frame {}: {na} vs {nb}",
                a.index
            );
            assert!(
                both as f64 >= 0.99 * na as f64,
                "yaw {yaw} frame {}",
                a.index
            );
            assert!(
                b.unscored.is_none(),
                "yaw {yaw} frame {}: {:?}",
                a.index,
                b.unscored
            );
        }
    }
}

#[test]
fn road_points_are_patchwork_ground_and_cover_its_ground_in_the_lane_ahead() {
    use roadtruth_pipeline::poses::PoseTrack;
    use roadtruth_pipeline::walk::label;
    use roadtruth_recording::Recording;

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
    let params = Params::default();
    for (rel, frames) in [(MOVING, 9), (STOPPED, 8)] {
        let Some(drive) = skip::shared_data(rel) else {
            return;
        };
        let scans: Vec<PathBuf> = (0..frames)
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
        for (i, cloud) in clouds.iter().enumerate() {
            if cloud.ring_count() < 64 {
                // The stopped excerpt's last scan (frame 77 of the drive) is cut short in the
                // shared data: 69,719 points, its 20 lowest lasers missing.
                println!(
                    "{rel} frame {i}: {} rings, {} points: not a whole sweep, left out",
                    cloud.ring_count(),
                    cloud.points.len()
                );
                assert_eq!((rel, i), (STOPPED, 7), "an incomplete sweep");
                continue;
            }
            let base_from_lidar = tf.lookup("imu_link", &cloud.frame_id).expect("calibrated");
            let s =
                roadtruth_pipeline::scan::process(cloud, &base_from_lidar, Some(&poses), &params)
                    .expect("rings");
            assert_eq!(s.labels.len(), ground[i].len(), "point order");
            let road: Vec<usize> = (0..s.labels.len())
                .filter(|&k| s.labels[k] == label::ROAD)
                .collect();
            let on_ground = road.iter().filter(|&&k| ground[i][k] == 1).count();
            let share = on_ground as f64 / road.len().max(1) as f64;
            // In the camera's view (image_02 spans ±41°): outside it the walk also follows the
            // road under the trucks' bodies, where Patchwork++'s patches hold their undersides.
            let in_view: Vec<usize> = road
                .iter()
                .copied()
                .filter(|&k| {
                    let p = s.points[k];
                    p[0] > 0.0 && p[1].atan2(p[0]).abs() < 41f32.to_radians()
                })
                .collect();
            let view_share = in_view.iter().filter(|&&k| ground[i][k] == 1).count() as f64
                / in_view.len().max(1) as f64;
            // The same lane check as the pipeline's, with Patchwork++'s ground.
            let plane = s.ground.expect("a ground plane");
            let heights: Vec<f32> = s.points.iter().map(|&p| plane.height(p) as f32).collect();
            let rings = roadtruth_pipeline::sensor::organise(cloud, &params.sensor).expect("rings");
            let check = roadtruth_pipeline::scan::ego_lane(
                &s.points,
                &rings,
                s.profile.ground_rings,
                &s.labels,
                &s.lane,
                &heights,
                |k| ground[i][k] == 1,
                &params.walk,
            );
            println!(
                "{rel} frame {i}: {} road points, {share:.4} Patchwork++ ground ({} in view: {view_share:.4}); lane ahead to {:.1} m: {} of {} Patchwork++ ground points road ({:?}); own check {:?}; sensor {:.3} m up, tilt {:.2}°",
                road.len(),
                in_view.len(),
                check.to_m,
                check.road,
                check.ground,
                check.coverage(),
                s.ego_lane_coverage,
                plane.sensor_height_m(),
                plane.tilt_deg(),
            );
            assert!(road.len() > 1000, "{rel} frame {i}: {}", road.len());
            assert!(view_share >= 0.99, "{rel} frame {i}: {view_share} in view");
            assert!(share >= 0.9, "{rel} frame {i}: {share}");
            if rel == STOPPED {
                // The car ahead stands 4.4 m from the lidar: no lane ahead to check.
                assert!(
                    check.to_m < 5.0 && check.coverage().is_none(),
                    "{rel} frame {i}"
                );
            } else {
                let coverage = check.coverage().expect("ground in the lane ahead");
                assert!(coverage >= 0.9, "{rel} frame {i}: {coverage}");
            }
            assert!((plane.sensor_height_m() - 1.73).abs() < 0.1);
        }
    }
}
