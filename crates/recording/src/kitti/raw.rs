//! KITTI raw drives (`YYYY_MM_DD_drive_NNNN_sync/`): velodyne scans, left colour images, oxts
//! packets and the day's calibration, as the topics of the bags made from them.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix4, Vector3};
use roadtruth_types::{CameraInfo, DistortionModel, Stamp, StampedTransform};

use super::calib::{Calib, homogeneous, inverse, isometry};
use super::clock::{Clock, midpoint, read_utc_timestamps};
use super::oxts::{Oxts, OxtsOrigin};
use super::{
    Builder, FRAME_BASE, FRAME_CAMERA, FRAME_IMU, FRAME_VELO, Item, KittiSource, TOPIC_CAMERA_INFO,
    TOPIC_CLOUD, TOPIC_FIX, TOPIC_IMAGE, TOPIC_IMU, TOPIC_ODOM, bad_line, list_frames,
};
use crate::error::Result;
use crate::limits::MAX_IMAGE_DIMENSION;
use crate::source::{Format, Warning, WarningSink};

const CAM_TO_CAM: &str = "calib_cam_to_cam.txt";
const VELO_TO_CAM: &str = "calib_velo_to_cam.txt";
const IMU_TO_VELO: &str = "calib_imu_to_velo.txt";

/// One sensor folder of a drive: its frame files and its own clock, if it has one.
struct Sensor {
    name: &'static str,
    frames: Vec<(u64, PathBuf)>,
    clock: Option<Clock>,
}

/// Opens a raw drive folder.
pub(super) fn open(dir: &Path, warnings: &WarningSink) -> Result<KittiSource> {
    let velo_dir = dir.join("velodyne_points");
    // Without the forward-facing stamps, the middle of the sweep is the nearest equivalent.
    let mut velo_clock = optional_clock(&velo_dir.join("timestamps.txt"))?;
    if velo_clock.is_none() {
        let start = optional_clock(&velo_dir.join("timestamps_start.txt"))?;
        let end = optional_clock(&velo_dir.join("timestamps_end.txt"))?;
        velo_clock = start.zip(end).and_then(|(s, e)| midpoint(&s, &e));
    }
    let mut velo = Sensor {
        name: "velodyne_points",
        frames: list_frames(&velo_dir.join("data"), "bin")?,
        clock: velo_clock,
    };
    let mut image = Sensor {
        name: "image_02",
        frames: list_frames(&dir.join("image_02/data"), "png")?,
        clock: optional_clock(&dir.join("image_02/timestamps.txt"))?,
    };
    let mut oxts = Sensor {
        name: "oxts",
        frames: list_frames(&dir.join("oxts/data"), "txt")?,
        clock: optional_clock(&dir.join("oxts/timestamps.txt"))?,
    };
    lend_clocks(&mut [&mut oxts, &mut image, &mut velo], warnings);

    let cam_to_cam = find_calib(dir, CAM_TO_CAM)?;
    let velo_to_cam = find_calib(dir, VELO_TO_CAM)?;
    let imu_to_velo = find_calib(dir, IMU_TO_VELO)?;
    let missing: Vec<&str> = [
        (CAM_TO_CAM, cam_to_cam.is_none()),
        (VELO_TO_CAM, velo_to_cam.is_none()),
        (IMU_TO_VELO, imu_to_velo.is_none()),
    ]
    .into_iter()
    .filter_map(|(name, absent)| absent.then_some(name))
    .collect();
    if !missing.is_empty() {
        warnings.push(Warning::new(
            "kitti_calibration_missing",
            format!(
                "{}: no {} in the drive folder or one level up; the topics and transforms \
                 built from them are left out",
                dir.display(),
                missing.join(", ")
            ),
        ));
    }

    let mut b = Builder::default();
    b.tf_static(static_transforms(
        cam_to_cam.as_ref(),
        velo_to_cam.as_ref(),
        imu_to_velo.as_ref(),
    )?);

    let cloud =
        (!velo.frames.is_empty()).then(|| b.channel(TOPIC_CLOUD, "sensor_msgs/PointCloud2"));
    let img =
        (!image.frames.is_empty()).then(|| b.channel(TOPIC_IMAGE, "sensor_msgs/CompressedImage"));
    if let (Some(_), Some(c2c)) = (img, &cam_to_cam) {
        b.camera_info = Some(camera_info(c2c)?);
    }
    let info = b
        .camera_info
        .is_some()
        .then(|| b.channel(TOPIC_CAMERA_INFO, "sensor_msgs/CameraInfo"));
    let has_oxts = !oxts.frames.is_empty();
    let fix = has_oxts.then(|| b.channel(TOPIC_FIX, "sensor_msgs/NavSatFix"));
    let imu = has_oxts.then(|| b.channel(TOPIC_IMU, "sensor_msgs/Imu"));
    let odom = has_oxts.then(|| b.channel(TOPIC_ODOM, "nav_msgs/Odometry"));

    if let Some(cloud) = cloud {
        for (index, path) in std::mem::take(&mut velo.frames) {
            let stamp = stamp_of(&velo, index, &path)?;
            b.event(stamp, cloud, Item::Cloud(b.clouds.len()));
            b.clouds.push(path);
        }
    }
    if let Some(img) = img {
        for (index, path) in std::mem::take(&mut image.frames) {
            let stamp = stamp_of(&image, index, &path)?;
            b.event(stamp, img, Item::Image(b.images.len()));
            if let Some(info) = info {
                b.event(stamp, info, Item::CameraInfo);
            }
            b.images.push(path);
        }
    }
    if let (Some(fix), Some(imu), Some(odom)) = (fix, imu, odom) {
        // The pose origin is frame 0's packet, so that one file is read at open.
        if let Some((_, first)) = oxts.frames.first() {
            b.oxts_origin = Some(OxtsOrigin::new(&Oxts::read(first)?));
        }
        for (index, path) in std::mem::take(&mut oxts.frames) {
            let stamp = stamp_of(&oxts, index, &path)?;
            let i = b.oxts.len();
            b.event(stamp, fix, Item::Fix(i));
            b.event(stamp, imu, Item::Imu(i));
            b.event(stamp, odom, Item::OxtsPose(i));
            b.oxts.push(path);
        }
    }
    b.finish(dir, Format::KittiRaw, FRAME_IMU)
}

/// Gives every sensor without its own timestamps the first clock available (oxts, then
/// `image_02`, then velodyne), or 10 Hz from 0 when no sensor has one, and says so.
fn lend_clocks(sensors: &mut [&mut Sensor], warnings: &WarningSink) {
    let lender = sensors
        .iter()
        .find_map(|s| s.clock.as_ref().map(|c| (s.name, c.clone())));
    let borrowers: Vec<&'static str> = sensors
        .iter()
        .filter(|s| s.clock.is_none() && !s.frames.is_empty())
        .map(|s| s.name)
        .collect();
    if borrowers.is_empty() {
        return;
    }
    let (code, message) = match &lender {
        Some(("oxts", clock)) => (
            "kitti_frame_clock_from_oxts",
            format!(
                "{} {} no timestamps.txt: using {} as their frame clock (KITTI sync frames share \
                 their index; camera and lidar stamps of a frame differ from the oxts stamp by \
                 up to ~15 ms)",
                borrowers.join(", "),
                if borrowers.len() == 1 { "has" } else { "have" },
                clock
                    .path()
                    .map_or_else(String::new, |p| p.display().to_string()),
            ),
        ),
        Some((name, clock)) => (
            "kitti_frame_clock_borrowed",
            format!(
                "{} without timestamps.txt: using {}'s clock {} (sync frames share their index)",
                borrowers.join(", "),
                name,
                clock
                    .path()
                    .map_or_else(String::new, |p| p.display().to_string()),
            ),
        ),
        None => (
            "kitti_no_timestamps",
            format!(
                "no timestamps.txt for {}: frames are stamped 10 Hz from the epoch (frame i at \
                 i × 100 ms)",
                borrowers.join(", ")
            ),
        ),
    };
    warnings.push(Warning::new(code, message));
    let clock = lender.map_or(Clock::TenHz, |(_, c)| c);
    for s in sensors.iter_mut() {
        if s.clock.is_none() {
            s.clock = Some(clock.clone());
        }
    }
}

fn stamp_of(sensor: &Sensor, index: u64, path: &Path) -> Result<Stamp> {
    sensor
        .clock
        .as_ref()
        .map_or(Ok(Stamp(0)), |c| c.stamp(index, path))
}

fn optional_clock(path: &Path) -> Result<Option<Clock>> {
    if path.is_file() {
        read_utc_timestamps(path).map(Some)
    } else {
        Ok(None)
    }
}

/// A calibration file in the drive folder or, as KITTI ships them, in the date folder above.
fn find_calib(dir: &Path, name: &str) -> Result<Option<Calib>> {
    let here = dir.join(name);
    let above = dir.parent().map(|p| p.join(name));
    match [Some(here), above]
        .into_iter()
        .flatten()
        .find(|p| p.is_file())
    {
        Some(path) => Calib::read(&path).map(Some),
        None => Ok(None),
    }
}

/// `sensor_msgs/CameraInfo` of `image_02` exactly as the bags write it: size from `S_rect_02`,
/// `plumb_bob` `D_02`, the unrectified `K_02` (kitti2bag's choice), `R_rect_02`, `P_rect_02`.
/// The images are rectified, so consumers should project with P.
fn camera_info(c2c: &Calib) -> Result<CameraInfo> {
    let [w, h] = c2c.numbers::<2>("S_rect_02")?;
    let size = |v: f64| {
        let r = v.round();
        (r >= 1.0 && r <= f64::from(MAX_IMAGE_DIMENSION)).then_some(r as u32)
    };
    let (Some(width), Some(height)) = (size(w), size(h)) else {
        return Err(bad_line(
            c2c.path(),
            c2c.line_of("S_rect_02"),
            format!("`S_rect_02`: image size {w} × {h} outside 1..={MAX_IMAGE_DIMENSION}"),
        ));
    };
    Ok(CameraInfo {
        stamp: Stamp::default(),
        frame_id: FRAME_CAMERA.to_owned(),
        width,
        height,
        distortion_model: DistortionModel::PlumbBob,
        d: c2c.numbers::<5>("D_02")?.to_vec(),
        k: c2c.numbers::<9>("K_02")?,
        r: c2c.numbers::<9>("R_rect_02")?,
        p: c2c.numbers::<12>("P_rect_02")?,
    })
}

/// `/tf_static` as the bags write it (pose of child in parent): `base_link → imu_link` identity;
/// `imu_link → velo_link` = inv(`calib_imu_to_velo`); `velo_link → camera_color_left` =
/// inv(T₂·`R_rect_00`·[R|T]`velo_to_cam`) with T₂ the rectified cam0 → cam2 baseline
/// (`P_rect_02[0,3] / P_rect_02[0,0]`, pykitti's `T_cam2_velo`). Empty without calibration.
fn static_transforms(
    cam_to_cam: Option<&Calib>,
    velo_to_cam: Option<&Calib>,
    imu_to_velo: Option<&Calib>,
) -> Result<Vec<StampedTransform>> {
    if cam_to_cam.is_none() && velo_to_cam.is_none() && imu_to_velo.is_none() {
        return Ok(Vec::new());
    }
    let edge = |parent: &str, child: &str, parent_from_child: Isometry3<f64>| StampedTransform {
        stamp: Stamp::default(),
        parent_frame: parent.to_owned(),
        child_frame: child.to_owned(),
        parent_from_child,
        is_static: true,
    };
    let mut out = vec![edge(FRAME_BASE, FRAME_IMU, Isometry3::identity())];
    if let Some(i2v) = imu_to_velo {
        let velo_from_imu = i2v.rt("R", "T")?;
        let imu_from_velo = inverse(&velo_from_imu, i2v.path(), "[R|T]")?;
        out.push(edge(FRAME_IMU, FRAME_VELO, isometry(&imu_from_velo)));
    }
    if let (Some(v2c), Some(c2c)) = (velo_to_cam, cam_to_cam) {
        let cam2_from_velo = cam2_from_velo(v2c, c2c)?;
        let velo_from_cam2 = inverse(&cam2_from_velo, v2c.path(), "T2·R_rect_00·[R|T]")?;
        out.push(edge(FRAME_VELO, FRAME_CAMERA, isometry(&velo_from_cam2)));
    }
    Ok(out)
}

/// Maps velodyne points into the rectified `image_02` camera frame.
fn cam2_from_velo(v2c: &Calib, c2c: &Calib) -> Result<Matrix4<f64>> {
    let cam0_from_velo = v2c.rt("R", "T")?;
    let rect_from_cam0 = homogeneous(&c2c.matrix3("R_rect_00")?, &Vector3::zeros());
    Ok(baseline(c2c, "P_rect_02")? * rect_from_cam0 * cam0_from_velo)
}

/// The translation (P[0,3] / P[0,0], 0, 0) from rectified cam0 to the camera whose projection
/// matrix is `key`.
pub(super) fn baseline(calib: &Calib, key: &str) -> Result<Matrix4<f64>> {
    let p = calib.numbers::<12>(key)?;
    if p[0] == 0.0 || !p[0].is_finite() {
        return Err(bad_line(
            calib.path(),
            calib.line_of(key),
            format!(
                "`{key}`: focal length P[0,0] = {} cannot give a baseline",
                p[0]
            ),
        ));
    }
    let mut t = Matrix4::identity();
    t[(0, 3)] = p[3] / p[0];
    Ok(t)
}
