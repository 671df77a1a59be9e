//! One drive from start to end: the clock, the order of messages, and the topics.
//!
//! | topic | type | rate | what |
//! | --- | --- | --- | --- |
//! | `/tf_static` | tf2_msgs/TFMessage | once | base_link → velodyne, camera (optical), gnss, imu |
//! | `/tf` | tf2_msgs/TFMessage | 50 Hz | odom → base_link (the drifting odometry) |
//! | `/odom` | nav_msgs/Odometry | 50 Hz | wheel + gyro dead reckoning in `odom` |
//! | `/truth/odom` | nav_msgs/Odometry | 50 Hz | the exact pose of base_link in `map` (ENU) |
//! | `/imu/data` | sensor_msgs/Imu | 100 Hz | gyro and accelerometer with bias and noise |
//! | `/gnss/fix` | sensor_msgs/NavSatFix | 1 Hz | WGS84 with noise; NO_FIX (NaN position) under the car park's roof and for 2 s after |
//! | `/lidar/points` | sensor_msgs/PointCloud2 | 10 Hz | the VLP-16 sweep (see [`crate::lidar`]) |
//! | `/lidar/truth` | sensor_msgs/PointCloud2 | 10 Hz | the same points, `intensity` = true class id |
//! | `/camera/image_raw` | sensor_msgs/Image rgb8 | `camera_hz` | the rendered image |
//! | `/camera/camera_info` | sensor_msgs/CameraInfo | with each image | plumb_bob, zero distortion |
//! | `/segmentation/truth` | sensor_msgs/Image mono8 | with each image | the exact class of each pixel |
//! | `/segmentation/shadow_blind` | sensor_msgs/Image mono8 | with each image | a model that misses road in strong shadow |
//! | `/segmentation/overexposure_blind` | sensor_msgs/Image mono8 | with each image | a model that misses saturated road |
//! | `/segmentation/boundary_noise` | sensor_msgs/Image mono8 | with each image | a model that misses half the road within 3 px of its edges |
//!
//! Every message's log time is its header stamp. A sweep is stamped at its first firing; a
//! camera frame is taken half-way through a sweep.
//!
//! [`Publish`] leaves topics out to imitate other rigs: without odometry there is no `/odom`,
//! `/tf` or `/truth/odom` (the truth pose would otherwise be taken for the odometry); without
//! the base_link edges `/tf_static` holds one transform, `velodyne` → `camera`; without GNSS
//! there is no `/gnss/fix`. Topics left out are not declared in the file at all.

use std::path::Path;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use roadtruth_recording::stream::Payload;
use roadtruth_types::{
    CameraInfo, DistortionModel, FixStatus, GnssFix, Image, Imu, Odometry, PixelEncoding, Stamp,
    StampedTransform,
};
use serde::Serialize;

use crate::camera::{self, CameraParams, Frame, FrameStats};
use crate::definitions::MsgKind;
use crate::error::{Result, SimError};
use crate::geo::{self, GeoOrigin, SunPosition};
use crate::lidar::{self, LidarParams, Scan};
use crate::output::{Format, Output, TopicId};
use crate::raycast::Solid;
pub use crate::rig::LidarMount;
use crate::rig::Rig;
use crate::rng::Noise;
use crate::scene::{Layout, Scene};
use crate::trajectory::{
    DrivingParams, Gnss, GnssReading, Odometer, Trajectory, imu_sample, stop_for_time,
};

/// Everything that decides a drive. Same `Params` → same bytes.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Params {
    /// Length of the drive (s).
    pub seconds: f64,
    /// Seeds every noise source.
    pub seed: u64,
    /// Start time, nanoseconds since the Unix epoch (UTC).
    pub start_unix_ns: i64,
    /// Where the loop's centre is on Earth.
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub altitude_m: f64,
    /// Camera resolution and rate (100 / `camera_hz` must be a whole number of 10 ms ticks).
    /// The default rate is 5 Hz: at 10 Hz rendering dominates and a 60 s drive takes about a
    /// minute on 2 cores instead of about half of one.
    pub width: u32,
    pub height: u32,
    pub camera_hz: f64,
    /// Width of the road, curb to curb (m, each 6–9), in the loop's south-east, north-east,
    /// north-west and south-west quadrants ([`crate::scene::Layout::road_half_widths_m`]).
    pub road_widths_m: [f64; 4],
    /// Put the moving cars into the scene: the lead car and the car cutting in in front of
    /// the ego vehicle ([`crate::trajectory::Trajectory::cut_in_pose`]).
    pub moving_car: bool,
    pub driving: DrivingParams,
    pub lidar: LidarParams,
    pub camera: CameraParams,
    /// Stops behind queues of stationary cars (none by default).
    #[serde(default)]
    pub stops: StopParams,
    /// Where the lidar sits on the vehicle: yaw, pitch, height.
    #[serde(default)]
    pub lidar_mount: LidarMount,
    /// Which rig topics are written.
    #[serde(default)]
    pub publish: Publish,
    /// Zebra crossings painted across the road ([`crate::scene::ZEBRA_AT_M`]).
    #[serde(default)]
    pub zebra: bool,
}

/// Stops behind a queue of [`crate::trajectory::QUEUE_CARS`] stationary cars standing in the
/// ego lane, the nearest car's rear [`crate::trajectory::QUEUE_GAP_M`] ahead of the ego's
/// front bumper at the stop. The vehicle brakes smoothly (at most `driving.brake_m_s2` on the
/// way in) so that it stands still at the given time. A drive with a queue has no moving
/// cars (they would drive into it): `moving_car` is ignored.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct StopParams {
    /// Drive time (s) at which the vehicle comes to a standstill behind a queue, mid-drive;
    /// the queue's stop replaces the default stop line. It waits `for_s`, then the queue
    /// pulls away and the vehicle drives on behind it.
    pub at_s: Option<f64>,
    /// How long the mid-drive stop lasts (s).
    pub for_s: f64,
    /// Seconds before the end of the drive at which the vehicle comes to a standstill behind
    /// a queue and stays to the end. If that moment falls inside another stop, the final stop
    /// begins with that one.
    pub at_end_s: Option<f64>,
}

impl Default for StopParams {
    fn default() -> Self {
        Self {
            at_s: None,
            for_s: 10.0,
            at_end_s: None,
        }
    }
}

impl StopParams {
    /// True when any queue stop is asked for.
    #[must_use]
    pub const fn any(&self) -> bool {
        self.at_s.is_some() || self.at_end_s.is_some()
    }
}

/// Which rig topics the drive writes (all by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Publish {
    /// `/odom`, `/tf` (odom → base_link) and `/truth/odom`.
    pub odometry: bool,
    /// base_link's edges in `/tf_static`; without them `/tf_static` carries only
    /// `velodyne` → `camera`.
    pub base_link_tf: bool,
    /// `/gnss/fix`.
    pub gnss: bool,
}

impl Default for Publish {
    fn default() -> Self {
        Self {
            odometry: true,
            base_link_tf: true,
            gnss: true,
        }
    }
}

/// The default start: a winter afternoon in Sydney, when the sun is low and shadows are long.
pub const DEFAULT_START: &str = "2026-06-15T14:00:00+10:00";

impl Default for Params {
    fn default() -> Self {
        Self {
            seconds: 60.0,
            seed: 1,
            start_unix_ns: geo::parse_iso8601(DEFAULT_START).unwrap_or(0),
            latitude_deg: -33.888,
            longitude_deg: 151.187,
            altitude_m: 40.0,
            width: 960,
            height: 604,
            camera_hz: 5.0,
            moving_car: true,
            road_widths_m: [7.5, 9.0, 6.0, 8.0],
            driving: DrivingParams::default(),
            lidar: LidarParams::default(),
            camera: CameraParams::default(),
            stops: StopParams::default(),
            lidar_mount: LidarMount::default(),
            publish: Publish::default(),
            zebra: false,
        }
    }
}

/// The simulation tick (s): the IMU's period; every other rate is a multiple.
pub const TICK_S: f64 = 0.01;
const TICK_NS: i64 = 10_000_000;
/// The longest drive allowed (s).
pub const MAX_SECONDS: f64 = 3600.0;

/// A prepared drive: the scene, the path, the rig. Sensors are sampled on demand.
#[derive(Debug, Clone)]
pub struct Simulator {
    pub params: Params,
    pub scene: Scene,
    pub trajectory: Trajectory,
    pub rig: Rig,
    pub origin: GeoOrigin,
    noise: Noise,
    camera_period_ticks: u64,
}

impl Simulator {
    /// Checks the parameters and plans the drive.
    pub fn new(params: Params) -> Result<Self> {
        let bad = |name, why: &str| SimError::BadParams {
            name,
            why: why.to_owned(),
        };
        if !(params.seconds > 0.0 && params.seconds <= MAX_SECONDS) {
            return Err(bad("seconds", "must be in (0, 3600]"));
        }
        if !(params.latitude_deg.abs() <= 85.0 && params.longitude_deg.abs() <= 180.0) {
            return Err(bad(
                "lat/lon",
                "latitude within ±85°, longitude within ±180°",
            ));
        }
        if !(16..=4096).contains(&params.width) || !(16..=4096).contains(&params.height) {
            return Err(bad("width/height", "each must be 16..=4096 pixels"));
        }
        let period = 1.0 / (params.camera_hz * TICK_S);
        if !(params.camera_hz > 0.0 && params.camera_hz <= 100.0)
            || (period - period.round()).abs() > 1e-9
        {
            return Err(bad(
                "camera_hz",
                "must divide 100 Hz (100, 50, 25, 20, 10, 5, 4, 2, 1, …)",
            ));
        }
        if params.start_unix_ns < 0 {
            return Err(bad("start", "must be after 1970"));
        }
        if !params.road_widths_m.iter().all(|w| (6.0..=9.0).contains(w)) {
            return Err(bad("road_widths_m", "each must be in [6, 9]"));
        }
        let m = &params.lidar_mount;
        let (lo, hi) = crate::rig::LIDAR_HEIGHTS_M;
        if !(lo..=hi).contains(&m.height_m) {
            return Err(bad("lidar_mount.height_m", "must be in [1.5, 2.5] m"));
        }
        if !(-360.0..=360.0).contains(&m.yaw_deg) {
            return Err(bad("lidar_mount.yaw_deg", "must be in [-360, 360]°"));
        }
        if !(-30.0..=30.0).contains(&m.pitch_deg) {
            return Err(bad("lidar_mount.pitch_deg", "must be in [-30, 30]°"));
        }
        let st = &params.stops;
        if let Some(at) = st.at_s {
            if !(at >= 0.0 && at < params.seconds) {
                return Err(bad("stops.at_s", "must be in [0, seconds)"));
            }
            if !(st.for_s > 0.0 && at + st.for_s <= params.seconds) {
                return Err(bad(
                    "stops.for_s",
                    "must be > 0 and the stop must end within the drive (--stop-at-end stops to the end)",
                ));
            }
        }
        if let Some(d) = st.at_end_s {
            if !(d > 0.0 && d < params.seconds) {
                return Err(bad("stops.at_end_s", "must be in (0, seconds)"));
            }
            if let Some(at) = st.at_s
                && params.seconds - d < at + st.for_s
            {
                return Err(bad(
                    "stops.at_end_s",
                    "the final stop must begin after the mid-drive stop ends",
                ));
            }
        }
        let scene = Scene::campus(Layout {
            road_half_widths_m: params.road_widths_m.map(|w| w / 2.0),
            zebra: params.zebra,
            ..Layout::default()
        });
        let centerline = scene.layout.centerline;
        let mut driving = params.driving;
        let mut queued = Vec::new();
        if let Some(at) = st.at_s {
            driving.stop_at_m = stop_for_time(centerline, &driving, at, false);
            driving.stop_s = st.for_s;
            queued.push(driving.stop_at_m);
        }
        if let Some(d) = st.at_end_s {
            let at_m = stop_for_time(centerline, &driving, params.seconds - d, true);
            driving.end_stop_at_m = Some(at_m);
            queued.push(at_m);
        }
        let mut trajectory = Trajectory::plan(centerline, &driving, params.seconds + 1.0);
        if st.any() {
            trajectory = trajectory.with_queues(&queued);
        }
        let origin = GeoOrigin {
            latitude_deg: params.latitude_deg,
            longitude_deg: params.longitude_deg,
            altitude_m: params.altitude_m,
        };
        Ok(Self {
            rig: Rig::with_lidar(params.width, params.height, &params.lidar_mount),
            noise: Noise::new(params.seed),
            camera_period_ticks: period.round() as u64,
            params,
            scene,
            trajectory,
            origin,
        })
    }

    /// The stamp of drive time `tick`.
    #[must_use]
    pub fn stamp(&self, tick: u64) -> Stamp {
        Stamp(self.params.start_unix_ns + tick as i64 * TICK_NS)
    }

    /// The sun at drive time `t_s`.
    pub fn sun(&self, t_s: f64) -> Result<SunPosition> {
        geo::sun_position(
            self.params.start_unix_ns + (t_s * 1e9) as i64,
            self.params.latitude_deg,
            self.params.longitude_deg,
            self.params.altitude_m,
        )
    }

    /// Number of sweeps in the drive.
    #[must_use]
    pub fn scan_count(&self) -> u64 {
        (self.params.seconds / lidar::SWEEP_S + 1e-9).floor() as u64
    }

    /// Number of camera frames in the drive.
    #[must_use]
    pub fn frame_count(&self) -> u64 {
        let ticks = self.total_ticks();
        let half = self.camera_period_ticks / 2;
        if ticks <= half {
            0
        } else {
            (ticks - half - 1) / self.camera_period_ticks + 1
        }
    }

    fn total_ticks(&self) -> u64 {
        (self.params.seconds / TICK_S + 1e-9).floor() as u64
    }

    /// Sweep `k` (starting at k × 0.1 s).
    #[must_use]
    pub fn scan(&self, k: u64) -> Scan {
        let tick = k * 10;
        lidar::sweep(
            &self.scene,
            &self.trajectory,
            &self.rig,
            &self.params.lidar,
            &self.noise,
            tick as f64 * TICK_S,
            self.stamp(tick),
            k,
            self.params.moving_car,
        )
    }

    /// Drive time (tick) of camera frame `k`: half a camera period after each period's start.
    #[must_use]
    pub fn frame_tick(&self, k: u64) -> u64 {
        k * self.camera_period_ticks + self.camera_period_ticks / 2
    }

    /// world ← camera optical frame at frame `k`.
    #[must_use]
    pub fn world_from_camera(&self, k: u64) -> Isometry3<f64> {
        let t = self.frame_tick(k) as f64 * TICK_S;
        self.trajectory.pose(t) * self.rig.base_from_camera
    }

    /// Renders camera frame `k` with `exposure` (`None`: the settled auto-exposure).
    pub fn frame(&self, k: u64, exposure: Option<f64>) -> Result<Frame> {
        let t = self.frame_tick(k) as f64 * TICK_S;
        let moving: Vec<Solid> = self
            .trajectory
            .traffic(t, self.params.moving_car)
            .as_slice()
            .to_vec();
        let sun = self.sun(t)?;
        Ok(camera::render(
            &self.scene,
            &self.rig.camera,
            &self.world_from_camera(k),
            &moving,
            &sun,
            exposure,
            &self.params.camera,
            &self.noise,
            k,
        ))
    }

    /// The CameraInfo of the rig's camera.
    #[must_use]
    pub fn camera_info(&self, stamp: Stamp) -> CameraInfo {
        let c = &self.rig.camera;
        CameraInfo {
            stamp,
            frame_id: CAMERA_FRAME.into(),
            width: c.width,
            height: c.height,
            distortion_model: DistortionModel::PlumbBob,
            d: vec![0.0; 5],
            k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
        }
    }

    /// True when the moving cars are in the scene (not with a queue stop).
    #[must_use]
    pub const fn moving_cars(&self) -> bool {
        self.params.moving_car && !self.params.stops.any()
    }

    /// The static transforms of the rig (only `velodyne` → `camera` without the base_link
    /// edges).
    #[must_use]
    pub fn static_transforms(&self, stamp: Stamp) -> Vec<StampedTransform> {
        if !self.params.publish.base_link_tf {
            return vec![StampedTransform {
                stamp,
                parent_frame: lidar::FRAME.into(),
                child_frame: CAMERA_FRAME.into(),
                parent_from_child: self.rig.base_from_lidar.inverse() * self.rig.base_from_camera,
                is_static: true,
            }];
        }
        let t = |child: &str, parent_from_child: Isometry3<f64>| StampedTransform {
            stamp,
            parent_frame: BASE_FRAME.into(),
            child_frame: child.into(),
            parent_from_child,
            is_static: true,
        };
        vec![
            t(lidar::FRAME, self.rig.base_from_lidar),
            t(CAMERA_FRAME, self.rig.base_from_camera),
            t(GNSS_FRAME, self.rig.base_from_gnss),
            t(IMU_FRAME, Isometry3::identity()),
        ]
    }
}

/// Frame ids.
pub const BASE_FRAME: &str = "base_link";
pub const CAMERA_FRAME: &str = "camera";
pub const GNSS_FRAME: &str = "gnss";
pub const IMU_FRAME: &str = "imu";
pub const ODOM_FRAME: &str = "odom";
pub const MAP_FRAME: &str = "map";

/// What was written.
#[derive(Debug, Clone, Serialize)]
pub struct DriveSummary {
    pub path: String,
    pub format: Format,
    pub seconds: f64,
    pub seed: u64,
    pub bytes: u64,
    pub messages: u64,
    /// Messages per topic.
    pub topics: std::collections::BTreeMap<String, u64>,
    pub scans: u64,
    pub frames: u64,
    /// Distance driven (m).
    pub distance_m: f64,
    pub sun_at_start: SunPosition,
    /// Mean over frames of the fraction of road pixels in strong shadow.
    pub mean_shadowed_road: f64,
    /// Mean over frames of the fraction of saturated pixels.
    pub mean_overexposed: f64,
    /// Mean over frames of the fraction of road pixels that are saturated.
    pub mean_overexposed_road: f64,
    /// Per frame: stamp and the camera's numbers.
    pub frame_stats: Vec<(i64, FrameStats)>,
    /// Drive times (s, start and end) in which the vehicle stands still (below
    /// 0.05 m/s) for at least half a second: the stop line's wait, queue stops.
    pub stationary_s: Vec<[f64; 2]>,
    /// Drive times (s) at which a stop behind a queue begins.
    pub queue_stops_s: Vec<f64>,
    /// The moving cars (lead, cutting in) are in the scene.
    pub moving_cars: bool,
    /// The lidar model (`vlp16`, `hdl32`, `hdl64`, `os64`), its beams and columns.
    pub lidar_model: String,
    pub lidar_beams: usize,
    pub lidar_columns: usize,
    /// Mean points per sweep on `/lidar/points`.
    pub mean_points_per_scan: f64,
    /// How the lidar sits on the vehicle.
    pub lidar_mount: LidarMount,
    /// Which rig topics were written.
    pub publish: Publish,
    /// Zebra crossings on the road.
    pub zebra: bool,
}

struct Topics {
    tf_static: TopicId,
    tf: Option<TopicId>,
    odom: Option<TopicId>,
    truth_odom: Option<TopicId>,
    imu: TopicId,
    gnss: Option<TopicId>,
    points: TopicId,
    lidar_truth: TopicId,
    image: TopicId,
    info: TopicId,
    seg_truth: TopicId,
    seg_shadow: TopicId,
    seg_exposure: TopicId,
    seg_boundary: TopicId,
}

fn topics(out: &mut Output, publish: Publish) -> Result<Topics> {
    let odometry = publish.odometry;
    Ok(Topics {
        tf_static: out.add_topic("/tf_static", MsgKind::TfMessage)?,
        tf: odometry
            .then(|| out.add_topic("/tf", MsgKind::TfMessage))
            .transpose()?,
        odom: odometry
            .then(|| out.add_topic("/odom", MsgKind::Odometry))
            .transpose()?,
        truth_odom: odometry
            .then(|| out.add_topic("/truth/odom", MsgKind::Odometry))
            .transpose()?,
        imu: out.add_topic("/imu/data", MsgKind::Imu)?,
        gnss: publish
            .gnss
            .then(|| out.add_topic("/gnss/fix", MsgKind::NavSatFix))
            .transpose()?,
        points: out.add_topic("/lidar/points", MsgKind::PointCloud2)?,
        lidar_truth: out.add_topic("/lidar/truth", MsgKind::PointCloud2)?,
        image: out.add_topic("/camera/image_raw", MsgKind::Image)?,
        info: out.add_topic("/camera/camera_info", MsgKind::CameraInfo)?,
        seg_truth: out.add_topic("/segmentation/truth", MsgKind::Image)?,
        seg_shadow: out.add_topic("/segmentation/shadow_blind", MsgKind::Image)?,
        seg_exposure: out.add_topic("/segmentation/overexposure_blind", MsgKind::Image)?,
        seg_boundary: out.add_topic("/segmentation/boundary_noise", MsgKind::Image)?,
    })
}

fn image(stamp: Stamp, width: u32, height: u32, encoding: PixelEncoding, data: Vec<u8>) -> Payload {
    Payload::Image(Image {
        stamp,
        frame_id: CAMERA_FRAME.into(),
        width,
        height,
        encoding,
        is_bigendian: false,
        step: width * encoding.bytes_per_pixel(),
        data,
    })
}

/// Generates the drive into `path`, calling `progress(seconds done)` once per simulated second.
pub fn write_drive(
    params: &Params,
    path: &Path,
    format: Format,
    progress: &mut dyn FnMut(f64),
) -> Result<DriveSummary> {
    let sim = Simulator::new(params.clone())?;
    let mut out = Output::create(path, format)?;
    let tp = topics(&mut out, params.publish)?;
    let mut odometer = Odometer::new(sim.noise);
    let mut gnss = Gnss::new(sim.noise);
    let mut exposure: Option<f64> = None;
    let mut frame_stats = Vec::new();
    let ticks = sim.total_ticks();
    let (w, h) = (params.width, params.height);
    let (mut points, mut scans) = (0_u64, 0_u64);
    for tick in 0..ticks {
        let t = tick as f64 * TICK_S;
        let stamp = sim.stamp(tick);
        let truth = sim.trajectory.state(t);
        if tick == 0 {
            out.write(
                tp.tf_static,
                stamp,
                &Payload::Transforms(sim.static_transforms(stamp)),
            )?;
        }
        let (gyro, accel) = imu_sample(&truth, &sim.noise, tick);
        out.write(
            tp.imu,
            stamp,
            &Payload::Imu(Imu {
                stamp,
                frame_id: IMU_FRAME.into(),
                orientation: Some(UnitQuaternion::from_euler_angles(0.0, 0.0, odometer.yaw)),
                angular_velocity_rad_s: gyro,
                linear_acceleration_m_s2: accel,
            }),
        )?;
        if tick % 2 == 0
            && let (Some(odom), Some(truth_odom), Some(tf)) = (tp.odom, tp.truth_odom, tp.tf)
        {
            let pose = odometer.pose();
            out.write(
                odom,
                stamp,
                &Payload::Odometry(Odometry {
                    stamp,
                    frame_id: ODOM_FRAME.into(),
                    child_frame_id: BASE_FRAME.into(),
                    pose,
                    linear_velocity_m_s: Vector3::new(odometer.speed_m_s, 0.0, 0.0),
                    angular_velocity_rad_s: Vector3::new(0.0, 0.0, odometer.yaw_rate_rad_s),
                }),
            )?;
            out.write(
                truth_odom,
                stamp,
                &Payload::Odometry(Odometry {
                    stamp,
                    frame_id: MAP_FRAME.into(),
                    child_frame_id: BASE_FRAME.into(),
                    pose: sim.trajectory.pose(t),
                    linear_velocity_m_s: Vector3::new(truth.speed_m_s, 0.0, 0.0),
                    angular_velocity_rad_s: Vector3::new(
                        0.0,
                        0.0,
                        truth.speed_m_s * truth.curvature,
                    ),
                }),
            )?;
            out.write(
                tf,
                stamp,
                &Payload::Transforms(vec![StampedTransform {
                    stamp,
                    parent_frame: ODOM_FRAME.into(),
                    child_frame: BASE_FRAME.into(),
                    parent_from_child: pose,
                    is_static: false,
                }]),
            )?;
        }
        if tick % 100 == 0
            && let Some(gnss_topic) = tp.gnss
        {
            let antenna = (sim.trajectory.pose(t) * sim.rig.base_from_gnss)
                .translation
                .vector;
            let fix = match gnss.read(&sim.scene, &antenna, t, tick / 100) {
                GnssReading::Fix { enu, sigma_m } => {
                    let (lat, lon, alt) = sim.origin.to_wgs84(&enu);
                    let v = sigma_m * sigma_m;
                    GnssFix {
                        stamp,
                        frame_id: GNSS_FRAME.into(),
                        status: FixStatus::Fix,
                        latitude_deg: lat,
                        longitude_deg: lon,
                        altitude_m: alt,
                        position_covariance: [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, 4.0 * v],
                        covariance_type: 2,
                    }
                }
                GnssReading::NoFix => GnssFix {
                    stamp,
                    frame_id: GNSS_FRAME.into(),
                    status: FixStatus::NoFix,
                    latitude_deg: f64::NAN,
                    longitude_deg: f64::NAN,
                    altitude_m: f64::NAN,
                    position_covariance: [0.0; 9],
                    covariance_type: 0,
                },
            };
            out.write(gnss_topic, stamp, &Payload::Gnss(fix))?;
        }
        if tick % 100 == 0 {
            progress(t);
        }
        if tick % 10 == 0 && tick / 10 < sim.scan_count() {
            let scan = sim.scan(tick / 10);
            points += scan.cloud.points.len() as u64;
            scans += 1;
            out.write(tp.points, stamp, &Payload::PointCloud(scan.cloud))?;
            out.write(tp.lidar_truth, stamp, &Payload::PointCloud(scan.truth))?;
        }
        let half = sim.camera_period_ticks / 2;
        if tick >= half && (tick - half) % sim.camera_period_ticks == 0 {
            let k = (tick - half) / sim.camera_period_ticks;
            let frame = sim.frame(k, exposure)?;
            exposure = Some(frame.stats.next_exposure);
            frame_stats.push((stamp.ns(), frame.stats));
            out.write(tp.info, stamp, &Payload::CameraInfo(sim.camera_info(stamp)))?;
            out.write(
                tp.image,
                stamp,
                &image(stamp, w, h, PixelEncoding::Rgb8, frame.rgb),
            )?;
            out.write(
                tp.seg_truth,
                stamp,
                &image(stamp, w, h, PixelEncoding::Mono8, frame.truth),
            )?;
            out.write(
                tp.seg_shadow,
                stamp,
                &image(stamp, w, h, PixelEncoding::Mono8, frame.shadow_blind),
            )?;
            out.write(
                tp.seg_exposure,
                stamp,
                &image(stamp, w, h, PixelEncoding::Mono8, frame.overexposure_blind),
            )?;
            out.write(
                tp.seg_boundary,
                stamp,
                &image(stamp, w, h, PixelEncoding::Mono8, frame.boundary_noise),
            )?;
        }
        odometer.step(&truth, TICK_S);
    }
    let topics = out.counts().clone();
    out.finish()?;
    progress(params.seconds);
    let bytes = std::fs::metadata(path)
        .map_err(|source| SimError::Io {
            path: path.to_owned(),
            source,
        })?
        .len();
    let n = frame_stats.len().max(1) as f64;
    Ok(DriveSummary {
        path: path.display().to_string(),
        format,
        seconds: params.seconds,
        seed: params.seed,
        bytes,
        messages: topics.values().sum(),
        scans: topics.get("/lidar/points").copied().unwrap_or(0),
        frames: frame_stats.len() as u64,
        topics,
        distance_m: sim.trajectory.state(params.seconds).s_m,
        sun_at_start: sim.sun(0.0)?,
        mean_shadowed_road: frame_stats.iter().map(|f| f.1.shadowed_road).sum::<f64>() / n,
        mean_overexposed: frame_stats.iter().map(|f| f.1.overexposed).sum::<f64>() / n,
        mean_overexposed_road: frame_stats
            .iter()
            .map(|f| f.1.overexposed_road)
            .sum::<f64>()
            / n,
        frame_stats,
        stationary_s: sim
            .trajectory
            .stationary(params.seconds, 0.5)
            .into_iter()
            .map(|(a, b)| [a, b])
            .collect(),
        queue_stops_s: sim.trajectory.queue_stop_times(),
        moving_cars: sim.moving_cars(),
        lidar_model: params.lidar.model.name().into(),
        lidar_beams: params.lidar.model.beams().len(),
        lidar_columns: params.lidar.model.columns(),
        mean_points_per_scan: points as f64 / scans.max(1) as f64,
        lidar_mount: params.lidar_mount,
        publish: params.publish,
        zebra: params.zebra,
    })
}
