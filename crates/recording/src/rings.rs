//! Ring (laser) ids of lidar points that arrive without them, recovered from geometry.
//!
//! Two ways: from the order the points are stored in ([`rings_from_azimuth_wraps`], for KITTI's
//! HDL-64E scans, which are stored laser by laser) and from the elevation of each point against
//! known beam angles ([`rings_from_elevation`]). Either way ring 0 is the lowest beam, as
//! [`roadtruth_types::PointCloud::ring`] requires.

use std::f64::consts::{PI, TAU};

use roadtruth_types::PointXyzi;

/// Azimuth the scan's first ring must sweep before a wrap can end it, and its last ring must
/// sweep to count as a ring of its own. The first and last rings may start or end anywhere in the
/// rotation, so only jitter or overshoot around the cut (a few degrees at most) is excluded.
const MIN_END_RING_SWEEP_RAD: f64 = 0.1;
/// Azimuth every later ring must have swept before a wrap can end it: those rings start at the
/// cut, so a "wrap" after less than half a turn is a point jittering back across the cut.
const MIN_RING_SWEEP_RAD: f64 = PI;
/// Steps smaller than this vote on the sweep direction; larger ones are gaps or wraps.
const DIRECTION_VOTE_STEP_RAD: f64 = 0.1;

/// Ring ids of a scan stored laser by laser, each laser one sweep of azimuth (KITTI's `.bin`).
///
/// Azimuth is measured in `[0, 2π)` from the sensor's +x axis in the sweep direction (found from
/// the points themselves). A new ring starts where azimuth jumps back by more than half a turn
/// after the ring has swept far enough, so jitter around the cut does not start spurious rings
/// (and a last laser that overshoots the cut by a few points keeps them).
/// KITTI stores the top laser first, so the order is reversed at the end: ring 0 = the last laser
/// stored = the lowest beam. `None` when the points show no wrap at all (not laser-ordered, or
/// a single sweep) or more rings than a `u16` holds.
#[must_use]
pub fn rings_from_azimuth_wraps(points: &[PointXyzi]) -> Option<Vec<u16>> {
    // Each point's azimuth once (NaN where it has none); the sweep is followed on these.
    let azimuths: Vec<f64> = points.iter().map(azimuth_ccw).collect();
    let direction = sweep_direction(&azimuths)?;
    let mut stored_ring = Vec::with_capacity(points.len());
    let mut ring: usize = 0;
    let mut swept = 0.0_f64;
    let mut previous: Option<f64> = None;
    for &ccw in &azimuths {
        if ccw.is_nan() {
            stored_ring.push(ring);
            continue;
        }
        // Measured in the sweep direction, in [0, 2π).
        let azimuth = if direction > 0.0 || ccw == 0.0 {
            ccw
        } else {
            TAU - ccw
        };
        if let Some(prev) = previous {
            let jump = azimuth - prev;
            let min_sweep = if ring == 0 {
                MIN_END_RING_SWEEP_RAD
            } else {
                MIN_RING_SWEEP_RAD
            };
            if jump < -PI && swept > min_sweep {
                ring += 1;
                swept = azimuth;
            } else {
                swept += wrap_to_pi(jump);
            }
        }
        previous = Some(azimuth);
        stored_ring.push(ring);
    }
    if ring > 0 && swept < MIN_END_RING_SWEEP_RAD {
        // The last laser overshot the cut by a few points: they belong to it.
        for r in stored_ring.iter_mut().rev().take_while(|r| **r == ring) {
            *r = ring - 1;
        }
        ring -= 1;
    }
    if ring == 0 || ring > usize::from(u16::MAX) {
        return None;
    }
    let last = ring;
    stored_ring
        .into_iter()
        .map(|r| u16::try_from(last - r).ok())
        .collect()
}

/// Ring ids from each point's elevation: the nearest of `elevations_rad` (one angle per beam,
/// any order), numbered from the lowest angle up. With no angles every point is ring 0; points
/// at the origin or with non-finite coordinates get the beam nearest elevation 0.
#[must_use]
pub fn rings_from_elevation(points: &[PointXyzi], elevations_rad: &[f64]) -> Vec<u16> {
    let mut sorted: Vec<f64> = elevations_rad
        .iter()
        .copied()
        .filter(|e| e.is_finite())
        .collect();
    sorted.sort_by(f64::total_cmp);
    if sorted.is_empty() {
        return vec![0; points.len()];
    }
    points
        .iter()
        .map(|p| {
            let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
            let elevation = z.atan2(x.hypot(y));
            let elevation = if elevation.is_finite() {
                elevation
            } else {
                0.0
            };
            let rank = nearest_index(&sorted, elevation);
            u16::try_from(rank).unwrap_or(u16::MAX)
        })
        .collect()
}

/// Width of the elevation histogram bins that [`rings_from_elevation_clusters`] groups beams in.
const ELEVATION_BIN_RAD: f64 = 0.05 * std::f64::consts::PI / 180.0;
/// Points nearer than this say little about their beam's elevation (the sensor's own offsets
/// dominate), so they do not shape the clusters.
const MIN_CLUSTER_RANGE_M: f64 = 2.0;
/// Most beams a sensor can have for the clustering to be believed.
const MAX_CLUSTERED_RINGS: usize = 256;

/// Ring ids for a sensor whose beam angles are unknown and whose points are not stored laser by
/// laser: elevations are histogrammed, each run of occupied bins separated from the next by an
/// empty bin is one beam, and every point takes the beam whose mean elevation is nearest (ring 0
/// lowest). `None` when fewer than two beams or implausibly many appear.
#[must_use]
pub fn rings_from_elevation_clusters(points: &[PointXyzi]) -> Option<Vec<u16>> {
    let elevation = |p: &PointXyzi| {
        let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
        let r = x.hypot(y);
        let e = z.atan2(r);
        (e.is_finite() && r.is_finite()).then_some((e, r.hypot(z)))
    };
    let bins = (std::f64::consts::PI / ELEVATION_BIN_RAD).ceil() as usize + 1;
    let bin_of =
        |e: f64| (((e + std::f64::consts::FRAC_PI_2) / ELEVATION_BIN_RAD) as usize).min(bins - 1);
    let mut count = vec![0u32; bins];
    let mut sum = vec![0f64; bins];
    for (e, range) in points.iter().filter_map(elevation) {
        if range >= MIN_CLUSTER_RANGE_M {
            let b = bin_of(e);
            count[b] += 1;
            sum[b] += e;
        }
    }
    // A bin needs a few points to count as occupied, so stray returns do not bridge two beams.
    let occupied_min = (points.len() / 20_000).max(2) as u32;
    let mut centres = Vec::new();
    let mut run: Option<(u32, f64)> = None;
    for b in 0..bins {
        if count[b] >= occupied_min {
            let (n, s) = run.unwrap_or((0, 0.0));
            run = Some((n + count[b], s + sum[b]));
        } else if let Some((n, s)) = run.take() {
            centres.push(s / f64::from(n));
        }
    }
    if let Some((n, s)) = run {
        centres.push(s / f64::from(n));
    }
    if centres.len() < 2 || centres.len() > MAX_CLUSTERED_RINGS {
        return None;
    }
    Some(rings_from_elevation(points, &centres))
}

/// Ring ids for a cloud that arrived without them: from azimuth wrap-arounds in point order
/// when the points are stored laser by laser (KITTI), else from elevation clusters.
#[must_use]
pub fn derive_rings(points: &[PointXyzi]) -> Option<Vec<u16>> {
    rings_from_azimuth_wraps(points).or_else(|| rings_from_elevation_clusters(points))
}

/// Index of the value in ascending `sorted` (non-empty) nearest to `x`.
fn nearest_index(sorted: &[f64], x: f64) -> usize {
    let above = sorted.partition_point(|&v| v < x);
    match (above.checked_sub(1), sorted.get(above)) {
        (Some(below), Some(&hi)) => {
            if hi - x < x - sorted[below] {
                above
            } else {
                below
            }
        }
        (Some(below), None) => below,
        (None, _) => 0,
    }
}

/// +1 when azimuth mostly increases from point to point (counter-clockwise seen from above),
/// −1 when it decreases; `None` for fewer than two usable points.
fn sweep_direction(azimuths: &[f64]) -> Option<f64> {
    let mut votes: i64 = 0;
    let mut counted = false;
    let mut previous: Option<f64> = None;
    for &a in azimuths.iter().filter(|a| !a.is_nan()) {
        if let Some(prev) = previous {
            let step = wrap_to_pi(a - prev);
            if step.abs() < DIRECTION_VOTE_STEP_RAD && step != 0.0 {
                votes += if step > 0.0 { 1 } else { -1 };
            }
            counted = true;
        }
        previous = Some(a);
    }
    counted.then_some(if votes >= 0 { 1.0 } else { -1.0 })
}

/// Counter-clockwise azimuth from +x in `[0, 2π)`, NaN for a point without one (at the axis or
/// not finite).
fn azimuth_ccw(p: &PointXyzi) -> f64 {
    let (x, y) = (p.x, p.y);
    if !(x.is_finite() && y.is_finite()) || (x == 0.0 && y == 0.0) {
        return f64::NAN;
    }
    let a = f64::from(fast_atan2(y, x));
    if a < 0.0 { a + TAU } else { a }
}

/// `atan2` to about 1e-5 rad, several times cheaper than the libm call: ring recovery compares
/// azimuth steps of ~1e-3 rad against thresholds of 0.1 rad and half a turn, and runs on every
/// point of every cloud that arrives without rings. `x` and `y` are finite, not both zero.
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI as PI_F32};
    let (ax, ay) = (x.abs(), y.abs());
    let (small, large) = if ax < ay { (ax, ay) } else { (ay, ax) };
    let t = small / large;
    let s = t * t;
    // Minimax polynomial for atan on [0, 1].
    let mut r = t
        * (0.999_977_26
            + s * (-0.332_623_47
                + s * (0.193_543_46 + s * (-0.116_432_87 + s * (0.052_653_32 - s * 0.011_721_2)))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI_F32 - r;
    }
    if y < 0.0 { -r } else { r }
}

/// The difference of two angles in `[0, 2π)` brought into `(-π, π]`.
fn wrap_to_pi(a: f64) -> f64 {
    if a > PI {
        a - TAU
    } else if a <= -PI {
        a + TAU
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic laser-ordered scan: `lasers` sweeps from the top beam down, each starting at
    /// the +x axis and turning counter-clockwise, with a little azimuth jitter.
    fn laser_ordered_scan(lasers: usize, per_ring: usize) -> (Vec<PointXyzi>, Vec<f64>) {
        let elevations: Vec<f64> = (0..lasers)
            .map(|k| (2.0 - 0.4 * k as f64).to_radians())
            .collect();
        let mut points = Vec::new();
        for (k, &el) in elevations.iter().enumerate() {
            for i in 0..per_ring {
                let jitter = if i % 7 == 3 { -0.002 } else { 0.0 };
                let az = TAU * (i as f64 + 0.5) / per_ring as f64 + jitter + 0.001 * k as f64;
                let r = 20.0;
                points.push(PointXyzi {
                    x: (r * el.cos() * az.cos()) as f32,
                    y: (r * el.cos() * az.sin()) as f32,
                    z: (r * el.sin()) as f32,
                    intensity: 0.0,
                });
            }
        }
        (points, elevations)
    }

    #[test]
    fn a_laser_ordered_scan_yields_one_ring_per_laser_lowest_first() {
        let (points, _) = laser_ordered_scan(8, 500);
        let rings = rings_from_azimuth_wraps(&points).expect("the scan has wraps");
        assert_eq!(rings.len(), 4000);
        // Stored first = top laser = highest ring id.
        assert_eq!(rings[0], 7);
        assert_eq!(rings[3999], 0);
        for k in 0..8 {
            assert!(
                rings[k * 500..(k + 1) * 500]
                    .iter()
                    .all(|&r| r == 7 - k as u16)
            );
        }
    }

    #[test]
    fn a_clockwise_sweep_is_recognised_too() {
        let (mut points, _) = laser_ordered_scan(4, 300);
        for p in &mut points {
            p.y = -p.y;
        }
        let rings = rings_from_azimuth_wraps(&points).expect("the scan has wraps");
        assert_eq!(rings.iter().max(), Some(&3));
        assert_eq!(rings[0], 3);
    }

    #[test]
    fn jitter_back_across_the_cut_starts_no_ring() {
        let ring = |az: &[f64]| -> Vec<PointXyzi> {
            az.iter()
                .map(|a| PointXyzi {
                    x: a.cos() as f32,
                    y: a.sin() as f32,
                    z: 0.0,
                    intensity: 0.0,
                })
                .collect()
        };
        let mut az: Vec<f64> = (0..100)
            .map(|i| 0.01 + TAU * f64::from(i) / 101.0)
            .collect();
        // The second sweep jitters back and forth across the cut right after starting.
        az.extend([0.001, -0.001, 0.002, -0.0005, 0.003]);
        az.extend((1..100).map(|i| 0.003 + TAU * f64::from(i) / 101.0));
        let rings = rings_from_azimuth_wraps(&ring(&az)).expect("one wrap");
        assert_eq!(rings.iter().filter(|&&r| r == 1).count(), 100);
        assert_eq!(rings.iter().filter(|&&r| r == 0).count(), 104);
    }

    #[test]
    fn a_single_sweep_has_no_rings() {
        let (points, _) = laser_ordered_scan(1, 400);
        assert_eq!(rings_from_azimuth_wraps(&points), None);
        assert_eq!(rings_from_azimuth_wraps(&[]), None);
    }

    #[test]
    fn elevation_rings_pick_the_nearest_beam_lowest_first() {
        let (points, elevations) = laser_ordered_scan(5, 10);
        let rings = rings_from_elevation(&points, &elevations);
        assert_eq!(rings[0], 4);
        assert_eq!(rings[49], 0);
        assert_eq!(rings_from_elevation(&points, &[]), vec![0; 50]);
    }

    proptest::proptest! {
        #[test]
        fn any_points_give_one_ring_per_point_or_none(
            raw in proptest::collection::vec((-50.0f32..50.0, -50.0f32..50.0, -5.0f32..5.0), 0..300)
        ) {
            let points: Vec<PointXyzi> = raw
                .iter()
                .map(|&(x, y, z)| PointXyzi { x, y, z, intensity: 0.0 })
                .collect();
            if let Some(rings) = rings_from_azimuth_wraps(&points) {
                proptest::prop_assert_eq!(rings.len(), points.len());
                proptest::prop_assert!(rings.contains(&0));
            }
            let by_elevation = rings_from_elevation(&points, &[-0.1, 0.0, 0.1]);
            proptest::prop_assert!(by_elevation.iter().all(|&r| r < 3));
        }
    }

    #[test]
    fn nearest_index_handles_both_ends() {
        let s = [-0.2, 0.0, 0.3];
        assert_eq!(nearest_index(&s, -5.0), 0);
        assert_eq!(nearest_index(&s, 0.1), 1);
        assert_eq!(nearest_index(&s, 0.2), 2);
        assert_eq!(nearest_index(&s, 9.0), 2);
    }

    #[test]
    fn elevation_clusters_recover_sixteen_beams_two_degrees_apart_in_any_point_order() {
        let beams: Vec<f64> = (0..16)
            .map(|i| (-15.0 + 2.0 * f64::from(i)).to_radians())
            .collect();
        let mut points = Vec::new();
        let mut truth = Vec::new();
        // Column-major order (every beam at one azimuth, then the next azimuth): no wraps per ring.
        for k in 0..900 {
            let az = f64::from(k) * 0.4_f64.to_radians();
            for (ring, &el) in beams.iter().enumerate() {
                let range = 5.0 + f64::from(k % 7);
                points.push(PointXyzi {
                    x: (range * el.cos() * az.cos()) as f32,
                    y: (range * el.cos() * az.sin()) as f32,
                    z: (range * el.sin()) as f32,
                    intensity: 0.0,
                });
                truth.push(ring as u16);
            }
        }
        let rings = rings_from_elevation_clusters(&points).expect("sixteen clusters");
        assert_eq!(rings, truth);
    }

    #[test]
    fn fast_atan2_stays_within_2e5_rad_of_libm_all_the_way_round() {
        let mut worst = 0.0f64;
        for k in 0..36_000 {
            let a = f64::from(k) * std::f64::consts::TAU / 36_000.0 - std::f64::consts::PI;
            for r in [0.01f64, 1.0, 120.0] {
                let (x, y) = ((r * a.cos()) as f32, (r * a.sin()) as f32);
                if x == 0.0 && y == 0.0 {
                    continue;
                }
                let err = (f64::from(fast_atan2(y, x)) - f64::from(y).atan2(f64::from(x))).abs();
                worst = worst.max(err);
            }
        }
        assert!(worst < 2e-5, "worst error {worst} rad");
    }
}
