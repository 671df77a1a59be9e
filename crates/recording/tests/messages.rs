//! Typed message decoding in both wire formats: hand-built payloads, hostile payloads, and the
//! real messages of the rosbag2 sqlite3 recording compared with its expected.json.
#![allow(clippy::float_cmp)] // decoded floats must be bit-exact copies of what was encoded

mod common;

use std::sync::Arc;

use roadtruth_recording::Encoding;
use roadtruth_recording::image_decode;
use roadtruth_recording::msg::{self, DecodeError, DecodeOptions, definition};
use roadtruth_recording::stream::Payload;
use roadtruth_recording::velodyne::Calibration;
use roadtruth_types::{CompressedFormat, DistortionModel, FixStatus, PixelEncoding, Stamp};
use sha2::{Digest, Sha256};

// ---------------------------------------------------------------------------------------------
// A tiny encoder of both wire formats.

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Ros1,
    CdrLe,
    CdrBe,
}

const MODES: [Mode; 3] = [Mode::Ros1, Mode::CdrLe, Mode::CdrBe];

impl Mode {
    fn encoding(self) -> Encoding {
        if self == Self::Ros1 {
            Encoding::Ros1
        } else {
            Encoding::Cdr
        }
    }
}

struct Enc {
    mode: Mode,
    buf: Vec<u8>,
}

impl Enc {
    fn new(mode: Mode) -> Self {
        let buf = match mode {
            Mode::Ros1 => Vec::new(),
            Mode::CdrLe => vec![0, 1, 0, 0],
            Mode::CdrBe => vec![0, 0, 0, 0],
        };
        Self { mode, buf }
    }
    fn align(&mut self, n: usize) {
        if self.mode != Mode::Ros1 {
            while !(self.buf.len() - 4).is_multiple_of(n) {
                self.buf.push(0);
            }
        }
    }
    fn prim<const N: usize>(&mut self, le: [u8; N]) -> &mut Self {
        self.align(N);
        let mut b = le;
        if self.mode == Mode::CdrBe {
            b.reverse();
        }
        self.buf.extend_from_slice(&b);
        self
    }
    fn u8(&mut self, v: u8) -> &mut Self {
        self.prim(v.to_le_bytes())
    }
    fn i8(&mut self, v: i8) -> &mut Self {
        self.prim(v.to_le_bytes())
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.prim(v.to_le_bytes())
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.prim(v.to_le_bytes())
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.prim(v.to_le_bytes())
    }
    fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }
    fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.buf.extend_from_slice(b);
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        if self.mode == Mode::Ros1 {
            self.u32(s.len() as u32).raw(s.as_bytes())
        } else {
            self.u32(s.len() as u32 + 1).raw(s.as_bytes()).raw(&[0])
        }
    }
    fn time(&mut self, stamp: Stamp) -> &mut Self {
        let sec = stamp.ns().div_euclid(1_000_000_000) as u32;
        let nsec = stamp.ns().rem_euclid(1_000_000_000) as u32;
        self.u32(sec).u32(nsec)
    }
    fn header(&mut self, stamp: Stamp, frame: &str) -> &mut Self {
        if self.mode == Mode::Ros1 {
            self.u32(42);
        }
        self.time(stamp).string(frame)
    }
}

const STAMP: Stamp = Stamp::from_ns(1_317_046_775_668_269_525);

fn options() -> DecodeOptions {
    DecodeOptions {
        velodyne: Arc::new(Calibration::vlp16()),
    }
}

fn decode(mode: Mode, message_type: &str, bytes: &[u8]) -> Result<Payload, DecodeError> {
    msg::decode(message_type, mode.encoding(), "/topic", bytes, &options())
}

// ---------------------------------------------------------------------------------------------
// Builders of one message of every type.

fn cloud_xyzi(e: &mut Enc, points: &[[f32; 4]]) {
    e.header(STAMP, "velo_link").u32(1).u32(points.len() as u32);
    e.u32(4);
    for (i, name) in ["x", "y", "z", "intensity"].iter().enumerate() {
        e.string(name).u32(4 * i as u32).u8(7).u32(1);
    }
    e.u8(0).u32(16).u32(16 * points.len() as u32);
    let data: Vec<u8> = points
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    e.u32(data.len() as u32).raw(&data).u8(1);
}

fn image(e: &mut Enc, height: u32, step: u32, data: &[u8]) {
    e.header(STAMP, "cam").u32(height).u32(2).string("bgr8");
    e.u8(0).u32(step).u32(data.len() as u32).raw(data);
}

fn compressed(e: &mut Enc) {
    e.header(STAMP, "cam")
        .string("rgb8; jpeg compressed bgr8")
        .u32(3)
        .raw(&[1, 2, 3]);
}

const K: [f64; 9] = [721.5, 0.0, 609.5, 0.0, 721.5, 172.8, 0.0, 0.0, 1.0];
const P: [f64; 12] = [
    721.5, 0.0, 609.5, 44.8, 0.0, 721.5, 172.8, 0.2, 0.0, 0.0, 1.0, 0.003,
];

fn camera_info(e: &mut Enc) {
    e.header(STAMP, "cam")
        .u32(375)
        .u32(1242)
        .string("plumb_bob");
    e.u32(5).f64s(&[-0.36, 0.16, 0.001, -0.0005, -0.03]);
    e.f64s(&K)
        .f64s(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
        .f64s(&P);
    e.u32(0).u32(0).u32(0).u32(0).u32(0).u32(0).u8(0);
}

fn nav_sat_fix(e: &mut Enc) {
    e.header(STAMP, "imu_link").i8(0).u16(1);
    e.f64(49.014_323_937_889)
        .f64(8.352_731_191_547_4)
        .f64(110.237_701_416_02);
    e.f64s(&[0.0; 9]).u8(0);
}

fn odometry(e: &mut Enc) {
    e.header(STAMP, "world").string("imu_link");
    e.f64s(&[0.489, 0.011, 0.005])
        .f64s(&[0.0, 0.0, 0.0, 1.0])
        .f64s(&[0.0; 36]);
    e.f64s(&[2.5, 0.1, 0.0])
        .f64s(&[0.0, 0.0, 0.02])
        .f64s(&[0.0; 36]);
}

fn tf(e: &mut Enc, rotation: [f64; 4]) {
    e.u32(2);
    e.header(STAMP, "base_link").string("imu_link");
    e.f64s(&[0.0; 3]).f64s(&[0.0, 0.0, 0.0, 1.0]);
    e.header(STAMP, "imu_link").string("velo_link");
    e.f64s(&[0.81, -0.31, 0.80]).f64s(&rotation);
}

fn imu(e: &mut Enc, orientation_cov0: f64) {
    e.header(STAMP, "imu_link").f64s(&[0.0, 0.0, 0.6, 0.8]);
    e.f64(orientation_cov0).f64s(&[0.0; 8]);
    e.f64s(&[0.01, 0.02, 0.03]).f64s(&[0.0; 9]);
    e.f64s(&[0.1, 0.2, 9.8]).f64s(&[0.0; 9]);
}

/// A VLP-16 packet in strongest-return mode: every block at `az0 + 40·b` (0.01°), every
/// channel 5 m (2500 counts) and reflectivity = channel.
fn vlp16_packet(az0: u16) -> Vec<u8> {
    let mut p = Vec::with_capacity(1206);
    for b in 0..12u16 {
        p.extend_from_slice(&[0xFF, 0xEE]);
        p.extend_from_slice(&((az0 + 40 * b) % 36000).to_le_bytes());
        for c in 0..32u8 {
            p.extend_from_slice(&2500u16.to_le_bytes());
            p.push(c);
        }
    }
    p.extend_from_slice(&123_456u32.to_le_bytes());
    p.extend_from_slice(&[0x37, 0x22]);
    p
}

fn velodyne_scan(e: &mut Enc, packet_len: usize) {
    e.header(STAMP, "velodyne").u32(2);
    for k in 0..2u16 {
        e.time(Stamp::from_ns(STAMP.ns() + i64::from(k) * 1_327_104));
        e.raw(&vlp16_packet(k * 480)[..packet_len]);
    }
}

/// Every type, as (type name, builder) in one encoding.
fn all_messages(mode: Mode) -> Vec<(&'static str, Vec<u8>)> {
    let build = |f: &dyn Fn(&mut Enc)| {
        let mut e = Enc::new(mode);
        f(&mut e);
        e.buf
    };
    vec![
        (
            "sensor_msgs/PointCloud2",
            build(&|e| cloud_xyzi(e, &[[1.0, 2.0, 3.0, 4.0], [f32::NAN, -0.5, 1e-40, 7.0]])),
        ),
        (
            "sensor_msgs/msg/Image",
            build(&|e| image(e, 2, 6, &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12])),
        ),
        ("sensor_msgs/msg/CompressedImage", build(&compressed)),
        ("sensor_msgs/CameraInfo", build(&camera_info)),
        ("sensor_msgs/msg/NavSatFix", build(&nav_sat_fix)),
        ("nav_msgs/Odometry", build(&odometry)),
        (
            "tf2_msgs/msg/TFMessage",
            build(&|e| tf(e, [-0.0074, 0.001, 0.0004, 0.99997])),
        ),
        ("sensor_msgs/Imu", build(&|e| imu(e, 0.0))),
        (
            "velodyne_msgs/msg/VelodyneScan",
            build(&|e| velodyne_scan(e, 1206)),
        ),
    ]
}

// ---------------------------------------------------------------------------------------------
// Round trips.

#[test]
fn every_type_round_trips_in_ros1_and_both_cdr_byte_orders() {
    for mode in MODES {
        for (ty, bytes) in all_messages(mode) {
            let payload = decode(mode, ty, &bytes).unwrap_or_else(|e| panic!("{mode:?} {ty}: {e}"));
            assert_eq!(payload.header_stamp(), Some(STAMP), "{mode:?} {ty}");
            let header = msg::header(ty, mode.encoding(), &bytes).expect("header");
            assert_eq!(header.stamp, STAMP, "{mode:?} {ty}");
            check_payload(mode, &payload);
        }
    }
}

fn check_payload(mode: Mode, payload: &Payload) {
    match payload {
        Payload::PointCloud(c) if c.frame_id == "velo_link" => {
            assert_eq!(c.len(), 2);
            assert_eq!(c.points[0].x.to_bits(), 1.0f32.to_bits());
            assert!(c.points[1].x.is_nan(), "NaNs are kept");
            assert_eq!(
                c.points[1].z.to_bits(),
                1e-40f32.to_bits(),
                "subnormals bit-exact"
            );
            assert_eq!(c.points[1].intensity, 7.0);
        }
        Payload::PointCloud(c) => {
            // VelodyneScan: 2 packets × 12 blocks × 32 channels, all 5 m away.
            assert_eq!(c.frame_id, "velodyne");
            assert_eq!(c.len(), 2 * 12 * 32);
            assert_eq!(c.ring_count(), 16);
            let p = c.points[0]; // laser 0 (−15°) at azimuth 0
            assert!((p.x - 5.0 * 15f32.to_radians().cos()).abs() < 1e-5, "{p:?}");
            assert!(p.y.abs() < 1e-6 && (p.z + 5.0 * 15f32.to_radians().sin()).abs() < 1e-5);
            let t = c.time_offset_s.as_ref().expect("times");
            // Second packet, last block, second sequence, last laser.
            let last = 1.327_104e-3 + 11.0 * 110.592e-6 + 55.296e-6 + 15.0 * 2.304e-6;
            assert!(
                (f64::from(t[t.len() - 1]) - last).abs() < 1e-7,
                "{}",
                t[t.len() - 1]
            );
        }
        Payload::Image(i) => {
            assert_eq!((i.width, i.height, i.step), (2, 2, 6));
            assert_eq!(i.encoding, PixelEncoding::Bgr8);
            let rgb = image_decode::to_rgb8(i).expect("rgb");
            assert_eq!(&rgb.into_raw()[..3], &[3, 2, 1]);
        }
        Payload::CompressedImage(i) => {
            assert_eq!(i.format, CompressedFormat::Jpeg);
            assert_eq!(i.data, [1, 2, 3]);
        }
        Payload::CameraInfo(c) => {
            assert_eq!((c.width, c.height), (1242, 375));
            assert_eq!(c.distortion_model, DistortionModel::PlumbBob);
            assert_eq!(c.d.len(), 5);
            assert_eq!(c.k, K);
            assert_eq!(c.p, P);
        }
        Payload::Gnss(g) => {
            assert_eq!(g.status, FixStatus::Fix);
            assert_eq!(g.latitude_deg, 49.014_323_937_889);
            assert_eq!(g.altitude_m, 110.237_701_416_02);
        }
        Payload::Odometry(o) => {
            assert_eq!(o.child_frame_id, "imu_link");
            assert_eq!(o.pose.translation.vector.x, 0.489);
            assert_eq!(o.linear_velocity_m_s.x, 2.5);
            assert_eq!(o.angular_velocity_rad_s.z, 0.02);
        }
        Payload::Transforms(t) => {
            assert_eq!(t.len(), 2);
            assert_eq!(
                (t[1].parent_frame.as_str(), t[1].child_frame.as_str()),
                ("imu_link", "velo_link")
            );
            assert_eq!(t[1].parent_from_child.translation.vector.y, -0.31);
            assert!(!t[0].is_static, "only /tf_static is static ({mode:?})");
        }
        Payload::Imu(i) => {
            let q = i.orientation.expect("orientation");
            assert!((q.k - 0.6).abs() < 1e-12);
            assert_eq!(i.linear_acceleration_m_s2.z, 9.8);
        }
    }
}

#[test]
fn cdr_big_endian_reads_the_same_numbers_as_little_endian() {
    let le = all_messages(Mode::CdrLe);
    let be = all_messages(Mode::CdrBe);
    for ((ty, a), (_, b)) in le.iter().zip(&be) {
        assert_ne!(a, b, "{ty}: the byte orders differ on the wire");
        // Debug text, because the clouds hold a NaN (never equal to itself).
        assert_eq!(
            format!("{:?}", decode(Mode::CdrLe, ty, a)),
            format!("{:?}", decode(Mode::CdrBe, ty, b)),
            "{ty}"
        );
    }
}

#[test]
fn tf_static_marks_transforms_static_and_a_zero_quaternion_is_invalid() {
    let mut e = Enc::new(Mode::CdrLe);
    tf(&mut e, [0.0, 0.0, 0.0, 1.0]);
    let p = msg::decode(
        "tf2_msgs/TFMessage",
        Encoding::Cdr,
        "/tf_static",
        &e.buf,
        &options(),
    )
    .expect("decodes");
    let Payload::Transforms(t) = p else {
        panic!("{p:?}")
    };
    assert!(t.iter().all(|t| t.is_static));

    let mut e = Enc::new(Mode::Ros1);
    tf(&mut e, [0.0; 4]);
    let err = decode(Mode::Ros1, "tf2_msgs/TFMessage", &e.buf).expect_err("zero quaternion");
    assert!(
        matches!(
            err,
            DecodeError::Invalid {
                field: "transforms.transform",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn imu_orientation_is_none_when_its_covariance_says_unknown() {
    let mut e = Enc::new(Mode::Ros1);
    imu(&mut e, -1.0);
    let Ok(Payload::Imu(i)) = decode(Mode::Ros1, "sensor_msgs/Imu", &e.buf) else {
        panic!("decodes");
    };
    assert_eq!(i.orientation, None);
}

#[test]
fn a_general_point_layout_decodes_ring_time_and_f64_coordinates() {
    // x y z float64, intensity uint16, ring uint16, t uint32 (Ouster), 4 bytes padding.
    for mode in MODES {
        let mut e = Enc::new(mode);
        e.header(STAMP, "os").u32(1).u32(2).u32(6);
        for (name, off, ty) in [
            ("x", 0, 8),
            ("y", 8, 8),
            ("z", 16, 8),
            ("intensity", 24, 4),
            ("ring", 26, 4),
            ("t", 28, 6),
        ] {
            e.string(name).u32(off).u8(ty).u32(1);
        }
        let big = mode == Mode::CdrBe;
        e.u8(u8::from(big)).u32(36).u32(72);
        let mut data = Vec::new();
        for k in 0..2u32 {
            let push = |d: &mut Vec<u8>, le: &[u8]| {
                let mut b = le.to_vec();
                if big {
                    b.reverse();
                }
                d.extend_from_slice(&b);
            };
            for v in [1.5f64 + f64::from(k), -2.25, 0.125] {
                push(&mut data, &v.to_le_bytes());
            }
            push(&mut data, &(300u16 + k as u16).to_le_bytes());
            push(&mut data, &(7u16 + k as u16).to_le_bytes());
            push(&mut data, &(50_000u32 * k).to_le_bytes());
            data.extend_from_slice(&[0; 4]);
        }
        e.u32(72).raw(&data).u8(1);
        let Ok(Payload::PointCloud(c)) = decode(mode, "sensor_msgs/PointCloud2", &e.buf) else {
            panic!("{mode:?} decodes");
        };
        assert_eq!(c.points[1].x, 2.5);
        assert_eq!(c.points[1].intensity, 301.0);
        assert_eq!(c.ring, Some(vec![7, 8]));
        assert_eq!(c.time_offset_s, Some(vec![0.0, 50e-6]));
    }
}

#[test]
fn absolute_float_point_times_become_relative_to_the_header_stamp() {
    let mut e = Enc::new(Mode::CdrLe);
    e.header(STAMP, "hesai").u32(1).u32(1).u32(4);
    for (name, off, ty) in [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("timestamp", 16, 8)] {
        e.string(name).u32(off).u8(ty).u32(1);
    }
    e.u8(0).u32(24).u32(24).u32(24);
    e.raw(&[0; 16])
        .raw(&(STAMP.seconds_f64() + 0.05).to_le_bytes())
        .u8(1);
    let Ok(Payload::PointCloud(c)) = decode(Mode::CdrLe, "sensor_msgs/PointCloud2", &e.buf) else {
        panic!("decodes");
    };
    let t = c.time_offset_s.expect("times")[0];
    assert!((t - 0.05).abs() < 1e-6, "{t}");
    assert_eq!(c.points[0].intensity, 0.0, "no intensity field: 0");
}

// ---------------------------------------------------------------------------------------------
// Hostile payloads.

#[test]
fn payloads_truncated_at_every_offset_return_truncated() {
    for mode in MODES {
        for (ty, bytes) in all_messages(mode) {
            for len in 0..bytes.len() {
                match decode(mode, ty, &bytes[..len]) {
                    Err(DecodeError::Truncated { offset, .. }) => {
                        assert!(offset <= len, "{mode:?} {ty} cut at {len}: offset {offset}");
                    }
                    other => panic!("{mode:?} {ty} cut at {len}: {other:?}"),
                }
            }
        }
    }
}

fn invalid_message(result: Result<Payload, DecodeError>) -> String {
    match result {
        Err(DecodeError::Invalid { field, what }) => format!("{field}: {what}"),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

/// A 3-point xyzi cloud with its step fields and data length overridden.
fn cloud_with(point_step: u32, row_step: u32, data_len: usize) -> Vec<u8> {
    let mut e = Enc::new(Mode::Ros1);
    e.header(STAMP, "velo").u32(1).u32(3).u32(4);
    for (i, name) in ["x", "y", "z", "intensity"].iter().enumerate() {
        e.string(name).u32(4 * i as u32).u8(7).u32(1);
    }
    e.u8(0).u32(point_step).u32(row_step);
    e.u32(data_len as u32).raw(&vec![0; data_len]).u8(1);
    e.buf
}

#[test]
fn inconsistent_point_cloud_geometry_is_invalid_naming_the_numbers() {
    let ty = "sensor_msgs/PointCloud2";
    let msg = invalid_message(decode(Mode::Ros1, ty, &cloud_with(12, 48, 48)));
    assert!(
        msg.contains("point_step 12") && msg.contains("extent 16"),
        "{msg}"
    );
    let msg = invalid_message(decode(Mode::Ros1, ty, &cloud_with(16, 40, 48)));
    assert!(msg.contains("row_step 40") && msg.contains("= 48"), "{msg}");
    let msg = invalid_message(decode(Mode::Ros1, ty, &cloud_with(16, 48, 47)));
    assert!(msg.contains("47 bytes") && msg.contains("= 48"), "{msg}");
    // Padding after the rows is tolerated.
    assert!(decode(Mode::Ros1, ty, &cloud_with(16, 48, 52)).is_ok());
}

#[test]
fn image_data_shorter_than_height_times_step_is_invalid() {
    let mut e = Enc::new(Mode::CdrLe);
    image(&mut e, 2, 6, &[0; 11]);
    let msg = invalid_message(decode(Mode::CdrLe, "sensor_msgs/Image", &e.buf));
    assert!(msg.contains("11 bytes") && msg.contains("= 12"), "{msg}");
    let mut e = Enc::new(Mode::CdrLe);
    image(&mut e, 2, 5, &[0; 12]);
    let msg = invalid_message(decode(Mode::CdrLe, "sensor_msgs/Image", &e.buf));
    assert!(msg.contains("step 5") && msg.contains("= 6"), "{msg}");
}

#[test]
fn counts_of_0xffffffff_are_refused_before_allocating() {
    let huge = |f: &dyn Fn(&mut Enc)| {
        let mut e = Enc::new(Mode::CdrLe);
        f(&mut e);
        e.u32(u32::MAX).raw(&[0; 64]);
        e.buf
    };
    let cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "sensor_msgs/PointCloud2",
            huge(&|e| {
                e.header(STAMP, "v").u32(1).u32(1);
            }),
        ),
        (
            "sensor_msgs/CompressedImage",
            huge(&|e| {
                e.header(STAMP, "c").string("png");
            }),
        ),
        ("tf2_msgs/TFMessage", huge(&|_| {})),
        (
            "velodyne_msgs/VelodyneScan",
            huge(&|e| {
                e.header(STAMP, "v");
            }),
        ),
        (
            "sensor_msgs/Imu",
            huge(&|e| {
                e.time(STAMP);
            }),
        ), // a frame_id length of 0xFFFFFFFF
    ];
    for (ty, bytes) in cases {
        match decode(Mode::CdrLe, ty, &bytes) {
            Err(DecodeError::TooLarge { declared, .. }) => {
                assert_eq!(declared, u64::from(u32::MAX));
            }
            Err(DecodeError::Truncated { .. }) => {}
            other => panic!("{ty}: {other:?}"),
        }
    }
}

#[test]
fn a_velodyne_packet_cut_to_1205_bytes_is_refused() {
    let mut e = Enc::new(Mode::CdrLe);
    velodyne_scan(&mut e, 1205);
    let err = decode(Mode::CdrLe, "velodyne_msgs/msg/VelodyneScan", &e.buf).expect_err("short");
    // The packet array is fixed-size on the wire: a short packet leaves the scan truncated.
    assert!(
        matches!(
            err,
            DecodeError::Truncated {
                field: "packets.data",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn parameter_list_cdr_and_unknown_types_are_refused_clearly() {
    let err =
        decode(Mode::CdrLe, "sensor_msgs/Imu", &[0, 3, 0, 0, 1, 2, 3, 4]).expect_err("PL_CDR");
    assert!(err.to_string().contains("PL_CDR"), "{err}");
    let err = decode(Mode::CdrLe, "std_msgs/String", &[0, 1, 0, 0]).expect_err("unknown");
    assert_eq!(err, DecodeError::UnsupportedType("std_msgs/String".into()));
}

// ---------------------------------------------------------------------------------------------
// Real recordings.

const DB3: &str = "bags/kitti_2011_09_26_0052_sqlite3/kitti_2011_09_26_0052_sqlite3.db3";
const EXPECTED: &str = "bags/kitti_2011_09_26_0052_sqlite3.expected.json";
const ROS1_BAG: &str = "bags/kitti_2011_09_26_0052_ros1_bz2.bag";

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

#[test]
fn the_sqlite3_recordings_messages_decode_to_the_expected_values() {
    let (Some(db), Some(expected)) = (common::shared_path(DB3), common::shared_path(EXPECTED))
    else {
        return;
    };
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(expected).expect("json")).expect("json");
    let expected = expected["messages"].as_array().expect("messages");
    let conn =
        rusqlite::Connection::open_with_flags(&db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .expect("open");
    let mut stmt = conn
        .prepare(
            "SELECT t.name, t.type, m.timestamp, m.data FROM messages m \
             JOIN topics t ON t.id = m.topic_id ORDER BY m.timestamp, m.id",
        )
        .expect("query");
    let rows: Vec<(String, String, i64, Vec<u8>)> = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .expect("rows")
        .collect::<Result<_, _>>()
        .expect("rows");
    assert_eq!(rows.len(), expected.len());
    let mut checked = 0;
    for (topic, ty, log_time, data) in &rows {
        let want = expected
            .iter()
            .find(|m| m["topic"] == topic.as_str() && m["log_time_ns"] == *log_time)
            .expect("expected entry");
        let payload = msg::decode(ty, Encoding::Cdr, topic, data, &options())
            .unwrap_or_else(|e| panic!("{topic}: {e}"));
        assert_eq!(
            payload.header_stamp().map(Stamp::ns),
            want["stamp_ns"].as_i64(),
            "{topic}"
        );
        match &payload {
            Payload::PointCloud(c) => {
                assert_eq!(c.len() as u64, want["point_count"].as_u64().expect("count"));
                for (p, w) in c
                    .points
                    .iter()
                    .zip(want["first_points_xyzi"].as_array().expect("pts"))
                {
                    let w = f64s(w);
                    let got = [p.x, p.y, p.z, p.intensity].map(f32::to_bits);
                    let want = [w[0], w[1], w[2], w[3]].map(|v| (v as f32).to_bits());
                    assert_eq!(got, want);
                }
                let bytes: &[u8] = bytemuck::cast_slice(&c.points);
                assert_eq!(hex(&Sha256::digest(bytes)), want["sha256_bin"]);
            }
            Payload::CompressedImage(i) => {
                assert_eq!(i.format, CompressedFormat::Png);
                let rgb = image_decode::decode_compressed(i).expect("png");
                assert_eq!(u64::from(rgb.width()), want["width"].as_u64().expect("w"));
                assert_eq!(hex(&Sha256::digest(rgb.as_raw())), want["sha256_rgb"]);
            }
            Payload::CameraInfo(c) => {
                assert_eq!(c.p.to_vec(), f64s(&want["P"]));
                assert_eq!(u64::from(c.width), want["width"].as_u64().expect("w"));
            }
            Payload::Gnss(g) => {
                assert_eq!(g.latitude_deg, want["latitude"].as_f64().expect("lat"));
                assert_eq!(g.longitude_deg, want["longitude"].as_f64().expect("lon"));
                assert_eq!(g.altitude_m, want["altitude"].as_f64().expect("alt"));
            }
            Payload::Imu(i) => {
                let q = i.orientation.expect("orientation");
                let w = f64s(&want["orientation_xyzw"]);
                for (a, b) in [q.i, q.j, q.k, q.w].iter().zip(&w) {
                    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
                }
            }
            Payload::Odometry(o) => {
                assert_eq!(o.child_frame_id, want["child_frame_id"]);
                let t = o.pose.translation.vector;
                for (a, b) in [t.x, t.y, t.z].iter().zip(&f64s(&want["position"])) {
                    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
                }
                let q = o.pose.rotation;
                for (a, b) in [q.i, q.j, q.k, q.w]
                    .iter()
                    .zip(&f64s(&want["orientation_xyzw"]))
                {
                    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
                }
            }
            Payload::Transforms(ts) => {
                let want = want["transforms"].as_array().expect("transforms");
                assert_eq!(ts.len(), want.len());
                for (t, w) in ts.iter().zip(want) {
                    assert!(t.is_static);
                    assert_eq!(t.parent_frame, w["parent"]);
                    assert_eq!(t.child_frame, w["child"]);
                    let v = t.parent_from_child.translation.vector;
                    for (a, b) in [v.x, v.y, v.z].iter().zip(&f64s(&w["translation"])) {
                        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
                    }
                    let q = t.parent_from_child.rotation;
                    for (a, b) in [q.i, q.j, q.k, q.w].iter().zip(&f64s(&w["rotation_xyzw"])) {
                        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
                    }
                }
            }
            Payload::Image(_) => panic!("the sqlite3 recording has no raw images"),
        }
        checked += 1;
    }
    assert_eq!(checked, 19);
}

#[test]
fn the_definitions_the_recordings_carry_match_our_decoders() {
    // rosbag2 (metadata v9) keeps ros2msg definitions in the message_definitions table.
    if let Some(db) = common::shared_path(DB3) {
        let conn =
            rusqlite::Connection::open_with_flags(&db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
                .expect("open");
        let mut stmt = conn
            .prepare("SELECT topic_type, encoded_message_definition FROM message_definitions")
            .expect("message_definitions table");
        let defs: Vec<(String, String)> = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .expect("rows")
            .collect::<Result<_, _>>()
            .expect("rows");
        assert_eq!(defs.len(), 7);
        for (ty, def) in &defs {
            assert!(msg::is_supported(ty), "{ty}");
            definition::check_known(ty, def).unwrap_or_else(|e| panic!("{ty}: {e}"));
        }
    }
    // ROS1 connection records carry `message_definition=` (and `type=`) fields.
    if let Some(bag) = common::shared_path(ROS1_BAG) {
        let raw = std::fs::read(bag).expect("bag");
        let mut checked = std::collections::BTreeSet::new();
        let key = b"message_definition=";
        let mut at = 0;
        while let Some(pos) = raw[at..].windows(key.len()).position(|w| w == key) {
            let start = at + pos;
            at = start + key.len();
            let len = u32::from_le_bytes(raw[start - 4..start].try_into().expect("4")) as usize;
            let text = std::str::from_utf8(&raw[at..start + len]).expect("utf8");
            // The connection header's `type=` field comes before (rosbags writes topic, type,
            // md5sum, message_definition).
            let tkey = b"type=";
            let tpos = raw[..start]
                .windows(tkey.len())
                .rposition(|w| w == tkey)
                .expect("type field");
            let tlen = u32::from_le_bytes(raw[tpos - 4..tpos].try_into().expect("4")) as usize;
            let ty = std::str::from_utf8(&raw[tpos + tkey.len()..tpos + tlen]).ok();
            let ty = ty.expect("type field");
            definition::check_known(ty, text).unwrap_or_else(|e| panic!("{ty}: {e}"));
            checked.insert(ty.to_owned());
        }
        assert_eq!(checked.len(), 7, "{checked:?}");
    }
}
