//! Writes the benchmark recordings of `scripts/bench.sh` (never into git: under `target/`).
//!
//! Two drives, each written in one pass to every container so all of them hold the same
//! payloads:
//! - `bulk`: KITTI-sized lidar sweeps (x/y/z/intensity f32) and PNG images at 10 Hz, plus
//!   `CameraInfo` and `NavSatFix` at 10 Hz, `Imu` at 100 Hz, TF at 50 Hz.
//! - `heavy`: only the small messages (`Imu` 100 Hz, `NavSatFix` 10 Hz, TF 50 Hz), for a long drive.
//!
//! For each drive it writes `<name>_mcap_zstd/` and (bulk only) `<name>_mcap_plain/`: rosbag2
//! folders (metadata v9, MCAP storage, CDR, empty schemas), `<name>_mcap_zstd.chunks.zst`: the
//! compressed chunk payloads of the zstd MCAP concatenated (a valid multi-frame `.zst`, so
//! `zstd -d` times decompression of exactly those bytes), and `<name>_ros1.stream`: the ROS1
//! payloads in a trivial framing that `scripts/bench_gen.py` wraps into a ROS1 bag with the
//! independent `rosbags` writer.
//!
//! Clouds and images come from the KITTI excerpt in `../shared/data` when `--kitti` points at it
//! (real scans with ±2 mm of noise added per frame, so no two sweeps share bytes; the original
//! PNG files); otherwise from a synthetic 64-beam sweep and synthetic PNGs.
//!
//! ```text
//! cargo run --release -p roadtruth-recording --example bench_gen -- --out DIR \
//!     [--kitti DIR] [--frames 440] [--heavy-seconds 3600] [--only bulk|heavy]
//! ```
#![allow(
    clippy::print_stdout,
    clippy::print_stderr,
    reason = "a command-line example reports what it wrote"
)]

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::ImageEncoder as _;
use roadtruth_recording::Encoding;
use roadtruth_recording::encode::{self, WireWriter};
use roadtruth_types::{
    CameraInfo, CompressedFormat, CompressedImage, DistortionModel, FixStatus, GnssFix, Imu,
    Isometry3, PointCloud, PointXyzi, Stamp, StampedTransform, Translation3, UnitQuaternion,
    Vector3,
};

type Error = Box<dyn std::error::Error>;

/// KITTI drive 0052's first stamp, so the files look like a real drive.
const START_NS: i64 = 1_317_046_775_668_269_525;
/// The drive advances in 10 ms ticks (the IMU rate).
const TICK_NS: i64 = 10_000_000;
/// Target uncompressed chunk size of the MCAP files (rosbag2's MCAP default is 4 MiB too).
const CHUNK_BYTES: u64 = 4 * 1024 * 1024;

/// One topic of the drives: name, ROS1 type, ROS2 type.
struct Topic {
    name: &'static str,
    ros1: &'static str,
    ros2: &'static str,
}

const CLOUD: usize = 0;
const IMAGE: usize = 1;
const INFO: usize = 2;
const FIX: usize = 3;
const IMU: usize = 4;
const TF: usize = 5;
const TF_STATIC: usize = 6;

const TOPICS: [Topic; 7] = [
    Topic {
        name: "/kitti/velo/pointcloud",
        ros1: "sensor_msgs/PointCloud2",
        ros2: "sensor_msgs/msg/PointCloud2",
    },
    Topic {
        name: "/kitti/camera_color_left/image_raw/compressed",
        ros1: "sensor_msgs/CompressedImage",
        ros2: "sensor_msgs/msg/CompressedImage",
    },
    Topic {
        name: "/kitti/camera_color_left/camera_info",
        ros1: "sensor_msgs/CameraInfo",
        ros2: "sensor_msgs/msg/CameraInfo",
    },
    Topic {
        name: "/kitti/oxts/gps/fix",
        ros1: "sensor_msgs/NavSatFix",
        ros2: "sensor_msgs/msg/NavSatFix",
    },
    Topic {
        name: "/kitti/oxts/imu",
        ros1: "sensor_msgs/Imu",
        ros2: "sensor_msgs/msg/Imu",
    },
    Topic {
        name: "/tf",
        ros1: "tf2_msgs/TFMessage",
        ros2: "tf2_msgs/msg/TFMessage",
    },
    Topic {
        name: "/tf_static",
        ros1: "tf2_msgs/TFMessage",
        ros2: "tf2_msgs/msg/TFMessage",
    },
];

struct Args {
    out: PathBuf,
    kitti: Option<PathBuf>,
    frames: u32,
    heavy_seconds: u32,
    only: Option<String>,
}

fn parse_args() -> Result<Args, Error> {
    let mut args = Args {
        out: PathBuf::new(),
        kitti: None,
        frames: 440,
        heavy_seconds: 3600,
        only: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--out" => args.out = PathBuf::from(value()?),
            "--kitti" => args.kitti = Some(PathBuf::from(value()?)),
            "--frames" => args.frames = value()?.parse()?,
            "--heavy-seconds" => args.heavy_seconds = value()?.parse()?,
            "--only" => args.only = Some(value()?),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    if args.out.as_os_str().is_empty() {
        return Err(
            "usage: bench_gen --out DIR [--kitti DIR] [--frames N] [--heavy-seconds N] \
                    [--only bulk|heavy]"
                .into(),
        );
    }
    Ok(args)
}

fn main() -> Result<(), Error> {
    let args = parse_args()?;
    fs::create_dir_all(&args.out)?;
    let wants = |name: &str| args.only.as_deref().is_none_or(|o| o == name);
    if wants("bulk") {
        let sensors = Sensors::load(args.kitti.as_deref())?;
        let drive = Drive {
            name: "bulk",
            ticks: u64::from(args.frames) * 10,
            sensors: Some(sensors),
        };
        drive.write(&args.out, true)?;
    }
    if wants("heavy") {
        let drive = Drive {
            name: "heavy",
            ticks: u64::from(args.heavy_seconds) * 100,
            sensors: None,
        };
        drive.write(&args.out, false)?;
    }
    Ok(())
}

/// The big payloads a bulk drive cycles through.
struct Sensors {
    scans: Vec<Vec<PointXyzi>>,
    pngs: Vec<Vec<u8>>,
    source: &'static str,
}

impl Sensors {
    fn load(kitti: Option<&Path>) -> Result<Self, Error> {
        if let Some(dir) = kitti.filter(|d| d.join("velodyne_points/data").is_dir()) {
            let mut scans = Vec::new();
            let mut pngs = Vec::new();
            for i in 0..9 {
                let bin = fs::read(dir.join(format!("velodyne_points/data/{i:010}.bin")))?;
                let floats: Vec<f32> = bin
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                scans.push(
                    floats
                        .chunks_exact(4)
                        .map(|p| PointXyzi {
                            x: p[0],
                            y: p[1],
                            z: p[2],
                            intensity: p[3],
                        })
                        .collect(),
                );
                pngs.push(fs::read(dir.join(format!("image_02/data/{i:010}.png")))?);
            }
            return Ok(Self {
                scans,
                pngs,
                source: "KITTI 2011_09_26_drive_0052 (9 scans + 9 PNGs, jittered per frame)",
            });
        }
        let mut rng = Rng(0x5eed);
        let scans = (0..4).map(|k| synthetic_sweep(k, &mut rng)).collect();
        let pngs = (0..4)
            .map(|k| synthetic_png(k, &mut rng))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            scans,
            pngs,
            source: "synthetic (64-beam sweep of a street, procedural PNGs)",
        })
    }
}

/// A cheap deterministic generator (xorshift64*), so every run writes the same bytes.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in [-1, 1).
    fn signed(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
}

/// A 64-beam sweep of a street (ground plane, building walls either side, noise): ≈120k points.
fn synthetic_sweep(k: u32, rng: &mut Rng) -> Vec<PointXyzi> {
    const BEAMS: u32 = 64;
    const STEPS: u32 = 1875;
    let mut points = Vec::with_capacity((BEAMS * STEPS) as usize);
    for beam in 0..BEAMS {
        let elev = (2.0 - 26.8 * beam as f32 / (BEAMS - 1) as f32).to_radians();
        for step in 0..STEPS {
            let az = std::f32::consts::TAU * step as f32 / STEPS as f32 + k as f32 * 0.01;
            let (s, c) = az.sin_cos();
            let ground = if elev < 0.0 {
                1.73 / -elev.tan()
            } else {
                f32::MAX
            };
            let wall = 7.5 / s.abs().max(1e-3) / elev.cos();
            let range = ground.min(wall).min(80.0) * (1.0 + 0.004 * rng.signed());
            let horizontal = range * elev.cos();
            points.push(PointXyzi {
                x: horizontal * c,
                y: horizontal * s,
                z: range * elev.sin(),
                intensity: (0.35 + 0.25 * rng.signed()).clamp(0.0, 1.0),
            });
        }
    }
    points
}

/// A 1242×375 street-like picture (sky gradient, road, textured facades, noise) as PNG.
fn synthetic_png(k: u32, rng: &mut Rng) -> Result<Vec<u8>, Error> {
    let (w, h) = (1242u32, 375u32);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let noise = rng.signed() * 12.0;
            let base: [f32; 3] = if y < 120 {
                [120.0 + y as f32 * 0.5, 160.0 + y as f32 * 0.4, 220.0]
            } else if y > 250 {
                [90.0, 90.0, 95.0]
            } else {
                let brick = ((x + k * 37) / 23 + y / 11) % 3;
                [140.0 + 30.0 * brick as f32, 110.0, 90.0]
            };
            for c in base {
                rgb.push((c + noise).clamp(0.0, 255.0) as u8);
            }
        }
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png).write_image(
        &rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(png)
}

/// One message of a drive, typed.
enum Sample {
    Cloud(PointCloud),
    Image(CompressedImage),
    Info(CameraInfo),
    Fix(GnssFix),
    Imu(Imu),
    Tf(Vec<StampedTransform>),
}

impl Sample {
    fn encode(&self, encoding: Encoding) -> Vec<u8> {
        encode::to_bytes(encoding, |w: &mut dyn WireWriter| match self {
            Self::Cloud(c) => encode::point_cloud2(w, c),
            Self::Image(i) => encode::compressed_image(w, i),
            Self::Info(c) => encode::camera_info(w, c),
            Self::Fix(g) => encode::nav_sat_fix(w, g),
            Self::Imu(m) => encode::imu(w, m),
            Self::Tf(t) => encode::tf_message(w, t),
        })
    }
}

/// A simulated drive: a 300 m-radius loop at 10 m/s.
struct Drive {
    name: &'static str,
    ticks: u64,
    sensors: Option<Sensors>,
}

impl Drive {
    fn pose(t_s: f64) -> Isometry3<f64> {
        let radius = 300.0;
        let heading = 10.0 * t_s / radius;
        Isometry3::from_parts(
            Translation3::new(radius * heading.sin(), radius * (1.0 - heading.cos()), 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, heading),
        )
    }

    /// The messages logged at `tick`, in the order they are written.
    fn samples(&self, tick: u64, rng: &mut Rng) -> Vec<(usize, Sample)> {
        let stamp = Stamp::from_ns(START_NS + tick as i64 * TICK_NS);
        let t_s = tick as f64 * 0.01;
        let mut out = Vec::new();
        if tick == 0 {
            out.push((
                TF_STATIC,
                Sample::Tf(vec![StampedTransform {
                    stamp,
                    parent_frame: "imu_link".into(),
                    child_frame: "velo_link".into(),
                    parent_from_child: Isometry3::from_parts(
                        Translation3::new(0.81, -0.32, 0.8),
                        UnitQuaternion::identity(),
                    ),
                    is_static: true,
                }]),
            ));
        }
        let frame = tick / 10;
        if tick.is_multiple_of(10) {
            if let Some(sensors) = &self.sensors {
                let scan = &sensors.scans[frame as usize % sensors.scans.len()];
                let points = scan
                    .iter()
                    .map(|p| PointXyzi {
                        x: p.x + 0.002 * rng.signed(),
                        y: p.y + 0.002 * rng.signed(),
                        z: p.z + 0.002 * rng.signed(),
                        intensity: p.intensity,
                    })
                    .collect();
                out.push((
                    CLOUD,
                    Sample::Cloud(PointCloud {
                        stamp,
                        frame_id: "velo_link".into(),
                        points,
                        ring: None,
                        time_offset_s: None,
                    }),
                ));
                out.push((
                    IMAGE,
                    Sample::Image(CompressedImage {
                        stamp,
                        frame_id: "camera_color_left".into(),
                        format: CompressedFormat::Png,
                        data: sensors.pngs[frame as usize % sensors.pngs.len()].clone(),
                    }),
                ));
                out.push((INFO, Sample::Info(kitti_camera_info(stamp))));
            }
            let pose = Self::pose(t_s);
            out.push((
                FIX,
                Sample::Fix(GnssFix {
                    stamp,
                    frame_id: "imu_link".into(),
                    status: FixStatus::Fix,
                    latitude_deg: 49.011 + pose.translation.vector.y / 111_111.0,
                    longitude_deg: 8.423 + pose.translation.vector.x / 73_000.0,
                    altitude_m: 112.9 + 0.05 * f64::from(rng.signed()),
                    position_covariance: [0.02, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.05],
                    covariance_type: 2,
                }),
            ));
        }
        out.push((
            IMU,
            Sample::Imu(Imu {
                stamp,
                frame_id: "imu_link".into(),
                orientation: Some(Self::pose(t_s).rotation),
                angular_velocity_rad_s: Vector3::new(
                    0.01 * f64::from(rng.signed()),
                    0.01 * f64::from(rng.signed()),
                    10.0 / 300.0 + 0.005 * f64::from(rng.signed()),
                ),
                linear_acceleration_m_s2: Vector3::new(
                    0.2 * f64::from(rng.signed()),
                    100.0 / 300.0 + 0.1 * f64::from(rng.signed()),
                    9.81 + 0.05 * f64::from(rng.signed()),
                ),
            }),
        ));
        if tick.is_multiple_of(2) {
            out.push((
                TF,
                Sample::Tf(vec![StampedTransform {
                    stamp,
                    parent_frame: "world".into(),
                    child_frame: "imu_link".into(),
                    parent_from_child: Self::pose(t_s),
                    is_static: false,
                }]),
            ));
        }
        out
    }

    fn write(&self, dir: &Path, with_plain: bool) -> Result<(), Error> {
        let started = std::time::Instant::now();
        let mut sinks = vec![McapSink::create(
            dir,
            &format!("{}_mcap_zstd", self.name),
            true,
        )?];
        if with_plain {
            sinks.push(McapSink::create(
                dir,
                &format!("{}_mcap_plain", self.name),
                false,
            )?);
        }
        let stream_path = dir.join(format!("{}_ros1.stream", self.name));
        let stream_tmp = stream_path.with_extension("stream.partial");
        let mut stream = BufWriter::with_capacity(1 << 20, File::create(&stream_tmp)?);
        stream.write_all(b"RTSTREAM1\n")?;
        for (i, t) in TOPICS.iter().enumerate() {
            writeln!(stream, "{i} {} {}", t.name, t.ros1)?;
        }
        stream.write_all(b"\n")?;

        let mut rng = Rng(0xb0a7 ^ self.ticks);
        let mut counts = [0u64; TOPICS.len()];
        for tick in 0..self.ticks {
            for (topic, sample) in self.samples(tick, &mut rng) {
                let log_time = (START_NS + tick as i64 * TICK_NS) as u64;
                let cdr = sample.encode(Encoding::Cdr);
                for sink in &mut sinks {
                    sink.write(topic, log_time, &cdr)?;
                }
                let ros1 = sample.encode(Encoding::Ros1);
                stream.write_all(&[topic as u8])?;
                stream.write_all(&log_time.to_le_bytes())?;
                stream.write_all(&(ros1.len() as u32).to_le_bytes())?;
                stream.write_all(&ros1)?;
                counts[topic] += 1;
            }
        }
        stream.flush()?;
        drop(stream);
        fs::rename(&stream_tmp, &stream_path)?;
        let end_ns = START_NS + (self.ticks.saturating_sub(1)) as i64 * TICK_NS;
        for sink in sinks {
            sink.finish(&counts, end_ns - START_NS)?;
        }
        let total: u64 = counts.iter().sum();
        let source = self.sensors.as_ref().map_or("", |s| s.source);
        println!(
            "{}: {total} messages in {:.1} s of drive, written in {:.1} s {source}",
            self.name,
            self.ticks as f64 * 0.01,
            started.elapsed().as_secs_f64()
        );
        Ok(())
    }
}

fn kitti_camera_info(stamp: Stamp) -> CameraInfo {
    CameraInfo {
        stamp,
        frame_id: "camera_color_left".into(),
        width: 1242,
        height: 375,
        distortion_model: DistortionModel::PlumbBob,
        d: vec![-0.3691, 0.1968, 0.0014, 0.0006, -0.0674],
        k: [959.79, 0.0, 696.02, 0.0, 956.93, 224.18, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            721.54, 0.0, 609.56, 44.86, 0.0, 721.54, 172.85, 0.216, 0.0, 0.0, 1.0, 0.0027,
        ],
    }
}

/// One rosbag2 folder with an MCAP file being written.
struct McapSink {
    folder: PathBuf,
    name: String,
    zstd: bool,
    writer: mcap::Writer<BufWriter<File>>,
    channels: Vec<u16>,
    start_ns: i64,
}

impl McapSink {
    fn create(dir: &Path, name: &str, zstd: bool) -> Result<Self, Error> {
        let folder = dir.join(name);
        if folder.exists() {
            fs::remove_dir_all(&folder)?;
        }
        fs::create_dir_all(&folder)?;
        let file =
            BufWriter::with_capacity(1 << 20, File::create(folder.join(format!("{name}.mcap")))?);
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(zstd.then_some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .create(file)?;
        let mut channels = Vec::new();
        for topic in &TOPICS {
            // Empty schemas: readers take the definitions from their own type store.
            let schema = writer.add_schema(topic.ros2, "", b"")?;
            channels.push(writer.add_channel(schema, topic.name, "cdr", &BTreeMap::new())?);
        }
        Ok(Self {
            folder,
            name: name.to_owned(),
            zstd,
            writer,
            channels,
            start_ns: START_NS,
        })
    }

    fn write(&mut self, topic: usize, log_time: u64, data: &[u8]) -> Result<(), Error> {
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[topic],
            sequence: 0,
            log_time,
            publish_time: log_time,
        };
        self.writer.write_to_known_channel(&header, data)?;
        Ok(())
    }

    fn finish(mut self, counts: &[u64], duration_ns: i64) -> Result<(), Error> {
        self.writer.finish()?;
        drop(self.writer);
        let mcap_name = format!("{}.mcap", self.name);
        fs::write(
            self.folder.join("metadata.yaml"),
            metadata_yaml(&mcap_name, counts, self.start_ns, duration_ns),
        )?;
        if self.zstd {
            let chunks = extract_chunks(&self.folder.join(&mcap_name))?;
            let out = self
                .folder
                .with_file_name(format!("{}.chunks.zst", self.name));
            fs::write(out, chunks)?;
        }
        Ok(())
    }
}

/// The compressed payloads of every chunk, concatenated: each is one zstd frame.
fn extract_chunks(path: &Path) -> Result<Vec<u8>, Error> {
    let bytes = fs::read(path)?;
    let summary = mcap::read::Summary::read(&bytes)?.ok_or("MCAP without a summary")?;
    let mut out = Vec::new();
    for chunk in &summary.chunk_indexes {
        // Chunk record: opcode u8, length u64, start u64, end u64, uncompressed size u64,
        // crc u32, compression (u32 length + text), records length u64, records.
        let at = chunk.chunk_start_offset as usize + 1 + 8 + 8 + 8 + 8 + 4;
        let name_len = u32::from_le_bytes(bytes[at..at + 4].try_into()?) as usize;
        let len_at = at + 4 + name_len;
        let len = u64::from_le_bytes(bytes[len_at..len_at + 8].try_into()?) as usize;
        out.extend_from_slice(&bytes[len_at + 8..len_at + 8 + len]);
    }
    Ok(out)
}

/// rosbag2 metadata v9 in the shape `ros2 bag record` (and `rosbags`) write.
fn metadata_yaml(file: &str, counts: &[u64], start_ns: i64, duration_ns: i64) -> String {
    use std::fmt::Write as _;
    let total: u64 = counts.iter().sum();
    let mut topics = String::new();
    for (topic, count) in TOPICS.iter().zip(counts) {
        if *count == 0 {
            continue;
        }
        let _ = write!(
            topics,
            "  - message_count: {count}\n    topic_metadata:\n      name: {}\n      \
             offered_qos_profiles: []\n      serialization_format: cdr\n      type: {}\n",
            topic.name, topic.ros2
        );
    }
    format!(
        "rosbag2_bagfile_information:\n  compression_format: ''\n  compression_mode: ''\n  \
         custom_data: null\n  duration:\n    nanoseconds: {duration_ns}\n  files:\n  - \
         duration:\n      nanoseconds: {duration_ns}\n    message_count: {total}\n    path: \
         {file}\n    starting_time:\n      nanoseconds_since_epoch: {start_ns}\n  \
         message_count: {total}\n  relative_file_paths:\n  - {file}\n  ros_distro: \
         roadtruth-bench\n  starting_time:\n    nanoseconds_since_epoch: {start_ns}\n  \
         storage_identifier: mcap\n  topics_with_message_count:\n{topics}  version: 9\n"
    )
}
