//! One sweep, processed once (SPEC §4 steps 1–4): organised by ring, deskewed, cleaned and
//! walked. Every reference frame that needs the sweep reuses the result.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use roadtruth_types::{PointCloud, Stamp};

use crate::clean;
use crate::ground::{self, GroundPlane};
use crate::params::{Params, PathModel};
use crate::poses::{PoseTrack, yaw};
use crate::sensor::{self, RingError, Rings, SensorProfile};
use crate::walk::{self, LaneIndex, WalkSummary, label};

/// How the lidar sits on the vehicle, as far as the recording says.
#[derive(Debug, Clone, Copy, Default)]
pub struct Mount {
    /// Vehicle ← lidar, when the TF names the vehicle frame (`base_link`, or the odometry's
    /// child frame).
    pub base_from_lidar: Option<Isometry3<f64>>,
    /// The scored camera's optical frame ← lidar, when known.
    pub camera_from_lidar: Option<Isometry3<f64>>,
}

/// Where "forward" came from (SPEC §4 step 4: from the rig, never from the lidar's own axes
/// unless nothing else is known).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ForwardSource {
    /// The vehicle frame's x axis (TF: `base_link` or the odometry's child frame).
    BaseLink,
    /// The scored camera's optical axis, levelled onto the ground plane.
    Camera,
    /// The lidar's own x axis (nothing else known).
    LidarX,
}

impl ForwardSource {
    /// The name written to frames.csv.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::BaseLink => "base_link",
            Self::Camera => "camera",
            Self::LidarX => "lidar_x",
        }
    }
}

/// Where the walk's seeds came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PathSource {
    /// The recorded future path reached every ring that was walked.
    Recorded,
    /// The recorded path was too short (slow, the end of the recording) and was extended along
    /// the heading (the R = v/ω arc while turning), or the constant-turn model was used.
    Extended,
    /// No usable path (no odometry, or standing still): straight ahead along the heading.
    Heading,
}

impl PathSource {
    /// The name written to frames.csv.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Recorded => "recorded",
            Self::Extended => "extended",
            Self::Heading => "heading",
        }
    }
}

/// A sweep after steps 1–4.
#[derive(Debug, Clone)]
pub struct ProcessedScan {
    pub stamp: Stamp,
    /// The lidar's frame (the cloud's `frame_id`).
    pub frame_id: String,
    /// Points in the lidar frame at `stamp` (deskewed when `deskewed`), cleaned.
    pub points: Vec<[f32; 3]>,
    /// [`walk::label`] of each point.
    pub labels: Vec<u8>,
    /// Ascending indices of the points the walk labelled ([`label::ROAD`] or
    /// [`label::NOT_ROAD`]): the only ones every frame that accumulates this scan projects.
    pub walked: Vec<u32>,
    /// Sorted indices of the [`label::NOT_ROAD`] points beyond a walk that stopped at a curb
    /// ([`walk::walk_noting_curbs`]).
    pub beyond_curb: Vec<u32>,
    /// The cloud's intensity per point, kept only when asked ([`process_with`]); else empty.
    pub intensities: Vec<f32>,
    /// Pose of the lidar in the odometry frame at `stamp`, when known.
    pub odom_from_lidar: Option<Isometry3<f64>>,
    pub deskewed: bool,
    /// True when per-point times came from the recording (not estimated from azimuth).
    pub recorded_times: bool,
    pub walk: WalkSummary,
    pub outliers_removed: usize,
    /// The road as a plane z = a·x + b·y + c in the lidar frame, fitted to the walked points.
    pub road_plane: Option<[f64; 3]>,
    /// The ground plane fitted to the scan's low rings (sensor height and tilt).
    pub ground: Option<GroundPlane>,
    /// The path the walk was seeded from, indexed by range (the lane ahead).
    pub lane: LaneIndex,
    pub forward_source: ForwardSource,
    pub path_source: PathSource,
    /// The truth's self-check: the share of ground points in the lane ahead that the walk
    /// labels road ([`ego_lane`]); `None` when the lane ahead holds too little ground.
    pub ego_lane_coverage: Option<f64>,
    /// The sensor's angular resolution (rad): the wider of the median spacing between rings
    /// and the median spacing of returns along a ring.
    pub angular_step_rad: f64,
    pub profile: SensorProfile,
}

impl ProcessedScan {
    /// Height of a lidar-frame point above the road plane (or above the sensor's ground
    /// estimate when no road was walked).
    #[must_use]
    pub fn height_above_road(&self, p: [f32; 3]) -> Option<f64> {
        let [a, b, c] = self.road_plane?;
        Some(f64::from(p[2]) - (a * f64::from(p[0]) + b * f64::from(p[1]) + c))
    }
}

/// Processes a sweep. `base_from_lidar` places the lidar on the vehicle; `poses` is the
/// vehicle's track (`odom_from_base`), `None` without odometry.
pub fn process(
    cloud: &PointCloud,
    base_from_lidar: &Isometry3<f64>,
    poses: Option<&PoseTrack>,
    params: &Params,
) -> Result<ProcessedScan, RingError> {
    process_with(cloud, base_from_lidar, poses, params, false)
}

/// [`process`], keeping the cloud's intensities when `keep_intensities` (for exporting
/// labelled points).
pub fn process_with(
    cloud: &PointCloud,
    base_from_lidar: &Isometry3<f64>,
    poses: Option<&PoseTrack>,
    params: &Params,
    keep_intensities: bool,
) -> Result<ProcessedScan, RingError> {
    let mount = Mount {
        base_from_lidar: Some(*base_from_lidar),
        camera_from_lidar: None,
    };
    process_mounted(cloud, &mount, poses, params, keep_intensities)
}

/// [`process_with`] for a lidar whose place on the vehicle may be unknown: "forward" is then
/// the scored camera's optical axis on the ground plane, else the lidar's x axis; poses are
/// used only with a known `base_from_lidar`.
pub fn process_mounted(
    cloud: &PointCloud,
    mount: &Mount,
    poses: Option<&PoseTrack>,
    params: &Params,
    keep_intensities: bool,
) -> Result<ProcessedScan, RingError> {
    let rings = sensor::organise(cloud, &params.sensor)?;
    let profile = SensorProfile::for_rings(&rings, &params.sensor);
    let mut points: Vec<[f32; 3]> = cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let max_gap = params.deskew.max_pose_gap_s;
    let poses = poses.filter(|_| mount.base_from_lidar.is_some());
    let base_from_lidar = mount.base_from_lidar.unwrap_or_else(Isometry3::identity);
    let pose_at = |t: Stamp| {
        poses
            .and_then(|track| track.at(t, max_gap))
            .map(|b| b * base_from_lidar)
    };
    let odom_from_lidar = pose_at(cloud.stamp);
    let (times, recorded_times) = sensor::point_times(cloud, &rings, &params.sensor);
    let deskewed = params.deskew.enabled
        && match odom_from_lidar {
            Some(reference) => deskew(&mut points, &times, cloud.stamp, &reference, &pose_at),
            None => false,
        };

    let mut valid = vec![true; points.len()];
    let outliers_removed = if params.clean.outliers {
        clean::remove_outliers(&points, &rings, &mut valid, &params.clean)
    } else {
        0
    };
    if params.clean.median {
        clean::median_filter(&mut points, &rings, &valid, params.clean.median_window);
    }

    let lidar_from_base = base_from_lidar.inverse();
    let up = match mount.base_from_lidar {
        Some(_) => lidar_from_base.rotation * Vector3::z(),
        None => Vector3::z(),
    };
    let ground = ground::fit(&points, &rings, profile.ground_rings, &valid, up);
    let heights: Option<Vec<f32>> =
        ground.map(|g| points.iter().map(|&p| g.height(p) as f32).collect());
    let (forward, forward_source) = forward_in_lidar(mount, ground.as_ref());
    let planned = path_in_lidar(
        cloud.stamp,
        odom_from_lidar.as_ref(),
        &lidar_from_base,
        poses,
        params,
        (forward, ground.as_ref()),
    );
    let mut labels: Vec<u8> = valid
        .iter()
        .map(|&v| if v { label::UNKNOWN } else { label::REMOVED })
        .collect();
    let mut beyond_curb = Vec::new();
    let sweep = walk::Sweep {
        points: &points,
        rings: &rings,
        ground_rings: profile.ground_rings,
        heights: heights.as_deref(),
    };
    // No ground plane, no truth: a sweep whose low rings are missing (a recording's last,
    // truncated message: KITTI's stopped excerpt ends on 69,719 of ~111,700 points) or that
    // sees only the cars around it gives the walk nothing to tell the road by, and a walk on
    // the lowest surface the path meets ran along the boot lid of the car ahead.
    let walked = heights.is_some();
    let walk = if walked {
        walk::walk_sweep(
            &sweep,
            &planned.path,
            &params.walk,
            &mut labels,
            &mut beyond_curb,
        )
    } else {
        walk::WalkSummary::default()
    };
    // Without a walk no seed was used: the path as far as the walk would have needed it.
    let farthest_seed_m = if walked {
        walk.farthest_seed_m
    } else {
        f64::INFINITY
    };
    let path_source = match planned.recorded_reach_m {
        Some(reach) if farthest_seed_m <= reach => PathSource::Recorded,
        _ if planned.moving => PathSource::Extended,
        _ => PathSource::Heading,
    };
    let lane = LaneIndex::new(&planned.path);
    let ego_lane_coverage = heights.as_deref().and_then(|h| {
        let tolerance = params.walk.seed_height_tolerance_m as f32;
        ego_lane(
            &points,
            &rings,
            profile.ground_rings,
            &labels,
            &lane,
            h,
            |i| h[i].abs() <= tolerance,
            &params.walk,
        )
        .coverage()
    });
    let intensities = if keep_intensities {
        cloud.points.iter().map(|p| p.intensity).collect()
    } else {
        Vec::new()
    };
    let road_plane = fit_plane(&points, &labels);
    let walked = (0u32..)
        .zip(&labels)
        .filter(|&(_, &l)| l == label::ROAD || l == label::NOT_ROAD)
        .map(|(i, _)| i)
        .collect();
    Ok(ProcessedScan {
        stamp: cloud.stamp,
        frame_id: cloud.frame_id.clone(),
        points,
        labels,
        walked,
        beyond_curb,
        intensities,
        odom_from_lidar,
        deskewed,
        recorded_times,
        walk,
        outliers_removed,
        road_plane,
        ground,
        lane,
        forward_source,
        path_source,
        ego_lane_coverage,
        angular_step_rad: angular_step_rad(&rings),
        profile,
    })
}

/// The wider of the median elevation step between neighbouring rings and the median azimuth
/// step along a ring (rad).
fn angular_step_rad(rings: &Rings) -> f64 {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let between = median(
        rings
            .elevation_deg
            .windows(2)
            .map(|w| (w[1] - w[0]).abs().to_radians())
            .collect(),
    );
    let along = median(
        rings
            .rings
            .iter()
            .filter(|r| r.len() >= 8)
            .map(|r| std::f64::consts::TAU / r.len() as f64)
            .collect(),
    );
    let step = between.max(along);
    // Without a measure (a single ring), the VLP-16's 2°.
    if step > 0.0 { step } else { 2f64.to_radians() }
}

/// The vehicle's forward direction in the lidar frame, levelled onto the ground plane when
/// there is one.
fn forward_in_lidar(mount: &Mount, ground: Option<&GroundPlane>) -> (Vector3<f64>, ForwardSource) {
    let level = |v: Vector3<f64>| match ground {
        Some(g) => g.level(v),
        None => Vector3::new(v.x, v.y, 0.0).try_normalize(1e-6),
    };
    if let Some(base_from_lidar) = mount.base_from_lidar {
        let x = base_from_lidar.inverse().rotation * Vector3::x();
        return (x, ForwardSource::BaseLink);
    }
    if let Some(camera_from_lidar) = mount.camera_from_lidar
        && let Some(axis) = level(camera_from_lidar.inverse().rotation * Vector3::z())
    {
        return (axis, ForwardSource::Camera);
    }
    (
        level(Vector3::x()).unwrap_or_else(Vector3::x),
        ForwardSource::LidarX,
    )
}

/// What the ego-lane check counted ([`ego_lane`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneCheck {
    /// Ground points of the walked rings in the lane ahead.
    pub ground: usize,
    /// … of which the walk labels road.
    pub road: usize,
    /// Where the check ended (m): its far limit, or the first obstacle in the lane.
    pub to_m: f64,
}

impl LaneCheck {
    /// `road / ground`, or `None` below 20 ground points (too little to judge).
    #[must_use]
    pub fn coverage(&self) -> Option<f64> {
        (self.ground >= 20).then(|| self.road as f64 / self.ground as f64)
    }
}

/// Lowest and highest point above the ground that stands in the lane as an obstacle (m): lower
/// is the road's own relief, higher is a bridge or a sign the vehicle drives under.
const OBSTACLE_HEIGHT_M: (f32, f32) = (0.3, 2.5);

/// The truth's self-check over one sweep: of the points of the walked rings that `is_ground`
/// calls ground and that lie in the lane ahead (within `lane_half_width_m` of the path, from
/// `lane_check_from_m` to `lane_check_to_m` or the first obstacle standing in the lane),
/// how many the walk labels road. `heights` are the points' heights above the ground plane.
#[allow(
    clippy::too_many_arguments,
    reason = "the sweep, its labels and its lane"
)]
pub fn ego_lane(
    points: &[[f32; 3]],
    rings: &Rings,
    ground_rings: usize,
    labels: &[u8],
    lane: &LaneIndex,
    heights: &[f32],
    is_ground: impl Fn(usize) -> bool,
    params: &crate::params::WalkParams,
) -> LaneCheck {
    let in_lane = |p: [f32; 3]| {
        lane.offset_m(p)
            .is_some_and(|o| o <= params.lane_half_width_m)
    };
    let rho = |p: [f32; 3]| (f64::from(p[0]).powi(2) + f64::from(p[1]).powi(2)).sqrt();
    // The first obstacle: any return in the lane standing clear of the road.
    let mut to_m = params.lane_check_to_m;
    for (i, &p) in points.iter().enumerate() {
        let h = heights[i];
        if labels[i] == label::REMOVED || h < OBSTACLE_HEIGHT_M.0 || h > OBSTACLE_HEIGHT_M.1 {
            continue;
        }
        let r = rho(p);
        if r >= params.own_body_m && r < to_m && in_lane(p) {
            to_m = r;
        }
    }
    let mut check = LaneCheck {
        to_m,
        ..LaneCheck::default()
    };
    for ring in rings.rings.iter().take(ground_rings) {
        for &i in ring {
            let i = i as usize;
            let p = points[i];
            let r = rho(p);
            if labels[i] == label::REMOVED
                || r < params.lane_check_from_m
                || r > to_m
                || !is_ground(i)
                || !in_lane(p)
            {
                continue;
            }
            check.ground += 1;
            check.road += usize::from(labels[i] == label::ROAD);
        }
    }
    check
}

/// Moves every point to where it would be at the sweep's stamp (the paper's eq. 1), from the
/// lidar's pose at the point's own time. Poses are evaluated on a fine grid of times (the
/// vehicle moves < 5 mm between grid steps at 10 m/s), not per point.
fn deskew(
    points: &mut [[f32; 3]],
    times: &[f32],
    stamp: Stamp,
    reference: &Isometry3<f64>,
    pose_at: &impl Fn(Stamp) -> Option<Isometry3<f64>>,
) -> bool {
    const STEPS: usize = 256;
    let (lo, hi) = times
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &t| {
            (l.min(t), h.max(t))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return false;
    }
    let span = f64::from(hi - lo).max(1e-9);
    let reference_inv = reference.inverse();
    let mut grid: Vec<Isometry3<f32>> = Vec::with_capacity(STEPS + 1);
    for k in 0..=STEPS {
        let dt = f64::from(lo) + span * k as f64 / STEPS as f64;
        let t = Stamp(stamp.ns() + (dt * 1e9).round() as i64);
        let Some(pose) = pose_at(t) else { return false };
        grid.push(nalgebra::convert(reference_inv * pose));
    }
    // The nearest grid step: t ≥ lo, so adding ½ and truncating rounds (no libm call).
    let per_s = STEPS as f64 / span;
    for (p, &t) in points.iter_mut().zip(times) {
        let k = ((f64::from(t - lo) * per_s + 0.5) as usize).min(STEPS);
        let q = grid[k] * Point3::new(p[0], p[1], p[2]);
        *p = [q.x, q.y, q.z];
    }
    true
}

/// The walk's seed path and what it was made of.
struct PlannedPath {
    /// Lidar frame at the scan's stamp, ordered from now on.
    path: Vec<[f64; 3]>,
    /// How far (horizontally, from the lidar) the recorded part reaches; `None` without one.
    recorded_reach_m: Option<f64>,
    /// The vehicle moves (the path is more than the heading).
    moving: bool,
}

/// Points of a straight or bent extension, this far apart (m) …
const STEP_M: f64 = 0.25;
/// … this many (100 m).
const STEPS: u32 = 400;
/// A recorded path shorter than this is standing still (m).
const STANDING_M: f64 = 0.5;
/// The tightest bend an extension follows (1/m): R = 5 m.
const MAX_CURVATURE: f64 = 0.2;

/// The vehicle's path ahead, in the lidar frame at `stamp`: the recorded future path (or the
/// constant-turn circle), extended along the heading where it is too short to reach the far
/// rings; without poses, straight ahead along `forward` on the ground.
fn path_in_lidar(
    stamp: Stamp,
    odom_from_lidar: Option<&Isometry3<f64>>,
    lidar_from_base: &Isometry3<f64>,
    poses: Option<&PoseTrack>,
    params: &Params,
    (forward, ground): (Vector3<f64>, Option<&GroundPlane>),
) -> PlannedPath {
    let to_lidar = |p: Point3<f64>| {
        let q = lidar_from_base * p;
        [q.x, q.y, q.z]
    };
    let mut path = Vec::new();
    let (Some(reference), Some(track)) = (odom_from_lidar, poses) else {
        // Straight ahead from the sensor's foot, on the ground plane (or in the lidar's xy
        // plane without one).
        let foot = ground.map_or_else(Vector3::zeros, GroundPlane::foot);
        for k in 1..=STEPS {
            let q = foot + forward * (f64::from(k) * STEP_M);
            path.push([q.x, q.y, q.z]);
        }
        return PlannedPath {
            path,
            recorded_reach_m: None,
            moving: false,
        };
    };
    let base_from_odom = (reference * lidar_from_base).inverse();
    match params.walk.path {
        PathModel::RecordedFuture => {
            let end = Stamp(stamp.ns() + (params.walk.lookahead_s * 1e9) as i64);
            let recorded: Vec<(Stamp, Point3<f64>, UnitQuaternion<f64>)> = track
                .between(stamp, end)
                .map(|(t, pose)| {
                    let b = base_from_odom * pose;
                    (*t, Point3::from(b.translation.vector), b.rotation)
                })
                .collect();
            let mut reach: f64 = 0.0;
            for (_, p, _) in &recorded {
                let q = to_lidar(*p);
                reach = reach.max(q[0].hypot(q[1]));
                path.push(q);
            }
            let first = recorded.first().map_or(Point3::origin(), |r| r.1);
            let (last_t, last, last_rotation) = recorded.last().copied().unwrap_or((
                stamp,
                Point3::origin(),
                UnitQuaternion::identity(),
            ));
            let moving = (last - first).norm() >= STANDING_M;
            // The heading at the path's end, and how fast it turns there (per metre).
            let heading = last_rotation * Vector3::x();
            let window_start = Stamp(last_t.ns() - (params.walk.heading_window_s * 1e9) as i64);
            let curvature = recorded
                .iter()
                .find(|(t, _, _)| *t >= window_start)
                .filter(|_| moving)
                .and_then(|(_, p, r)| {
                    let travelled = (last - p).norm();
                    (travelled > 0.3).then(|| {
                        let turn = crate::sensor::wrap_pi((yaw(&last_rotation) - yaw(r)) as f32);
                        (f64::from(turn) / travelled).clamp(-MAX_CURVATURE, MAX_CURVATURE)
                    })
                })
                .unwrap_or(0.0);
            extend_along(last, heading, curvature, &to_lidar, &mut path);
            PlannedPath {
                path,
                recorded_reach_m: Some(reach),
                moving,
            }
        }
        PathModel::ConstantTurn => {
            let dt = 0.1;
            let before = track.at(Stamp(stamp.ns() - (dt * 1e9) as i64), 1.0);
            let after = track.at(Stamp(stamp.ns() + (dt * 1e9) as i64), 1.0);
            let (v, omega) = match (before, after) {
                (Some(a), Some(b)) => (
                    (b.translation.vector - a.translation.vector).norm() / (2.0 * dt),
                    f64::from(crate::sensor::wrap_pi(
                        (yaw(&b.rotation) - yaw(&a.rotation)) as f32,
                    )) / (2.0 * dt),
                ),
                _ => (0.0, 0.0),
            };
            // R = v/ω: the circle through the vehicle, tangent to its heading.
            let curvature = if v < 0.1 { 0.0 } else { omega / v };
            extend_along(
                Point3::origin(),
                Vector3::x(),
                curvature.clamp(-MAX_CURVATURE, MAX_CURVATURE),
                &to_lidar,
                &mut path,
            );
            PlannedPath {
                path,
                recorded_reach_m: None,
                moving: v >= 0.1,
            }
        }
    }
}

/// Extends a path (vehicle frame) from `from` along `heading`, bending by `curvature` (1/m,
/// positive to the left) on the level.
fn extend_along(
    from: Point3<f64>,
    heading: Vector3<f64>,
    curvature: f64,
    to_lidar: &impl Fn(Point3<f64>) -> [f64; 3],
    out: &mut Vec<[f64; 3]>,
) {
    let h = Vector3::new(heading.x, heading.y, 0.0)
        .try_normalize(1e-6)
        .unwrap_or_else(Vector3::x);
    let left = Vector3::new(-h.y, h.x, 0.0);
    for k in 1..=STEPS {
        let s = f64::from(k) * STEP_M;
        let (ahead, side) = if curvature.abs() < 1e-4 {
            (s, 0.0)
        } else {
            let th = s * curvature;
            (th.sin() / curvature, (1.0 - th.cos()) / curvature)
        };
        out.push(to_lidar(from + h * ahead + left * side));
    }
}

/// Least-squares plane z = a·x + b·y + c through the road points.
fn fit_plane(points: &[[f32; 3]], labels: &[u8]) -> Option<[f64; 3]> {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    let mut n = 0usize;
    for (p, &l) in points.iter().zip(labels) {
        if l != label::ROAD {
            continue;
        }
        let v = Vector3::new(f64::from(p[0]), f64::from(p[1]), 1.0);
        m += v * v.transpose();
        rhs += v * f64::from(p[2]);
        n += 1;
    }
    if n < 10 {
        return None;
    }
    let s = m.lu().solve(&rhs)?;
    Some([s.x, s.y, s.z])
}
