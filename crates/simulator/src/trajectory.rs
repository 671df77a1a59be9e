//! The ego vehicle's motion and its motion sensors: the exact path around the loop with a
//! speed profile, poses at any time, wheel + gyro odometry that drifts, the IMU, and GNSS with
//! noise and an outage under the car park's roof.
//!
//! `base_link` stands on the road under the vehicle's centre, x forward, y left, z up. The
//! road is flat, so the true pose has only a heading.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::raycast::Solid;
use crate::rng::{Noise, Stream};
use crate::scene::{RoundedRect, Scene, car};

/// How the vehicle drives.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DrivingParams {
    /// Offset of the lane from the road's centre line (m, negative = inside the loop: the
    /// left lane when driving anticlockwise, as in Australia).
    pub lane_offset_m: f64,
    /// Top speed (m/s).
    pub max_speed_m_s: f64,
    pub accel_m_s2: f64,
    pub brake_m_s2: f64,
    /// Lateral acceleration allowed in the corners (m/s²).
    pub lateral_m_s2: f64,
    /// Arc length of the stop line along the lane (m) and how long the vehicle waits (s).
    /// A queue stop (`drive::StopParams::at_s`) moves this line to where the queue stands.
    pub stop_at_m: f64,
    pub stop_s: f64,
    /// Arc length of a final stop along the lane (m): the vehicle stops there and stays
    /// stopped to the end of the drive (`drive::StopParams::at_end_s` places it). `None`: no
    /// final stop.
    #[serde(default)]
    pub end_stop_at_m: Option<f64>,
}

impl Default for DrivingParams {
    fn default() -> Self {
        Self {
            lane_offset_m: -1.9,
            max_speed_m_s: 12.0,
            accel_m_s2: 1.5,
            brake_m_s2: 2.0,
            lateral_m_s2: 2.0,
            stop_at_m: 120.0,
            stop_s: 3.0,
            end_stop_at_m: None,
        }
    }
}

/// The speed profile is integrated on this grid; between samples the acceleration is
/// constant, so the position at any time is exact for the profile.
pub const PROFILE_DT_S: f64 = 0.01;

/// The vehicle's state at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Arc length along the lane (m, growing past one lap).
    pub s_m: f64,
    pub speed_m_s: f64,
    pub accel_m_s2: f64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Curvature of the path (1/m, positive turning left).
    pub curvature: f64,
}

/// The exact path of the vehicle over a drive.
#[derive(Debug, Clone)]
pub struct Trajectory {
    lane: RoundedRect,
    /// (arc length, speed, acceleration) at each profile step.
    profile: Vec<(f64, f64, f64)>,
    stops: Vec<PlannedStop>,
    queues: Vec<Queue>,
}

/// A stop the planned vehicle reaches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedStop {
    /// The stop's arc length along the lane (m; the vehicle stands within 2 cm before it).
    pub at_m: f64,
    /// How long it waits (s; infinite for the final stop).
    pub wait_s: f64,
    /// Drive time its wait begins (s).
    pub start_s: f64,
}

/// A queue of stationary cars ahead of one stop.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Queue {
    /// The ego's arc length at the stop (m).
    stop_m: f64,
    /// Drive time the standstill begins (s).
    start_s: f64,
    /// After the wait the queue drives off ahead of the ego (false at the final stop).
    drives_off: bool,
}

/// Below this speed (m/s) the vehicle counts as stationary.
pub const STATIONARY_M_S: f64 = 0.05;
/// Cars in a queue.
pub const QUEUE_CARS: usize = 3;
/// From the ego's front bumper to the nearest queue car's rear at the stop (m).
pub const QUEUE_GAP_M: f64 = 6.0;
/// Between one queue car's front and the next one's rear (m).
pub const QUEUE_SPACING_M: f64 = 2.5;
/// The ego's front bumper ahead of `base_link` (m).
pub const EGO_FRONT_M: f64 = 2.3;
/// A car's length (m), as [`car`] builds it.
pub const CAR_LENGTH_M: f64 = 4.5;
/// When the ego drives on, each queue car moves this many metres per metre the ego drives,
/// so the queue pulls away ahead of it.
const QUEUE_DRIVE_OFF: f64 = 1.5;
/// A queue car is in the scene while its centre is less than this far ahead of the ego along
/// the lane (m): the queue appears out of sight and leaves out of the lidar's range.
const QUEUE_IN_SCENE_M: f64 = 150.0;
const QUEUE_COLOURS: [[f32; 3]; QUEUE_CARS] =
    [[0.05, 0.10, 0.35], [0.70, 0.68, 0.62], [0.60, 0.05, 0.04]];
/// The most solids [`Trajectory::traffic`] returns.
pub const MAX_TRAFFIC: usize = 6;

/// The cars that move (or stand in queues) at one time: at most [`MAX_TRAFFIC`] solids.
#[derive(Debug, Clone, Copy)]
pub struct Traffic {
    solids: [Solid; MAX_TRAFFIC],
    len: usize,
}

impl Traffic {
    fn push(&mut self, s: Solid) {
        if self.len < MAX_TRAFFIC {
            self.solids[self.len] = s;
            self.len += 1;
        }
    }

    /// The solids.
    #[must_use]
    pub fn as_slice(&self) -> &[Solid] {
        &self.solids[..self.len]
    }
}

impl Trajectory {
    /// Plans `seconds` of driving on the lane of `centerline`.
    ///
    /// The vehicle stops at the stop line (`stop_at_m`) for `stop_s`, then at the final stop
    /// (`end_stop_at_m`) for good, in the order of their arc lengths; a stop already passed
    /// more than a metre without stopping is skipped.
    #[must_use]
    pub fn plan(centerline: RoundedRect, p: &DrivingParams, seconds: f64) -> Self {
        let lane = centerline.offset(p.lane_offset_m);
        let steps = (seconds / PROFILE_DT_S).ceil() as usize + 2;
        let mut profile = Vec::with_capacity(steps);
        let mut stops = vec![(p.stop_at_m, p.stop_s)];
        if let Some(end) = p.end_stop_at_m {
            stops.push((end, f64::INFINITY));
            stops.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        let mut stop_times: Vec<Option<f64>> = vec![None; stops.len()];
        let mut next = 0;
        let (mut s, mut v) = (0.0_f64, 0.0_f64);
        let mut waited: Option<f64> = None;
        let dt = PROFILE_DT_S;
        for step in 0..steps {
            // The fastest speed from which every constraint ahead can still be met by braking.
            let mut allowed = p.max_speed_m_s;
            for i in 0..=60 {
                let ahead = f64::from(i);
                let (_, _, _, k) = lane.point_at(s + ahead);
                if k > 0.0 {
                    let limit = (p.lateral_m_s2 / k).sqrt();
                    allowed = allowed.min((limit * limit + 2.0 * p.brake_m_s2 * ahead).sqrt());
                }
            }
            while next < stops.len() && waited.is_none() && stops[next].0 - s < -1.0 {
                next += 1;
            }
            if let Some(&(stop_at_m, stop_s)) = stops.get(next) {
                let to_stop = stop_at_m - s;
                if to_stop < 0.02 && v < 0.05 {
                    allowed = 0.0;
                    if stop_times[next].is_none() {
                        stop_times[next] = Some(step as f64 * dt);
                    }
                    let w = waited.get_or_insert(0.0);
                    *w += dt;
                    if *w >= stop_s {
                        next += 1;
                        waited = None;
                    }
                } else if to_stop > 0.0 {
                    allowed = allowed.min((2.0 * p.brake_m_s2 * to_stop).sqrt());
                }
            }
            let mut a = ((allowed - v) / dt).clamp(-1.5 * p.brake_m_s2, p.accel_m_s2);
            if v + a * dt < 0.0 {
                a = -v / dt;
            }
            profile.push((s, v, a));
            s += v * dt + 0.5 * a * dt * dt;
            v = (v + a * dt).max(0.0);
        }
        let stops = stops
            .iter()
            .zip(stop_times)
            .filter_map(|(&(at_m, wait_s), t)| {
                t.map(|start_s| PlannedStop {
                    at_m,
                    wait_s,
                    start_s,
                })
            })
            .collect();
        Self {
            lane,
            profile,
            stops,
            queues: Vec::new(),
        }
    }

    /// The stops the vehicle reached, in drive order.
    #[must_use]
    pub fn stops(&self) -> &[PlannedStop] {
        &self.stops
    }

    /// Puts a queue of [`QUEUE_CARS`] stationary cars in the lane ahead of each stop the
    /// vehicle reached whose arc length is in `at_m`: the nearest car's rear [`QUEUE_GAP_M`]
    /// ahead of the ego's front bumper once it stands. Queue cars replace the moving cars in
    /// [`Trajectory::traffic`].
    #[must_use]
    pub fn with_queues(mut self, at_m: &[f64]) -> Self {
        self.queues = self
            .stops
            .iter()
            .filter(|stop| at_m.iter().any(|a| a.to_bits() == stop.at_m.to_bits()))
            .map(|stop| Queue {
                stop_m: self.state(stop.start_s).s_m,
                start_s: stop.start_s,
                drives_off: stop.wait_s.is_finite(),
            })
            .collect();
        self
    }

    /// Drive times (s) at which the stops behind queues begin.
    #[must_use]
    pub fn queue_stop_times(&self) -> Vec<f64> {
        self.queues.iter().map(|q| q.start_s).collect()
    }

    /// Intervals of drive time (start, end, s) in which the vehicle is stationary (speed
    /// below [`STATIONARY_M_S`]) for at least `min_s`, within the first `seconds`.
    #[must_use]
    pub fn stationary(&self, seconds: f64, min_s: f64) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut from: Option<f64> = None;
        let last = ((seconds / PROFILE_DT_S).round() as usize).min(self.profile.len());
        for (i, &(_, v, a)) in self.profile[..last].iter().enumerate() {
            let t = i as f64 * PROFILE_DT_S;
            // Stationary over the whole step: at rest at its start and not accelerating.
            let still = v < STATIONARY_M_S && v + a * PROFILE_DT_S < STATIONARY_M_S;
            match (still, from) {
                (true, None) => from = Some(t),
                (false, Some(f)) => {
                    if t - f >= min_s {
                        out.push((f, t));
                    }
                    from = None;
                }
                _ => {}
            }
        }
        if let Some(f) = from {
            let end = last as f64 * PROFILE_DT_S;
            if end - f >= min_s {
                out.push((f, end));
            }
        }
        out
    }

    /// The lane the vehicle follows.
    #[must_use]
    pub fn lane(&self) -> RoundedRect {
        self.lane
    }

    /// The state at `t` seconds after the start (clamped to the planned span).
    #[must_use]
    pub fn state(&self, t: f64) -> State {
        let last = self.profile.len().saturating_sub(1);
        let i = ((t / PROFILE_DT_S).floor().max(0.0) as usize).min(last);
        let tau = (t - i as f64 * PROFILE_DT_S).max(0.0);
        let (s0, v0, a) = self.profile.get(i).copied().unwrap_or((0.0, 0.0, 0.0));
        let s = s0 + v0 * tau + 0.5 * a * tau * tau;
        let (x, y, yaw, curvature) = self.lane.point_at(s);
        State {
            s_m: s,
            speed_m_s: v0 + a * tau,
            accel_m_s2: a,
            x,
            y,
            yaw,
            curvature,
        }
    }

    /// world ← base_link at `t`.
    #[must_use]
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        let st = self.state(t);
        Isometry3::from_parts(
            Translation3::new(st.x, st.y, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, st.yaw),
        )
    }

    /// The car driving ahead in the same lane, 15–25 m in front (it stops when the ego does).
    #[must_use]
    pub fn lead_car(&self, t: f64) -> Solid {
        let st = self.state(t);
        let gap = 20.0 + 5.0 * (std::f64::consts::TAU * st.s_m / 120.0).sin();
        let (x, y, yaw, _) = self.lane.point_at(st.s_m + gap);
        car(x, y, 0.0, yaw, [0.75, 0.75, 0.78])
    }

    /// Where the car cutting in is at `t`: (x, y, heading). It keeps [`CUT_IN_GAP_M`] ahead
    /// of the ego vehicle along the lane (from 3 m, pulling ahead over the first
    /// [`CUT_IN_START_S`] seconds), in the outer lane [`ADJACENT_LANE_M`] to the right,
    /// then moves into the ego lane between [`CUT_IN_START_S`] and [`cut_in_time_s`] on a
    /// smoothstep, heading into the move, and stays there.
    #[must_use]
    pub fn cut_in_pose(&self, t: f64) -> (f64, f64, f64) {
        let st = self.state(t);
        let smooth = |u: f64| {
            let u = u.clamp(0.0, 1.0);
            u * u * (3.0 - 2.0 * u)
        };
        let gap = 3.0 + (CUT_IN_GAP_M - 3.0) * smooth(t / CUT_IN_START_S);
        let u = (t - CUT_IN_START_S) / CUT_IN_S;
        let right = ADJACENT_LANE_M * (1.0 - smooth(u));
        // d(right)/dt: negative while moving left.
        let rate = if (0.0..1.0).contains(&u) {
            -ADJACENT_LANE_M * 6.0 * u * (1.0 - u) / CUT_IN_S
        } else {
            0.0
        };
        let (x, y, yaw, _) = self.lane.point_at(st.s_m + gap);
        // Right of an anticlockwise heading is outwards, where the outer lane is.
        let (sy, cy) = yaw.sin_cos();
        let heading = yaw + (-rate).atan2(st.speed_m_s.max(1.0));
        (x + right * sy, y - right * cy, heading)
    }

    /// The car cutting in (see [`Trajectory::cut_in_pose`]).
    #[must_use]
    pub fn cut_in_car(&self, t: f64) -> Solid {
        let (x, y, yaw) = self.cut_in_pose(t);
        car(x, y, 0.0, yaw, [0.55, 0.12, 0.10])
    }

    /// The cars that move: the lead car and the car cutting in.
    #[must_use]
    pub fn moving_cars(&self, t: f64) -> [Solid; 2] {
        [self.lead_car(t), self.cut_in_car(t)]
    }

    /// Every car that is not part of the static scene at `t`: the queues' cars when there
    /// are queues ([`Trajectory::with_queues`]), else the moving cars if `moving`.
    #[must_use]
    pub fn traffic(&self, t: f64, moving: bool) -> Traffic {
        let lead = self.lead_car(t);
        let mut out = Traffic {
            solids: [lead; MAX_TRAFFIC],
            len: 0,
        };
        if self.queues.is_empty() {
            if moving {
                out.push(lead);
                out.push(self.cut_in_car(t));
            }
            return out;
        }
        for (at, albedo) in self.queue_cars(t) {
            let (x, y, yaw, _) = self.lane.point_at(at);
            out.push(car(x, y, 0.0, yaw, albedo));
        }
        out
    }

    /// The arc lengths (m) along the lane of the queue cars' centres that are in the scene at
    /// drive time `t`, nearest queue first, with their colours.
    #[must_use]
    pub fn queue_cars(&self, t: f64) -> Vec<(f64, [f32; 3])> {
        let ego = self.state(t).s_m;
        let mut out = Vec::new();
        for q in &self.queues {
            let moved = if q.drives_off {
                (ego - q.stop_m).max(0.0) * QUEUE_DRIVE_OFF
            } else {
                0.0
            };
            for (i, albedo) in QUEUE_COLOURS.iter().enumerate() {
                let at = q.stop_m
                    + EGO_FRONT_M
                    + QUEUE_GAP_M
                    + CAR_LENGTH_M / 2.0
                    + i as f64 * (CAR_LENGTH_M + QUEUE_SPACING_M)
                    + moved;
                let ahead = at - ego;
                if ahead > 0.0 && ahead < QUEUE_IN_SCENE_M {
                    out.push((at, *albedo));
                }
            }
        }
        out
    }
}

/// The arc length (m) of a stop line at which the vehicle, driving as `p` says (with `p`'s
/// own stop line and final stop), begins to stand still at drive time `at_s` (to the profile's
/// 10 ms), found by bisection: stopping further along takes longer. With `end` the placed stop
/// is the final one (`end_stop_at_m`), else the stop line (`stop_at_m`, waiting `p.stop_s`).
#[must_use]
pub fn stop_for_time(centerline: RoundedRect, p: &DrivingParams, at_s: f64, end: bool) -> f64 {
    let with = |at_m: f64| {
        let mut q = *p;
        if end {
            q.end_stop_at_m = Some(at_m);
        } else {
            q.stop_at_m = at_m;
        }
        q
    };
    let horizon = at_s + 2.0;
    // Stop time of the placed stop, or infinity when it is not reached in the horizon.
    let time_of = |at_m: f64| {
        Trajectory::plan(centerline, &with(at_m), horizon)
            .stops()
            .iter()
            .find(|s| s.at_m.to_bits() == at_m.to_bits())
            .map_or(f64::INFINITY, |s| s.start_s)
    };
    // Without the placed stop the vehicle gets no further than this by `at_s`.
    let free = {
        let mut q = *p;
        if end {
            q.end_stop_at_m = None;
        } else {
            q.stop_at_m = f64::INFINITY;
        }
        Trajectory::plan(centerline, &q, horizon).state(at_s).s_m
    };
    let (mut lo, mut hi) = (0.0, free + 1.0);
    while hi - lo > 1e-4 {
        let mid = f64::midpoint(lo, hi);
        if time_of(mid) <= at_s + 1e-9 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// When the car cutting in starts to move into the ego lane, and how long the move takes (s).
pub const CUT_IN_START_S: f64 = 8.0;
pub const CUT_IN_S: f64 = 3.0;
/// How far ahead of the ego vehicle the car cutting in drives, centre to `base_link`, along
/// the lane (m): behind the lead car, whose rear is at least 12.75 m ahead.
pub const CUT_IN_GAP_M: f64 = 8.0;
/// From the ego lane's centre to the outer lane's (m): the lanes sit at ±1.9 m.
pub const ADJACENT_LANE_M: f64 = 3.8;

/// The time (s) at which the car cutting in is wholly in the ego lane, ahead of the ego.
#[must_use]
pub const fn cut_in_time_s() -> f64 {
    CUT_IN_START_S + CUT_IN_S
}

/// Wheel-speed + gyro dead reckoning with a scale error, a gyro bias and white noise, so the
/// odometry drifts from the truth as a real one does (about 1 % of distance, 2°/min).
#[derive(Debug, Clone)]
pub struct Odometer {
    noise: Noise,
    tick: u64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Last measured speed (m/s) and yaw rate (rad/s).
    pub speed_m_s: f64,
    pub yaw_rate_rad_s: f64,
}

/// Odometer errors.
const WHEEL_SCALE: f64 = 1.008;
const WHEEL_NOISE_M_S: f64 = 0.02;
const GYRO_BIAS_RAD_S: f64 = 0.000_6;
const GYRO_NOISE_RAD_S: f64 = 0.002;

impl Odometer {
    /// Starts at the odom frame's origin (the vehicle's first pose).
    #[must_use]
    pub fn new(noise: Noise) -> Self {
        Self {
            noise,
            tick: 0,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            speed_m_s: 0.0,
            yaw_rate_rad_s: 0.0,
        }
    }

    /// Integrates one step of `dt` seconds from the true state at its start.
    pub fn step(&mut self, truth: &State, dt: f64) {
        let i = self.tick;
        self.tick += 1;
        let v = truth.speed_m_s * WHEEL_SCALE
            + if truth.speed_m_s > 0.0 {
                WHEEL_NOISE_M_S * self.noise.gaussian(Stream::Odometry, 2 * i)
            } else {
                0.0
            };
        let w = truth.speed_m_s * truth.curvature
            + GYRO_BIAS_RAD_S
            + GYRO_NOISE_RAD_S * self.noise.gaussian(Stream::Odometry, 2 * i + 1);
        let mid = self.yaw + 0.5 * w * dt;
        self.x += v * dt * mid.cos();
        self.y += v * dt * mid.sin();
        self.yaw += w * dt;
        self.speed_m_s = v;
        self.yaw_rate_rad_s = w;
    }

    /// odom ← base_link.
    #[must_use]
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw),
        )
    }
}

/// One IMU sample: angular velocity and specific force in the IMU (= base_link) axes.
#[must_use]
pub fn imu_sample(truth: &State, noise: &Noise, index: u64) -> (Vector3<f64>, Vector3<f64>) {
    let n = |k: u64| noise.gaussian(Stream::Imu, 6 * index + k);
    let yaw_rate = truth.speed_m_s * truth.curvature;
    let gyro = Vector3::new(
        0.002 * n(0),
        0.002 * n(1),
        yaw_rate + GYRO_BIAS_RAD_S + GYRO_NOISE_RAD_S * n(2),
    );
    let accel = Vector3::new(
        truth.accel_m_s2 + 0.05 * n(3) + 0.02,
        truth.speed_m_s * yaw_rate + 0.05 * n(4) - 0.01,
        9.806_65 + 0.05 * n(5),
    );
    (gyro, accel)
}

/// GNSS receiver model at 1 Hz.
#[derive(Debug, Clone)]
pub struct Gnss {
    noise: Noise,
    bias: Vector3<f64>,
    /// Drive time (s) of the last sample taken under the roof, if any.
    last_covered_s: Option<f64>,
}

/// What the receiver reports for one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GnssReading {
    /// A fix: position in the local ENU frame and its horizontal σ (m).
    Fix { enu: Vector3<f64>, sigma_m: f64 },
    /// No satellites in view (under the roof, or re-acquiring after it).
    NoFix,
}

/// Seconds the receiver needs to re-acquire after the sky returns.
const REACQUIRE_S: f64 = 2.0;

impl Gnss {
    /// A receiver with no bias yet.
    #[must_use]
    pub fn new(noise: Noise) -> Self {
        Self {
            noise,
            bias: Vector3::zeros(),
            last_covered_s: None,
        }
    }

    /// The reading of epoch `index` at drive time `t_s` for an antenna at `antenna` (world).
    pub fn read(
        &mut self,
        scene: &Scene,
        antenna: &Vector3<f64>,
        t_s: f64,
        index: u64,
    ) -> GnssReading {
        let n = |k: u64| self.noise.gaussian(Stream::Gnss, 6 * index + k);
        // A slowly wandering bias (first-order Gauss–Markov, ~0.6 m) plus white noise.
        self.bias = self.bias * 0.9 + Vector3::new(n(0), n(1), 2.0 * n(2)) * 0.25;
        if scene.in_car_park(antenna) {
            self.last_covered_s = Some(t_s);
            return GnssReading::NoFix;
        }
        let since = self.last_covered_s.map(|c| t_s - c);
        if since.is_some_and(|s| s < REACQUIRE_S) {
            return GnssReading::NoFix;
        }
        let sigma_m = if since.is_some_and(|s| s < REACQUIRE_S + 3.0) {
            2.5
        } else {
            0.5
        };
        let white = Vector3::new(n(3), n(4), 2.0 * n(5)) * sigma_m;
        GnssReading::Fix {
            enu: antenna + self.bias + white,
            sigma_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Layout;

    #[test]
    fn the_speed_profile_starts_at_rest_stops_once_and_respects_its_limits() {
        let p = DrivingParams::default();
        let traj = Trajectory::plan(Layout::default().centerline, &p, 120.0);
        let mut max_v: f64 = 0.0;
        let mut stopped_s = 0.0;
        let mut prev = traj.state(0.0);
        assert!(prev.speed_m_s.abs() < 1e-12);
        for i in 1..12_000 {
            let st = traj.state(f64::from(i) * 0.01);
            max_v = max_v.max(st.speed_m_s);
            assert!(st.s_m >= prev.s_m - 1e-12, "never backwards");
            assert!(st.speed_m_s * st.speed_m_s * st.curvature <= p.lateral_m_s2 + 0.2);
            if st.speed_m_s < 1e-9 && st.s_m > 1.0 {
                stopped_s += 0.01;
                assert!(
                    (st.s_m - p.stop_at_m).abs() < 0.05,
                    "stops at the line: {st:?}"
                );
            }
            prev = st;
        }
        assert!(max_v > 11.9 && max_v <= 12.0 + 1e-9, "{max_v}");
        assert!((stopped_s - p.stop_s).abs() < 0.05, "{stopped_s}");
        // Distance is the integral of speed.
        let (a, b) = (traj.state(30.0), traj.state(30.5));
        assert!((b.s_m - a.s_m - 0.25 * (a.speed_m_s + b.speed_m_s)).abs() < 0.05);
    }

    #[test]
    fn gnss_reports_no_fix_under_the_car_park_roof_and_recovers_after_it() {
        let scene = Scene::campus(Layout::default());
        let traj = Trajectory::plan(scene.layout.centerline, &DrivingParams::default(), 80.0);
        let mut gnss = Gnss::new(Noise::new(2));
        let (mut covered, mut no_fix_covered, mut fixes_after) = (0, 0, 0);
        let mut left_at: Option<f64> = None;
        for i in 0..80 {
            let t = f64::from(i);
            let antenna = traj.pose(t) * nalgebra::Point3::new(0.0, 0.0, 1.95);
            let inside = scene.in_car_park(&antenna.coords);
            let reading = gnss.read(&scene, &antenna.coords, t, i as u64);
            if inside {
                covered += 1;
                if reading == GnssReading::NoFix {
                    no_fix_covered += 1;
                }
            } else if covered > 0 {
                let left = *left_at.get_or_insert(t);
                if t - left >= REACQUIRE_S
                    && let GnssReading::Fix { enu, .. } = reading
                {
                    fixes_after += 1;
                    assert!((enu - antenna.coords).norm() < 10.0);
                }
            }
        }
        assert!(
            covered >= 3,
            "the drive passes under the roof for {covered} s"
        );
        assert_eq!(no_fix_covered, covered);
        assert!(fixes_after > 10, "{fixes_after}");
    }

    #[test]
    fn odometry_drifts_by_about_a_percent_of_the_distance() {
        let layout = Layout::default();
        let traj = Trajectory::plan(layout.centerline, &DrivingParams::default(), 60.0);
        let mut odo = Odometer::new(Noise::new(1));
        for i in 0..6000 {
            odo.step(&traj.state(f64::from(i) * 0.01), 0.01);
        }
        let start = traj.pose(0.0);
        let truth = start.inverse() * traj.pose(60.0);
        let err = (odo.pose().translation.vector - truth.translation.vector).norm();
        let dist = traj.state(60.0).s_m;
        assert!(
            err > 0.001 * dist && err < 0.05 * dist,
            "error {err} over {dist} m"
        );
    }
}
