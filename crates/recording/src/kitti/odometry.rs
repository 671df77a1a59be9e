//! KITTI odometry sequences (`sequences/NN/`): velodyne scans, left colour images, `calib.txt`,
//! `times.txt` and, for the training sequences, ground-truth `poses.txt`.

use std::path::Path;

use nalgebra::Matrix4;
use roadtruth_types::{CameraInfo, DistortionModel, Stamp, StampedTransform};

use super::calib::{Calib, extend_3x4, inverse, isometry, parse_numbers};
use super::clock::{Clock, read_relative_times};
use super::raw::baseline;
use super::{
    Builder, FRAME_CAMERA, FRAME_VELO, Item, KittiSource, TOPIC_CAMERA_INFO, TOPIC_CLOUD,
    TOPIC_IMAGE, TOPIC_ODOM, bad_line, list_frames, png_dimensions, read_text,
};
use crate::error::Result;
use crate::source::{Format, Warning, WarningSink};

/// Opens an odometry sequence folder.
pub(super) fn open(dir: &Path, warnings: &WarningSink) -> Result<KittiSource> {
    let clouds = list_frames(&dir.join("velodyne"), "bin")?;
    let images = list_frames(&dir.join("image_2"), "png")?;
    let calib_path = dir.join("calib.txt");
    let calib = if calib_path.is_file() {
        Some(Calib::read(&calib_path)?)
    } else {
        warnings.push(Warning::new(
            "kitti_calibration_missing",
            format!(
                "{}: no calib.txt; camera_info, /tf_static and /odom are left out",
                dir.display()
            ),
        ));
        None
    };
    let times = dir.join("times.txt");
    let clock = if times.is_file() {
        warnings.push(Warning::new(
            "kitti_relative_time",
            format!(
                "{}: times.txt holds seconds from the sequence start and absolute time is \
                 unknown; stamps count from the epoch (1970-01-01)",
                times.display()
            ),
        ));
        read_relative_times(&times)?
    } else {
        warnings.push(Warning::new(
            "kitti_no_timestamps",
            format!(
                "{}: no times.txt; frames are stamped 10 Hz from the epoch (frame i at i × 100 ms)",
                dir.display()
            ),
        ));
        Clock::TenHz
    };

    let mut b = Builder::default();
    // Tr maps velodyne points into camera 0 (rectified); P2's baseline moves them on to cam 2.
    let cam0_from_velo = calib.as_ref().map(|c| c.matrix3x4("Tr")).transpose()?;
    if let (Some(c), Some(cam0_from_velo)) = (&calib, &cam0_from_velo) {
        let cam2_from_velo = baseline(c, "P2")? * cam0_from_velo;
        let velo_from_cam2 = inverse(&cam2_from_velo, c.path(), "T2·Tr")?;
        b.tf_static(vec![StampedTransform {
            stamp: Stamp::default(),
            parent_frame: FRAME_VELO.to_owned(),
            child_frame: FRAME_CAMERA.to_owned(),
            parent_from_child: isometry(&velo_from_cam2),
            is_static: true,
        }]);
    }

    let cloud = (!clouds.is_empty()).then(|| b.channel(TOPIC_CLOUD, "sensor_msgs/PointCloud2"));
    let img = (!images.is_empty()).then(|| b.channel(TOPIC_IMAGE, "sensor_msgs/CompressedImage"));
    if let (Some((_, first)), Some(c)) = (images.first(), &calib) {
        b.camera_info = Some(camera_info(c, png_dimensions(first)?)?);
    }
    let info = b
        .camera_info
        .is_some()
        .then(|| b.channel(TOPIC_CAMERA_INFO, "sensor_msgs/CameraInfo"));
    let poses_path = dir.join("poses.txt");
    let poses = match &cam0_from_velo {
        Some(tr) if poses_path.is_file() => {
            Some(read_poses(&poses_path, tr, calib_path.as_path())?)
        }
        _ => None,
    };
    let odom = poses
        .is_some()
        .then(|| b.channel(TOPIC_ODOM, "nav_msgs/Odometry"));

    // /odom follows the scans (or the images when there are none).
    let frame_indices: Vec<(u64, std::path::PathBuf)> = if clouds.is_empty() {
        images.clone()
    } else {
        clouds.clone()
    };
    if let Some(cloud) = cloud {
        for (index, path) in clouds {
            b.event(
                clock.stamp(index, &path)?,
                cloud,
                Item::Cloud(b.clouds.len()),
            );
            b.clouds.push(path);
        }
    }
    if let Some(img) = img {
        for (index, path) in images {
            let stamp = clock.stamp(index, &path)?;
            b.event(stamp, img, Item::Image(b.images.len()));
            if let Some(info) = info {
                b.event(stamp, info, Item::CameraInfo);
            }
            b.images.push(path);
        }
    }
    if let (Some(odom), Some(all_poses)) = (odom, &poses) {
        let mut without_pose = 0usize;
        for (index, path) in &frame_indices {
            let Some(pose) = usize::try_from(*index).ok().and_then(|i| all_poses.get(i)) else {
                without_pose += 1;
                continue;
            };
            b.event(clock.stamp(*index, path)?, odom, Item::Pose(b.poses.len()));
            b.poses.push(*pose);
        }
        if without_pose > 0 {
            warnings.push(Warning::new(
                "kitti_missing_poses",
                format!(
                    "{}: {} lines, so {without_pose} frames have no /odom message",
                    poses_path.display(),
                    all_poses.len()
                ),
            ));
        }
    }
    b.finish(dir, Format::KittiOdometry, FRAME_VELO)
}

/// Reads `poses.txt` and moves each pose into the lidar frame.
///
/// Each line is the pose of camera 0 at frame *i* in camera 0's frame at frame 0, `Pᵢ`
/// (3×4 row-major). `/odom` carries the pose of `velo_link` at frame *i* in `world` (=
/// `velo_link` at frame 0): `Tr⁻¹·Pᵢ·Tr`, where `Tr` (calib.txt) maps velodyne points into
/// camera 0. poses.txt has no velocities, so the twist is zero.
fn read_poses(
    path: &Path,
    cam0_from_velo: &Matrix4<f64>,
    calib_path: &Path,
) -> Result<Vec<nalgebra::Isometry3<f64>>> {
    let velo_from_cam0 = inverse(cam0_from_velo, calib_path, "Tr")?;
    let text = read_text(path)?;
    let lines: Vec<&str> = text.lines().collect();
    let used = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    let mut poses = Vec::with_capacity(used);
    for (i, line) in lines.iter().take(used).enumerate() {
        let cam0_0_from_cam0_i = extend_3x4(&parse_numbers::<12>(path, i + 1, "pose", line)?);
        poses.push(isometry(
            &(velo_from_cam0 * cam0_0_from_cam0_i * cam0_from_velo),
        ));
    }
    Ok(poses)
}

/// `CameraInfo` of `image_2` from `calib.txt`'s `P2`: K = P2's left 3×3, R = identity, no distortion
/// (odometry images are rectified), size from the first PNG.
fn camera_info(calib: &Calib, (width, height): (u32, u32)) -> Result<CameraInfo> {
    let p = calib.numbers::<12>("P2")?;
    if p[0] == 0.0 {
        return Err(bad_line(
            calib.path(),
            calib.line_of("P2"),
            "`P2`: focal length P[0,0] is 0",
        ));
    }
    Ok(CameraInfo {
        stamp: Stamp::default(),
        frame_id: FRAME_CAMERA.to_owned(),
        width,
        height,
        distortion_model: DistortionModel::PlumbBob,
        d: vec![0.0; 5],
        k: [p[0], p[1], p[2], p[4], p[5], p[6], p[8], p[9], p[10]],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p,
    })
}
