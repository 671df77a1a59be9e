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
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WalkSummary {
    /// Rings whose walk started (a start point on the road was found).
    pub rings_walked: usize,
    /// Ground rings whose start point was rejected (something stands in the path).
    pub rings_blocked: usize,
    /// Why the walks stopped: angle, curb, gap, length, met (one count per side).
    pub stops: [usize; 5],
    /// Walks started beside an obstacle in the lane rather than on the path's crossing.
    pub side_seeds: usize,
    /// Horizontal range of the farthest start point (m).
    pub farthest_seed_m: f64,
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
    let sweep = Sweep {
        points,
        rings,
        ground_rings,
        heights: None,
    };
    walk_sweep(&sweep, path, params, labels, beyond_curb)
}

/// One sweep as the walk sees it.
#[derive(Debug, Clone, Copy)]
pub struct Sweep<'a> {
    pub points: &'a [[f32; 3]],
    pub rings: &'a Rings,
    /// The lowest rings are walked, this many.
    pub ground_rings: usize,
    /// Height of each point above the sweep's fitted ground plane ([`crate::ground`]), when
    /// one was found: the height tests use it instead of the lidar's own z (which tilts with
    /// the mounting), a start point must lie on the plane, and rings whose start is blocked
    /// are seeded again on the ground beside the obstacle, within the lane ahead.
    pub heights: Option<&'a [f32]>,
}

impl Sweep<'_> {
    /// The height of point `i`: above the ground plane, or the lidar's z without one.
    fn z(&self, i: usize) -> f64 {
        match self.heights {
            Some(h) => f64::from(h[i]),
            None => f64::from(self.points[i][2]),
        }
    }
}

/// [`walk_noting_curbs`] over a [`Sweep`].
pub fn walk_sweep(
    sweep: &Sweep<'_>,
    path: &[[f64; 3]],
    params: &WalkParams,
    labels: &mut [u8],
    beyond_curb: &mut Vec<u32>,
) -> WalkSummary {
    let points = sweep.points;
    let mut summary = WalkSummary::default();
    let members: Vec<Vec<u32>> = sweep
        .rings
        .rings
        .iter()
        .take(sweep.ground_rings)
        .map(|r| {
            r.iter()
                .copied()
                .filter(|&i| labels[i as usize] != label::REMOVED)
                .collect()
        })
        .collect();
    // Start candidates and their height above the path (or above the ground plane).
    let starts: Vec<Option<(usize, f64)>> = members
        .iter()
        .map(|ring| {
            crossing(points, ring, path).map(|(j, q)| {
                let i = ring[j] as usize;
                match sweep.heights {
                    Some(h) => (j, f64::from(h[i])),
                    None => (j, f64::from(points[i][2]) - q[2]),
                }
            })
        })
        .collect();
    let tolerance = params.start_height_tolerance_m;
    // With a ground plane the start must lie on it; without one, the road is the lowest
    // surface the path meets: something standing in the path (a car ahead) lifts the start of
    // the rings it covers, never lowers it. A few rings may start on returns below the road
    // (multipath reflections off wet or shiny surfaces, which KITTI's HDL-64E records metres
    // under the street), so the reference is the lowest height that a quarter of the rings
    // (at least two) agree on.
    let reference = if sweep.heights.is_some() {
        Some(0.0)
    } else {
        let mut offsets: Vec<f64> = starts.iter().flatten().map(|s| s.1).collect();
        offsets.sort_by(f64::total_cmp);
        let quorum = (offsets.len().div_ceil(4)).max(2).min(offsets.len());
        (0..offsets.len())
            .find(|&i| {
                offsets[i..]
                    .iter()
                    .take_while(|&&o| o - offsets[i] <= tolerance)
                    .count()
                    >= quorum
            })
            .map(|i| offsets[i])
            .or(offsets.first().copied())
    };
    let Some(reference) = reference else {
        return summary;
    };
    // On the plane a start is held as tightly as a seed beside an obstacle: 20 cm up is the
    // bottom edge of a car's bumper, and a walk started there runs along the car's face.
    let tolerance = if sweep.heights.is_some() {
        params.seed_height_tolerance_m
    } else {
        tolerance
    };
    let mut walked = vec![false; members.len()];
    let mut blocked = Vec::new();
    for (k, (ring, start)) in members.iter().zip(&starts).enumerate() {
        match *start {
            Some((j0, offset)) if (offset - reference).abs() <= tolerance => {
                walk_ring(
                    sweep,
                    ring,
                    j0,
                    params,
                    labels,
                    &mut summary.stops,
                    beyond_curb,
                );
                note_seed(&mut summary, points[ring[j0] as usize]);
                walked[k] = true;
            }
            Some(_) => {
                summary.rings_blocked += 1;
                blocked.push(k);
            }
            None => {}
        }
    }
    // A ring whose crossing is blocked (a car standing on it, a pole in the lane) is seeded
    // again on the ground of the lane ahead, at most once on each side of it, where the
    // ground is the road the other rings walked: within a curb's height of its level, not a
    // raised floor or sidewalk that the plane's tolerance alone would take.
    if sweep.heights.is_some() && !blocked.is_empty() {
        let lane = LaneIndex::new(path);
        let level = road_level(sweep, &members, &lane, params, labels);
        for k in blocked {
            let ring = &members[k];
            for j in side_seeds(sweep, ring, &lane, level, params, labels) {
                if labels[ring[j] as usize] == label::ROAD {
                    continue;
                }
                walk_ring(
                    sweep,
                    ring,
                    j,
                    params,
                    labels,
                    &mut summary.stops,
                    beyond_curb,
                );
                note_seed(&mut summary, points[ring[j] as usize]);
                summary.side_seeds += 1;
                walked[k] = true;
            }
        }
    }
    summary.rings_walked = walked.iter().filter(|&&w| w).count();
    // A point marked beyond a curb may be road again after the other side's walk.
    beyond_curb.retain(|&i| labels[i as usize] == label::NOT_ROAD);
    beyond_curb.sort_unstable();
    beyond_curb.dedup();
    summary
}

fn note_seed(summary: &mut WalkSummary, p: [f32; 3]) {
    let rho = planar(f64::from(p[0]), f64::from(p[1]));
    summary.farthest_seed_m = summary.farthest_seed_m.max(rho);
}

/// The path's point at each horizontal range from the sensor, for "is this point in the lane
/// ahead": a point is in the lane when it lies within a lane's half width of the path's point
/// at its own range.
#[derive(Debug, Clone)]
pub struct LaneIndex {
    /// `at[k]`: the path's first point at a range of at least `k · STEP` m (x, y).
    at: Vec<Option<[f64; 2]>>,
}

impl LaneIndex {
    const STEP_M: f64 = 0.1;
    const MAX_M: f64 = 80.0;

    /// Indexes a path (lidar frame, ordered from now on).
    #[must_use]
    pub fn new(path: &[[f64; 3]]) -> Self {
        let n = (Self::MAX_M / Self::STEP_M) as usize + 1;
        let mut at = vec![None; n];
        let mut k = 0usize;
        for q in path {
            let rho = planar(q[0], q[1]);
            while k < n && k as f64 * Self::STEP_M <= rho {
                at[k] = Some([q[0], q[1]]);
                k += 1;
            }
        }
        Self { at }
    }

    /// Horizontal distance of `p` from the path's point at the same range (m), `None` when the
    /// path does not reach that range.
    #[must_use]
    pub fn offset_m(&self, p: [f32; 3]) -> Option<f64> {
        let (x, y) = (f64::from(p[0]), f64::from(p[1]));
        let rho = planar(x, y);
        // rho ≥ 0: adding ½ and truncating rounds (no libm call).
        let q = (*self.at.get((rho / Self::STEP_M + 0.5) as usize)?)?;
        Some(planar(x - q[0], y - q[1]))
    }
}

/// The height of the road walked in the lane ahead (the median over the rings' road points
/// within the lane's half width of the path), `None` when no ring walked any there.
fn road_level(
    sweep: &Sweep<'_>,
    members: &[Vec<u32>],
    lane: &LaneIndex,
    params: &WalkParams,
    labels: &[u8],
) -> Option<f64> {
    let mut heights: Vec<f64> = members
        .iter()
        .flatten()
        .filter(|&&i| labels[i as usize] == label::ROAD)
        .filter(|&&i| {
            lane.offset_m(sweep.points[i as usize])
                .is_some_and(|o| o <= params.lane_half_width_m)
        })
        .map(|&i| sweep.z(i as usize))
        .collect();
    if heights.is_empty() {
        return None;
    }
    let mid = heights.len() / 2;
    Some(*heights.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// Seeds on one ring's ground within the lane ahead that is not road yet: the point on the
/// plane (its neighbours too: flat) nearest to where the lane's centre crosses the ring, on
/// each side of it.
fn side_seeds(
    sweep: &Sweep<'_>,
    ring: &[u32],
    lane: &LaneIndex,
    level: Option<f64>,
    params: &WalkParams,
    labels: &[u8],
) -> Vec<usize> {
    let n = ring.len();
    if n < 8 {
        return Vec::new();
    }
    let tolerance = params.seed_height_tolerance_m;
    let flat = |j: usize| {
        let z = sweep.z(ring[j] as usize);
        z.abs() <= tolerance
            && level.is_none_or(|l| (z - l).abs() < params.curb_height_m)
            && seed_ground(sweep, ring, j, params, labels)
    };
    // The lane's points of this ring, with how far each is from the lane's centre.
    let mut best: [Option<(f64, usize)>; 2] = [None, None];
    let mut lane_points: Vec<(usize, f64)> = Vec::new();
    for (j, &i) in ring.iter().enumerate() {
        // Unwalked, or marked non-road beyond a stop: the far side of a narrow obstacle in the
        // lane (a pole, a car) is road again where it lies flat on the ground.
        if !matches!(labels[i as usize], label::UNKNOWN | label::NOT_ROAD) {
            continue;
        }
        let Some(offset) = lane.offset_m(sweep.points[i as usize]) else {
            continue;
        };
        if offset <= params.lane_half_width_m {
            lane_points.push((j, offset));
        }
    }
    if lane_points.is_empty() {
        return Vec::new();
    }
    // The side of the centre a point is on: the sign of its azimuth from the nearest one.
    let centre = lane_points
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0.0, |&(j, _)| sweep.rings.azimuth[ring[j] as usize]);
    for &(j, offset) in &lane_points {
        if !flat(j) {
            continue;
        }
        let side = usize::from(
            crate::sensor::wrap_pi(sweep.rings.azimuth[ring[j] as usize] - centre) < 0.0,
        );
        if best[side].is_none_or(|(o, _)| offset < o) {
            best[side] = Some((offset, j));
        }
    }
    best.iter().flatten().map(|&(_, j)| j).collect()
}

/// Whether a seed's neighbourhood is road-like: along the ring, a segment (as long as the
/// walk's) on each side of it holds points, none removed and none a gap apart, within half a
/// curb of its height, and the ring does not bend there. A point on a curb's edge or face
/// fails: one side rises or drops, or the trace turns. (A walk's angle test needs a segment
/// behind it, so a walk started on an edge would not see the corner it starts on.)
fn seed_ground(
    sweep: &Sweep<'_>,
    ring: &[u32],
    j: usize,
    params: &WalkParams,
    labels: &[u8],
) -> bool {
    let n = ring.len() as isize;
    let at = |k: isize| ring[k.rem_euclid(n) as usize] as usize;
    let p = |k: isize| {
        let q = sweep.points[at(k)];
        [f64::from(q[0]), f64::from(q[1]), f64::from(q[2])]
    };
    let j = j as isize;
    let (here, z) = (p(j), sweep.z(at(j)));
    let segment_m = params
        .segment_m
        .max(planar(here[0], here[1]) * params.segment_per_range);
    let mut ends = [here; 2];
    for (end, dir) in ends.iter_mut().zip([-1isize, 1]) {
        let mut k = j;
        loop {
            let next = k + dir;
            if (next - j).abs() >= n {
                return false;
            }
            let q = p(next);
            if labels[at(next)] == label::REMOVED
                || horizontal(q, p(k)) > params.max_gap_m
                || (sweep.z(at(next)) - z).abs() >= params.curb_height_m / 2.0
            {
                return false;
            }
            if horizontal(q, here) >= segment_m {
                *end = q;
                break;
            }
            k = next;
        }
    }
    let (v1, v2) = (sub(here, ends[0]), sub(ends[1], here));
    let cos = dot(v1, v2) / (dot(v1, v1).sqrt() * dot(v2, v2).sqrt()).max(1e-12);
    cos >= params.max_angle_change_deg.to_radians().cos()
}

/// Where the path crosses the ring: the first path point whose horizontal distance from the
/// sensor reaches the ring's range at that azimuth. Returns the ring position nearest to it
/// and that path point.
fn crossing(points: &[[f32; 3]], ring: &[u32], path: &[[f64; 3]]) -> Option<(usize, [f64; 3])> {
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
            return Some((pick, *q));
        }
    }
    None
}

fn walk_ring(
    sweep: &Sweep<'_>,
    ring: &[u32],
    j0: usize,
    params: &WalkParams,
    labels: &mut [u8],
    stops: &mut [usize; 5],
    beyond_curb: &mut Vec<u32>,
) {
    let points = sweep.points;
    let n = ring.len();
    labels[ring[j0] as usize] = label::ROAD;
    let mut walked = 1usize;
    for dir in [1isize, -1] {
        let stop = walk_side(sweep, ring, j0, dir, params, labels, &mut walked);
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
            let last_road = ring[(j_stop as isize - dir).rem_euclid(n) as usize] as usize;
            beyond_curb.extend(curb_beyond(sweep, &marked, last_road));
        }
        if walked >= n {
            break;
        }
    }
}

/// Walks one way from `j0`; returns the stop position and why.
fn walk_side(
    sweep: &Sweep<'_>,
    ring: &[u32],
    j0: usize,
    dir: isize,
    params: &WalkParams,
    labels: &mut [u8],
    walked: &mut usize,
) -> Option<(usize, Stop)> {
    let points = sweep.points;
    let n = ring.len() as isize;
    let at = |j: isize| ring[j.rem_euclid(n) as usize] as usize;
    let p = |j: isize| {
        let q = points[at(j)];
        [f64::from(q[0]), f64::from(q[1]), f64::from(q[2])]
    };
    let z = |j: isize| sweep.z(at(j));
    let max_cos = params.max_angle_change_deg.to_radians().cos();
    // Heights and arc positions of the road walked on this side, newest last.
    let start = p(j0 as isize);
    let start_azimuth = start[1].atan2(start[0]);
    let max_turn = params.max_azimuth_deg.to_radians();
    // Segments long enough that range noise cannot bend them: on a far ring neighbouring
    // returns are centimetres apart and a few centimetres of noise would turn a short segment
    // by tens of degrees.
    let segment_m = params
        .segment_m
        .max(planar(start[0], start[1]) * params.segment_per_range);
    let mut heights: Vec<f64> = vec![z(j0 as isize)];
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
        let b_z = z(next);
        if (b_z - road_z).abs() >= params.curb_height_m {
            return Some((next.rem_euclid(n) as usize, Stop::Curb));
        }
        if let (Some(a), Some(c)) = (
            back_by(&trail, &p, segment_m),
            ahead_by(next, dir, n, &p, segment_m),
        ) {
            let v1 = sub(b, a);
            let v2 = sub(c, b);
            let cos = dot(v1, v2) / (dot(v1, v1).sqrt() * dot(v2, v2).sqrt()).max(1e-12);
            if cos < max_cos {
                // The segments span a few decimetres, so the bend is first seen up to a
                // segment before the corner. Stop at the sharpest point within that segment;
                // the points before it are still road.
                let corner = sharpest(next, dir, n, &p, segment_m);
                let mut k = next;
                while k != corner {
                    if (z(k) - road_z).abs() >= params.curb_height_m {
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
        heights.push(b_z);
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
    sweep: &Sweep<'_>,
    marked: &'a [u32],
    last_road: usize,
) -> impl Iterator<Item = u32> + 'a {
    let points = sweep.points;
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
    let road_z = sweep.z(last_road);
    let rises = marked[..near].iter().map(|&i| sweep.z(i as usize) - road_z);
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
        let (s, labels) = walk_without_plane(&points, &rings);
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

    /// Walks one ring of `street` along the straight path, heights from the lidar's own z (no
    /// ground plane: the start is the lowest surface the path meets).
    fn walk_without_plane(points: &[[f32; 3]], rings: &Rings) -> (WalkSummary, Vec<u8>) {
        let mut labels = vec![label::UNKNOWN; points.len()];
        let s = walk(
            points,
            rings,
            1,
            &straight_path(),
            &WalkParams::default(),
            &mut labels,
        );
        (s, labels)
    }

    /// Walks one ring of `street` along the straight path, heights taken from the road
    /// plane 1.8 m below the sensor.
    fn walk_on_plane(points: &[[f32; 3]], rings: &Rings) -> (WalkSummary, Vec<u8>) {
        let heights: Vec<f32> = points.iter().map(|p| p[2] + 1.8).collect();
        let sweep = Sweep {
            points,
            rings,
            ground_rings: 1,
            heights: Some(&heights),
        };
        let mut labels = vec![label::UNKNOWN; points.len()];
        let s = walk_sweep(
            &sweep,
            &straight_path(),
            &WalkParams::default(),
            &mut labels,
            &mut Vec::new(),
        );
        (s, labels)
    }

    #[test]
    fn a_ring_whose_path_crossing_is_blocked_is_seeded_on_the_ground_beside_it() {
        // A car (0.5 m up) standing on the path across |y| < 0.9 m, as when stopped in a queue.
        let (mut points, rings) = street(3600);
        for p in &mut points {
            if p[0] > 0.0 && p[1].abs() < 0.9 {
                p[2] = -1.3;
            }
        }
        let (s, labels) = walk_on_plane(&points, &rings);
        assert_eq!((s.rings_walked, s.rings_blocked, s.side_seeds), (1, 1, 2));
        let mut beside = [0usize; 2];
        for (p, l) in points.iter().zip(&labels) {
            if *l == label::ROAD {
                assert!(p[1].abs() >= 0.9 && p[1].abs() < 3.5, "road label at {p:?}");
            }
            // The lane beside the car, clear of the edge margins, is road on both sides.
            if p[0] > 0.0 && (1.1..1.4).contains(&p[1].abs()) {
                assert_eq!(*l, label::ROAD, "missed road at {p:?}");
                beside[usize::from(p[1] > 0.0)] += 1;
            }
        }
        assert!(beside[0] > 10 && beside[1] > 10, "{beside:?}");
        // Without the plane (the old quorum rule, one ring) the ring's only start is the car's.
        let (s, _) = walk_without_plane(&points, &rings);
        assert_eq!(s.side_seeds, 0);
    }

    #[test]
    fn seeds_never_start_off_the_lane_ahead_or_off_the_ground() {
        // The whole ring ahead is a wall 0.5 m up except a strip of ground 5 m to the left
        // (outside the lane): no seed.
        let (mut points, rings) = street(3600);
        for p in &mut points {
            p[2] = if p[1] < 4.5 { -1.3 } else { -1.8 };
        }
        let (s, labels) = walk_on_plane(&points, &rings);
        assert_eq!((s.rings_walked, s.side_seeds), (0, 0));
        assert!(labels.iter().all(|&l| l == label::UNKNOWN));
    }

    #[test]
    fn a_seed_is_never_on_a_curbs_edge_where_a_walk_would_climb_the_face() {
        // A car across 0.9 m right to 1.21 m left of the path (turning in), the left curb at
        // 1.25 m, and this ring grazing the curb's face at 4 cm for half a metre before its
        // top (9 cm): between the car and the face lie four road points. The simulated car
        // park showed it: a seed on the last of them walked the face and the sidewalk beyond
        // (a 4 cm step passes the 5 cm curb test, and a walk's angle test needs a segment
        // behind it).
        let (mut points, rings) = street(3600);
        for p in &mut points {
            if p[0] > 0.0 {
                p[2] = match p[1] {
                    y if (-0.9..1.215).contains(&y) => -1.3,
                    y if (1.255..1.75).contains(&y) => -1.76,
                    y if y >= 1.75 => -1.71,
                    _ => p[2],
                };
            }
        }
        let (s, labels) = walk_on_plane(&points, &rings);
        for (p, l) in points.iter().zip(&labels) {
            if *l == label::ROAD {
                assert!(p[1] < 1.255, "road label on the curb at {p:?}");
            }
        }
        // The right side is seeded and walked as before.
        assert_eq!((s.rings_blocked, s.side_seeds), (1, 1));
        assert!(
            points
                .iter()
                .zip(&labels)
                .any(|(p, &l)| p[0] > 0.0 && p[1] < -1.1 && l == label::ROAD)
        );
    }
}
