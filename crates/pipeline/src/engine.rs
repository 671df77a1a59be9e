//! The streaming pipeline: typed messages in time order go in, each camera frame's lidar truth
//! comes out as soon as the scans around it are processed. Each scan is processed once and
//! shared by every frame that needs it; what no frame can need any more is dropped, so memory
//! stays flat however long the drive.

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};
use roadtruth_types::{CameraInfo, GnssFix, Odometry, PointCloud, Stamp, StampedTransform};

use crate::camera::CameraModel;
use crate::frame::{self, Build, FrameCalibration, FramePoints, Quality};
use crate::geolocate::{Geolocator, Located};
use crate::params::{Intrinsics, Params};
use crate::poses::{PoseSource, PoseTrack, StaticTransforms};
use crate::scan::{self, Mount, ProcessedScan};
use crate::score::Unscored;
use crate::shade::ShadeSample;
use crate::truth::TruthImage;

/// Where the vehicle's motion comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Motion {
    /// nav_msgs/Odometry messages (their `child_frame_id` is the vehicle frame).
    Odometry,
    /// Dynamic transforms `odom_frame → base_frame` on `/tf`.
    Tf {
        odom_frame: String,
        base_frame: String,
    },
    /// None: every frame is scored from its own scan, without deskew or accumulation.
    None,
}

/// How the engine is set up for one recording.
#[derive(Debug, Clone)]
pub struct EngineConfig {
    pub params: Params,
    pub motion: Motion,
    /// Resolved intrinsics (`Auto` is taken as `Raw`).
    pub intrinsics: Intrinsics,
    /// Keep each frame's labelled points ([`FrameTruth::points`]) for export; off for
    /// evaluations, which need only the truth image.
    pub keep_points: bool,
}

/// One camera image of the recording (its pixels stay with the caller).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameInput {
    /// Position of the image in the recording's camera stream, from 0.
    pub index: u64,
    pub stamp: Stamp,
    pub frame_id: String,
}

/// How the camera looks out of the vehicle, for the sun's position relative to it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CameraPose {
    /// Azimuth of the optical axis relative to the vehicle's heading, clockwise (°).
    pub yaw_from_heading_deg: f64,
    /// Downward tilt of the optical axis (°).
    pub pitch_down_deg: f64,
    pub hfov_deg: f64,
    pub vfov_deg: f64,
}

/// A frame's lidar truth, ready to be scored against a prediction.
#[derive(Debug, Clone)]
pub struct FrameTruth {
    pub index: u64,
    pub stamp: Stamp,
    /// `None` when the frame cannot be scored whatever the prediction (`unscored` says why).
    pub truth: Option<TruthImage>,
    pub quality: Quality,
    pub unscored: Option<Unscored>,
    pub camera: Option<CameraPose>,
    /// Pose of the vehicle in the odometry frame at the image's time.
    pub odom_from_base: Option<Isometry3<f64>>,
    /// Where the vehicle was (step 11).
    pub location: Located,
    /// The labelled points the truth was drawn from, when [`EngineConfig::keep_points`].
    pub points: Option<Box<FramePoints>>,
    /// Road samples in the image with their shade from the lidar geometry
    /// ([`crate::shade::road_shade`]); `None` without the sun's direction in the lidar frame
    /// (no place, heading or vehicle frame; the sun too low) or without a road plane.
    pub road_shade: Option<Vec<ShadeSample>>,
}

type ScanResult = (Stamp, Result<ProcessedScan, Unscored>);

/// Accumulated scans that moved less than this from the frame's own (m) saw the same ground.
const STANDING_TRAVEL_M: f64 = 0.5;

/// Scans held back at most while the camera's calibration is not yet known (without a vehicle
/// frame, "forward" comes from the camera); past this they go on with the lidar's own x axis.
const MAX_WAITING_FOR_CAMERA: usize = 64;

/// Scans processed on the pool at most at once; past this the stream waits for the oldest.
const MAX_IN_FLIGHT: usize = 8;

/// Frames whose truth images are drawn on the pool at most at once; past this the stream
/// waits for the oldest.
const MAX_DRAWING: usize = 4;

/// What drawing a frame's truth image gives.
type Drawn = (
    TruthImage,
    Quality,
    Option<Box<FramePoints>>,
    Option<Vec<ShadeSample>>,
);

/// A frame on its way out: every field but its truth set on the stream's thread (so nothing
/// depends on thread timing), its truth image being drawn on the pool.
#[derive(Debug)]
struct Drawing {
    frame: FrameTruth,
    image: Option<std::sync::mpsc::Receiver<Drawn>>,
}

/// Everything drawing one frame's truth image needs, owned, for the pool.
struct DrawJob {
    params: Params,
    calibration: FrameCalibration,
    odom_from_lidar_at_frame: Option<Isometry3<f64>>,
    scans: Vec<Arc<ProcessedScan>>,
    reference: usize,
    stamp: Stamp,
    keep_points: bool,
    largest_pose_gap_s: Option<f64>,
    /// Unit direction to the sun in the lidar frame, for the road's shade.
    sun_in_lidar: Option<Vector3<f64>>,
}

impl DrawJob {
    fn draw(self) -> Drawn {
        let build = Build {
            params: &self.params,
            calibration: &self.calibration,
            odom_from_lidar_at_frame: self.odom_from_lidar_at_frame,
        };
        let scans: Vec<&ProcessedScan> = self.scans.iter().map(AsRef::as_ref).collect();
        let mut points = self.keep_points.then(Box::<FramePoints>::default);
        let (truth, mut quality) = frame::truth_image_with_points(
            &build,
            &scans,
            self.reference,
            self.stamp,
            points.as_deref_mut(),
        );
        quality.largest_pose_gap_s = self.largest_pose_gap_s;
        let shade = self.sun_in_lidar.and_then(|sun| {
            crate::shade::road_shade(
                scans[self.reference],
                sun,
                &self.calibration.camera,
                &self.calibration.camera_from_lidar,
                &self.params.conditions,
            )
        });
        (truth, quality, points, shade)
    }
}

/// The streaming pipeline.
#[derive(Debug)]
pub struct Engine {
    config: EngineConfig,
    tf: StaticTransforms,
    poses: PoseTrack,
    base_frame: Option<String>,
    camera_info: Option<CameraInfo>,
    raw_scans: VecDeque<PointCloud>,
    /// Scans being processed on the rayon pool, oldest first.
    in_flight: VecDeque<(Stamp, std::sync::mpsc::Receiver<ScanResult>)>,
    scans: VecDeque<Arc<ProcessedScan>>,
    scan_failure: Option<(Stamp, Unscored)>,
    frames: VecDeque<FrameInput>,
    /// Frames going out, oldest first.
    drawing: VecDeque<Drawing>,
    /// The newest stamp of any message.
    clock: Stamp,
    /// The newest stamp of a scan, an image or another topic's message: how far the data
    /// have come, when the pose topics are read ahead of them ([`Self::pose_lookahead_s`]).
    data_clock: Stamp,
    /// No more pose messages will come (the cursor reading them ahead is at the end): nothing
    /// waits for the look-ahead any more.
    poses_done: bool,
    /// The most scans waiting raw (not yet processed) and frames waiting for their truth at
    /// once so far: the stream's working set ([`Self::peak_waiting`]).
    peak_waiting: (usize, usize),
    scans_processed: u64,
    geolocator: Geolocator,
}

impl Engine {
    /// A new engine.
    #[must_use]
    pub fn new(config: EngineConfig) -> Self {
        let base_frame = match &config.motion {
            Motion::Tf { base_frame, .. } => Some(base_frame.clone()),
            _ => None,
        };
        Self {
            tf: StaticTransforms::new(),
            poses: PoseTrack::new(),
            base_frame,
            camera_info: None,
            raw_scans: VecDeque::new(),
            in_flight: VecDeque::new(),
            scans: VecDeque::new(),
            scan_failure: None,
            frames: VecDeque::new(),
            drawing: VecDeque::new(),
            clock: Stamp(i64::MIN),
            data_clock: Stamp(i64::MIN),
            poses_done: false,
            peak_waiting: (0, 0),
            scans_processed: 0,
            geolocator: Geolocator::new(config.params.geolocation.clone()),
            config,
        }
    }

    /// Scans processed so far.
    #[must_use]
    pub fn scans_processed(&self) -> u64 {
        self.scans_processed
    }

    /// The calibration the frames were projected with, as stable text: the camera's size,
    /// distortion model and K, D, R, P, and every fixed transform (for provenance hashes).
    #[must_use]
    pub fn calibration_text(&self) -> String {
        let mut text = match &self.camera_info {
            Some(c) => format!(
                "camera {} {}x{} {:?} D {:?} K {:?} R {:?} P {:?}\n",
                c.frame_id, c.width, c.height, c.distortion_model, c.d, c.k, c.r, c.p
            ),
            None => "camera none\n".to_owned(),
        };
        for line in self.tf.describe() {
            text.push_str(&line);
            text.push('\n');
        }
        text
    }

    /// The most scans that waited raw for their poses, and frames that waited for their
    /// truth, at one time so far: what the stream holds beside the scan window. With the poses
    /// read ahead ([`Self::pose_lookahead_s`]) both stay near zero and a few sweeps; read with
    /// the scans, a scan waits for the look-ahead's poses (~40 of a 10 Hz lidar).
    #[must_use]
    pub fn peak_waiting(&self) -> (usize, usize) {
        self.peak_waiting
    }

    /// Scans and frames held right now (for memory checks).
    #[must_use]
    pub fn held(&self) -> (usize, usize, usize) {
        (
            self.raw_scans.len() + self.in_flight.len() + self.scans.len(),
            self.frames.len() + self.drawing.len(),
            self.poses.len(),
        )
    }

    /// How far ahead of the scans and images the pose topics (odometry, GNSS, TF) may be
    /// pushed: the path look-ahead a scan waits for (0 without motion). A scan then finds
    /// its future poses already there and is processed as it comes, instead of waiting,
    /// raw, for the stream to bring them; frames wait only for their future scans. The
    /// truth is the same: what a scan or frame uses is bounded by its own stamp, not by how
    /// far the stream has come.
    #[must_use]
    pub fn pose_lookahead_s(&self) -> f64 {
        if self.uses_motion() {
            self.config.params.walk.lookahead_s
        } else {
            0.0
        }
    }

    /// The pose topics, read ahead, are at their end: a scan or frame waiting for poses or
    /// fixes to come would wait for nothing, so only the data's own waits remain.
    pub fn poses_finished(&mut self, out: &mut Vec<FrameTruth>) {
        self.poses_done = true;
        self.advance(out, false);
    }

    fn tick(&mut self, t: Stamp) {
        self.clock = self.clock.max(t);
    }

    /// A scan, an image or another topic's message.
    fn tick_data(&mut self, t: Stamp) {
        self.tick(t);
        self.data_clock = self.data_clock.max(t);
    }

    /// `/tf_static` transforms, or `/tf` transforms (the odometry edge goes to the pose
    /// track when motion comes from TF; every other edge is taken as fixed).
    pub fn push_transforms(&mut self, transforms: &[StampedTransform], out: &mut Vec<FrameTruth>) {
        for t in transforms {
            if let Motion::Tf {
                odom_frame,
                base_frame,
            } = &self.config.motion
                && !t.is_static
                && t.parent_frame.trim_start_matches('/') == odom_frame
                && t.child_frame.trim_start_matches('/') == base_frame
            {
                if self.poses.push(t.stamp, t.parent_from_child) {
                    self.geolocator
                        .push_odometry_sample(t.stamp, &t.parent_from_child);
                }
            } else {
                self.tf.insert(t);
            }
            self.tick(t.stamp);
        }
        self.advance(out, false);
    }

    /// An odometry message (used when motion comes from odometry).
    pub fn push_odometry(&mut self, odometry: &Odometry, out: &mut Vec<FrameTruth>) {
        if self.config.motion == Motion::Odometry {
            if self.base_frame.is_none() {
                self.base_frame = Some(odometry.child_frame_id.trim_start_matches('/').to_owned());
            }
            if self.poses.push(odometry.stamp, odometry.pose) {
                self.geolocator
                    .push_odometry_sample(odometry.stamp, &odometry.pose);
            }
        }
        self.tick(odometry.stamp);
        self.advance(out, false);
    }

    /// A GNSS fix.
    pub fn push_gnss(&mut self, fix: &GnssFix, out: &mut Vec<FrameTruth>) {
        self.geolocator.push_fix(fix);
        self.tick(fix.stamp);
        self.advance(out, false);
    }

    /// The camera's calibration (the latest one is used).
    pub fn push_camera_info(&mut self, info: &CameraInfo) {
        self.camera_info = Some(info.clone());
    }

    /// A lidar sweep.
    pub fn push_scan(&mut self, cloud: PointCloud, out: &mut Vec<FrameTruth>) {
        self.tick_data(cloud.stamp);
        self.raw_scans.push_back(cloud);
        self.advance(out, false);
        self.note_waiting();
    }

    fn note_waiting(&mut self) {
        let (scans, frames) = self.peak_waiting;
        self.peak_waiting = (
            scans.max(self.raw_scans.len()),
            frames.max(self.frames.len()),
        );
    }

    /// A camera image.
    pub fn push_frame(&mut self, frame: FrameInput, out: &mut Vec<FrameTruth>) {
        self.tick_data(frame.stamp);
        self.frames.push_back(frame);
        self.advance(out, false);
        self.note_waiting();
    }

    /// Advances the clock without data (e.g. other topics of the recording).
    pub fn push_clock(&mut self, t: Stamp, out: &mut Vec<FrameTruth>) {
        self.tick_data(t);
        self.advance(out, false);
    }

    /// The end of the recording: everything pending comes out.
    pub fn finish(&mut self, out: &mut Vec<FrameTruth>) {
        self.advance(out, true);
    }

    /// The smallest lidar road pixel count a frame is scored with.
    #[must_use]
    pub fn min_road_pixels(&self) -> usize {
        let score = &self.config.params.score;
        if self.uses_motion() {
            score.min_lidar_road_pixels
        } else {
            score.min_lidar_road_pixels_single_scan
        }
    }

    /// The lowest lidar road pixel count any frame of this engine may be scored with.
    #[must_use]
    pub fn min_road_pixels_floor(&self) -> usize {
        let score = &self.config.params.score;
        score
            .min_lidar_road_pixels
            .min(score.min_lidar_road_pixels_single_scan)
    }

    /// [`Self::min_road_pixels`] for a frame: a frame whose accumulated scans all stood where
    /// its own did (the vehicle stopped) has no more truth than its own scan, and is held to
    /// the single-scan count.
    fn min_road_pixels_for(&self, quality: &Quality) -> usize {
        let score = &self.config.params.score;
        if !self.uses_motion() || quality.accumulated_travel_m < STANDING_TRAVEL_M {
            score.min_lidar_road_pixels_single_scan
        } else {
            score.min_lidar_road_pixels
        }
    }

    fn uses_motion(&self) -> bool {
        self.config.motion != Motion::None
    }

    fn sweep_period_s(&self) -> f64 {
        let n = self.scans.len();
        if n >= 2 {
            let span = self.scans[n - 1].stamp.seconds_since(self.scans[0].stamp);
            if span > 0.0 {
                return span / (n - 1) as f64;
            }
        }
        self.config.params.sensor.sweep_period_s
    }

    fn advance(&mut self, out: &mut Vec<FrameTruth>, finished: bool) {
        let lookahead = if self.poses_done {
            0.0
        } else {
            self.pose_lookahead_s()
        };
        while let Some(cloud) = self.raw_scans.front() {
            if !finished && self.clock.seconds_since(cloud.stamp) < lookahead {
                break;
            }
            if !finished
                && self.raw_scans.len() <= MAX_WAITING_FOR_CAMERA
                && self.waits_for_camera(&cloud.frame_id)
            {
                break;
            }
            let Some(cloud) = self.raw_scans.pop_front() else {
                break;
            };
            self.dispatch_scan(cloud);
        }
        // Scans come off the pool only where the stream says (a frame going out, too many in
        // flight, the end), never because one happened to finish: what the scan window holds,
        // and so each frame's truth, must not depend on thread timing.
        if finished {
            self.collect_scans(true);
        }
        let future = self.config.params.accumulate.future_scans;
        let period = self.sweep_period_s();
        // The frame's future scans are in once the data are that far past it, however far
        // ahead the poses are (the same point of the stream when they are not).
        let data_wait = (future as f64 + 2.0) * period;
        let wait = if self.poses_done {
            0.0
        } else {
            (lookahead + data_wait).max(self.config.params.geolocation.max_interpolation_gap_s)
        };
        while let Some(frame) = self.frames.front() {
            // A frame goes out at a fixed point of the stream — once the recording's clock is
            // `wait` past its stamp (its future scans, the path look-ahead and the GNSS
            // interpolation gap are all in by then) — never earlier because the pool happened
            // to finish its scans sooner: what the geolocator has seen at that point, and so
            // the frame's position, must not depend on thread timing.
            let ready = finished
                || (self.clock.seconds_since(frame.stamp) > wait
                    && self.data_clock.seconds_since(frame.stamp) > data_wait);
            if !ready {
                break;
            }
            // Wait for the scans this frame can use (the nearest and its future scans, with
            // half a sweep to spare), not for the newest: the pool goes on with those while
            // this frame is drawn.
            let through = Stamp(
                frame
                    .stamp
                    .ns()
                    .saturating_add(((future as f64 + 1.5) * period * 1e9) as i64),
            );
            if finished {
                self.collect_scans(true);
            } else {
                self.collect_through(through);
            }
            let Some(frame) = self.frames.pop_front() else {
                break;
            };
            let drawing = self.start_frame(&frame, through);
            self.drawing.push_back(drawing);
            if self.drawing.len() > MAX_DRAWING {
                self.emit_one(out, true);
            }
        }
        while self.emit_one(out, finished) {}
        self.prune();
    }

    /// Hands on the oldest frame going out once its truth image is drawn (`block`: waits for
    /// it); false when there is none or it is not drawn yet.
    fn emit_one(&mut self, out: &mut Vec<FrameTruth>, block: bool) -> bool {
        let Some(front) = self.drawing.front() else {
            return false;
        };
        let drawn = match &front.image {
            None => None,
            Some(rx) => match crate::jobs::receive(rx, block) {
                Some(d) => Some(d),
                None => return false,
            },
        };
        let Some(Drawing { mut frame, .. }) = self.drawing.pop_front() else {
            return false;
        };
        match drawn {
            None => {}
            Some(Some((truth, quality, points, shade))) => {
                if quality.lidar_road_pixels < self.min_road_pixels_for(&quality) {
                    frame.unscored = Some(Unscored::TooFewLidarRoadPixels);
                }
                frame.quality = Quality {
                    pose_source: frame.quality.pose_source,
                    ..quality
                };
                frame.truth = Some(truth);
                frame.points = points;
                frame.road_shade = shade;
            }
            // The drawing panicked: the frame is lost, not the drive.
            Some(None) => frame.unscored = Some(Unscored::NoScan),
        }
        out.push(frame);
        true
    }

    fn base_from_lidar(&self, lidar_frame: &str) -> Option<Isometry3<f64>> {
        match &self.base_frame {
            Some(base) => self.tf.lookup(base, lidar_frame),
            // Without odometry naming the vehicle frame, the conventional names (REP 105) give
            // the vehicle's level and heading; a lidar mounted pitched would otherwise look for
            // the road along its own tilted axis.
            None => ["base_link", "base_footprint"]
                .iter()
                .find_map(|base| self.tf.lookup(base, lidar_frame)),
        }
    }

    /// The scored camera ← lidar, when the camera's calibration and the TF are in.
    fn camera_from_lidar(&self, lidar_frame: &str) -> Option<Isometry3<f64>> {
        let info = self.camera_info.as_ref()?;
        self.tf.lookup(&info.frame_id, lidar_frame)
    }

    /// True while a scan's "forward" would come from the camera whose calibration has not
    /// arrived yet (no vehicle frame in the TF).
    fn waits_for_camera(&self, lidar_frame: &str) -> bool {
        self.base_from_lidar(lidar_frame).is_none() && self.camera_from_lidar(lidar_frame).is_none()
    }

    /// How the lidar sits on the vehicle; `None` when motion is used but the vehicle frame is
    /// not connected to the lidar.
    fn mount(&self, lidar_frame: &str) -> Option<Mount> {
        let base_from_lidar = self.base_from_lidar(lidar_frame);
        if self.uses_motion() && base_from_lidar.is_none() {
            return None;
        }
        Some(Mount {
            base_from_lidar,
            camera_from_lidar: self.camera_from_lidar(lidar_frame),
        })
    }

    /// Starts processing a scan on the rayon pool, with a copy of the poses it needs.
    fn dispatch_scan(&mut self, cloud: PointCloud) {
        let stamp = cloud.stamp;
        let (tx, rx) = std::sync::mpsc::channel();
        match self.mount(&cloud.frame_id) {
            None => {
                let _ = tx.send((stamp, Err(Unscored::NoCalibration)));
            }
            Some(mount) => {
                let poses = self.uses_motion().then(|| self.poses.clone());
                let params = self.config.params.clone();
                let keep = self.config.keep_points;
                rayon::spawn(move || {
                    let result =
                        scan::process_mounted(&cloud, &mount, poses.as_ref(), &params, keep)
                            .map_err(|_| Unscored::NoRings);
                    let _ = tx.send((stamp, result));
                });
            }
        }
        self.in_flight.push_back((stamp, rx));
        if self.in_flight.len() > MAX_IN_FLIGHT {
            self.collect_one(true);
        }
    }

    /// Moves finished scans, in order, from the pool to the shared window; `block` waits for
    /// all of them.
    fn collect_scans(&mut self, block: bool) {
        while !self.in_flight.is_empty() {
            if !self.collect_one(block) {
                break;
            }
        }
    }

    /// Moves the scans stamped up to `last` from the pool to the shared window, waiting for
    /// them; later ones stay in flight.
    fn collect_through(&mut self, last: Stamp) {
        while self
            .in_flight
            .front()
            .is_some_and(|(stamp, _)| *stamp <= last)
        {
            self.collect_one(true);
        }
    }

    fn collect_one(&mut self, block: bool) -> bool {
        let Some((_, rx)) = self.in_flight.front() else {
            return false;
        };
        let Some(received) = crate::jobs::receive(rx, block) else {
            return false;
        };
        let Some((stamp, _)) = self.in_flight.pop_front() else {
            return false;
        };
        match received {
            Some((_, Ok(processed))) => {
                self.scans.push_back(Arc::new(processed));
                self.scans_processed += 1;
            }
            Some((_, Err(reason))) => self.scan_failure = Some((stamp, reason)),
            // The worker died (a panic in processing): the scan is lost, not the drive.
            None => self.scan_failure = Some((stamp, Unscored::NoRings)),
        }
        true
    }

    /// A frame going out: everything but its truth image now, the image on the pool.
    /// `through`: the last stamp of the scans the frame may use.
    fn start_frame(&self, frame: &FrameInput, through: Stamp) -> Drawing {
        let mut result = FrameTruth {
            index: frame.index,
            stamp: frame.stamp,
            truth: None,
            quality: Quality::default(),
            unscored: None,
            camera: None,
            odom_from_base: self
                .poses
                .at(frame.stamp, self.config.params.deskew.max_pose_gap_s),
            location: self.geolocator.locate(frame.stamp),
            points: None,
            road_shade: None,
        };
        result.quality.pose_source = Some(match self.config.motion {
            Motion::Odometry => PoseSource::Odometry,
            Motion::Tf { .. } => PoseSource::Tf,
            Motion::None => PoseSource::None,
        });
        let image = match self.try_frame(frame, through, &mut result) {
            Ok(job) => {
                let (tx, rx) = std::sync::mpsc::channel();
                rayon::spawn(move || {
                    let _ = tx.send(job.draw());
                });
                Some(rx)
            }
            Err(reason) => {
                result.unscored = Some(reason);
                None
            }
        };
        Drawing {
            frame: result,
            image,
        }
    }

    fn try_frame(
        &self,
        frame: &FrameInput,
        through: Stamp,
        result: &mut FrameTruth,
    ) -> Result<DrawJob, Unscored> {
        let params = &self.config.params;
        let info = self.camera_info.as_ref().ok_or(Unscored::NoCameraInfo)?;
        let camera = CameraModel::from_info(info, self.config.intrinsics)
            .map_err(|_| Unscored::NoCameraInfo)?;
        // The scans the frame may use, whatever else the window holds by now.
        let scans: Vec<Arc<ProcessedScan>> = self
            .scans
            .iter()
            .filter(|s| s.stamp <= through)
            .cloned()
            .collect();
        // Nearest processed scan.
        let reference = scans
            .iter()
            .enumerate()
            .min_by_key(|(_, s)| (s.stamp.ns() - frame.stamp.ns()).unsigned_abs())
            .map(|(i, _)| i);
        let Some(reference) = reference.filter(|&i| {
            scans[i].stamp.seconds_since(frame.stamp).abs() <= params.project.max_scan_offset_s
        }) else {
            return Err(match self.scan_failure {
                Some((t, reason))
                    if t.seconds_since(frame.stamp).abs() <= params.project.max_scan_offset_s =>
                {
                    reason
                }
                _ => Unscored::NoScan,
            });
        };
        let lidar_frame = scans[reference].frame_id.clone();
        let camera_frame = if info.frame_id.is_empty() {
            frame.frame_id.as_str()
        } else {
            info.frame_id.as_str()
        };
        let camera_from_lidar = self
            .tf
            .lookup(camera_frame, &lidar_frame)
            .ok_or(Unscored::NoCalibration)?;
        result.camera = self.camera_pose(camera_frame, &camera);
        let odom_from_lidar_at_frame = if self.uses_motion() {
            let base_from_lidar = self
                .base_from_lidar(&lidar_frame)
                .ok_or(Unscored::NoCalibration)?;
            let pose = self
                .poses
                .at(frame.stamp, params.deskew.max_pose_gap_s)
                .ok_or(Unscored::NoPose)?;
            Some(pose * base_from_lidar)
        } else {
            None
        };
        let calibration = FrameCalibration {
            camera,
            camera_from_lidar,
        };
        let largest_pose_gap_s = if self.uses_motion() {
            let span = params.sensor.sweep_period_s;
            let from = Stamp(
                frame.stamp.ns()
                    - ((params.accumulate.past_scans as f64 + 1.0) * span * 1e9) as i64,
            );
            let to = Stamp(
                frame.stamp.ns()
                    + ((params.accumulate.future_scans as f64 + 1.0) * span * 1e9) as i64,
            );
            self.poses.largest_gap_s(from, to)
        } else {
            None
        };
        let sun_in_lidar = self.sun_in_lidar(&lidar_frame, frame.stamp, &result.location);
        Ok(DrawJob {
            sun_in_lidar,
            params: params.clone(),
            calibration,
            odom_from_lidar_at_frame,
            scans,
            reference,
            stamp: frame.stamp,
            keep_points: self.config.keep_points,
            largest_pose_gap_s,
        })
    }

    /// The unit direction to the sun in the lidar frame at `stamp`: SPA from the frame's place,
    /// the vehicle's heading, the vehicle frame's mount of the lidar (the vehicle taken as
    /// level). `None` when any is unknown or the sun is too low for shade geometry.
    fn sun_in_lidar(
        &self,
        lidar_frame: &str,
        stamp: Stamp,
        location: &Located,
    ) -> Option<Vector3<f64>> {
        let (latitude, longitude, altitude) = location.position()?;
        let heading = location.heading_deg?;
        let sun = crate::conditions::sun_position(stamp, latitude, longitude, altitude)?;
        if sun.elevation_deg < self.config.params.conditions.shade_min_sun_elevation_deg {
            return None;
        }
        let base_from_lidar = self.base_from_lidar(lidar_frame)?;
        let in_vehicle = crate::shade::enu_to_vehicle(
            crate::shade::sun_enu(sun.azimuth_deg, sun.elevation_deg),
            heading,
        );
        Some(base_from_lidar.rotation.inverse() * in_vehicle)
    }

    fn camera_pose(&self, camera_frame: &str, camera: &CameraModel) -> Option<CameraPose> {
        let base = self.base_frame.as_deref()?;
        let base_from_camera = self.tf.lookup(base, camera_frame)?;
        let axis = base_from_camera.rotation * Vector3::z();
        let (hfov_deg, vfov_deg) = camera.fov_deg();
        Some(CameraPose {
            yaw_from_heading_deg: -axis.y.atan2(axis.x).to_degrees(),
            pitch_down_deg: (-axis.z).clamp(-1.0, 1.0).asin().to_degrees(),
            hfov_deg,
            vfov_deg,
        })
    }

    fn prune(&mut self) {
        let past = self.config.params.accumulate.past_scans;
        // The oldest time a frame still to come may refer to.
        // (The data's clock: poses read ahead are not data yet to come.)
        let oldest = self.frames.front().map_or(self.data_clock, |f| f.stamp);
        let first_needed = self
            .scans
            .partition_point(|s| s.stamp < oldest)
            .saturating_sub(past + 1);
        self.scans.drain(..first_needed);
        if let Some(first) = self.scans.front() {
            let keep = Stamp(first.stamp.ns() - 1_000_000_000);
            self.poses.prune_before(keep.min(oldest));
        }
        // Dead reckoning looks back over its alignment window.
        let window = self.config.params.geolocation.alignment_window_s + 1.0;
        self.geolocator
            .prune_before(Stamp(oldest.ns().saturating_sub((window * 1e9) as i64)));
    }
}
