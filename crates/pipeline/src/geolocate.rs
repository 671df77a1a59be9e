//! Where the vehicle was at a frame's time (SPEC §4 step 11): GNSS fixes interpolated, and
//! dead reckoning by odometry through outages.
//!
//! # Frames and units
//! Positions are computed in a local east-north-up tangent plane placed at a nearby fix (exact
//! WGS84 → ECEF → ENU, no small-area approximation), so results hold anywhere on a long drive
//! and across the antimeridian. Headings are degrees from north, clockwise, in [0, 360).
//!
//! # Method
//! Odometry's x axis is not east, and its yaw drifts. So for each anchoring fix the yaw
//! alignment θ (ENU ← odometry, a rotation about up) is fitted by least squares (2-D Procrustes)
//! between the GNSS track and the odometry track over `alignment_window_s` of fixes: the window
//! ending at the fix before t, and the one starting at the fix after t. Between the fix A
//! before t and the fix B after it:
//!
//! `p(t) = (1 − w)·(p_A + R(θ_A)·(o(t) − o(t_A))) + w·(p_B + R(θ_B)·(o(t) − o(t_B)))`,
//! `w = (t − t_A)/(t_B − t_A)`,
//!
//! i.e. the odometry shapes the path between fixes (a 1 Hz GNSS chord cuts curves by decimetres)
//! and the blend removes odometry drift at both ends. When B is more than
//! `max_interpolation_gap_s` after A this is dead reckoning; when only one anchor lies within
//! `max_dead_reckoning_s`, that one alone is used. Without odometry, fixes ≤ the gap apart are
//! interpolated linearly. Heading is the odometry's yaw turned by θ; without an alignment it
//! is the direction of the GNSS track around t. The GNSS antenna's lever arm is ignored (the fix is taken as the
//! position of the vehicle's base frame).
//!
//! Results use the data pushed so far: a frame located before the fix after an outage arrives
//! is dead-reckoned forward only.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Vector3};
use roadtruth_types::{GnssFix, Stamp};
use serde::{Deserialize, Serialize};

/// Thresholds of geolocation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeolocateParams {
    /// Two fixes at most this far apart are interpolated (source `gnss`). Default 2.0 s.
    pub max_interpolation_gap_s: f64,
    /// Dead reckoning at most this long from its anchoring fix. Default 120 s.
    pub max_dead_reckoning_s: f64,
    /// A yaw alignment needs at least this many fixes with odometry. Default 5.
    pub min_fixes_for_alignment: usize,
    /// Fixes this long before (or after) the anchoring fix enter its alignment. Default 30 s.
    pub alignment_window_s: f64,
    /// The odometry track of an alignment must spread at least this far (RMS distance from its
    /// centroid), or its yaw is unobservable (a parked vehicle). Default 3 m.
    pub min_alignment_spread_m: f64,
    /// Odometry samples further apart than this are not interpolated across. Default 0.5 s.
    pub max_odometry_gap_s: f64,
    /// Without odometry, heading comes from the GNSS track: the first and last fix within
    /// `max_interpolation_gap_s` of the time, if at least this far apart. Default 0.5 m.
    pub min_track_distance_m: f64,
    /// Data older than this before the newest pushed stamp is dropped even if
    /// [`Geolocator::prune_before`] is never called. Default 600 s.
    pub max_history_s: f64,
}

impl Default for GeolocateParams {
    fn default() -> Self {
        Self {
            max_interpolation_gap_s: 2.0,
            max_dead_reckoning_s: 120.0,
            min_fixes_for_alignment: 5,
            alignment_window_s: 30.0,
            min_alignment_spread_m: 3.0,
            max_odometry_gap_s: 0.5,
            min_track_distance_m: 0.5,
            max_history_s: 600.0,
        }
    }
}

/// How a position was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionSource {
    Gnss,
    DeadReckoning,
    None,
}

/// A position on WGS84. With [`PositionSource::None`] the coordinates are NaN.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Located {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Height above the WGS84 ellipsoid (as NavSatFix reports it).
    pub altitude_m: f64,
    /// Vehicle heading, degrees from north, clockwise, in [0, 360).
    pub heading_deg: Option<f64>,
    pub source: PositionSource,
}

impl Located {
    const NOWHERE: Self = Self {
        latitude_deg: f64::NAN,
        longitude_deg: f64::NAN,
        altitude_m: f64::NAN,
        heading_deg: None,
        source: PositionSource::None,
    };

    /// (latitude °, longitude °, altitude m), `None` when the source is `none`.
    #[must_use]
    pub fn position(&self) -> Option<(f64, f64, f64)> {
        (self.source != PositionSource::None).then_some((
            self.latitude_deg,
            self.longitude_deg,
            self.altitude_m,
        ))
    }
}

const WGS84_A: f64 = 6_378_137.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;
const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A local east-north-up frame tangent to WGS84 at an origin (exact, via ECEF).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentPlane {
    origin_ecef: Vector3<f64>,
    sin_lat: f64,
    cos_lat: f64,
    sin_lon: f64,
    cos_lon: f64,
}

impl TangentPlane {
    /// The plane at (latitude °, longitude °, ellipsoidal altitude m).
    #[must_use]
    pub fn new(latitude_deg: f64, longitude_deg: f64, altitude_m: f64) -> Self {
        let (sin_lat, cos_lat) = latitude_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = longitude_deg.to_radians().sin_cos();
        Self {
            origin_ecef: ecef(latitude_deg, longitude_deg, altitude_m),
            sin_lat,
            cos_lat,
            sin_lon,
            cos_lon,
        }
    }

    /// East, north, up (m) of a WGS84 point.
    #[must_use]
    pub fn to_enu(&self, latitude_deg: f64, longitude_deg: f64, altitude_m: f64) -> Vector3<f64> {
        let d = ecef(latitude_deg, longitude_deg, altitude_m) - self.origin_ecef;
        let (sp, cp, sl, cl) = (self.sin_lat, self.cos_lat, self.sin_lon, self.cos_lon);
        Vector3::new(
            -sl * d.x + cl * d.y,
            -sp * cl * d.x - sp * sl * d.y + cp * d.z,
            cp * cl * d.x + cp * sl * d.y + sp * d.z,
        )
    }

    /// (latitude °, longitude °, altitude m) of an east-north-up point.
    #[must_use]
    pub fn to_geodetic(&self, enu: &Vector3<f64>) -> (f64, f64, f64) {
        let (sp, cp, sl, cl) = (self.sin_lat, self.cos_lat, self.sin_lon, self.cos_lon);
        let (e, n, u) = (enu.x, enu.y, enu.z);
        let d = Vector3::new(
            -sl * e - sp * cl * n + cp * cl * u,
            cl * e - sp * sl * n + cp * sl * u,
            cp * n + sp * u,
        );
        geodetic(&(self.origin_ecef + d))
    }
}

fn ecef(latitude_deg: f64, longitude_deg: f64, altitude_m: f64) -> Vector3<f64> {
    let (sp, cp) = latitude_deg.to_radians().sin_cos();
    let (sl, cl) = longitude_deg.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - WGS84_E2 * sp * sp).sqrt();
    Vector3::new(
        (n + altitude_m) * cp * cl,
        (n + altitude_m) * cp * sl,
        (n * (1.0 - WGS84_E2) + altitude_m) * sp,
    )
}

/// ECEF → geodetic: Bowring's start, then fixed-point iterations (sub-millimetre near the
/// surface after two).
fn geodetic(x: &Vector3<f64>) -> (f64, f64, f64) {
    let b = WGS84_A * (1.0 - WGS84_F);
    let ep2 = (WGS84_A * WGS84_A - b * b) / (b * b);
    let p = x.x.hypot(x.y);
    let theta = (x.z * WGS84_A).atan2(p * b);
    let mut lat =
        (x.z + ep2 * b * theta.sin().powi(3)).atan2(p - WGS84_E2 * WGS84_A * theta.cos().powi(3));
    let mut h = 0.0;
    for _ in 0..3 {
        let (s, c) = lat.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * s * s).sqrt();
        h = if c.abs() > 1e-3 {
            p / c - n
        } else {
            x.z / s - n * (1.0 - WGS84_E2)
        };
        lat = x.z.atan2(p * (1.0 - WGS84_E2 * n / (n + h)));
    }
    (lat.to_degrees(), x.y.atan2(x.x).to_degrees(), h)
}

#[derive(Debug, Clone, Copy)]
struct Fix {
    t: i64,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
}

#[derive(Debug, Clone, Copy)]
struct OdomSample {
    t: i64,
    position: Vector3<f64>,
    /// Yaw of the base's x axis in the odometry frame, radians from odometry x towards y.
    yaw: f64,
}

/// Positions at frame times from GNSS fixes and odometry pushed in (roughly) time order.
#[derive(Debug, Clone)]
pub struct Geolocator {
    params: GeolocateParams,
    fixes: VecDeque<Fix>,
    odometry: VecDeque<OdomSample>,
    newest: Option<i64>,
}

fn ns(seconds: f64) -> i64 {
    (seconds * 1e9).clamp(0.0, 9.0e18) as i64
}

/// Inserts keeping `items` sorted by `key`; an equal key replaces.
fn insert_sorted<T>(items: &mut VecDeque<T>, item: T, key: impl Fn(&T) -> i64) {
    let k = key(&item);
    if items.back().is_none_or(|last| key(last) < k) {
        items.push_back(item);
        return;
    }
    let i = items.partition_point(|x| key(x) < k);
    match items.get_mut(i) {
        Some(existing) if key(existing) == k => *existing = item,
        _ => items.insert(i, item),
    }
}

/// Where `t` lies between `from` and `to`, 0–1 (stamps far apart must not overflow).
fn fraction(from: i64, t: i64, to: i64) -> f64 {
    let span = to.abs_diff(from) as f64;
    if span == 0.0 {
        return 0.0;
    }
    (t.abs_diff(from) as f64 / span).clamp(0.0, 1.0)
}

fn rotate(theta: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = theta.sin_cos();
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// ENU yaw (radians from east, counter-clockwise) → heading (degrees from north, clockwise).
fn heading_from_enu_yaw(yaw: f64) -> f64 {
    (90.0 - yaw.to_degrees()).rem_euclid(360.0)
}

/// One side of a bridge between fixes: its fix in the plane, odometry there, yaw alignment.
struct Anchor {
    t: i64,
    enu: Vector3<f64>,
    odom: Option<OdomSample>,
    theta: Option<f64>,
}

impl Geolocator {
    /// An empty geolocator.
    #[must_use]
    pub fn new(params: GeolocateParams) -> Self {
        Self {
            params,
            fixes: VecDeque::new(),
            odometry: VecDeque::new(),
            newest: None,
        }
    }

    /// Adds a GNSS fix; fixes without a position (NoFix, unknown status, non-finite or
    /// impossible coordinates) are ignored.
    pub fn push_fix(&mut self, fix: &GnssFix) {
        let valid = fix.status.has_fix()
            && fix.latitude_deg.is_finite()
            && fix.longitude_deg.is_finite()
            && fix.altitude_m.is_finite()
            && fix.latitude_deg.abs() <= 90.0
            && fix.longitude_deg.abs() <= 360.0;
        if !valid {
            return;
        }
        let f = Fix {
            t: fix.stamp.ns(),
            latitude_deg: fix.latitude_deg,
            longitude_deg: fix.longitude_deg,
            altitude_m: fix.altitude_m,
        };
        insert_sorted(&mut self.fixes, f, |f| f.t);
        self.saw(f.t);
    }

    /// Adds the vehicle's (base) pose in the odometry frame at `stamp`.
    pub fn push_odometry_sample(&mut self, stamp: Stamp, odom_from_base: &Isometry3<f64>) {
        let position = odom_from_base.translation.vector;
        let x_axis = odom_from_base.rotation * Vector3::x();
        let yaw = x_axis.y.atan2(x_axis.x);
        if !position.iter().all(|c| c.is_finite()) || !yaw.is_finite() {
            return;
        }
        let s = OdomSample {
            t: stamp.ns(),
            position,
            yaw,
        };
        insert_sorted(&mut self.odometry, s, |s| s.t);
        self.saw(s.t);
    }

    fn saw(&mut self, t: i64) {
        let newest = self.newest.map_or(t, |n| n.max(t));
        self.newest = Some(newest);
        let horizon = newest.saturating_sub(ns(self.params.max_history_s));
        self.prune_before(Stamp::from_ns(horizon));
    }

    /// Drops what no [`Geolocator::locate`] at `t` or later can need: fixes and odometry older
    /// than `t` − max(dead reckoning, interpolation gap) − alignment window.
    pub fn prune_before(&mut self, t: Stamp) {
        let p = &self.params;
        let reach = p.max_dead_reckoning_s.max(p.max_interpolation_gap_s) + p.alignment_window_s;
        let horizon = t.ns().saturating_sub(ns(reach));
        while self.fixes.front().is_some_and(|f| f.t < horizon) {
            self.fixes.pop_front();
        }
        // Keep the sample just before the horizon so times after it still interpolate.
        while self.odometry.get(1).is_some_and(|s| s.t <= horizon) {
            self.odometry.pop_front();
        }
    }

    /// Fixes and odometry samples currently kept (memory stays bounded on long drives).
    #[must_use]
    pub fn retained(&self) -> (usize, usize) {
        (self.fixes.len(), self.odometry.len())
    }

    /// Odometry at `t`, interpolated between the samples around it.
    fn odom_at(&self, t: i64) -> Option<OdomSample> {
        let i = self.odometry.partition_point(|s| s.t < t);
        let after = self.odometry.get(i)?;
        if after.t == t {
            return Some(*after);
        }
        let before = self.odometry.get(i.checked_sub(1)?)?;
        if after.t.saturating_sub(before.t) > ns(self.params.max_odometry_gap_s) {
            return None;
        }
        let w = fraction(before.t, t, after.t);
        let dyaw = (after.yaw - before.yaw + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        Some(OdomSample {
            t,
            position: before.position.lerp(&after.position, w),
            yaw: before.yaw + w * dyaw,
        })
    }

    /// Yaw θ with ENU ≈ R(θ)·odometry + c, fitted over the fixes with stamps in [from, to].
    fn alignment(&self, plane: &TangentPlane, from: i64, to: i64) -> Option<f64> {
        let start = self.fixes.partition_point(|f| f.t < from);
        let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = self
            .fixes
            .range(start..)
            .take_while(|f| f.t <= to)
            .filter_map(|f| {
                let o = self.odom_at(f.t)?;
                Some((
                    o.position,
                    plane.to_enu(f.latitude_deg, f.longitude_deg, f.altitude_m),
                ))
            })
            .collect();
        if pairs.len() < self.params.min_fixes_for_alignment.max(2) {
            return None;
        }
        let n = pairs.len() as f64;
        let (co, ce) = pairs
            .iter()
            .fold((Vector3::zeros(), Vector3::zeros()), |(a, b), (o, e)| {
                (a + o / n, b + e / n)
            });
        let (mut cross, mut dot, mut spread) = (0.0, 0.0, 0.0);
        for (o, e) in &pairs {
            let (o, e) = (o - co, e - ce);
            cross += o.x * e.y - o.y * e.x;
            dot += o.x * e.x + o.y * e.y;
            spread += o.x * o.x + o.y * o.y;
        }
        ((spread / n).sqrt() >= self.params.min_alignment_spread_m).then(|| cross.atan2(dot))
    }

    fn anchor(&self, plane: &TangentPlane, f: &Fix, window: (i64, i64)) -> Anchor {
        Anchor {
            t: f.t,
            enu: plane.to_enu(f.latitude_deg, f.longitude_deg, f.altitude_m),
            odom: self.odom_at(f.t),
            theta: self.alignment(plane, window.0, window.1),
        }
    }

    /// Heading of the GNSS track: from the first to the last fix within the interpolation gap
    /// of `t`, when they lie far enough apart.
    fn track_heading(&self, plane: &TangentPlane, t: i64) -> Option<f64> {
        let reach = ns(self.params.max_interpolation_gap_s);
        let start = self
            .fixes
            .partition_point(|f| f.t < t.saturating_sub(reach));
        let end = self
            .fixes
            .partition_point(|f| f.t <= t.saturating_add(reach));
        let (first, last) = (self.fixes.get(start)?, self.fixes.get(end.checked_sub(1)?)?);
        let d = plane.to_enu(last.latitude_deg, last.longitude_deg, last.altitude_m)
            - plane.to_enu(first.latitude_deg, first.longitude_deg, first.altitude_m);
        (d.xy().norm() >= self.params.min_track_distance_m)
            .then(|| heading_from_enu_yaw(d.y.atan2(d.x)))
    }

    /// Position and heading at `t` (see the module docs for the method).
    #[must_use]
    pub fn locate(&self, t: Stamp) -> Located {
        let t = t.ns();
        let p = &self.params;
        let i = self.fixes.partition_point(|f| f.t <= t);
        let before = i.checked_sub(1).and_then(|j| self.fixes.get(j));
        let after = self.fixes.get(i);
        let Some(reference) = before.or(after) else {
            return Located::NOWHERE;
        };
        let plane = TangentPlane::new(
            reference.latitude_deg,
            reference.longitude_deg,
            reference.altitude_m,
        );
        let window = ns(p.alignment_window_s);
        let a = before.map(|f| self.anchor(&plane, f, (f.t.saturating_sub(window), f.t)));
        let b = after.map(|f| self.anchor(&plane, f, (f.t, f.t.saturating_add(window))));
        let gap_ok = matches!((&a, &b),
            (Some(a), Some(b)) if b.t.saturating_sub(a.t) <= ns(p.max_interpolation_gap_s));
        let source = if gap_ok {
            PositionSource::Gnss
        } else {
            PositionSource::DeadReckoning
        };

        // One anchor's dead reckoning: its fix plus the odometry displacement since, rotated
        // into ENU by its alignment (or the other anchor's when it has none).
        let odom_t = self.odom_at(t);
        let reckon = |anchor: &Anchor, other: Option<&Anchor>| -> Option<(Vector3<f64>, f64)> {
            let (o_t, o_anchor) = (odom_t?, anchor.odom?);
            if t.abs_diff(anchor.t) > ns(p.max_dead_reckoning_s).unsigned_abs() {
                return None;
            }
            let theta = anchor.theta.or_else(|| other?.theta)?;
            let moved = rotate(theta, &(o_t.position - o_anchor.position));
            Some((anchor.enu + moved, o_t.yaw + theta))
        };
        let forward = a.as_ref().and_then(|a| reckon(a, b.as_ref()));
        let backward = b.as_ref().and_then(|b| reckon(b, a.as_ref()));

        let (enu, odom_yaw, source) = match (&a, &b, forward, backward) {
            (Some(a), _, _, _) if a.t == t => (a.enu, forward.map(|f| f.1), PositionSource::Gnss),
            (Some(a), Some(b), Some((pf, yf)), Some((pb, yb))) => {
                let w = fraction(a.t, t, b.t);
                let yaw = if w < 0.5 { yf } else { yb };
                (pf * (1.0 - w) + pb * w, Some(yaw), source)
            }
            (_, _, Some((pos, yaw)), _) | (_, _, None, Some((pos, yaw))) => {
                (pos, Some(yaw), source)
            }
            (Some(a), Some(b), None, None) if gap_ok => {
                let w = fraction(a.t, t, b.t);
                (a.enu * (1.0 - w) + b.enu * w, None, PositionSource::Gnss)
            }
            _ => return Located::NOWHERE,
        };
        let heading_deg = odom_yaw
            .map(heading_from_enu_yaw)
            .or_else(|| self.track_heading(&plane, t));
        let (latitude_deg, longitude_deg, altitude_m) = plane.to_geodetic(&enu);
        Located {
            latitude_deg,
            longitude_deg: wrap_longitude(longitude_deg),
            altitude_m,
            heading_deg,
            source,
        }
    }
}

fn wrap_longitude(lon: f64) -> f64 {
    let l = (lon + 180.0).rem_euclid(360.0) - 180.0;
    if l <= -180.0 { 180.0 } else { l }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enu_and_geodetic_round_trip_to_a_millimetre_over_ten_kilometres() {
        let plane = TangentPlane::new(-33.888, 151.187, 40.0);
        for enu in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(10_000.0, -7_000.0, 35.0),
            Vector3::new(-3.0, 4.0, -1.0),
        ] {
            let (lat, lon, alt) = plane.to_geodetic(&enu);
            let back = plane.to_enu(lat, lon, alt);
            assert!((back - enu).norm() < 1e-3, "{enu} → {back}");
        }
        // 0.001° of latitude is 110.9 m there.
        let north = plane.to_enu(-33.887, 151.187, 40.0);
        assert!((north.y - 110.92).abs() < 0.05, "{north}");
    }

    #[test]
    fn the_plane_works_at_the_pole_and_across_the_antimeridian() {
        let plane = TangentPlane::new(89.9999, 179.9999, 0.0);
        let (lat, lon, _) = plane.to_geodetic(&Vector3::new(50.0, 0.0, 0.0));
        let back = plane.to_enu(lat, lon, 0.0);
        assert!((back.x - 50.0).abs() < 1e-3, "{back}");
        assert!((wrap_longitude(180.5) + 179.5).abs() < 1e-9);
        assert!((wrap_longitude(-180.0) - 180.0).abs() < 1e-9);
    }

    #[test]
    fn extreme_stamps_do_not_overflow() {
        let mut g = Geolocator::new(GeolocateParams::default());
        let fix = |t: i64| GnssFix {
            stamp: Stamp::from_ns(t),
            frame_id: String::new(),
            status: roadtruth_types::FixStatus::Fix,
            latitude_deg: 1.0,
            longitude_deg: 2.0,
            altitude_m: 3.0,
            position_covariance: [0.0; 9],
            covariance_type: 0,
        };
        g.push_fix(&fix(i64::MIN));
        g.push_fix(&fix(i64::MAX));
        g.push_odometry_sample(Stamp::from_ns(i64::MIN), &Isometry3::identity());
        g.push_odometry_sample(Stamp::from_ns(i64::MAX), &Isometry3::identity());
        for t in [i64::MIN, -1, 0, i64::MAX] {
            let _ = g.locate(Stamp::from_ns(t));
        }
        g.prune_before(Stamp::from_ns(i64::MIN));
        g.prune_before(Stamp::from_ns(i64::MAX));
    }

    #[test]
    fn headings_are_clockwise_from_north() {
        assert!((heading_from_enu_yaw(0.0) - 90.0).abs() < 1e-12);
        assert!((heading_from_enu_yaw(std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert!((heading_from_enu_yaw(std::f64::consts::PI) - 270.0).abs() < 1e-12);
    }
}
