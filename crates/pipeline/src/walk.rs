//! The road walk (SPEC §4 step 4, the paper's §III-B): on each ground-hitting ring, start where
//! the vehicle's path crosses the ring (the vehicle drove there, so it is road) and walk
//! outwards both ways until the ring bends (an obstacle), steps (a curb) or breaks (a gap).

use crate::params::WalkParams;
use crate::sensor::Rings;

/// Label of a lidar point.
pub mod label {
    /// Not walked.
    pub const UNKNOWN: u8 = 0;
    /// Walked: road.
    pub const ROAD: u8 = 1;
    /// The stop point of a walk and what lies beyond it on the ring.
    pub const NOT_ROAD: u8 = 2;
    /// Removed as an outlier.
    pub const REMOVED: u8 = 3;
}

/// What the walk of one sweep found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct WalkSummary {
    /// Rings whose walk started (a start point on the road was found).
    pub rings_walked: usize,
    /// Ground rings whose start point was rejected (something stands in the path).
    pub rings_blocked: usize,
    /// Why the walks stopped: angle, curb, gap, length, met (one count per side).
    pub stops: [usize; 5],
}

/// Why a walk stopped (kept for tests and diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    Angle,
    Curb,
    Gap,
    Length,
    Met,
}

/// Walks the `ground_rings` lowest rings. `path` is the vehicle's future path in the sweep's
/// frame (metres, ordered from now on), at road height plus a constant; `labels` must be
/// `UNKNOWN` or `REMOVED` (for invalid points) on entry.
pub fn walk(
    points: &[[f32; 3]],
    rings: &Rings,
    ground_rings: usize,
    path: &[[f64; 3]],
    params: &WalkParams,
    labels: &mut [u8],
) -> WalkSummary {
    walk_noting_curbs(
        points,
        rings,
        ground_rings,
        path,
        params,
        labels,
        &mut Vec::new(),
    )
}

/// What beyond a stop counts as a curb: the ring rises by at least this over the road …
pub const CURB_MIN_STEP_M: f64 = 0.04;
/// … and nowhere by more than this (a car, a wall or a bush rises higher) …
pub const CURB_MAX_STEP_M: f64 = 0.30;
/// … nor dips by more than this below it, within this distance of the stop (the curb and the
/// near sidewalk; further out, grass and driveways sit at the same height).
pub const CURB_MAX_DIP_M: f64 = 0.03;
/// See [`CURB_MIN_STEP_M`].
pub const CURB_EXTENT_M: f64 = 1.5;

/// [`walk`], also noting in `beyond_curb` the points labelled [`label::NOT_ROAD`] because
/// they lie beyond a walk that stopped at a height step: the curb and the sidewalk behind it
/// (within [`CURB_EXTENT_M`], rising [`CURB_MIN_STEP_M`]–[`CURB_MAX_STEP_M`] above the last
/// road point), as opposed to what stands beyond a bend (cars, walls). The road labels are the
/// same as [`walk`]'s.
pub fn walk_noting_curbs(
    points: &[[f32; 3]],
    rings: &Rings,
    ground_rings: usize,
    path: &[[f64; 3]],
    params: &WalkParams,
    labels: &mut [u8],
    beyond_curb: &mut Vec<u32>,
) -> WalkSummary {
    let mut summary = WalkSummary::default();
    let members: Vec<Vec<u32>> = rings
        .rings
        .iter()
        .take(ground_rings)
        .map(|r| {
            r.iter()
                .copied()
                .filter(|&i| labels[i as usize] != label::REMOVED)
                .collect()
        })
        .collect();
    // Start candidates and their height above the path.
    let starts: Vec<Option<(usize, f64)>> = members
        .iter()
        .map(|ring| crossing(points, ring, path))
        .collect();
    let mut offsets: Vec<f64> = starts.iter().flatten().map(|s| s.1).collect();
    if offsets.is_empty() {
        return summary;
    }
    // The road is the lowest surface the path meets: something standing in the path (a car
    // ahead) lifts the start of the rings it covers, never lowers it. A few rings may start on
    // returns below the road (multipath reflections off wet or shiny surfaces, which KITTI's
    // HDL-64E records metres under the street), so the reference is the lowest height that a
    // quarter of the rings (at least two) agree on.
    offsets.sort_by(f64::total_cmp);
    let tolerance = params.start_height_tolerance_m;
    let quorum = (offsets.len().div_ceil(4)).max(2).min(offsets.len());
    let reference = (0..offsets.len())
        .find(|&i| {
            offsets[i..]
                .iter()
                .take_while(|&&o| o - offsets[i] <= tolerance)
                .count()
                >= quorum
        })
        .map_or(offsets[0], |i| offsets[i]);
    for (ring, start) in members.iter().zip(&starts) {
        let Some((j0, offset)) = *start else { continue };
        if offset < reference - tolerance || offset > reference + tolerance {
            summary.rings_blocked += 1;
            continue;
        }
        summary.rings_walked += 1;
        walk_ring(
            points,
            ring,
            j0,
            params,
            labels,
            &mut summary.stops,
            beyond_curb,
        );
    }
    // A point marked beyond a curb may be road again after the other side's walk.
    beyond_curb.retain(|&i| labels[i as usize] == label::NOT_ROAD);
    beyond_curb.sort_unstable();
    beyond_curb.dedup();
    summary
}

/// Where the path crosses the ring: the first path point whose horizontal distance from the
/// sensor reaches the ring's range at that azimuth. Returns the ring position nearest to it
/// and its height above the path there.
fn crossing(points: &[[f32; 3]], ring: &[u32], path: &[[f64; 3]]) -> Option<(usize, f64)> {
    if ring.len() < 8 {
        return None;
    }
    let azimuth = |i: u32| {
        let p = points[i as usize];
        p[1].atan2(p[0])
    };
    for q in path {
        let rho = planar(q[0], q[1]);
        if rho < 0.5 {
            continue;
        }
        let a = q[1].atan2(q[0]) as f32;
        let j = ring.partition_point(|&i| azimuth(i) < a) % ring.len();
        let jm = (j + ring.len() - 1) % ring.len();
        let pick = if (crate::sensor::wrap_pi(azimuth(ring[jm]) - a)).abs()
            < (crate::sensor::wrap_pi(azimuth(ring[j]) - a)).abs()
        {
            jm
        } else {
            j
        };
        let p = points[ring[pick] as usize];
        let ring_rho = planar(f64::from(p[0]), f64::from(p[1]));
        if rho >= ring_rho {
            return Some((pick, f64::from(p[2]) - q[2]));
        }
    }
    None
}

fn walk_ring(
    points: &[[f32; 3]],
    ring: &[u32],
    j0: usize,
    params: &WalkParams,
    labels: &mut [u8],
    stops: &mut [usize; 5],
    beyond_curb: &mut Vec<u32>,
) {
    let n = ring.len();
    labels[ring[j0] as usize] = label::ROAD;
    let mut walked = 1usize;
    for dir in [1isize, -1] {
        let stop = walk_side(points, ring, j0, dir, params, labels, &mut walked);
        if let Some((_, why)) = stop {
            stops[why as usize] += 1;
        }
        if let Some((j_stop, Stop::Angle | Stop::Curb)) = stop {
            unmark_before(points, ring, j_stop, dir, params.edge_margin_m, labels);
            let mut marked = Vec::new();
            mark_beyond(
                points,
                ring,
                j_stop,
                dir,
                (params.non_road_extent_m, params.max_gap_m),
                labels,
                Some(&mut marked),
            );
            let n = ring.len() as isize;
            let last_road = points[ring[(j_stop as isize - dir).rem_euclid(n) as usize] as usize];
            beyond_curb.extend(curb_beyond(points, &marked, last_road));
        }
        if walked >= n {
            break;
        }
    }
}

/// Walks one way from `j0`; returns the stop position and why.
fn walk_side(
    points: &[[f32; 3]],
    ring: &[u32],
    j0: usize,
    dir: isize,
    params: &WalkParams,
    labels: &mut [u8],
    walked: &mut usize,
) -> Option<(usize, Stop)> {
    let n = ring.len() as isize;
    let at = |j: isize| ring[j.rem_euclid(n) as usize] as usize;
    let p = |j: isize| {
        let q = points[at(j)];
        [f64::from(q[0]), f64::from(q[1]), f64::from(q[2])]
    };
    let max_cos = params.max_angle_change_deg.to_radians().cos();
    // Heights and arc positions of the road walked on this side, newest last.
    let start = p(j0 as isize);
    let start_azimuth = start[1].atan2(start[0]);
    let max_turn = params.max_azimuth_deg.to_radians();
    let mut heights: Vec<f64> = vec![start[2]];
    let mut trail: Vec<isize> = vec![j0 as isize];
    let mut arc = 0.0;
    let mut j = j0 as isize;
    loop {
        let next = j + dir;
        if labels[at(next)] == crate::walk::label::ROAD || *walked >= ring.len() {
            return Some((next.rem_euclid(n) as usize, Stop::Met));
        }
        let (b, prev) = (p(next), p(j));
        let step = planar(b[0] - prev[0], b[1] - prev[1]);
        if step > params.max_gap_m {
            return Some((next.rem_euclid(n) as usize, Stop::Gap));
        }
        let window = heights.len().min(params.height_window.max(1));
        let road_z = heights[heights.len() - window..].iter().sum::<f64>() / window as f64;
        if (b[2] - road_z).abs() >= params.curb_height_m {
            return Some((next.rem_euclid(n) as usize, Stop::Curb));
        }
        if let (Some(a), Some(c)) = (
            back_by(&trail, &p, params.segment_m),
            ahead_by(next, dir, n, &p, params.segment_m),
        ) {
            let v1 = sub(b, a);
            let v2 = sub(c, b);
            let cos = dot(v1, v2) / (dot(v1, v1).sqrt() * dot(v2, v2).sqrt()).max(1e-12);
            if cos < max_cos {
                // The segments span a few decimetres, so the bend is first seen up to a
                // segment before the corner. Stop at the sharpest point within that segment;
                // the points before it are still road.
                let corner = sharpest(next, dir, n, &p, params.segment_m);
                let mut k = next;
                while k != corner {
                    let q = p(k);
                    if (q[2] - road_z).abs() >= params.curb_height_m {
                        return Some((k.rem_euclid(n) as usize, Stop::Curb));
                    }
                    labels[at(k)] = label::ROAD;
                    *walked += 1;
                    k += dir;
                }
                return Some((corner.rem_euclid(n) as usize, Stop::Angle));
            }
        }
        arc += step;
        let turned = crate::sensor::wrap_pi((b[1].atan2(b[0]) - start_azimuth) as f32).abs();
        if arc > params.max_walk_m || f64::from(turned) > max_turn {
            return Some((next.rem_euclid(n) as usize, Stop::Length));
        }
        labels[at(next)] = label::ROAD;
        *walked += 1;
        heights.push(b[2]);
        trail.push(next);
        j = next;
    }
}

/// The point within `len` ahead of `from` where the ring bends most (smallest cosine between
/// the segments before and after it).
fn sharpest(from: isize, dir: isize, n: isize, p: &impl Fn(isize) -> [f64; 3], len: f64) -> isize {
    let start = p(from);
    let mut best = (from, f64::INFINITY);
    let mut k = from;
    for _ in 0..n.min(4096) {
        if horizontal(p(k), start) > len {
            break;
        }
        if let (Some(a), Some(c)) = (ahead_by(k, -dir, n, p, len), ahead_by(k, dir, n, p, len)) {
            let b = p(k);
            let (v1, v2) = (sub(b, a), sub(c, b));
            let cos = dot(v1, v2) / (dot(v1, v1).sqrt() * dot(v2, v2).sqrt()).max(1e-12);
            if cos < best.1 {
                best = (k, cos);
            }
        }
        k += dir;
    }
    best.0
}

/// The walked point at least `len` metres (horizontally) behind the trail's end.
fn back_by(trail: &[isize], p: &impl Fn(isize) -> [f64; 3], len: f64) -> Option<[f64; 3]> {
    let head = p(*trail.last()?);
    trail
        .iter()
        .rev()
        .map(|&j| p(j))
        .find(|q| horizontal(*q, head) >= len)
}

/// The ring point at least `len` metres ahead of `from`, within a few times that arc.
fn ahead_by(
    from: isize,
    dir: isize,
    n: isize,
    p: &impl Fn(isize) -> [f64; 3],
    len: f64,
) -> Option<[f64; 3]> {
    let b = p(from);
    let mut j = from;
    for _ in 0..n.min(4096) {
        j += dir;
        let q = p(j);
        let d = horizontal(q, b);
        if d >= len {
            return Some(q);
        }
    }
    None
}

fn mark_beyond(
    points: &[[f32; 3]],
    ring: &[u32],
    j_stop: usize,
    dir: isize,
    (extent, max_gap): (f64, f64),
    labels: &mut [u8],
    mut marked: Option<&mut Vec<u32>>,
) {
    let n = ring.len() as isize;
    let stop = points[ring[j_stop] as usize];
    let mut prev = stop;
    let mut j = j_stop as isize;
    for _ in 0..n {
        let i = ring[j.rem_euclid(n) as usize] as usize;
        if labels[i] == label::ROAD {
            break;
        }
        let q = points[i];
        let d = planar(f64::from(q[0] - stop[0]), f64::from(q[1] - stop[1]));
        // A jump in range means the ring left the obstacle for whatever lies behind it (often
        // road again, behind a parked car): unknown, not non-road.
        let step = planar(f64::from(q[0] - prev[0]), f64::from(q[1] - prev[1]));
        if d > extent || step > max_gap {
            break;
        }
        prev = q;
        labels[i] = label::NOT_ROAD;
        if let Some(m) = marked.as_deref_mut() {
            m.push(i as u32);
        }
        j += dir;
    }
}

/// The points of one stop's non-road run (in ring order from the stop) that are a curb and
/// the sidewalk behind it, or none when the run is not a low step.
fn curb_beyond<'a>(
    points: &[[f32; 3]],
    marked: &'a [u32],
    last_road: [f32; 3],
) -> impl Iterator<Item = u32> + 'a {
    let Some(&first) = marked.first() else {
        return [].iter().copied();
    };
    let stop = points[first as usize];
    let near = marked
        .iter()
        .take_while(|&&i| {
            let q = points[i as usize];
            planar(f64::from(q[0] - stop[0]), f64::from(q[1] - stop[1])) <= CURB_EXTENT_M
        })
        .count();
    let rises = marked[..near]
        .iter()
        .map(|&i| f64::from(points[i as usize][2] - last_road[2]));
    let (lo, hi) = rises.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
        (lo.min(r), hi.max(r))
    });
    let step = (CURB_MIN_STEP_M..=CURB_MAX_STEP_M).contains(&hi) && lo >= -CURB_MAX_DIP_M;
    marked[..if step { near } else { 0 }].iter().copied()
}

/// Takes the road label off the walked points within `margin` of where the walk stopped: at a
/// boundary a few centimetres of error put a point on either side, so the truth leaves it out.
fn unmark_before(
    points: &[[f32; 3]],
    ring: &[u32],
    j_stop: usize,
    dir: isize,
    margin: f64,
    labels: &mut [u8],
) {
    let n = ring.len() as isize;
    let stop = points[ring[j_stop] as usize];
    let mut j = j_stop as isize - dir;
    for _ in 0..n {
        let i = ring[j.rem_euclid(n) as usize] as usize;
        let q = points[i];
        if labels[i] != label::ROAD
            || planar(f64::from(q[0] - stop[0]), f64::from(q[1] - stop[1])) > margin
        {
            break;
        }
        labels[i] = label::UNKNOWN;
        j -= dir;
    }
}

fn horizontal(a: [f64; 3], b: [f64; 3]) -> f64 {
    planar(a[0] - b[0], a[1] - b[1])
}

/// The length of (dx, dy). Not `f64::hypot`: that is a libm call guarding against overflow,
/// which metre-scale inputs (from `f32` coordinates) never come near, and it was 1.5 % of
/// an evaluation's instructions.
fn planar(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One ring at 6 m around a sensor 1.8 m up: a road 7 m wide (|y| < 3.5) with 12 cm curbs.
    fn street(n: usize) -> (Vec<[f32; 3]>, Rings) {
        let mut points = Vec::new();
        let mut rings = Rings::default();
        let mut ring = Vec::new();
        for j in 0..n {
            let a = -std::f32::consts::PI + std::f32::consts::TAU * j as f32 / n as f32;
            let (x, y) = (6.0 * a.cos(), 6.0 * a.sin());
            let z = if y.abs() < 3.5 { -1.8 } else { -1.68 };
            ring.push(points.len() as u32);
            points.push([x, y, z]);
            rings.azimuth.push(a);
        }
        rings.rings.push(ring);
        rings.elevation_deg.push(-16.0);
        (points, rings)
    }

    fn straight_path() -> Vec<[f64; 3]> {
        (0..100).map(|i| [f64::from(i) * 0.2, 0.0, -1.8]).collect()
    }

    #[test]
    fn the_walk_labels_the_road_between_the_curbs() {
        let (points, rings) = street(3600);
        let mut labels = vec![label::UNKNOWN; points.len()];
        let s = walk(
            &points,
            &rings,
            1,
            &straight_path(),
            &WalkParams::default(),
            &mut labels,
        );
        assert_eq!(s.rings_walked, 1);
        for (p, l) in points.iter().zip(&labels) {
            let on_road = p[1].abs() < 3.5 && p[0] > 0.0;
            if *l == label::ROAD {
                assert!(on_road, "road label at {p:?}");
            }
            // The last 10 cm before a curb are left unlabelled (`edge_margin_m`).
            if on_road && p[1].abs() < 3.5 - 0.12 {
                assert_eq!(*l, label::ROAD, "missed road at {p:?}");
            }
        }
        // Beyond each curb, the stop point and the next metres are non-road.
        let not_road = labels.iter().filter(|&&l| l == label::NOT_ROAD).count();
        assert!(not_road > 100, "{not_road}");
    }

    #[test]
    fn a_ring_whose_start_is_on_an_obstacle_is_not_walked() {
        let (mut points, rings) = street(3600);
        // A box standing across the path on this ring only, 0.5 m up.
        for p in &mut points {
            if p[0] > 0.0 && p[1].abs() < 0.5 {
                p[2] = -1.3;
            }
        }
        let (mut points2, rings2) = street(3600);
        for p in &mut points2 {
            p[0] *= 1.2;
            p[1] *= 1.2;
        }
        let mut all = points.clone();
        all.extend(points2);
        let mut r = rings;
        let offset = points.len() as u32;
        r.rings
            .push(rings2.rings[0].iter().map(|i| i + offset).collect());
        r.azimuth.extend(rings2.azimuth);
        r.elevation_deg.push(-14.0);
        // Three rings so the median height is the road's.
        let (points3, rings3) = street(3600);
        let offset3 = all.len() as u32;
        all.extend(points3.iter().map(|p| [p[0] * 1.4, p[1] * 1.4, p[2]]));
        r.rings
            .push(rings3.rings[0].iter().map(|i| i + offset3).collect());
        r.azimuth.extend(rings3.azimuth);
        r.elevation_deg.push(-12.0);
        let mut labels = vec![label::UNKNOWN; all.len()];
        let s = walk(
            &all,
            &r,
            3,
            &straight_path(),
            &WalkParams::default(),
            &mut labels,
        );
        assert_eq!((s.rings_walked, s.rings_blocked), (2, 1));
    }
}
