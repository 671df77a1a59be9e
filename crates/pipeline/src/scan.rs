//! One sweep, processed once (SPEC §4 steps 1–4): organised by ring, deskewed, cleaned and
//! walked. Every reference frame that needs the sweep reuses the result.

use nalgebra::{Isometry3, Point3, Vector3};
use roadtruth_types::{PointCloud, Stamp};

use crate::clean;
use crate::params::{Params, PathModel};
use crate::poses::{PoseTrack, yaw};
use crate::sensor::{self, RingError, SensorProfile};
use crate::walk::{self, WalkSummary, label};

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
    let rings = sensor::organise(cloud, &params.sensor)?;
    let profile = SensorProfile::for_cloud(rings.rings.len(), &params.sensor);
    let mut points: Vec<[f32; 3]> = cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let max_gap = params.deskew.max_pose_gap_s;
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
    let path = path_in_lidar(
        cloud.stamp,
        odom_from_lidar.as_ref(),
        &lidar_from_base,
        poses,
        params,
    );
    let mut labels: Vec<u8> = valid
        .iter()
        .map(|&v| if v { label::UNKNOWN } else { label::REMOVED })
        .collect();
    let mut beyond_curb = Vec::new();
    let walk = walk::walk_noting_curbs(
        &points,
        &rings,
        profile.ground_rings,
        &path,
        &params.walk,
        &mut labels,
        &mut beyond_curb,
    );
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
        profile,
    })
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
    for (p, &t) in points.iter_mut().zip(times) {
        let k = ((f64::from(t - lo) / span * STEPS as f64).round() as usize).min(STEPS);
        let q = grid[k] * Point3::new(p[0], p[1], p[2]);
        *p = [q.x, q.y, q.z];
    }
    true
}

/// The vehicle's path ahead, in the lidar frame at `stamp`.
fn path_in_lidar(
    stamp: Stamp,
    odom_from_lidar: Option<&Isometry3<f64>>,
    lidar_from_base: &Isometry3<f64>,
    poses: Option<&PoseTrack>,
    params: &Params,
) -> Vec<[f64; 3]> {
    let to_lidar = |p: Point3<f64>| {
        let q = lidar_from_base * p;
        [q.x, q.y, q.z]
    };
    let straight = |from: Point3<f64>, dir: Vector3<f64>, out: &mut Vec<[f64; 3]>| {
        for k in 1..=400 {
            out.push(to_lidar(from + dir * (f64::from(k) * 0.25)));
        }
    };
    let mut path = Vec::new();
    let (Some(reference), Some(track)) = (odom_from_lidar, poses) else {
        straight(Point3::origin(), Vector3::x(), &mut path);
        return path;
    };
    let base_from_odom = (reference * lidar_from_base).inverse();
    match params.walk.path {
        PathModel::RecordedFuture => {
            let end = Stamp(stamp.ns() + (params.walk.lookahead_s * 1e9) as i64);
            let mut last = Point3::origin();
            for (_, pose) in track.between(stamp, end) {
                let p = base_from_odom * Point3::from(pose.translation.vector);
                path.push(to_lidar(p));
                last = p;
            }
            // Slow or stopped: the recorded path ends before the far rings; go on straight
            // ahead along the vehicle's heading at the end of the path.
            let heading = track
                .at(end, f64::INFINITY)
                .or_else(|| track.at(track.last_stamp().unwrap_or(stamp), f64::INFINITY))
                .map_or(Vector3::x(), |pose| {
                    (base_from_odom.rotation * pose.rotation) * Vector3::x()
                });
            straight(last, heading, &mut path);
        }
        PathModel::ConstantTurn => {
            let dt = 0.1;
            let before = track.at(Stamp(stamp.ns() - (dt * 1e9) as i64), 1.0);
            let after = track.at(Stamp(stamp.ns() + (dt * 1e9) as i64), 1.0);
            let omega = match (before, after) {
                (Some(a), Some(b)) => {
                    crate::sensor::wrap_pi((yaw(&b.rotation) - yaw(&a.rotation)) as f32) as f64
                        / (2.0 * dt)
                }
                _ => 0.0,
            };
            let v = match (before, after) {
                (Some(a), Some(b)) => {
                    (b.translation.vector - a.translation.vector).norm() / (2.0 * dt)
                }
                _ => 0.0,
            };
            if omega.abs() < 1e-3 || v < 0.1 {
                straight(Point3::origin(), Vector3::x(), &mut path);
            } else {
                // R = v/ω: the circle through the vehicle, tangent to its heading.
                let r = v / omega;
                for k in 1..=400 {
                    let s = f64::from(k) * 0.25;
                    let th = s / r;
                    path.push(to_lidar(Point3::new(
                        r * th.sin(),
                        r * (1.0 - th.cos()),
                        0.0,
                    )));
                }
            }
        }
    }
    path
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
