//! Which of the road the camera sees lies in the shade of what the lidar sees (issue 26): the
//! sun's visibility from the lidar geometry, for the shadow class of a road wholly in shade.
//!
//! From the frame's reference scan, in the lidar frame:
//! 1. A 2.5-D height map: per `shade_cell_m` square cell within `shade_range_m` of the lidar,
//!    the highest return's height above the scan's road plane. A cell whose highest return
//!    came from the top beam (within `shade_top_beam_margin_deg` of the scan's highest
//!    elevation angle) is taken to continue upward without end: the lidar's vertical field
//!    stops there (+15° for a VLP-16), a wall seen to the top beam need not stop.
//! 2. Up to `shade_samples` road points, evenly spread over the lidar road points the camera
//!    sees (projected into its image).
//! 3. From each, a march towards the sun over the height map in half-cell steps: the point is
//!    in shade when a cell stands higher than the sun ray above it plus `shade_clearance_m`.
//!
//! The sun direction comes from the frame's time and place (SPA) and the vehicle's heading,
//! rotated into the lidar frame; the vehicle is taken as level (its few degrees of pitch and
//! roll move the ray by as many degrees). What it cannot see: blockers beyond the map or the
//! lidar's range, thin blockers the scan's sampling misses, and cloud — the image check in
//! [`crate::conditions`] stands for the last.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;
use crate::conditions::ConditionParams;
use crate::scan::ProcessedScan;
use crate::walk::label;

/// One road sample: its pixel and what the lidar geometry says of its light.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShadeSample {
    pub u: u32,
    pub v: u32,
    /// Something the lidar sees stands between it and the sun.
    pub shaded: bool,
}

/// The direction to the sun, east-north-up, from its azimuth (° from north, clockwise) and
/// elevation (°).
#[must_use]
pub fn sun_enu(azimuth_deg: f64, elevation_deg: f64) -> Vector3<f64> {
    let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    Vector3::new(a.sin() * e.cos(), a.cos() * e.cos(), e.sin())
}

/// An east-north-up direction in the vehicle frame (x forward, y left, z up) of a level
/// vehicle heading `heading_deg` (° from north, clockwise).
#[must_use]
pub fn enu_to_vehicle(d: Vector3<f64>, heading_deg: f64) -> Vector3<f64> {
    let h = heading_deg.to_radians();
    let forward = Vector3::new(h.sin(), h.cos(), 0.0);
    let left = Vector3::new(-h.cos(), h.sin(), 0.0);
    Vector3::new(d.dot(&forward), d.dot(&left), d.z)
}

/// The road samples of `scan` with their shade, `sun` the unit direction to the sun in the
/// lidar frame. `None` without a road plane, with the sun below `shade_min_sun_elevation_deg`
/// over the road plane, or when no road point is in the camera's view.
#[must_use]
pub fn road_shade(
    scan: &ProcessedScan,
    sun: Vector3<f64>,
    camera: &CameraModel,
    camera_from_lidar: &Isometry3<f64>,
    params: &ConditionParams,
) -> Option<Vec<ShadeSample>> {
    // The walked points, road or not: [`shade_samples`] keeps the road ones it samples.
    let project = |p: [f32; 3]| {
        let q = camera_from_lidar * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        camera.project([q.x, q.y, q.z])
    };
    shade_samples(
        &scan.points,
        &scan.labels,
        &scan.walked,
        scan.road_plane?,
        sun,
        &project,
        params,
    )
}

/// [`road_shade`] of any cloud: `points` in the lidar frame with their `labels`
/// ([`label::REMOVED`] ones are left out), `road` indices of its points of which the
/// [`label::ROAD`] ones are sampled (those without a label count as road), `plane` the
/// road as z = a·x + b·y + c, `project` a point's pixel (`None` out of view).
#[must_use]
pub fn shade_samples(
    points: &[[f32; 3]],
    labels: &[u8],
    road: &[u32],
    plane: [f64; 3],
    sun: Vector3<f64>,
    project: &dyn Fn([f32; 3]) -> Option<(u32, u32)>,
    params: &ConditionParams,
) -> Option<Vec<ShadeSample>> {
    let [a, b, c] = plane;
    let sun = sun.try_normalize(1e-9)?;
    // Elevation over the road plane, and the sun's bearing along it.
    let normal = Vector3::new(-a, -b, 1.0).normalize();
    let sin_el = sun.dot(&normal);
    if sin_el < params.shade_min_sun_elevation_deg.to_radians().sin() {
        return None;
    }
    let horizontal = (sun - normal * sin_el).try_normalize(1e-9)?;
    let rise = sin_el / (1.0 - sin_el * sin_el).max(1e-12).sqrt();
    let height = |p: &[f32; 3]| f64::from(p[2]) - (a * f64::from(p[0]) + b * f64::from(p[1]) + c);

    let map = HeightMap::new(points, labels, params, plane)?;

    // The road points the camera sees, thinned to about `shade_samples` (projected lazily:
    // every k-th road point first, more only when too few land in view).
    let wanted = params.shade_samples.max(1);
    let mut seen = Vec::with_capacity(wanted);
    let mut step = (road.len() / (4 * wanted)).max(1);
    loop {
        seen.clear();
        for &i in road.iter().step_by(step) {
            let Some(&p) = points.get(i as usize) else {
                continue;
            };
            if labels.get(i as usize).is_some_and(|&l| l != label::ROAD) {
                continue;
            }
            if let Some((u, v)) = project(p) {
                seen.push((p, u, v));
            }
        }
        if seen.len() >= wanted || step == 1 {
            break;
        }
        step = (step * seen.len().max(1) / wanted).clamp(1, step - 1);
    }
    if seen.is_empty() {
        return None;
    }
    let thin = seen.len().div_ceil(wanted);
    let samples = seen
        .iter()
        .step_by(thin)
        .map(|&(p, u, v)| {
            let xy = [f64::from(p[0]), f64::from(p[1])];
            ShadeSample {
                u,
                v,
                shaded: map.blocks(
                    xy,
                    height(&p) + params.shade_clearance_m,
                    [horizontal.x, horizontal.y],
                    rise,
                ),
            }
        })
        .collect();
    Some(samples)
}

/// Highest return per cell, heights above the road plane; `f32::INFINITY` for a column seen
/// up to the top beam, `f32::NEG_INFINITY` for an empty cell.
struct HeightMap {
    cell: f64,
    half: f64,
    n: usize,
    top: Vec<f32>,
}

impl HeightMap {
    fn new(
        points: &[[f32; 3]],
        labels: &[u8],
        params: &ConditionParams,
        [a, b, c]: [f64; 3],
    ) -> Option<Self> {
        let cell = params.shade_cell_m;
        let half = params.shade_range_m;
        if !(cell > 0.0 && half > cell) {
            return None;
        }
        let n = (2.0 * half / cell).ceil() as usize;
        // The scan's highest beam: the largest elevation angle any return came from (as its
        // tangent, which orders the same and spares an arctangent per point).
        let elevation = |p: &[f32; 3]| {
            let (x, y) = (f64::from(p[0]), f64::from(p[1]));
            let r = (x * x + y * y).sqrt();
            if r > 1e-6 {
                f64::from(p[2]) / r
            } else {
                f64::NEG_INFINITY
            }
        };
        let kept = |i: usize| labels.get(i).is_none_or(|&l| l != label::REMOVED);
        // One pass: per cell the highest return and the steepest one; the scan's top beam over
        // every return (those beyond the map too).
        let mut top = vec![f32::NEG_INFINITY; n * n];
        let mut steepest = vec![f32::NEG_INFINITY; n * n];
        let mut top_beam = f64::NEG_INFINITY;
        for (i, p) in points.iter().enumerate() {
            if !kept(i) || !p.iter().all(|x| x.is_finite()) {
                continue;
            }
            let e = elevation(p);
            top_beam = top_beam.max(e);
            let Some(k) = Self::index(cell, half, n, f64::from(p[0]), f64::from(p[1])) else {
                continue;
            };
            let height = f64::from(p[2]) - (a * f64::from(p[0]) + b * f64::from(p[1]) + c);
            top[k] = top[k].max(height as f32);
            steepest[k] = steepest[k].max(e as f32);
        }
        if !top_beam.is_finite() {
            return None;
        }
        let open_from = (top_beam.atan() - params.shade_top_beam_margin_deg.to_radians()).tan();
        for (t, &e) in top.iter_mut().zip(&steepest) {
            if f64::from(e) >= open_from {
                *t = f32::INFINITY;
            }
        }
        Some(Self { cell, half, n, top })
    }

    fn index(cell: f64, half: f64, n: usize, x: f64, y: f64) -> Option<usize> {
        let (i, j) = ((x + half) / cell, (y + half) / cell);
        (i >= 0.0 && j >= 0.0 && (i as usize) < n && (j as usize) < n)
            .then(|| j as usize * n + i as usize)
    }

    /// True when a cell along `direction` from `from` stands above `base + rise · distance`.
    fn blocks(&self, from: [f64; 2], base: f64, direction: [f64; 2], rise: f64) -> bool {
        let step = self.cell / 2.0;
        let mut s = self.cell;
        loop {
            let (x, y) = (from[0] + s * direction[0], from[1] + s * direction[1]);
            let Some(k) = Self::index(self.cell, self.half, self.n, x, y) else {
                return false;
            };
            if f64::from(self.top[k]) > base + rise * s {
                return true;
            }
            s += step;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lidar 1.9 m over a flat road: z = −1.9 in its frame.
    const PLANE: [f64; 3] = [0.0, 0.0, -1.9];

    /// Road points 5–25 m ahead, 3 m either side, and a wall along y = `wall_y` from the road
    /// up to `wall_top` above it.
    fn scene(wall_y: f64, wall_top: f64) -> (Vec<[f32; 3]>, Vec<u8>, Vec<u32>) {
        let (mut points, mut labels, mut road) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..=40 {
            for j in -6..=6 {
                road.push(points.len() as u32);
                points.push([5.0 + 0.5 * i as f32, 0.5 * j as f32, -1.9]);
                labels.push(label::ROAD);
            }
        }
        for i in 0..=120 {
            for k in 0..=((wall_top / 0.25) as usize) {
                points.push([
                    0.25 * i as f32,
                    wall_y as f32,
                    (-1.9 + 0.25 * k as f64) as f32,
                ]);
                labels.push(label::NOT_ROAD);
            }
        }
        (points, labels, road)
    }

    fn share(points: &[[f32; 3]], labels: &[u8], road: &[u32], sun: Vector3<f64>) -> f64 {
        // Every point in view, at a pixel of its own.
        let index = |p: [f32; 3]| Some(((4.0 * p[0]) as u32, (4.0 * (p[1] + 10.0)) as u32));
        let samples = shade_samples(
            points,
            labels,
            road,
            PLANE,
            sun,
            &index,
            &ConditionParams::default(),
        )
        .expect("samples");
        assert!(samples.len() >= 100, "{}", samples.len());
        samples.iter().filter(|s| s.shaded).count() as f64 / samples.len() as f64
    }

    /// The sun 30° up, straight to the left (+y).
    fn from_the_left() -> Vector3<f64> {
        let e = 30_f64.to_radians();
        Vector3::new(0.0, e.cos(), e.sin())
    }

    /// A tall return far off: the scan's top beam, so the wall's top is not.
    fn with_a_higher_beam(scene: &mut (Vec<[f32; 3]>, Vec<u8>, Vec<u32>)) {
        scene.0.push([-30.0, -30.0, 40.0]);
        scene.1.push(label::NOT_ROAD);
    }

    #[test]
    fn a_tall_wall_between_the_road_and_the_sun_shades_all_of_it() {
        let mut s = scene(6.0, 12.0);
        with_a_higher_beam(&mut s);
        assert!((share(&s.0, &s.1, &s.2, from_the_left()) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_same_wall_on_the_far_side_shades_none_of_it() {
        let mut s = scene(-6.0, 12.0);
        with_a_higher_beam(&mut s);
        assert!(share(&s.0, &s.1, &s.2, from_the_left()) < 1e-9);
    }

    #[test]
    fn a_low_wall_shades_the_road_near_it_only() {
        // 3 m high, 6 m to the left of the road's middle: the ray from the road's near edge
        // (3 m away) passes 1.7 m up, from its far edge (9 m away) 5.2 m up.
        let mut s = scene(6.0, 3.0);
        with_a_higher_beam(&mut s);
        let shaded = share(&s.0, &s.1, &s.2, from_the_left());
        assert!(shaded > 0.2 && shaded < 0.8, "{shaded}");
    }

    #[test]
    fn a_wall_seen_up_to_the_top_beam_continues_upward() {
        // A wall up to the lidar's own height (1.9 m): at every distance its top is at 0°, as
        // high as anything came back from. Seen to the top beam, it may go on upward: the road
        // is in its shade. The same wall under a higher beam ends where it is seen to end, and
        // the sun 30° up clears it over the whole road (1.7 m + 0.3 m up at 3 m).
        let s = scene(6.0, 1.9);
        assert!((share(&s.0, &s.1, &s.2, from_the_left()) - 1.0).abs() < 1e-9);
        let mut seen_over = scene(6.0, 1.9);
        with_a_higher_beam(&mut seen_over);
        let shaded = share(&seen_over.0, &seen_over.1, &seen_over.2, from_the_left());
        assert!(shaded < 1e-9, "{shaded}");
    }

    #[test]
    fn a_sun_below_the_horizon_gives_no_samples() {
        let s = scene(6.0, 3.0);
        let low = Vector3::new(0.0, 1.0, -0.1);
        let none = shade_samples(
            &s.0,
            &s.1,
            &s.2,
            PLANE,
            low,
            &|_| Some((0, 0)),
            &ConditionParams::default(),
        );
        assert!(none.is_none());
    }

    #[test]
    fn the_sun_turns_with_the_vehicle() {
        // Sun in the east, vehicle heading north: the sun is on its right (−y).
        let d = enu_to_vehicle(sun_enu(90.0, 0.0), 0.0);
        assert!((d - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12, "{d:?}");
        // Heading east: ahead.
        let d = enu_to_vehicle(sun_enu(90.0, 0.0), 90.0);
        assert!((d - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{d:?}");
    }
}
