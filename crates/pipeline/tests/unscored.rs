//! Frames that cannot be scored say why; they are never 0 %.

use nalgebra::Isometry3;
use roadtruth_pipeline::engine::{Engine, EngineConfig, FrameInput, FrameTruth, Motion};
use roadtruth_pipeline::params::{Intrinsics, Params};
use roadtruth_pipeline::{RoadMask, Unscored, score};
use roadtruth_types::{
    CameraInfo, DistortionModel, Odometry, PointCloud, PointXyzi, Stamp, StampedTransform, Vector3,
};

fn engine(motion: Motion) -> Engine {
    Engine::new(EngineConfig {
        params: Params::default(),
        motion,
        intrinsics: Intrinsics::Raw,
        keep_points: false,
    })
}

fn info() -> CameraInfo {
    CameraInfo {
        stamp: Stamp(0),
        frame_id: "camera".into(),
        width: 64,
        height: 48,
        distortion_model: DistortionModel::None,
        d: vec![],
        k: [50.0, 0.0, 32.0, 0.0, 50.0, 24.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            50.0, 0.0, 32.0, 0.0, 0.0, 50.0, 24.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

fn calibration() -> Vec<StampedTransform> {
    vec![StampedTransform {
        stamp: Stamp(0),
        parent_frame: "lidar".into(),
        child_frame: "camera".into(),
        parent_from_child: Isometry3::identity(),
        is_static: true,
    }]
}

/// A small sweep: one ring of points in the air (nothing to walk).
fn scan(t: i64) -> PointCloud {
    let points: Vec<PointXyzi> = (0..360)
        .map(|a| {
            let a = f64::from(a).to_radians();
            PointXyzi {
                x: (10.0 * a.cos()) as f32,
                y: (10.0 * a.sin()) as f32,
                z: 0.0,
                intensity: 0.0,
            }
        })
        .collect();
    PointCloud {
        stamp: Stamp(t),
        frame_id: "lidar".into(),
        ring: Some(vec![0; points.len()]),
        points,
        time_offset_s: None,
    }
}

fn frame(i: u64, t: i64) -> FrameInput {
    FrameInput {
        index: i,
        stamp: Stamp(t),
        frame_id: "camera".into(),
    }
}

fn reasons(out: &[FrameTruth]) -> Vec<Option<Unscored>> {
    out.iter().map(|f| f.unscored).collect()
}

#[test]
fn each_unscoreable_frame_names_its_reason() {
    let mut out = Vec::new();
    // No CameraInfo yet.
    let mut e = engine(Motion::None);
    e.push_frame(frame(0, 0), &mut out);
    e.finish(&mut out);
    assert_eq!(reasons(&out), vec![Some(Unscored::NoCameraInfo)]);

    // CameraInfo, but no scan near the frame.
    out.clear();
    let mut e = engine(Motion::None);
    e.push_camera_info(&info());
    e.push_transforms(&calibration(), &mut out);
    e.push_frame(frame(0, 0), &mut out);
    e.finish(&mut out);
    assert_eq!(reasons(&out), vec![Some(Unscored::NoScan)]);

    // A scan, but odometry expected and none at the frame's time.
    out.clear();
    let mut e = engine(Motion::Odometry);
    e.push_camera_info(&info());
    e.push_transforms(&calibration(), &mut out);
    e.push_odometry(
        &Odometry {
            stamp: Stamp(5_000_000_000),
            frame_id: "odom".into(),
            child_frame_id: "lidar".into(),
            pose: Isometry3::identity(),
            linear_velocity_m_s: Vector3::zeros(),
            angular_velocity_rad_s: Vector3::zeros(),
        },
        &mut out,
    );
    e.push_scan(scan(0), &mut out);
    e.push_frame(frame(0, 0), &mut out);
    e.finish(&mut out);
    assert_eq!(reasons(&out), vec![Some(Unscored::NoPose)]);

    // Everything there, but the lidar finds no road in view.
    out.clear();
    let mut e = engine(Motion::None);
    e.push_camera_info(&info());
    e.push_transforms(&calibration(), &mut out);
    e.push_scan(scan(0), &mut out);
    e.push_frame(frame(0, 0), &mut out);
    e.finish(&mut out);
    assert_eq!(reasons(&out), vec![Some(Unscored::TooFewLidarRoadPixels)]);
    let truth = out[0]
        .truth
        .as_ref()
        .expect("a truth image, just an empty one");
    assert_eq!(
        score(truth, &RoadMask::new(64, 48), &Params::default()),
        Err(Unscored::TooFewLidarRoadPixels)
    );
}

#[test]
fn the_calibration_text_changes_with_the_intrinsics_and_the_transforms() {
    let mut out = Vec::new();
    let mut e = engine(Motion::None);
    assert!(e.calibration_text().starts_with("camera none"));
    e.push_camera_info(&info());
    e.push_transforms(&calibration(), &mut out);
    let first = e.calibration_text();
    assert!(
        first.contains("K [50.0,") && first.contains("lidar camera 0 0 0"),
        "{first}"
    );
    let mut other = info();
    other.k[0] = 51.0;
    e.push_camera_info(&other);
    assert_ne!(e.calibration_text(), first);
}
