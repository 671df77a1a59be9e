//! The ground plane of one sweep (SPEC §4 step 4, issue "lidar truth that holds on real
//! drives"): the sensor's height and tilt over the road, estimated from the scan itself, so the
//! walk's height tests do not depend on how the lidar is mounted (1.5–2.5 m up, pitched, rolled,
//! yawed any way).
//!
//! The fit is robust by construction: each ground ring is cut into azimuth sectors and only the
//! lowest return of a sector is a candidate (on a fixed-elevation beam a car, a wall or a curb
//! returns *above* the ground behind it), a deterministic RANSAC over the candidates picks the
//! plane most of them agree on, and least squares over every ground-ring point near it refines
//! it. No intensity is used: paint is ground like the asphalt around it.

use nalgebra::{Matrix3, Vector3};

use crate::sensor::Rings;

/// A plane `n·p + d = 0` with `n` the unit upward normal: `height(p) = n·p + d` is a point's
/// height above the ground (m), and `d` the sensor's height (the lidar origin is at `p = 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPlane {
    pub normal: Vector3<f64>,
    pub d: f64,
    /// Candidates within [`INLIER_M`] of the plane, over all candidates.
    pub support: f64,
}

/// Candidates this close to a plane support it (m).
pub const INLIER_M: f64 = 0.08;
/// RANSAC counts candidates this close (m): tight enough that a plane tilted through the road
/// on one side and a 15 cm sidewalk on the other gathers less than the road's own plane.
const DRAW_INLIER_M: f64 = 0.04;
/// Candidates up to this far below a plane count against it (m).
const BELOW_M: f64 = 0.5;
/// The refinement keeps points this close (m).
const REFINE_M: f64 = 0.06;
/// A plane that fewer candidates than this share support is no ground plane (a sweep whose
/// low rings are missing, or that sees only cars around it).
const MIN_SUPPORT: f64 = 0.15;
/// Azimuth sectors per ring for the candidates.
const SECTORS: usize = 90;
/// Horizontal range of the candidates (m): nearer returns are the vehicle itself, farther ones
/// are few and noisy.
const RANGE_M: (f64, f64) = (2.0, 40.0);
/// RANSAC draws (deterministic).
const DRAWS: usize = 160;
/// Largest tilt of the ground from the prior "up" (°).
const MAX_TILT_DEG: f64 = 35.0;

impl GroundPlane {
    /// Height of a point above the plane (m).
    #[must_use]
    pub fn height(&self, p: [f32; 3]) -> f64 {
        self.normal.x * f64::from(p[0])
            + self.normal.y * f64::from(p[1])
            + self.normal.z * f64::from(p[2])
            + self.d
    }

    /// The sensor's height above the ground (m).
    #[must_use]
    pub fn sensor_height_m(&self) -> f64 {
        self.d
    }

    /// The angle between the plane's normal and the lidar's z axis (°).
    #[must_use]
    pub fn tilt_deg(&self) -> f64 {
        self.normal.z.clamp(-1.0, 1.0).acos().to_degrees()
    }

    /// `v` with its component along the normal removed, normalised; `None` when `v` is
    /// (nearly) vertical.
    #[must_use]
    pub fn level(&self, v: Vector3<f64>) -> Option<Vector3<f64>> {
        let flat = v - self.normal * self.normal.dot(&v);
        let n = flat.norm();
        (n > 1e-6).then(|| flat / n)
    }

    /// The foot of the sensor on the plane (the point of the ground straight below it).
    #[must_use]
    pub fn foot(&self) -> Vector3<f64> {
        -self.normal * self.d
    }
}

/// Fits the ground plane to the `ground_rings` lowest rings. `up` is the prior upward direction
/// in the lidar frame (the vehicle's z when the TF says how the lidar is mounted, else the
/// lidar's own z); planes tilted more than 35° from it are not considered. `valid` marks the
/// points that may be used. `None` when too few candidates agree on any plane.
#[must_use]
pub fn fit(
    points: &[[f32; 3]],
    rings: &Rings,
    ground_rings: usize,
    valid: &[bool],
    up: Vector3<f64>,
) -> Option<GroundPlane> {
    let up = up.try_normalize(1e-9)?;
    let (candidates, near) = gather(points, rings, ground_rings, valid);
    let count = candidates.len();
    if count < 12 {
        return None;
    }
    let min_cos = MAX_TILT_DEG.to_radians().cos();
    let mut best: Option<(f64, f64, Vector3<f64>)> = None;
    let mut rng = SplitMix(0x9e37_79b9_7f4a_7c15);
    for _ in 0..DRAWS {
        let mut pick = || candidates.point((rng.next() % count as u64) as usize);
        let (a, b, c) = (pick(), pick(), pick());
        let Some(mut n) = (b - a).cross(&(c - a)).try_normalize(1e-9) else {
            continue;
        };
        if n.dot(&up) < 0.0 {
            n = -n;
        }
        if n.dot(&up) < min_cos {
            continue;
        }
        let d = -n.dot(&a);
        let inliers = f64::from(candidates.draw_support(&n, d));
        // Most support wins; between planes of (nearly) equal support the lower one, because
        // the road is the lowest wide surface (sidewalks and car bodies stand on it).
        let better = match best {
            None => true,
            Some((count, best_d, _)) => {
                inliers > count * 1.05 || (inliers * 1.05 >= count && d > best_d + 0.05)
            }
        };
        if better {
            best = Some((inliers, d, n));
        }
    }
    let (_, d0, n0) = best?;
    let mut plane = GroundPlane {
        normal: n0,
        d: d0,
        support: 0.0,
    };
    // Refine by least squares over every ground-ring point near the plane, to a fixed point:
    // nearby RANSAC planes (another draw, the same scan turned) end on the same inliers and
    // so on the same plane.
    for threshold in [REFINE_M; 6] {
        let Some(next) = refine(&near, &plane, threshold) else {
            break;
        };
        let moved = (next.d - plane.d).abs() + (next.normal - plane.normal).norm();
        plane = next;
        if moved < 1e-9 {
            break;
        }
    }
    let support = candidates.within(&plane.normal, plane.d, INLIER_M);
    plane.support = support as f64 / count as f64;
    (support >= 10 && plane.support >= MIN_SUPPORT).then_some(plane)
}

/// Lanes of the column loops: each lane sums its own share, so the loops vectorise and the
/// sums do not depend on how the compiler schedules them (the same scan, the same plane).
const LANES: usize = 8;

/// One chunk of [`LANES`] points: x, y, z and weight.
type Chunk<'a> = (
    &'a [f32; LANES],
    &'a [f32; LANES],
    &'a [f32; LANES],
    &'a [f32; LANES],
);

/// Points as columns, padded with zeros to a whole number of [`LANES`] (the padding has
/// weight 0, and `len` excludes it).
#[derive(Default)]
struct Columns {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// RANSAC weight of a candidate: 1/r² (r ≥ 2 m): a ring's candidates grow with its
    /// radius, and the vehicle stands on the road while far rings are mostly sidewalks,
    /// verges and plazas. Zero for the padding.
    w: Vec<f32>,
    len: usize,
}

impl Columns {
    fn push(&mut self, p: [f32; 3]) {
        self.x.push(p[0]);
        self.y.push(p[1]);
        self.z.push(p[2]);
        self.w.push(1.0 / (p[0] * p[0] + p[1] * p[1]).max(4.0));
        self.len += 1;
    }

    fn pad(mut self) -> Self {
        let padded = self.len.div_ceil(LANES) * LANES;
        for column in [&mut self.x, &mut self.y, &mut self.z, &mut self.w] {
            column.resize(padded, 0.0);
        }
        self
    }

    fn len(&self) -> usize {
        self.len
    }

    fn point(&self, i: usize) -> Vector3<f64> {
        Vector3::new(
            f64::from(self.x[i]),
            f64::from(self.y[i]),
            f64::from(self.z[i]),
        )
    }

    /// The lanes' chunks of the four columns (arrays: no bounds checks in the lane loops).
    fn chunks(&self) -> impl Iterator<Item = Chunk<'_>> {
        fn lanes(c: &[f32]) -> &[[f32; LANES]] {
            c.as_chunks::<LANES>().0
        }
        lanes(&self.x)
            .iter()
            .zip(lanes(&self.y))
            .zip(lanes(&self.z))
            .zip(lanes(&self.w))
            .map(|(((x, y), z), w)| (x, y, z, w))
    }

    /// The weighted support of the plane `n·p + d = 0` as RANSAC counts it: candidates within
    /// [`DRAW_INLIER_M`] add their weight; a candidate a little below the plane takes twice
    /// its weight away (the ground has nothing just under it, so a plane tilted through a
    /// sidewalk on one side, with the road below it, loses to the road's own plane); returns
    /// far below (multipath) do not count.
    fn draw_support(&self, n: &Vector3<f64>, d: f64) -> f32 {
        let (nx, ny, nz, d) = (n.x as f32, n.y as f32, n.z as f32, d as f32);
        let (inlier, below) = (DRAW_INLIER_M as f32, BELOW_M as f32);
        let mut sum = [0f32; LANES];
        for (x, y, z, w) in self.chunks() {
            for l in 0..LANES {
                let h = nx * x[l] + ny * y[l] + nz * z[l] + d;
                let near = f32::from(u8::from(h.abs() <= inlier));
                let under = f32::from(u8::from(h < -inlier && h >= -below));
                sum[l] += w[l] * (near - 2.0 * under);
            }
        }
        sum.iter().sum()
    }

    /// How many of the points lie within `threshold` of the plane.
    fn within(&self, n: &Vector3<f64>, d: f64, threshold: f64) -> usize {
        let (nx, ny, nz, d, t) = (
            n.x as f32,
            n.y as f32,
            n.z as f32,
            d as f32,
            threshold as f32,
        );
        let mut count = [0u32; LANES];
        for (x, y, z, w) in self.chunks() {
            for l in 0..LANES {
                let h = nx * x[l] + ny * y[l] + nz * z[l] + d;
                count[l] += u32::from(h.abs() <= t && w[l] > 0.0);
            }
        }
        count.iter().map(|&c| c as usize).sum()
    }
}

/// In one pass over the ground rings (a sweep is stored in firing order, so a ring's points
/// are gathered from all over it, and once is cheaper than twice): the candidates, the lowest
/// return of each (ring, azimuth sector) within range; and every valid point within range,
/// what [`refine`] fits in all its rounds.
fn gather(
    points: &[[f32; 3]],
    rings: &Rings,
    ground_rings: usize,
    valid: &[bool],
) -> (Columns, Columns) {
    // Sectors from the azimuth by one multiplication (a division per point costs more).
    let per_rad = SECTORS as f32 / std::f32::consts::TAU;
    let (mut candidates, mut near) = (Columns::default(), Columns::default());
    for ring in rings.rings.iter().take(ground_rings) {
        let mut lowest: [Option<(f32, [f32; 3])>; SECTORS] = [None; SECTORS];
        for &i in ring {
            if !valid[i as usize] {
                continue;
            }
            let p = points[i as usize];
            if !in_range(p) {
                continue;
            }
            near.push(p);
            let a = rings.azimuth[i as usize];
            let s = ((a + std::f32::consts::PI) * per_rad) as usize % SECTORS;
            if lowest[s].is_none_or(|(z, _)| p[2] < z) {
                lowest[s] = Some((p[2], p));
            }
        }
        for &(_, p) in lowest.iter().flatten() {
            candidates.push(p);
        }
    }
    (candidates.pad(), near.pad())
}

/// Whether a point lies within the candidates' horizontal range (squared: no square root).
fn in_range(p: [f32; 3]) -> bool {
    let rho2 = f64::from(p[0]).powi(2) + f64::from(p[1]).powi(2);
    (RANGE_M.0 * RANGE_M.0..=RANGE_M.1 * RANGE_M.1).contains(&rho2)
}

/// Least squares (total: the smallest eigenvector of the scatter) over the ground-ring points
/// (`near`, from [`gather`]) within `threshold` of `plane`. The sums are masked rather
/// than branched on (a point is in or out at random, as far as a branch predictor can tell).
fn refine(near: &Columns, plane: &GroundPlane, threshold: f64) -> Option<GroundPlane> {
    let n = &plane.normal;
    let (nx, ny, nz, d, t) = (
        n.x as f32,
        n.y as f32,
        n.z as f32,
        plane.d as f32,
        threshold as f32,
    );
    // Σ1, Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz over the inliers.
    let mut sums = [0f64; 10];
    for (xs, ys, zs, ws) in near.chunks() {
        for l in 0..LANES {
            let (x, y, z) = (xs[l], ys[l], zs[l]);
            let h = nx * x + ny * y + nz * z + d;
            let m = if h.abs() <= t && ws[l] > 0.0 {
                1.0
            } else {
                0.0
            };
            let (x, y, z) = (f64::from(x) * m, f64::from(y) * m, f64::from(z) * m);
            let (px, py, pz) = (f64::from(xs[l]), f64::from(ys[l]), f64::from(zs[l]));
            sums[0] += m;
            sums[1] += x;
            sums[2] += y;
            sums[3] += z;
            sums[4] += x * px;
            sums[5] += x * py;
            sums[6] += x * pz;
            sums[7] += y * py;
            sums[8] += y * pz;
            sums[9] += z * pz;
        }
    }
    let count = sums[0];
    if count < 30.0 {
        return None;
    }
    let mean = Vector3::new(sums[1], sums[2], sums[3]) / count;
    let scatter = Matrix3::new(
        sums[4], sums[5], sums[6], sums[5], sums[7], sums[8], sums[6], sums[8], sums[9],
    );
    let cov = scatter / count - mean * mean.transpose();
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let mut normal = eig.eigenvectors.column(k).into_owned();
    if normal.dot(&plane.normal) < 0.0 {
        normal = -normal;
    }
    // A refit that swings far from the RANSAC plane has locked onto something else.
    if normal.dot(&plane.normal) < 5f64.to_radians().cos() {
        return None;
    }
    Some(GroundPlane {
        normal,
        d: -normal.dot(&mean),
        support: plane.support,
    })
}

/// A small deterministic generator (SplitMix64): the same scan gives the same plane.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, UnitQuaternion};

    /// Rings of a sensor `height` m over flat ground, tilted by `rotation`, with a box (a car)
    /// 6–10 m ahead, 15 cm sidewalks beyond |y| > 4 m and walls at |y| = 6.5 m.
    fn scene(height: f64, rotation: UnitQuaternion<f64>) -> (Vec<[f32; 3]>, Rings) {
        let mut points = Vec::new();
        let mut rings = Rings::default();
        for k in 0..12 {
            let el = (-20.0 + 1.5 * f64::from(k)).to_radians();
            let mut ring = Vec::new();
            for j in 0..1800 {
                let az = -std::f64::consts::PI + std::f64::consts::TAU * f64::from(j) / 1800.0;
                let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                // Ray in the level frame, cast from (0, 0, height) onto z = 0 (or the sidewalk).
                let world = rotation * dir;
                if world.z >= -1e-3 {
                    continue;
                }
                let mut t = height / -world.z;
                let hit = world * t;
                if hit.y.abs() > 4.0 {
                    t = (height - 0.15) / -world.z;
                }
                let mut hit = world * t;
                // Buildings line the 2.5 m sidewalks.
                if hit.y.abs() > 6.5 {
                    hit = world * (6.5 / world.y.abs().max(1e-6));
                }
                let face = world * (6.0 / world.x.max(1e-6));
                // The car's rear face at x = 6, from its 0.2 m ground clearance up (lower rays
                // pass under it to the ground).
                let hit =
                    if (6.0..10.0).contains(&hit.x) && hit.y.abs() < 0.9 && height + face.z > 0.2 {
                        face
                    } else {
                        hit
                    };
                let local = rotation.inverse() * hit;
                ring.push(points.len() as u32);
                points.push([local.x as f32, local.y as f32, local.z as f32]);
                rings.azimuth.push(local.y.atan2(local.x) as f32);
            }
            ring.sort_by(|&a, &b| rings.azimuth[a as usize].total_cmp(&rings.azimuth[b as usize]));
            rings.rings.push(ring);
            rings.elevation_deg.push(el.to_degrees());
        }
        (points, rings)
    }

    #[test]
    fn the_plane_gives_the_sensor_height_and_tilt_of_any_mounting() {
        for (height, roll, pitch, yaw) in [
            (1.73, 0.0, 0.0, 0.0),
            (2.1, 0.0, 7.0, 90.0),
            (1.5, 3.0, -5.0, 180.0),
            (2.5, 0.0, 12.0, -90.0),
        ] {
            let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(
                f64::to_radians(roll),
                f64::to_radians(pitch),
                f64::to_radians(yaw),
            ));
            let (points, rings) = scene(height, r);
            let valid = vec![true; points.len()];
            let plane = fit(&points, &rings, 12, &valid, Vector3::z()).expect("a plane is found");
            assert!(
                (plane.sensor_height_m() - height).abs() < 0.02,
                "height {height}: fitted {}",
                plane.sensor_height_m()
            );
            let tilt = (roll.to_radians().cos() * pitch.to_radians().cos())
                .acos()
                .to_degrees();
            assert!(
                (plane.tilt_deg() - tilt).abs() < 0.3,
                "tilt {tilt}: fitted {}",
                plane.tilt_deg()
            );
            // Up in the world is the plane's normal in the sensor.
            let up = r.inverse() * Vector3::z();
            assert!(
                plane.normal.dot(&up) > 0.9999,
                "{:?} vs {up:?}",
                plane.normal
            );
        }
    }

    #[test]
    fn too_few_points_give_no_plane() {
        let (points, mut rings) = scene(1.8, UnitQuaternion::identity());
        for r in &mut rings.rings {
            r.truncate(1);
        }
        let valid = vec![true; points.len()];
        assert!(fit(&points, &rings, 12, &valid, Vector3::z()).is_none());
    }
}
