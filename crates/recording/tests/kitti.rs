//! KITTI raw drives and odometry sequences read as recordings that match the bags made from them.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use roadtruth_recording::rings::rings_from_azimuth_wraps;
use roadtruth_recording::{Format, Message, Payload, Recording, RecordingError};
use roadtruth_types::{PointXyzi, Stamp, StampedTransform};
use sha2::{Digest, Sha256};

const DRIVE: &str = "kitti/raw/2011_09_26_drive_0052_sync";
const MCAP_EXPECTED: &str = "bags/kitti_2011_09_26_0052_mcap.expected.json";

/// `oxts/timestamps.txt` of the excerpt as integer ns (computed with Python's calendar.timegm).
const OXTS_STAMPS_NS: [i64; 9] = [
    1_317_046_775_668_269_525,
    1_317_046_775_768_277_195,
    1_317_046_775_868_353_650,
    1_317_046_775_978_242_861,
    1_317_046_776_078_420_770,
    1_317_046_776_178_320_711,
    1_317_046_776_288_269_732,
    1_317_046_776_388_262_967,
    1_317_046_776_488_275_473,
];

fn read_all(path: &Path) -> (Recording, Vec<Message>) {
    let rec = Recording::open(path).expect("opens");
    let all = rec.select(&[]);
    let messages = rec
        .messages(&all)
        .collect::<Result<Vec<_>, _>>()
        .expect("every message reads");
    (rec, messages)
}

fn on<'a>(messages: &'a [Message], topic: &str) -> Vec<&'a Message> {
    messages.iter().filter(|m| &*m.topic == topic).collect()
}

fn expected_json() -> Option<serde_json::Value> {
    let path = common::shared_path(MCAP_EXPECTED)?;
    let text = std::fs::read_to_string(path).expect("expected.json reads");
    Some(serde_json::from_str(&text).expect("expected.json parses"))
}

/// The expected.json messages of one topic, in order.
fn expected_on(doc: &serde_json::Value, topic: &str) -> Vec<serde_json::Value> {
    doc["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .filter(|m| m["topic"] == topic)
        .cloned()
        .collect()
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn bin_points(path: &Path) -> Vec<PointXyzi> {
    let bytes = std::fs::read(path).expect("bin reads");
    bytes
        .chunks_exact(16)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            PointXyzi {
                x: f(0),
                y: f(4),
                z: f(8),
                intensity: f(12),
            }
        })
        .collect()
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

fn quat_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

fn assert_close(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    assert_eq!(actual.len(), expected.len(), "{what}");
    for (a, e) in actual.iter().zip(expected) {
        assert!((a - e).abs() <= tol, "{what}: {actual:?} vs {expected:?}");
    }
}

#[test]
fn the_drive_excerpt_reads_nine_frames_of_every_topic_on_the_oxts_clock() {
    let Some(drive) = common::shared_path(DRIVE) else {
        return;
    };
    let (rec, messages) = read_all(&drive);
    assert_eq!(rec.format(), &Format::KittiRaw);
    let topics: Vec<&str> = rec.channels().iter().map(|c| c.topic.as_str()).collect();
    assert_eq!(
        topics,
        [
            "/tf_static",
            "/kitti/velo/pointcloud",
            "/kitti/camera_color_left/image_raw/compressed",
            "/kitti/camera_color_left/camera_info",
            "/kitti/oxts/gps/fix",
            "/kitti/oxts/imu",
            "/odom",
        ]
    );
    for topic in &topics[1..] {
        let on_topic = on(&messages, topic);
        assert_eq!(on_topic.len(), 9, "{topic}");
        let stamps: Vec<i64> = on_topic.iter().map(|m| m.log_time.ns()).collect();
        assert_eq!(stamps, OXTS_STAMPS_NS, "{topic}");
        for m in on_topic {
            assert_eq!(m.payload.header_stamp(), Some(m.log_time), "{topic}");
        }
    }
    assert_eq!(on(&messages, "/tf_static").len(), 1);
    assert_eq!(messages.len(), 6 * 9 + 1);
    // The bags' write order: /tf_static, then per frame cloud, image, camera_info, fix, imu, odom.
    let first_frame: Vec<&str> = messages[..7].iter().map(|m| &*m.topic).collect();
    assert_eq!(first_frame, topics);
    assert!(messages.windows(2).all(|w| w[0].log_time <= w[1].log_time));
    let codes: Vec<String> = rec.warnings().into_iter().map(|w| w.code).collect();
    assert!(
        codes.contains(&"kitti_frame_clock_from_oxts".to_owned()),
        "{codes:?}"
    );
}

#[test]
fn frame_0_cloud_is_the_bin_file_bit_for_bit_with_64_rings() {
    let Some(drive) = common::shared_path(DRIVE) else {
        return;
    };
    let rec = Recording::open(&drive).expect("opens");
    let select = rec.select(&["/kitti/velo/pointcloud"]);
    let first = rec
        .messages(&select)
        .next()
        .expect("one cloud")
        .expect("reads");
    let Payload::PointCloud(cloud) = first.payload else {
        panic!("a point cloud, got {:?}", first.payload);
    };
    assert_eq!(cloud.stamp, Stamp(1_317_046_775_668_269_525));
    assert_eq!(cloud.frame_id, "velo_link");
    assert_eq!(cloud.len(), 114_278);
    let p = cloud.points[0];
    assert!(
        (p.x - 34.809).abs() < 1e-3 && (p.y - 5.520).abs() < 1e-3,
        "{p:?}"
    );
    assert!((p.z - 1.401).abs() < 1e-3 && p.intensity == 0.0, "{p:?}");
    let from_file = bin_points(&drive.join("velodyne_points/data/0000000000.bin"));
    let bits = |ps: &[PointXyzi]| -> Vec<[u32; 4]> {
        ps.iter()
            .map(|p| {
                [
                    p.x.to_bits(),
                    p.y.to_bits(),
                    p.z.to_bits(),
                    p.intensity.to_bits(),
                ]
            })
            .collect()
    };
    assert!(bits(&cloud.points) == bits(&from_file));
    assert_eq!(cloud.ring_count(), 64);
    assert_eq!(cloud.time_offset_s, None);
}

#[test]
#[allow(clippy::print_stderr)] // the per-ring point counts are part of what this test reports
fn every_real_scan_has_64_rings_with_mean_elevation_rising_with_ring_id() {
    let Some(drive) = common::shared_path(DRIVE) else {
        return;
    };
    for frame in 0..9 {
        let path = drive.join(format!("velodyne_points/data/{frame:010}.bin"));
        let points = bin_points(&path);
        let rings = rings_from_azimuth_wraps(&points).expect("laser-ordered scan");
        let mut count = [0usize; 64];
        let mut elevation_sum = [0.0f64; 64];
        for (p, &r) in points.iter().zip(&rings) {
            let r = usize::from(r);
            assert!(r < 64, "frame {frame}: ring {r}");
            count[r] += 1;
            elevation_sum[r] += f64::from(p.z).atan2(f64::from(p.x).hypot(f64::from(p.y)));
        }
        let mean: Vec<f64> = (0..64)
            .map(|r| (elevation_sum[r] / count[r] as f64).to_degrees())
            .collect();
        assert!(
            mean.windows(2).all(|w| w[0] < w[1]),
            "frame {frame}: {mean:?}"
        );
        // The HDL-64E spans about −24.8° … +2°.
        assert!(mean[0] < -22.0 && mean[63] > 2.0, "frame {frame}: {mean:?}");
        assert!(count.iter().all(|&c| c > 1000), "frame {frame}: {count:?}");
        if frame == 0 {
            eprintln!("frame 0 points per ring (ring 0 = lowest): {count:?}");
            assert_eq!(count[0], 1082);
            assert_eq!(count[63], 1671);
        }
    }
}

#[test]
#[allow(clippy::float_cmp)] // values parsed from the same decimal text must be the same doubles
fn gnss_imu_and_odom_follow_the_bag_convention() {
    let (Some(drive), Some(doc)) = (common::shared_path(DRIVE), expected_json()) else {
        return;
    };
    let (_rec, messages) = read_all(&drive);
    let fixes = on(&messages, "/kitti/oxts/gps/fix");
    let Payload::Gnss(fix) = &fixes[0].payload else {
        panic!("a fix");
    };
    assert_eq!(fix.latitude_deg, 49.014_323_937_889);
    assert_eq!(fix.longitude_deg, 8.352_731_191_547_4);
    assert_eq!(fix.frame_id, "imu_link");
    assert!(fix.status.has_fix());

    for (m, e) in on(&messages, "/kitti/oxts/imu")
        .iter()
        .zip(expected_on(&doc, "/kitti/oxts/imu"))
    {
        let Payload::Imu(imu) = &m.payload else {
            panic!("an imu message");
        };
        let q = imu.orientation.expect("oxts has attitude");
        assert_close(&quat_xyzw(&q), &f64s(&e["orientation_xyzw"]), 1e-9, "imu");
    }

    let odoms = on(&messages, "/odom");
    let pose = |i: usize| {
        let Payload::Odometry(o) = &odoms[i].payload else {
            panic!("odometry");
        };
        o.clone()
    };
    let o0 = pose(0);
    assert_eq!(
        (o0.frame_id.as_str(), o0.child_frame_id.as_str()),
        ("world", "imu_link")
    );
    assert!(o0.pose.translation.vector.norm() < 1e-9);
    assert!(o0.pose.rotation.angle() < 1e-12);
    let p2 = pose(2).pose.translation.vector;
    assert_close(
        p2.as_slice(),
        &[0.489, 0.011, 0.005],
        1e-3,
        "frame 2 position",
    );
    for (i, e) in expected_on(&doc, "/odom").iter().enumerate() {
        let o = pose(i);
        let t = o.pose.translation.vector;
        assert_close(t.as_slice(), &f64s(&e["position"]), 1e-6, "odom position");
        let q = quat_xyzw(&o.pose.rotation);
        assert_close(&q, &f64s(&e["orientation_xyzw"]), 1e-9, "odom rotation");
    }
    // Twist in the child frame: vf of frame 0 is 2.5036 m/s forward.
    assert!((o0.linear_velocity_m_s.x - 2.503_611_593_621_5).abs() < 1e-12);
}

#[test]
fn camera_topics_match_the_mcap_bag() {
    let (Some(drive), Some(doc)) = (common::shared_path(DRIVE), expected_json()) else {
        return;
    };
    let (_rec, messages) = read_all(&drive);
    let expected_infos = expected_on(&doc, "/kitti/camera_color_left/camera_info");
    let infos = on(&messages, "/kitti/camera_color_left/camera_info");
    for (m, e) in infos.iter().zip(&expected_infos) {
        let Payload::CameraInfo(info) = &m.payload else {
            panic!("camera info");
        };
        assert_eq!(info.p.to_vec(), f64s(&e["P"]));
        assert_eq!((info.width, info.height), (1242, 375));
        assert_eq!(info.frame_id, "camera_color_left");
        assert_eq!(info.d.len(), 5);
    }
    let expected_images = expected_on(&doc, "/kitti/camera_color_left/image_raw/compressed");
    let images = on(&messages, "/kitti/camera_color_left/image_raw/compressed");
    for (m, e) in images.iter().zip(&expected_images) {
        let Payload::CompressedImage(img) = &m.payload else {
            panic!("compressed image");
        };
        assert_eq!(hex(&Sha256::digest(&img.data)), e["sha256_png"]);
    }
    assert_eq!(expected_images.len(), 3);
}

fn assert_tf_matches(transforms: &[StampedTransform], doc: &serde_json::Value) {
    let expected = &expected_on(doc, "/tf_static")[0]["transforms"];
    let expected = expected.as_array().expect("transforms");
    assert_eq!(transforms.len(), expected.len());
    for (t, e) in transforms.iter().zip(expected) {
        assert_eq!(t.parent_frame, e["parent"].as_str().expect("parent"));
        assert_eq!(t.child_frame, e["child"].as_str().expect("child"));
        assert!(t.is_static);
        let what = format!("{} → {}", t.parent_frame, t.child_frame);
        let translation = t.parent_from_child.translation.vector;
        assert_close(
            translation.as_slice(),
            &f64s(&e["translation"]),
            1e-6,
            &what,
        );
        let q = f64s(&e["rotation_xyzw"]);
        let expected_q = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        assert!(
            t.parent_from_child.rotation.angle_to(&expected_q) < 1e-6,
            "{what}"
        );
        assert_close(&quat_xyzw(&t.parent_from_child.rotation), &q, 1e-6, &what);
    }
}

#[test]
fn tf_static_matches_the_mcap_bag() {
    let (Some(drive), Some(doc)) = (common::shared_path(DRIVE), expected_json()) else {
        return;
    };
    let (_rec, messages) = read_all(&drive);
    let Payload::Transforms(tf) = &messages[0].payload else {
        panic!("/tf_static comes first");
    };
    assert_eq!(messages[0].log_time, Stamp(OXTS_STAMPS_NS[0]));
    assert!(tf.iter().all(|t| t.stamp == Stamp(OXTS_STAMPS_NS[0])));
    assert_tf_matches(tf, &doc);
}

/// Copies frames `0..frames` of the real drive (all three sensors and the oxts timestamps) into
/// `dest`, without the calibration files.
fn copy_drive(drive: &Path, dest: &Path, frames: usize) {
    for (sensor, ext) in [
        ("velodyne_points", "bin"),
        ("image_02", "png"),
        ("oxts", "txt"),
    ] {
        let data = dest.join(sensor).join("data");
        std::fs::create_dir_all(&data).expect("mkdir");
        for i in 0..frames {
            let name = format!("{i:010}.{ext}");
            std::fs::copy(
                drive.join(sensor).join("data").join(&name),
                data.join(&name),
            )
            .expect("copy frame");
        }
    }
    std::fs::copy(
        drive.join("oxts/timestamps.txt"),
        dest.join("oxts/timestamps.txt"),
    )
    .expect("copy timestamps");
}

const CALIB_FILES: [&str; 3] = [
    "calib_cam_to_cam.txt",
    "calib_velo_to_cam.txt",
    "calib_imu_to_velo.txt",
];

#[test]
fn calibration_one_level_up_is_found_as_kitti_ships_it() {
    let (Some(drive), Some(doc)) = (common::shared_path(DRIVE), expected_json()) else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let date = tmp.path().join("2011_09_26");
    let copy = date.join("2011_09_26_drive_0052_sync");
    copy_drive(&drive, &copy, 2);
    for name in CALIB_FILES {
        std::fs::copy(drive.join(name), date.join(name)).expect("copy calib");
    }
    let (rec, messages) = read_all(&copy);
    assert_eq!(
        on(&messages, "/kitti/camera_color_left/camera_info").len(),
        2
    );
    let Payload::Transforms(tf) = &messages[0].payload else {
        panic!("/tf_static comes first");
    };
    assert_tf_matches(tf, &doc);
    assert!(
        !rec.warnings()
            .iter()
            .any(|w| w.code == "kitti_calibration_missing")
    );
}

#[test]
fn a_drive_without_calibration_has_no_camera_info_or_tf_and_says_so() {
    let Some(drive) = common::shared_path(DRIVE) else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let copy = tmp.path().join("drive");
    copy_drive(&drive, &copy, 1);
    let (rec, messages) = read_all(&copy);
    let topics: Vec<&str> = rec.channels().iter().map(|c| c.topic.as_str()).collect();
    assert!(
        !topics.contains(&"/tf_static")
            && !topics.contains(&"/kitti/camera_color_left/camera_info")
    );
    assert_eq!(messages.len(), 5);
    assert!(
        rec.warnings()
            .iter()
            .any(|w| w.code == "kitti_calibration_missing")
    );
}

// ---------------------------------------------------------------- generated fixtures

/// A laser-ordered synthetic scan: `lasers` sweeps of `per_ring` points, top laser first.
fn synthetic_scan(lasers: usize, per_ring: usize, shift_m: f32) -> Vec<u8> {
    let mut out = Vec::new();
    for k in 0..lasers {
        let elevation = (2.0 - 2.0 * k as f64).to_radians();
        for i in 0..per_ring {
            let azimuth = std::f64::consts::TAU * (i as f64 + 0.5) / per_ring as f64;
            let r = 10.0;
            let p = [
                (r * elevation.cos() * azimuth.cos()) as f32 + shift_m,
                (r * elevation.cos() * azimuth.sin()) as f32,
                (r * elevation.sin()) as f32,
                0.25,
            ];
            for v in p {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    out
}

/// KITTI odometry sequence 00's calib.txt (P0..P3) with a simple axis-permutation `Tr`
/// (cam x = −velo y, cam y = −velo z, cam z = velo x; lidar 0.27 m behind, 0.08 m above).
const ODOMETRY_CALIB: &str = "\
P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P2: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03
P3: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03
Tr: 0 -1 0 0 0 0 -1 -0.08 1 0 0 -0.27
";

/// Camera 0 moves 0.8 m forward (+z) a frame and, at frame 2, has turned 0.1 rad about its
/// y axis (which points down).
const ODOMETRY_POSES: &str = "\
1 0 0 0 0 1 0 0 0 0 1 0
1 0 0 0 0 1 0 0 0 0 1 0.8
0.995004165278 0 0.099833416647 0 0 1 0 0 -0.099833416647 0 0.995004165278 1.6
";

fn odometry_fixture(with_images: bool) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().expect("tempdir");
    let seq = tmp.path();
    std::fs::create_dir(seq.join("velodyne")).expect("mkdir");
    for i in 0..3 {
        std::fs::write(
            seq.join(format!("velodyne/{i:06}.bin")),
            synthetic_scan(4, 200, i as f32),
        )
        .expect("write scan");
    }
    if with_images {
        std::fs::create_dir(seq.join("image_2")).expect("mkdir");
        for i in 0..2 {
            image::RgbImage::from_pixel(64, 48, image::Rgb([i * 100, 50, 200]))
                .save(seq.join(format!("image_2/{i:06}.png")))
                .expect("write png");
        }
    }
    std::fs::write(seq.join("calib.txt"), ODOMETRY_CALIB).expect("calib");
    std::fs::write(seq.join("poses.txt"), ODOMETRY_POSES).expect("poses");
    std::fs::write(
        seq.join("times.txt"),
        "0.000000e+00\n1.036896e-01\n2.073793e-01\n",
    )
    .expect("times");
    tmp
}

#[test]
#[allow(clippy::float_cmp)] // values parsed from the same decimal text must be the same doubles
fn a_generated_odometry_sequence_reads_with_its_counts_stamps_and_lidar_poses() {
    let tmp = odometry_fixture(true);
    let (rec, messages) = read_all(tmp.path());
    assert_eq!(rec.format(), &Format::KittiOdometry);
    let mut counts = BTreeMap::new();
    for m in &messages {
        *counts.entry(&*m.topic).or_insert(0) += 1;
    }
    assert_eq!(
        counts,
        BTreeMap::from([
            ("/kitti/camera_color_left/camera_info", 2),
            ("/kitti/camera_color_left/image_raw/compressed", 2),
            ("/kitti/velo/pointcloud", 3),
            ("/odom", 3),
            ("/tf_static", 1),
        ])
    );
    let cloud_stamps: Vec<i64> = on(&messages, "/kitti/velo/pointcloud")
        .iter()
        .map(|m| m.log_time.ns())
        .collect();
    assert_eq!(cloud_stamps, [0, 103_689_600, 207_379_300]);
    assert!(
        rec.warnings()
            .iter()
            .any(|w| w.code == "kitti_relative_time")
    );

    let Payload::PointCloud(cloud) = &on(&messages, "/kitti/velo/pointcloud")[2].payload else {
        panic!("cloud");
    };
    assert_eq!(cloud.len(), 800);
    assert_eq!(cloud.ring_count(), 4);
    assert_eq!(cloud.ring.as_ref().map(|r| (r[0], r[799])), Some((3, 0)));

    let Payload::CameraInfo(info) =
        &on(&messages, "/kitti/camera_color_left/camera_info")[1].payload
    else {
        panic!("camera info");
    };
    assert_eq!((info.width, info.height), (64, 48));
    assert_eq!(info.p[3], 45.382_25);
    assert_eq!(
        info.k,
        [
            718.856, 0.0, 607.1928, 0.0, 718.856, 185.2157, 0.0, 0.0, 1.0
        ]
    );

    let odoms = on(&messages, "/odom");
    let pose = |i: usize| {
        let Payload::Odometry(o) = &odoms[i].payload else {
            panic!("odometry");
        };
        o.clone()
    };
    assert_eq!(pose(0).child_frame_id, "velo_link");
    assert!(pose(0).pose.translation.vector.norm() < 1e-12);
    // Forward for camera 0 (+z) is forward for the lidar (+x); the lever arm cancels while the
    // rotation is zero.
    let t1 = pose(1).pose.translation.vector;
    assert_close(t1.as_slice(), &[0.8, 0.0, 0.0], 1e-12, "frame 1");
    // A turn about camera y (down) is a turn about lidar −z; the 0.27 m lever arm moves it.
    let p2 = pose(2).pose;
    let (axis, angle) = p2.rotation.axis_angle().expect("turned");
    assert!((angle - 0.1).abs() < 1e-9 && (axis.into_inner() + Vector3::z()).norm() < 1e-9);
    let lever = nalgebra::Vector3::new(-0.27, 0.0, 0.08);
    let expected = Vector3::new(1.6, 0.0, 0.0) + p2.rotation * lever - lever;
    assert_close(
        p2.translation.vector.as_slice(),
        expected.as_slice(),
        1e-9,
        "frame 2",
    );

    let Payload::Transforms(tf) = &messages[0].payload else {
        panic!("/tf_static first");
    };
    assert_eq!(
        (tf[0].parent_frame.as_str(), tf[0].child_frame.as_str()),
        ("velo_link", "camera_color_left")
    );
    let baseline = 45.382_25 / 718.856;
    assert_close(
        tf[0].parent_from_child.translation.vector.as_slice(),
        &[0.27, baseline, -0.08],
        1e-12,
        "camera in lidar",
    );
}

#[test]
fn an_odometry_sequence_without_times_is_10_hz_and_says_so() {
    let tmp = odometry_fixture(false);
    std::fs::remove_file(tmp.path().join("times.txt")).expect("rm");
    let (rec, messages) = read_all(tmp.path());
    let stamps: Vec<i64> = on(&messages, "/odom")
        .iter()
        .map(|m| m.log_time.ns())
        .collect();
    assert_eq!(stamps, [0, 100_000_000, 200_000_000]);
    assert!(
        rec.warnings()
            .iter()
            .any(|w| w.code == "kitti_no_timestamps")
    );
    assert!(on(&messages, "/kitti/camera_color_left/camera_info").is_empty());
}

/// A minimal raw drive: `frames` synthetic scans, oxts packets and oxts timestamps.
fn raw_fixture(frames: usize) -> tempfile::TempDir {
    use std::fmt::Write;
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    std::fs::create_dir_all(d.join("velodyne_points/data")).expect("mkdir");
    std::fs::create_dir_all(d.join("oxts/data")).expect("mkdir");
    let mut stamps = String::new();
    for i in 0..frames {
        std::fs::write(
            d.join(format!("velodyne_points/data/{i:010}.bin")),
            synthetic_scan(2, 50, 0.0),
        )
        .expect("scan");
        let mut packet = vec![0.0f64; 30];
        packet[0] = 49.0;
        packet[1] = 8.0 + 1e-6 * i as f64;
        let line: Vec<String> = packet.iter().map(f64::to_string).collect();
        std::fs::write(d.join(format!("oxts/data/{i:010}.txt")), line.join(" ")).expect("oxts");
        let _ = writeln!(stamps, "2011-09-26 14:19:35.{:09}", 100_000_000 * i);
    }
    std::fs::write(d.join("oxts/timestamps.txt"), stamps).expect("timestamps");
    tmp
}

fn error_of(path: &Path) -> RecordingError {
    let rec = match Recording::open(path) {
        Ok(rec) => rec,
        Err(e) => return e,
    };
    let all = rec.select(&[]);
    rec.messages(&all)
        .find_map(Result::err)
        .expect("some message fails")
}

fn file(path: &Path, name: &str) -> PathBuf {
    path.join(name)
}

#[test]
fn a_generated_raw_drive_reads_on_its_oxts_clock() {
    let tmp = raw_fixture(3);
    let (rec, messages) = read_all(tmp.path());
    assert_eq!(rec.format(), &Format::KittiRaw);
    assert_eq!(messages.len(), 3 * 4);
    let stamps: Vec<i64> = on(&messages, "/kitti/velo/pointcloud")
        .iter()
        .map(|m| m.log_time.ns())
        .collect();
    let base = 1_317_046_775_000_000_000;
    assert_eq!(stamps, [base, base + 100_000_000, base + 200_000_000]);
}

#[test]
fn a_17_byte_scan_is_an_error_naming_the_file() {
    let tmp = raw_fixture(2);
    let bad = file(tmp.path(), "velodyne_points/data/0000000001.bin");
    std::fs::write(&bad, [0u8; 17]).expect("write");
    let err = error_of(tmp.path());
    let msg = err.to_string();
    assert!(
        matches!(&err, RecordingError::Malformed { path, offset: 16, .. } if *path == bad),
        "{msg}"
    );
    assert!(
        msg.contains("0000000001.bin") && msg.contains("17 bytes"),
        "{msg}"
    );
}

#[test]
fn an_oxts_packet_with_29_values_is_an_error_naming_file_and_line() {
    let tmp = raw_fixture(2);
    let bad = file(tmp.path(), "oxts/data/0000000001.txt");
    std::fs::write(&bad, vec!["1.5"; 29].join(" ")).expect("write");
    let err = error_of(tmp.path());
    assert!(
        matches!(&err, RecordingError::BadTextFile { path, line: 1, what } if *path == bad && what.contains("found 29")),
        "{err}"
    );
}

#[test]
fn a_garbage_timestamp_line_is_an_error_naming_file_and_line() {
    let tmp = raw_fixture(3);
    let ts = file(tmp.path(), "oxts/timestamps.txt");
    std::fs::write(
        &ts,
        "2011-09-26 14:19:35.668269525\n2011-09-26 14:19:3x.768277195\n2011-09-26 14:19:35.868353650\n",
    )
    .expect("write");
    let err = error_of(tmp.path());
    assert!(
        matches!(&err, RecordingError::BadTextFile { path, line: 2, .. } if *path == ts),
        "{err}"
    );
}

#[test]
fn calibration_without_p_rect_02_is_an_error_naming_the_file() {
    let Some(drive) = common::shared_path(DRIVE) else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let copy = tmp.path().join("drive");
    copy_drive(&drive, &copy, 1);
    let text = std::fs::read_to_string(drive.join("calib_cam_to_cam.txt")).expect("calib");
    let without: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with("P_rect_02"))
        .collect();
    let calib = copy.join("calib_cam_to_cam.txt");
    std::fs::write(&calib, without.join("\n")).expect("write");
    let err = Recording::open(&copy).expect_err("P_rect_02 is required");
    let msg = err.to_string();
    assert!(
        matches!(&err, RecordingError::BadTextFile { path, line: 33, what } if *path == calib && what.contains("P_rect_02")),
        "{msg}"
    );
}

#[test]
fn a_folder_without_kitti_layout_is_not_kitti() {
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir(tmp.path().join("images")).expect("mkdir");
    let sink = roadtruth_recording::WarningSink::default();
    assert!(
        roadtruth_recording::kitti::open_folder(tmp.path(), &sink)
            .expect("no error")
            .is_none()
    );
}
