//! The truth survives the file: a short static drive written to MCAP and read back through
//! `roadtruth_recording::Recording` — truth clouds, truth labels, the rig's static transforms,
//! the true poses and the CameraInfo, nothing from the simulator itself — still puts the
//! truth-road lidar points on road pixels of the truth image.

#![allow(clippy::print_stderr, reason = "the measured share is worth seeing")]

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3};
use roadtruth_recording::{Payload, Recording};
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params, write_drive};
use roadtruth_simulator::output::Format;
use roadtruth_types::{CameraInfo, Image, PointCloud};

/// world ← base_link at `ns`, interpolated between the two nearest `/truth/odom` poses.
fn pose_at(poses: &[(i64, Isometry3<f64>)], ns: i64) -> Isometry3<f64> {
    let i = poses
        .partition_point(|(t, _)| *t <= ns)
        .clamp(1, poses.len() - 1);
    let ((t0, a), (t1, b)) = (poses[i - 1], poses[i]);
    let s = ((ns - t0) as f64 / (t1 - t0) as f64).clamp(0.0, 1.0);
    a.lerp_slerp(&b, s)
}

#[test]
fn truth_road_lidar_points_read_back_from_mcap_project_onto_road_pixels_of_the_read_back_labels() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("static.mcap");
    let params = Params {
        seconds: 2.0,
        width: 480,
        height: 302,
        moving_car: false,
        camera_hz: 10.0,
        ..Params::default()
    };
    write_drive(&params, &path, Format::Mcap, &mut |_| {}).expect("written");

    let rec = Recording::open(&path).expect("opens");
    let wanted = [
        "/lidar/truth",
        "/segmentation/truth",
        "/tf_static",
        "/truth/odom",
        "/camera/camera_info",
    ];
    let selected = rec.select(&wanted);
    let mut clouds: Vec<PointCloud> = Vec::new();
    let mut labels: BTreeMap<i64, Image> = BTreeMap::new();
    let mut infos: BTreeMap<i64, CameraInfo> = BTreeMap::new();
    let mut poses: Vec<(i64, Isometry3<f64>)> = Vec::new();
    let (mut base_from_lidar, mut base_from_camera) = (None, None);
    for m in rec.messages(&selected) {
        let m = m.expect("decodes");
        match (&*m.topic, m.payload) {
            ("/lidar/truth", Payload::PointCloud(c)) => clouds.push(c),
            ("/segmentation/truth", Payload::Image(i)) => {
                labels.insert(i.stamp.0, i);
            }
            ("/camera/camera_info", Payload::CameraInfo(c)) => {
                infos.insert(c.stamp.0, c);
            }
            ("/truth/odom", Payload::Odometry(o)) => {
                assert_eq!(o.frame_id, "map");
                poses.push((o.stamp.0, o.pose));
            }
            ("/tf_static", Payload::Transforms(ts)) => {
                for t in ts {
                    assert_eq!(t.parent_frame, "base_link");
                    match t.child_frame.as_str() {
                        "velodyne" => base_from_lidar = Some(t.parent_from_child),
                        "camera" => base_from_camera = Some(t.parent_from_child),
                        _ => {}
                    }
                }
            }
            (topic, p) => panic!("{topic}: unexpected {p:?}"),
        }
    }
    let base_from_lidar = base_from_lidar.expect("/tf_static has velodyne");
    let base_from_camera = base_from_camera.expect("/tf_static has camera");
    assert_eq!((clouds.len(), labels.len(), infos.len()), (20, 20, 20));
    assert_eq!(poses.len(), 100);

    let road = Class::Road.id();
    let (mut on_road, mut total) = (0usize, 0usize);
    // Frame k is taken half-way through sweep k.
    for (cloud, (stamp, label)) in clouds.iter().zip(&labels) {
        assert_eq!(*stamp - cloud.stamp.0, 50_000_000);
        let info = &infos[stamp];
        let (w, h) = (info.width as usize, info.height as usize);
        assert_eq!((label.width as usize, label.height as usize), (w, h));
        let [fx, _, cx, _, fy, cy, ..] = info.k;
        let camera_from_world = (pose_at(&poses, *stamp) * base_from_camera).inverse();
        let times = cloud.time_offset_s.as_ref().expect("time");
        for (p, &dt) in cloud.points.iter().zip(times) {
            // The class id is stored exactly (a small integer in an f32).
            if p.intensity.to_bits() != f32::from(road).to_bits() {
                continue;
            }
            let at = cloud.stamp.0 + (f64::from(dt) * 1e9).round() as i64;
            let world = pose_at(&poses, at)
                * base_from_lidar
                * Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
            let c = camera_from_world * world;
            if c.z <= 1e-9 {
                continue;
            }
            let (u, v) = ((fx * c.x / c.z + cx).round(), (fy * c.y / c.z + cy).round());
            if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
                continue;
            }
            total += 1;
            if label.data[v as usize * label.step as usize + u as usize] == road {
                on_road += 1;
            }
        }
    }
    assert!(total > 10_000, "{total} projected road points");
    let share = on_road as f64 / total as f64;
    eprintln!(
        "through the file: {on_road} of {total} truth-road points on road pixels ({share:.4})"
    );
    assert!(share >= 0.99, "{on_road} of {total} = {share}");
}
