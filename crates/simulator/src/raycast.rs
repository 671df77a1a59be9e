//! Exact ray casting against the scene's solid objects: boxes turned about the vertical,
//! vertical cylinders and spheres, found through a uniform grid over the ground plane.
//!
//! The ground (road, curbs, sidewalks) is not here: it is a height field with vertical steps
//! and is cast in `scene.rs`. Everything is in the world frame (east-north-up, metres).

use nalgebra::Vector3;

use crate::classes::Class;

/// A ray `origin + t · dir`, `dir` of unit length, so `t` is metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vector3<f64>,
    pub dir: Vector3<f64>,
}

impl Ray {
    /// The point at distance `t`.
    #[must_use]
    pub fn at(&self, t: f64) -> Vector3<f64> {
        self.origin + self.dir * t
    }
}

/// A solid's shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box with its centre, half extents along its own axes and the cosine and sine of its
    /// heading about z (kept so a ray test needs no trigonometry). Build with
    /// [`Shape::turned_box`].
    Box {
        center: Vector3<f64>,
        half: Vector3<f64>,
        cos_sin: (f64, f64),
    },
    /// A vertical cylinder: axis at (x, y), from `z0` to `z1`.
    Cylinder {
        x: f64,
        y: f64,
        radius: f64,
        z0: f64,
        z1: f64,
    },
    /// A sphere.
    Sphere { center: Vector3<f64>, radius: f64 },
}

/// A solid with its class and colour (linear RGB albedo).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solid {
    pub shape: Shape,
    pub class: Class,
    pub albedo: [f32; 3],
}

/// Where a ray meets a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray (m).
    pub t: f64,
    /// Unit normal facing the ray's origin.
    pub normal: Vector3<f64>,
    pub class: Class,
    pub albedo: [f32; 3],
    /// Zebra-crossing paint: the lidar sees it far brighter than asphalt.
    pub paint: bool,
}

impl Shape {
    /// A box turned by `yaw` (rad) about the vertical.
    #[must_use]
    pub fn turned_box(center: Vector3<f64>, half: Vector3<f64>, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        Self::Box {
            center,
            half,
            cos_sin: (c, s),
        }
    }

    /// The nearest intersection in (`t_min`, `t_max`) and its outward normal.
    #[must_use]
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<(f64, Vector3<f64>)> {
        match *self {
            Self::Box {
                center,
                half,
                cos_sin: (c, s),
            } => {
                let rel = ray.origin - center;
                // Into the box frame: rotate by −yaw.
                let o = [c * rel.x + s * rel.y, -s * rel.x + c * rel.y, rel.z];
                let d = [
                    c * ray.dir.x + s * ray.dir.y,
                    -s * ray.dir.x + c * ray.dir.y,
                    ray.dir.z,
                ];
                let h = [half.x, half.y, half.z];
                let (mut t0, mut t1) = (t_min, t_max);
                let mut axis = 0usize;
                let mut sign = 1.0;
                for k in 0..3 {
                    if d[k].abs() < 1e-15 {
                        if o[k].abs() > h[k] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / d[k];
                    let (mut a, mut b) = ((-h[k] - o[k]) * inv, (h[k] - o[k]) * inv);
                    let mut face = -1.0;
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                        face = 1.0;
                    }
                    if a > t0 {
                        t0 = a;
                        axis = k;
                        sign = face;
                    }
                    t1 = t1.min(b);
                    if t0 > t1 {
                        return None;
                    }
                }
                if t0 <= t_min {
                    // The origin is inside the box (or on its face): no entering hit.
                    return None;
                }
                let mut n = [0.0; 3];
                n[axis] = sign;
                let normal = Vector3::new(c * n[0] - s * n[1], s * n[0] + c * n[1], n[2]);
                Some((t0, normal))
            }
            Self::Cylinder {
                x,
                y,
                radius,
                z0,
                z1,
            } => {
                let (ox, oy) = (ray.origin.x - x, ray.origin.y - y);
                let (dx, dy) = (ray.dir.x, ray.dir.y);
                let a = dx * dx + dy * dy;
                let mut best: Option<(f64, Vector3<f64>)> = None;
                if a > 1e-18 {
                    let b = ox * dx + oy * dy;
                    let cc = ox * ox + oy * oy - radius * radius;
                    let disc = b * b - a * cc;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = ray.origin.z + t * ray.dir.z;
                        if t > t_min && t < t_max && z >= z0 && z <= z1 {
                            let n = Vector3::new(ox + t * dx, oy + t * dy, 0.0) / radius;
                            best = Some((t, n));
                        }
                    }
                }
                // Caps.
                if ray.dir.z.abs() > 1e-15 {
                    for (zc, nz) in [(z1, 1.0), (z0, -1.0)] {
                        let t = (zc - ray.origin.z) / ray.dir.z;
                        if t > t_min && t < best.map_or(t_max, |b| b.0) {
                            let (px, py) = (ox + t * dx, oy + t * dy);
                            if px * px + py * py <= radius * radius {
                                best = Some((t, Vector3::new(0.0, 0.0, nz)));
                            }
                        }
                    }
                }
                best
            }
            Self::Sphere { center, radius } => {
                let oc = ray.origin - center;
                let b = oc.dot(&ray.dir);
                let c = oc.norm_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                (t > t_min && t < t_max).then(|| (t, (oc + ray.dir * t) / radius))
            }
        }
    }

    /// The shape's footprint on the ground plane, as (min x, min y, max x, max y).
    #[must_use]
    pub fn footprint(&self) -> [f64; 4] {
        match *self {
            Self::Box {
                center,
                half,
                cos_sin: (c, s),
            } => {
                let ex = (c * half.x).abs() + (s * half.y).abs();
                let ey = (s * half.x).abs() + (c * half.y).abs();
                [center.x - ex, center.y - ey, center.x + ex, center.y + ey]
            }
            Self::Cylinder { x, y, radius, .. } => [x - radius, y - radius, x + radius, y + radius],
            Self::Sphere { center, radius } => [
                center.x - radius,
                center.y - radius,
                center.x + radius,
                center.y + radius,
            ],
        }
    }

    /// The highest z of the shape.
    #[must_use]
    pub fn top(&self) -> f64 {
        match *self {
            Self::Box { center, half, .. } => center.z + half.z,
            Self::Cylinder { z1, .. } => z1,
            Self::Sphere { center, radius } => center.z + radius,
        }
    }
}

/// The nearest hit among `solids` (no acceleration: for the few moving objects).
#[must_use]
pub fn nearest(solids: &[Solid], ray: &Ray, t_max: f64) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    for s in solids {
        let limit = best.map_or(t_max, |b| b.t);
        if let Some((t, n)) = s.shape.intersect(ray, 1e-9, limit) {
            best = Some(hit(s, ray, t, n));
        }
    }
    best
}

fn hit(s: &Solid, ray: &Ray, t: f64, n: Vector3<f64>) -> Hit {
    let normal = if n.dot(&ray.dir) > 0.0 { -n } else { n };
    Hit {
        t,
        normal,
        class: s.class,
        albedo: s.albedo,
        paint: false,
    }
}

/// A uniform grid of square cells over the ground plane, each listing the solids whose
/// footprint overlaps it. Rays walk it cell by cell (Amanatides & Woo) and stop at the first
/// cell whose exit lies beyond the nearest hit found so far.
#[derive(Debug, Clone)]
pub struct Grid {
    solids: Vec<Solid>,
    min: [f64; 2],
    cell_m: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
    /// Per cell, the highest z of its solids: a ray passing above it skips the cell.
    cell_top_m: Vec<f64>,
    top_m: f64,
}

impl Grid {
    /// Builds the grid over `solids` with cells of `cell_m` metres.
    #[must_use]
    pub fn new(solids: Vec<Solid>, cell_m: f64) -> Self {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        let mut top_m: f64 = 0.0;
        for s in &solids {
            let f = s.shape.footprint();
            lo = [lo[0].min(f[0]), lo[1].min(f[1])];
            hi = [hi[0].max(f[2]), hi[1].max(f[3])];
            top_m = top_m.max(s.shape.top());
        }
        if solids.is_empty() {
            lo = [0.0, 0.0];
            hi = [cell_m, cell_m];
        }
        let nx = (((hi[0] - lo[0]) / cell_m).ceil() as usize).max(1);
        let ny = (((hi[1] - lo[1]) / cell_m).ceil() as usize).max(1);
        let mut cells = vec![Vec::new(); nx * ny];
        for (i, s) in solids.iter().enumerate() {
            let f = s.shape.footprint();
            let x0 = ((f[0] - lo[0]) / cell_m).floor().max(0.0) as usize;
            let y0 = ((f[1] - lo[1]) / cell_m).floor().max(0.0) as usize;
            let x1 = (((f[2] - lo[0]) / cell_m).floor() as usize).min(nx - 1);
            let y1 = (((f[3] - lo[1]) / cell_m).floor() as usize).min(ny - 1);
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    cells[cy * nx + cx].push(i as u32);
                }
            }
        }
        let cell_top_m = cells
            .iter()
            .map(|c| {
                c.iter()
                    .map(|&i| solids[i as usize].shape.top())
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        Self {
            solids,
            min: lo,
            cell_m,
            nx,
            ny,
            cells,
            cell_top_m,
            top_m,
        }
    }

    /// The solids the grid holds.
    #[must_use]
    pub fn solids(&self) -> &[Solid] {
        &self.solids
    }

    /// The nearest hit closer than `t_max`.
    #[must_use]
    pub fn nearest(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let mut best: Option<(f64, Vector3<f64>, u32)> = None;
        self.walk(ray, t_max, |cell, t_exit| {
            for &i in cell {
                let limit = best.map_or(t_max, |b| b.0);
                if let Some((t, n)) = self.solids[i as usize].shape.intersect(ray, 1e-9, limit) {
                    best = Some((t, n, i));
                }
            }
            best.is_some_and(|b| b.0 <= t_exit)
        });
        best.map(|(t, n, i)| hit(&self.solids[i as usize], ray, t, n))
    }

    /// True when any solid lies on the ray closer than `t_max` (shadow rays).
    #[must_use]
    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        let mut found = false;
        self.walk(ray, t_max, |cell, _| {
            found = cell.iter().any(|&i| {
                self.solids[i as usize]
                    .shape
                    .intersect(ray, 1e-9, t_max)
                    .is_some()
            });
            found
        });
        found
    }

    /// Calls `visit(cell, t_exit)` for each cell the ray crosses, in order, until it returns
    /// true or the ray leaves the grid or the height band of the solids.
    fn walk(&self, ray: &Ray, t_max: f64, mut visit: impl FnMut(&[u32], f64) -> bool) {
        let (o, d) = (ray.origin, ray.dir);
        // Clip to the slab 0 ≤ z ≤ top, where every solid lies.
        let (mut t0, mut t1) = (0.0_f64, t_max);
        if d.z.abs() > 1e-15 {
            let (a, b) = ((0.0 - o.z) / d.z, (self.top_m - o.z) / d.z);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        } else if o.z < 0.0 || o.z > self.top_m {
            return;
        }
        // Clip to the grid's rectangle.
        let hi = [
            self.min[0] + self.nx as f64 * self.cell_m,
            self.min[1] + self.ny as f64 * self.cell_m,
        ];
        for (k, (ok, dk)) in [(o.x, d.x), (o.y, d.y)].into_iter().enumerate() {
            if dk.abs() < 1e-15 {
                if ok < self.min[k] || ok > hi[k] {
                    return;
                }
            } else {
                let (a, b) = ((self.min[k] - ok) / dk, (hi[k] - ok) / dk);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return;
        }
        let p = ray.at(t0);
        let clamp = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
        let mut cx = clamp((p.x - self.min[0]) / self.cell_m, self.nx);
        let mut cy = clamp((p.y - self.min[1]) / self.cell_m, self.ny);
        let step = |dk: f64, ck: usize, mink: f64| -> (i64, f64, f64) {
            if dk > 1e-15 {
                let next = mink + (ck + 1) as f64 * self.cell_m;
                (1, (next - 0.0) / dk, self.cell_m / dk)
            } else if dk < -1e-15 {
                let next = mink + ck as f64 * self.cell_m;
                (-1, next / dk, -self.cell_m / dk)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, nxt_x, dtx) = step(d.x, cx, self.min[0] - o.x);
        let (sy, nxt_y, dty) = step(d.y, cy, self.min[1] - o.y);
        let (mut tmx, mut tmy) = (nxt_x, nxt_y);
        let mut t_enter = t0;
        loop {
            let t_exit = tmx.min(tmy).min(t1);
            let c = cy * self.nx + cx;
            let low = o.z + d.z * if d.z > 0.0 { t_enter } else { t_exit };
            if low <= self.cell_top_m[c]
                && !self.cells[c].is_empty()
                && visit(&self.cells[c], t_exit)
            {
                return;
            }
            if t_exit >= t1 {
                return;
            }
            t_enter = t_exit;
            if tmx < tmy {
                let n = cx as i64 + sx;
                if n < 0 || n >= self.nx as i64 {
                    return;
                }
                cx = n as usize;
                tmx += dtx;
            } else {
                let n = cy as i64 + sy;
                if n < 0 || n >= self.ny as i64 {
                    return;
                }
                cy = n as usize;
                tmy += dty;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray {
            origin: Vector3::from(o),
            dir: Vector3::from(d).normalize(),
        }
    }

    fn solid(shape: Shape) -> Solid {
        Solid {
            shape,
            class: Class::Building,
            albedo: [0.5; 3],
        }
    }

    #[test]
    fn a_turned_box_is_hit_on_its_near_face_at_the_exact_distance() {
        let b = Shape::turned_box(
            Vector3::new(10.0, 0.0, 1.0),
            Vector3::new(1.0, 2.0, 1.0),
            std::f64::consts::FRAC_PI_2,
        );
        // Turned 90°, its 2 m half extent lies along x: the near face is at x = 8.
        let (t, n) = b
            .intersect(&ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
            .expect("hit");
        assert!((t - 8.0).abs() < 1e-12);
        assert!((n - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn cylinders_and_spheres_are_hit_where_geometry_says() {
        let c = Shape::Cylinder {
            x: 5.0,
            y: 0.0,
            radius: 0.5,
            z0: 0.0,
            z1: 3.0,
        };
        let (t, _) = c
            .intersect(&ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
            .expect("hit");
        assert!((t - 4.5).abs() < 1e-12);
        assert!(
            c.intersect(&ray([0.0, 0.0, 3.5], [1.0, 0.0, 0.0]), 0.0, 100.0)
                .is_none()
        );
        let s = Shape::Sphere {
            center: Vector3::new(0.0, 0.0, 10.0),
            radius: 2.0,
        };
        let (t, n) = s
            .intersect(&ray([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]), 0.0, 100.0)
            .expect("hit");
        assert!((t - 8.0).abs() < 1e-12 && (n.z + 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_grid_finds_the_same_nearest_hit_as_testing_every_solid() {
        let mut rng = crate::rng::SplitMix::new(3);
        let solids: Vec<Solid> = (0..200)
            .map(|i| {
                let (x, y) = (rng.range(-50.0, 50.0), rng.range(-50.0, 50.0));
                solid(match i % 3 {
                    0 => Shape::turned_box(
                        Vector3::new(x, y, 2.0),
                        Vector3::new(rng.range(0.5, 4.0), rng.range(0.5, 4.0), 2.0),
                        rng.range(0.0, 3.0),
                    ),
                    1 => Shape::Cylinder {
                        x,
                        y,
                        radius: 0.3,
                        z0: 0.0,
                        z1: rng.range(1.0, 8.0),
                    },
                    _ => Shape::Sphere {
                        center: Vector3::new(x, y, rng.range(1.0, 6.0)),
                        radius: rng.range(0.5, 3.0),
                    },
                })
            })
            .collect();
        let grid = Grid::new(solids.clone(), 4.0);
        for _ in 0..2000 {
            let r = ray(
                [
                    rng.range(-60.0, 60.0),
                    rng.range(-60.0, 60.0),
                    rng.range(0.2, 5.0),
                ],
                [
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-0.3, 0.3),
                ],
            );
            let a = grid.nearest(&r, 300.0).map(|h| h.t);
            let b = nearest(&solids, &r, 300.0).map(|h| h.t);
            assert_eq!(a, b);
            assert_eq!(grid.occluded(&r, 300.0), b.is_some());
        }
    }
}
