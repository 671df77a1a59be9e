//! The world: a campus-like closed loop of road with curbs, sidewalks and grass, buildings,
//! trees, street-light poles, parked cars, a roofed car park over part of the loop, and the
//! cars driving ahead of the ego vehicle (their motion is in [`crate::trajectory`]).
//!
//! World frame: east-north-up, metres, origin at the loop's centre (placed on Earth by
//! [`crate::geo::GeoOrigin`]). The road surface is the plane z = 0; everything off the road
//! (sidewalks, grass) stands on a curb: 9 cm on the inside of the loop, 14 cm outside.
//! The road is 7.5, 9, 6 and 8 m wide in the loop's south-east, north-east, north-west and
//! south-west quadrants ([`Layout::road_half_widths_m`]).
//! The layout does not depend on the seed: the same campus is driven by every drive, so drives
//! at different times of day can be compared.

use nalgebra::Vector3;

use crate::classes::Class;
use crate::raycast::{Grid, Hit, Ray, Shape, Solid};
use crate::rng::SplitMix;

/// A rounded rectangle centred on the origin: half extents and corner radius (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundedRect {
    pub half_x: f64,
    pub half_y: f64,
    pub radius: f64,
}

impl RoundedRect {
    /// The same shape grown outwards by `d` metres (shrunk for negative `d`).
    #[must_use]
    pub fn offset(self, d: f64) -> Self {
        Self {
            half_x: self.half_x + d,
            half_y: self.half_y + d,
            radius: self.radius + d,
        }
    }

    /// Signed distance from the outline: negative inside.
    #[must_use]
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        let qx = x.abs() - (self.half_x - self.radius);
        let qy = y.abs() - (self.half_y - self.radius);
        let outside = qx.max(0.0).hypot(qy.max(0.0));
        outside + qx.max(qy).min(0.0) - self.radius
    }

    /// Perimeter (m).
    #[must_use]
    pub fn length(&self) -> f64 {
        4.0 * (self.half_x - self.radius)
            + 4.0 * (self.half_y - self.radius)
            + std::f64::consts::TAU * self.radius
    }

    /// The point at arc length `s` (wrapped), going anticlockwise from the middle of the
    /// southern side: (x, y, heading rad, curvature 1/m).
    #[must_use]
    pub fn point_at(&self, s: f64) -> (f64, f64, f64, f64) {
        use std::f64::consts::FRAC_PI_2;
        let (a, b, r) = (
            self.half_x - self.radius,
            self.half_y - self.radius,
            self.radius,
        );
        let arc = FRAC_PI_2 * r;
        let mut s = s.rem_euclid(self.length());
        // (length, kind): straight sides start at a corner's end; arcs turn anticlockwise.
        let pieces: [(f64, u8); 9] = [
            (a, 0),
            (arc, 1),
            (2.0 * b, 2),
            (arc, 3),
            (2.0 * a, 4),
            (arc, 5),
            (2.0 * b, 6),
            (arc, 7),
            (a, 8),
        ];
        for (len, kind) in pieces {
            if s <= len || kind == 8 {
                return match kind {
                    0 => (s, -self.half_y, 0.0, 0.0),
                    2 => (self.half_x, -b + s, FRAC_PI_2, 0.0),
                    4 => (a - s, self.half_y, 2.0 * FRAC_PI_2, 0.0),
                    6 => (-self.half_x, b - s, 3.0 * FRAC_PI_2, 0.0),
                    8 => (-a + s, -self.half_y, 0.0, 0.0),
                    _ => {
                        let (cx, cy, start) = match kind {
                            1 => (a, -b, -FRAC_PI_2),
                            3 => (a, b, 0.0),
                            5 => (-a, b, FRAC_PI_2),
                            _ => (-a, -b, 2.0 * FRAC_PI_2),
                        };
                        let phi = start + s / r;
                        (
                            cx + r * phi.cos(),
                            cy + r * phi.sin(),
                            phi + FRAC_PI_2,
                            1.0 / r,
                        )
                    }
                };
            }
            s -= len;
        }
        unreachable!("the last piece always returns")
    }

    /// Every `t` where the 2D line `o + t·d` crosses the outline (unsorted).
    fn crossings(&self, o: [f64; 2], d: [f64; 2], out: &mut Cuts) {
        let (a, b, r) = (
            self.half_x - self.radius,
            self.half_y - self.radius,
            self.radius,
        );
        // Straight sides: (axis, value, half length along the other axis).
        for (axis, value, half) in [
            (1, -self.half_y, a),
            (1, self.half_y, a),
            (0, -self.half_x, b),
            (0, self.half_x, b),
        ] {
            if d[axis].abs() > 1e-15 {
                let t = (value - o[axis]) / d[axis];
                let other = o[1 - axis] + t * d[1 - axis];
                if other.abs() <= half {
                    out.push(t);
                }
            }
        }
        // Corner arcs.
        let dd = d[0] * d[0] + d[1] * d[1];
        if dd < 1e-18 {
            return;
        }
        for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let (cx, cy) = (sx * a, sy * b);
            let (ox, oy) = (o[0] - cx, o[1] - cy);
            let bq = ox * d[0] + oy * d[1];
            let cq = ox * ox + oy * oy - r * r;
            let disc = bq * bq - dd * cq;
            if disc < 0.0 {
                continue;
            }
            let sq = disc.sqrt();
            for t in [(-bq - sq) / dd, (-bq + sq) / dd] {
                let (px, py) = (ox + t * d[0], oy + t * d[1]);
                if px * sx >= 0.0 && py * sy >= 0.0 {
                    out.push(t);
                }
            }
        }
    }
}

/// Crossings of a line with the road's edges: each quadrant's two (a line meets each
/// outline at most 8 times) and the two axes.
struct Cuts {
    t: [f64; 72],
    n: usize,
}

impl Default for Cuts {
    fn default() -> Self {
        Self { t: [0.0; 72], n: 0 }
    }
}

/// The quadrant of (x, y): 0 south-east, 1 north-east, 2 north-west, 3 south-west.
fn quadrant(x: f64, y: f64) -> usize {
    match (x >= 0.0, y >= 0.0) {
        (true, false) => 0,
        (true, true) => 1,
        (false, true) => 2,
        (false, false) => 3,
    }
}

impl Cuts {
    fn push(&mut self, t: f64) {
        if self.n < self.t.len() {
            self.t[self.n] = t;
            self.n += 1;
        }
    }
}

/// What lies on the ground at a place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ground {
    Road,
    Sidewalk,
    Grass,
}

/// Layout parameters of the campus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// The road's centre line.
    pub centerline: RoundedRect,
    /// Half the road's width (m) in each quadrant of the loop: south-east, north-east,
    /// north-west, south-west (the order the ego drives them from its start). The width steps
    /// where the axes cross the road, at the middle of each straight side, with a curb face
    /// across the road's edge there, so every piece of ground is still a plane.
    pub road_half_widths_m: [f64; 4],
    /// Width of the sidewalks on both sides (m).
    pub sidewalk_m: f64,
    /// The car park: x range on the northern side, roof height.
    pub car_park_x_m: (f64, f64),
    pub car_park_roof_m: f64,
    /// Zebra crossings across the road at [`ZEBRA_AT_M`] (paint on the road plane: class road).
    pub zebra: bool,
}

/// Where the zebra crossings start along the centre line (m from the middle of the southern
/// side, anticlockwise): one on each straight side, each within one quadrant. The first is
/// 33 m ahead of the start, so the default drive meets it 20–30 m ahead at 2–4 s.
pub const ZEBRA_AT_M: [f64; 4] = [33.0, 125.0, 200.0, 356.0];
/// A crossing's band along the road (m).
pub const ZEBRA_BAND_M: f64 = 3.0;
/// A stripe's width, and the gap between two (m).
pub const ZEBRA_STRIPE_M: f64 = 0.5;
/// Unpainted road between the stripes and each curb (m).
pub const ZEBRA_CURB_M: f64 = 0.25;

impl Default for Layout {
    /// A 150 × 100 m loop (centre line), 7.5, 9, 6 and 8 m of road, 2.5 m sidewalks, a 50 m
    /// car park.
    fn default() -> Self {
        Self {
            centerline: RoundedRect {
                half_x: 75.0,
                half_y: 50.0,
                radius: 22.0,
            },
            road_half_widths_m: [3.75, 4.5, 3.0, 4.0],
            sidewalk_m: 2.5,
            car_park_x_m: (-30.0, 20.0),
            car_park_roof_m: 3.4,
            zebra: false,
        }
    }
}

/// Lowest and highest curb the scene may have (m).
pub const CURB_M: (f64, f64) = (0.08, 0.15);
/// Curb height inside and outside the loop (m).
pub const CURB_INNER_M: f64 = 0.09;
pub const CURB_OUTER_M: f64 = 0.14;

const ALBEDO_ROAD: [f32; 3] = [0.09, 0.09, 0.10];
const ALBEDO_MARKING: [f32; 3] = [0.65, 0.65, 0.62];
/// Zebra-crossing paint, fresh and bright.
pub const ALBEDO_ZEBRA: [f32; 3] = [0.80, 0.80, 0.77];
const ALBEDO_SIDEWALK: [f32; 3] = [0.32, 0.31, 0.29];
const ALBEDO_CURB: [f32; 3] = [0.42, 0.41, 0.39];
const ALBEDO_GRASS: [f32; 3] = [0.10, 0.19, 0.05];
const ALBEDO_CONCRETE: [f32; 3] = [0.30, 0.30, 0.30];

/// The static world plus the car that drives ahead.
#[derive(Debug, Clone)]
pub struct Scene {
    pub layout: Layout,
    grid: Grid,
    /// Point lights under the car park's roof (world positions).
    pub lamps: Vec<Vector3<f64>>,
}

impl Scene {
    /// The campus.
    #[must_use]
    pub fn campus(layout: Layout) -> Self {
        let solids = campus_solids(&layout);
        let (x0, x1) = layout.car_park_x_m;
        let lamp_y = layout.centerline.half_y;
        let lamps = (0..((x1 - x0) / 10.0).ceil().max(0.0) as u32)
            .map(|i| x0 + 5.0 + 10.0 * f64::from(i))
            .filter(|&x| x < x1)
            .map(|x| Vector3::new(x, lamp_y, layout.car_park_roof_m - 0.3))
            .collect();
        Self {
            layout,
            grid: Grid::new(solids, 4.0),
            lamps,
        }
    }

    /// The static solids.
    #[must_use]
    pub fn solids(&self) -> &[Solid] {
        self.grid.solids()
    }

    /// Curb height at a place (m): 9 cm on the inside of the loop, 14 cm outside. Constant
    /// on each side, so every raised top is a plane and its hits are exact.
    #[must_use]
    pub fn curb_height(&self, x: f64, y: f64) -> f64 {
        if self.lateral_offset(x, y) < 0.0 {
            CURB_INNER_M
        } else {
            CURB_OUTER_M
        }
    }

    /// Lateral offset from the road's centre line (m, positive outwards).
    #[must_use]
    pub fn lateral_offset(&self, x: f64, y: f64) -> f64 {
        self.layout.centerline.signed_distance(x, y)
    }

    /// Half the road's width at (x, y) (m): the width of its quadrant.
    #[must_use]
    pub fn road_half_width(&self, x: f64, y: f64) -> f64 {
        self.layout.road_half_widths_m[quadrant(x, y)]
    }

    /// What the ground is at (x, y).
    #[must_use]
    pub fn ground(&self, x: f64, y: f64) -> Ground {
        let d = self.lateral_offset(x, y).abs();
        let w = self.road_half_width(x, y);
        if d < w {
            Ground::Road
        } else if d < w + self.layout.sidewalk_m || self.in_car_park(&Vector3::new(x, y, 0.0)) {
            Ground::Sidewalk
        } else {
            Ground::Grass
        }
    }

    /// Height of the ground surface at (x, y): 0 on the road, the curb height elsewhere.
    #[must_use]
    pub fn ground_height(&self, x: f64, y: f64) -> f64 {
        match self.ground(x, y) {
            Ground::Road => 0.0,
            _ => self.curb_height(x, y),
        }
    }

    /// True under the car park's roof.
    #[must_use]
    pub fn in_car_park(&self, p: &Vector3<f64>) -> bool {
        let (x0, x1) = self.layout.car_park_x_m;
        let hy = self.layout.centerline.half_y;
        p.x > x0
            && p.x < x1
            && (p.y - hy).abs() < CAR_PARK_HALF_WIDTH_M
            && p.z < self.layout.car_park_roof_m
    }

    /// The nearest surface along `ray` closer than `t_max`, static or among `moving`.
    #[must_use]
    pub fn cast(&self, ray: &Ray, moving: &[Solid], t_max: f64) -> Option<Hit> {
        let mut best = self.grid.nearest(ray, t_max);
        let limit = best.map_or(t_max, |h| h.t);
        if let Some(h) = crate::raycast::nearest(moving, ray, limit) {
            best = Some(h);
        }
        let limit = best.map_or(t_max, |h| h.t);
        if let Some(h) = self.cast_ground(ray, limit) {
            best = Some(h);
        }
        best
    }

    /// True when something blocks `ray` before `t_max` (shadow rays).
    #[must_use]
    pub fn occluded(&self, ray: &Ray, moving: &[Solid], t_max: f64) -> bool {
        self.grid.occluded(ray, t_max)
            || crate::raycast::nearest(moving, ray, t_max).is_some()
            || self.cast_ground(ray, t_max).is_some()
    }

    /// The ray against the ground: the road plane, the curb faces and the raised tops.
    ///
    /// The ray's ground track is cut where it crosses the road's two edges; on each piece the
    /// ground is flat (road at 0, or off-road at the curb height), so the hit is either the
    /// curb's vertical face at the piece's start or the piece's top.
    fn cast_ground(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        self.cast_ground_with(ray, t_max, true)
    }

    /// [`Self::cast_ground`], with the one-piece shortcut switchable so a test can compare.
    fn cast_ground_with(&self, ray: &Ray, t_max: f64, shortcut: bool) -> Option<Hit> {
        let (o, d) = (ray.origin, ray.dir);
        let top = CURB_M.1 + 1e-6;
        if d.z >= 0.0 && o.z >= top {
            return None;
        }
        let t_lo = if o.z > top { (top - o.z) / d.z } else { 0.0 };
        let t_hi = if d.z < 0.0 {
            t_max.min(-o.z / d.z + 1e-9)
        } else {
            t_max.min((top - o.z) / d.z)
        };
        if t_lo >= t_hi {
            return None;
        }
        // The lateral offset changes by at most the distance travelled: when both road edges
        // and both axes (where the width steps) are farther than the ray's ground track, the
        // track is one piece (most rays).
        let p_lo = ray.at(t_lo);
        let w = self.road_half_width(p_lo.x, p_lo.y);
        let track = d.x.hypot(d.y) * (t_hi - t_lo);
        let offset = self.lateral_offset(p_lo.x, p_lo.y).abs();
        if shortcut
            && (offset - w).abs() > track + 1e-6
            && p_lo.x.abs() > track + 1e-6
            && p_lo.y.abs() > track + 1e-6
        {
            if d.z >= 0.0 {
                return None;
            }
            let road = offset < w;
            let t = if road {
                -o.z / d.z
            } else {
                self.curb_top(ray, p_lo)
            };
            return (t >= t_lo && t <= t_hi + 1e-9 && t > 1e-9 && t <= t_max)
                .then(|| self.ground_hit(ray, t, Vector3::z()));
        }
        let mut cuts = Cuts::default();
        for (q, &w) in self.layout.road_half_widths_m.iter().enumerate() {
            let mut mine = Cuts::default();
            for edge in [
                self.layout.centerline.offset(w),
                self.layout.centerline.offset(-w),
            ] {
                edge.crossings([o.x, o.y], [d.x, d.y], &mut mine);
            }
            // Each quadrant's edges count only inside it (on its boundary too: a spare cut
            // splits a flat piece in two and changes nothing).
            for &t in &mine.t[..mine.n] {
                let p = ray.at(t);
                if quadrant(p.x, p.y) == q || p.x.abs() < 1e-9 || p.y.abs() < 1e-9 {
                    cuts.push(t);
                }
            }
        }
        // The axes, where the width steps: a face there runs across the road, its normal
        // along the ray's crossing axis.
        let mut steps = [f64::NAN; 2];
        for axis in 0..2 {
            if d[axis].abs() > 1e-15 {
                steps[axis] = -o[axis] / d[axis];
                cuts.push(steps[axis]);
            }
        }
        let cuts = &mut cuts.t[..cuts.n];
        cuts.sort_unstable_by(f64::total_cmp);
        let mut start = t_lo;
        let inside = cuts.iter().copied().filter(|&t| t > t_lo && t < t_hi);
        for end in inside.chain(std::iter::once(t_hi)) {
            if end > start {
                let mid = ray.at(0.5 * (start + end));
                let road = self.ground(mid.x, mid.y) == Ground::Road;
                if road {
                    if d.z < 0.0 {
                        let t = -o.z / d.z;
                        if t >= start && t <= end && t > 1e-9 {
                            return Some(self.ground_hit(ray, t, Vector3::z()));
                        }
                    }
                } else {
                    let p = ray.at(start);
                    if start > t_lo && p.z <= self.curb_height(p.x, p.y) {
                        // The curb's face, facing the road.
                        let across = if start.to_bits() == steps[0].to_bits() {
                            Some(Vector3::x())
                        } else if start.to_bits() == steps[1].to_bits() {
                            Some(Vector3::y())
                        } else {
                            None
                        };
                        let n = self.face_normal(p.x, p.y, &d, across);
                        return Some(Hit {
                            t: start,
                            normal: n,
                            class: Class::Sidewalk,
                            albedo: ALBEDO_CURB,
                            paint: false,
                        });
                    }
                    if d.z < 0.0 {
                        let t = self.curb_top(ray, mid);
                        if t >= start && t <= end && t > 1e-9 {
                            return Some(self.ground_hit(ray, t, Vector3::z()));
                        }
                    }
                }
            }
            start = end;
        }
        None
    }

    /// Where a descending ray meets the raised top on the side of `near`.
    fn curb_top(&self, ray: &Ray, near: Vector3<f64>) -> f64 {
        (self.curb_height(near.x, near.y) - ray.origin.z) / ray.dir.z
    }

    fn ground_hit(&self, ray: &Ray, t: f64, normal: Vector3<f64>) -> Hit {
        let p = ray.at(t);
        let mut paint = false;
        let (class, albedo) = match self.ground(p.x, p.y) {
            Ground::Road => (
                Class::Road,
                if self.layout.zebra && self.is_zebra(p.x, p.y) {
                    paint = true;
                    ALBEDO_ZEBRA
                } else if self.is_marking(p.x, p.y) {
                    ALBEDO_MARKING
                } else {
                    ALBEDO_ROAD
                },
            ),
            Ground::Sidewalk if self.in_car_park(&p) => (Class::Sidewalk, ALBEDO_CONCRETE),
            Ground::Sidewalk => (Class::Sidewalk, ALBEDO_SIDEWALK),
            Ground::Grass => (Class::Terrain, ALBEDO_GRASS),
        };
        Hit {
            t,
            normal,
            class,
            albedo,
            paint,
        }
    }

    /// The zebra crossings (with [`Layout::zebra`]): for each, the point on the centre line
    /// where its band starts and the road's heading there (x, y, heading rad), and its half
    /// width of road (m).
    #[must_use]
    pub fn zebra_crossings(&self) -> Vec<(f64, f64, f64, f64)> {
        if !self.layout.zebra {
            return Vec::new();
        }
        ZEBRA_AT_M
            .iter()
            .map(|&s| {
                let (x, y, yaw, _) = self.layout.centerline.point_at(s);
                let mid = self.layout.centerline.point_at(s + ZEBRA_BAND_M / 2.0);
                (x, y, yaw, self.road_half_width(mid.0, mid.1))
            })
            .collect()
    }

    /// True on a zebra stripe: within a crossing's band, [`ZEBRA_STRIPE_M`] wide stripes
    /// along the road with gaps as wide, from [`ZEBRA_CURB_M`] inside one curb to as far
    /// inside the other.
    #[must_use]
    pub fn is_zebra(&self, x: f64, y: f64) -> bool {
        ZEBRA_AT_M.iter().any(|&s| {
            let (x0, y0, yaw, _) = self.layout.centerline.point_at(s);
            let (sy, cy) = yaw.sin_cos();
            let along = (x - x0) * cy + (y - y0) * sy;
            let across = (y - y0) * cy - (x - x0) * sy;
            if !(0.0..ZEBRA_BAND_M).contains(&along) || across.abs() > 6.0 {
                return false;
            }
            let w = self.road_half_width(x, y) - ZEBRA_CURB_M;
            let d = self.lateral_offset(x, y);
            d.abs() < w && (d + w).rem_euclid(2.0 * ZEBRA_STRIPE_M) < ZEBRA_STRIPE_M
        })
    }

    /// A dashed centre line: 3 m dashes every 9 m, 12 cm wide.
    fn is_marking(&self, x: f64, y: f64) -> bool {
        if self.lateral_offset(x, y).abs() > 0.06 {
            return false;
        }
        let along = (y.atan2(x) + std::f64::consts::PI) * 60.0;
        along.rem_euclid(9.0) < 3.0
    }

    /// The face's normal towards the ray: `across` for a face where the width steps, the
    /// road edge's normal otherwise.
    fn face_normal(
        &self,
        x: f64,
        y: f64,
        d: &Vector3<f64>,
        across: Option<Vector3<f64>>,
    ) -> Vector3<f64> {
        let e = 1e-4;
        let c = &self.layout.centerline;
        let g = if let Some(n) = across {
            n
        } else {
            Vector3::new(
                c.signed_distance(x + e, y) - c.signed_distance(x - e, y),
                c.signed_distance(x, y + e) - c.signed_distance(x, y - e),
                0.0,
            )
        };
        let n = g.try_normalize(1e-12).unwrap_or_else(Vector3::x);
        if n.dot(d) > 0.0 { -n } else { n }
    }
}

/// Half the car park's width across the road (m): road, sidewalks and a parking row each side.
pub const CAR_PARK_HALF_WIDTH_M: f64 = 9.0;

/// A car's box (4.5 × 1.8 × 1.5 m) standing on the ground at (x, y) with heading `yaw`.
#[must_use]
pub fn car(x: f64, y: f64, ground_z: f64, yaw: f64, albedo: [f32; 3]) -> Solid {
    Solid {
        shape: Shape::turned_box(
            Vector3::new(x, y, ground_z + 0.2 + 0.65),
            Vector3::new(2.25, 0.9, 0.65),
            yaw,
        ),
        class: Class::Car,
        albedo,
    }
}

const CAR_COLOURS: [[f32; 3]; 5] = [
    [0.60, 0.05, 0.04],
    [0.05, 0.10, 0.35],
    [0.55, 0.55, 0.57],
    [0.04, 0.04, 0.04],
    [0.70, 0.68, 0.62],
];

fn campus_solids(layout: &Layout) -> Vec<Solid> {
    let mut rng = SplitMix::new(0x00ca_3905);
    let mut out = Vec::new();
    let c = layout.centerline;
    // The widest road, for what stands beside it around the loop.
    let w = layout
        .road_half_widths_m
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let (px0, px1) = layout.car_park_x_m;
    let near_car_park = |x: f64, y: f64, margin: f64| {
        x > px0 - margin
            && x < px1 + margin
            && (y - c.half_y).abs() < CAR_PARK_HALF_WIDTH_M + margin
    };
    // Buildings: outside the loop along each side, and two inside.
    let box_solid = |cx: f64, cy: f64, hx: f64, hy: f64, h: f64, albedo: [f32; 3]| Solid {
        shape: Shape::turned_box(
            Vector3::new(cx, cy, h / 2.0),
            Vector3::new(hx, hy, h / 2.0),
            0.0,
        ),
        class: Class::Building,
        albedo,
    };
    let facade = |rng: &mut SplitMix| {
        let t = rng.range(0.0, 1.0) as f32;
        [0.35 + 0.2 * t, 0.30 + 0.12 * t, 0.24 + 0.05 * t]
    };
    for &x in &[-55.0, -22.0, 12.0, 48.0] {
        let h = rng.range(8.0, 20.0);
        let a = facade(&mut rng);
        out.push(box_solid(x, -(c.half_y + 20.0), 13.0, 9.0, h, a));
        let h = rng.range(8.0, 20.0);
        let a = facade(&mut rng);
        if !near_car_park(x, c.half_y + 20.0, 2.0) {
            out.push(box_solid(x, c.half_y + 20.0, 13.0, 9.0, h, a));
        }
    }
    for &y in &[-25.0, 12.0] {
        for sx in [-1.0, 1.0] {
            let h = rng.range(10.0, 22.0);
            let a = facade(&mut rng);
            out.push(box_solid(sx * (c.half_x + 19.0), y, 9.0, 14.0, h, a));
        }
    }
    let a = facade(&mut rng);
    out.push(box_solid(-35.0, -8.0, 18.0, 14.0, 12.0, a));
    let a = facade(&mut rng);
    out.push(box_solid(30.0, -6.0, 16.0, 18.0, 16.0, a));
    // The car park: two walls and a roof over the northern side.
    let (xm, hx) = (f64::midpoint(px0, px1), (px1 - px0) / 2.0);
    let roof = layout.car_park_roof_m;
    for sy in [-1.0, 1.0] {
        out.push(Solid {
            shape: Shape::turned_box(
                Vector3::new(
                    xm,
                    c.half_y + sy * (CAR_PARK_HALF_WIDTH_M + 0.2),
                    roof / 2.0,
                ),
                Vector3::new(hx, 0.2, roof / 2.0 + 0.2),
                0.0,
            ),
            class: Class::Building,
            albedo: ALBEDO_CONCRETE,
        });
    }
    out.push(Solid {
        shape: Shape::turned_box(
            Vector3::new(xm, c.half_y, roof + 0.2),
            Vector3::new(hx, CAR_PARK_HALF_WIDTH_M + 0.4, 0.2),
            0.0,
        ),
        class: Class::Building,
        albedo: ALBEDO_CONCRETE,
    });
    // Cars parked inside the car park, nose to the wall, on both sides.
    let mut k = 0;
    let mut x = px0 + 4.0;
    while x < px1 - 3.0 {
        for sy in [-1.0, 1.0] {
            if rng.range(0.0, 1.0) < 0.7 {
                // Off a wide road: the rows move to the wall (a car is 4.5 m long).
                let y = c.half_y + sy * (CAR_PARK_HALF_WIDTH_M - 2.4).max(w + 2.25);
                out.push(car(
                    x,
                    y,
                    CURB_M.1,
                    std::f64::consts::FRAC_PI_2,
                    CAR_COLOURS[k % 5],
                ));
                k += 1;
            }
        }
        x += 2.8;
    }
    // Trees in the grass and poles on the outer sidewalk, around the loop.
    let outline = c.offset(w + layout.sidewalk_m + 3.5);
    let mut s = 4.0;
    while s < outline.length() {
        let (x, y, _, _) = outline.point_at(s);
        if !near_car_park(x, y, 6.0) {
            let crown = rng.range(1.8, 2.8);
            let trunk = rng.range(2.5, 3.5);
            let g = rng.range(0.8, 1.2) as f32;
            out.push(Solid {
                shape: Shape::Cylinder {
                    x,
                    y,
                    radius: 0.18,
                    z0: 0.0,
                    z1: trunk + crown * 0.5,
                },
                class: Class::Vegetation,
                albedo: [0.20, 0.14, 0.08],
            });
            out.push(Solid {
                shape: Shape::Sphere {
                    center: Vector3::new(x, y, trunk + crown),
                    radius: crown,
                },
                class: Class::Vegetation,
                albedo: [0.06 * g, 0.17 * g, 0.05 * g],
            });
        }
        s += rng.range(11.0, 19.0);
    }
    let inner = c.offset(-(w + layout.sidewalk_m + 4.0));
    let mut s = 10.0;
    while s < inner.length() {
        let (x, y, _, _) = inner.point_at(s);
        if !near_car_park(x, y, 6.0) && rng.range(0.0, 1.0) < 0.6 {
            let crown = rng.range(1.5, 2.5);
            out.push(Solid {
                shape: Shape::Cylinder {
                    x,
                    y,
                    radius: 0.15,
                    z0: 0.0,
                    z1: 3.0 + crown * 0.5,
                },
                class: Class::Vegetation,
                albedo: [0.20, 0.14, 0.08],
            });
            out.push(Solid {
                shape: Shape::Sphere {
                    center: Vector3::new(x, y, 3.0 + crown),
                    radius: crown,
                },
                class: Class::Vegetation,
                albedo: [0.07, 0.15, 0.05],
            });
        }
        s += rng.range(14.0, 24.0);
    }
    // On the outer sidewalk, 0.6 m from the curb of each quadrant.
    let mut s = 0.0;
    while s < c.length() {
        let (x, y, yaw, _) = c.point_at(s);
        let out_m = layout.road_half_widths_m[quadrant(x, y)] + 0.6;
        let (x, y) = (x + out_m * yaw.sin(), y - out_m * yaw.cos());
        if !near_car_park(x, y, 1.0) {
            out.push(Solid {
                shape: Shape::Cylinder {
                    x,
                    y,
                    radius: 0.09,
                    z0: 0.0,
                    z1: 6.5,
                },
                class: Class::Pole,
                albedo: [0.45, 0.46, 0.48],
            });
        }
        s += 27.0;
    }
    // A row of cars parked on the grass outside the eastern side.
    let mut y = -20.0;
    while y < 20.0 {
        if rng.range(0.0, 1.0) < 0.75 {
            let x = c.half_x + w + layout.sidewalk_m + 1.8;
            let z = CURB_M.0;
            out.push(car(
                x,
                y,
                z,
                std::f64::consts::FRAC_PI_2 * 0.0 + std::f64::consts::FRAC_PI_2,
                CAR_COLOURS[k % 5],
            ));
            k += 1;
        }
        y += 2.7;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_centre_line_has_the_perimeter_and_curvature_of_a_rounded_rectangle() {
        let c = Layout::default().centerline;
        let expected = 4.0 * 53.0 + 4.0 * 28.0 + std::f64::consts::TAU * 22.0;
        assert!((c.length() - expected).abs() < 1e-9);
        for i in 0..400 {
            let s = c.length() * f64::from(i) / 400.0;
            let (x, y, _, _) = c.point_at(s);
            assert!(c.signed_distance(x, y).abs() < 1e-9, "s = {s}");
        }
        let (_, _, heading, k) = c.point_at(53.0 + 0.5 * std::f64::consts::FRAC_PI_2 * 22.0);
        assert!((heading - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        assert!((k - 1.0 / 22.0).abs() < 1e-12);
    }

    #[test]
    fn a_ray_down_the_road_meets_the_curb_face_at_the_road_edge() {
        let scene = Scene::campus(Layout::default());
        // From 1 m above the road's centre line on the southern side, looking south along
        // the ground at a shallow angle: it meets the inside edge of the curb at y = −53.75.
        let o = Vector3::new(0.0, -50.0, 0.05);
        let ray = Ray {
            origin: o,
            dir: Vector3::new(0.0, -1.0, 0.0),
        };
        let h = scene.cast(&ray, &[], 100.0).expect("the curb");
        assert!((h.t - 3.75).abs() < 1e-9, "{h:?}");
        assert_eq!(h.class, Class::Sidewalk);
        assert!((h.normal - Vector3::y()).norm() < 1e-6);
        // Steeper: onto the road itself.
        let down = Ray {
            origin: Vector3::new(0.0, -50.0, 1.9),
            dir: Vector3::new(0.0, -1.0, -1.0).normalize(),
        };
        let h = scene.cast(&down, &[], 100.0).expect("the road");
        assert_eq!(h.class, Class::Road);
        assert!(down.at(h.t).z.abs() < 1e-9);
        // Over the curb onto the sidewalk at curb height.
        let far = Ray {
            origin: Vector3::new(5.0, -50.0, 1.9),
            dir: Vector3::new(0.0, -4.5, -1.8).normalize(),
        };
        let h = scene.cast(&far, &[], 100.0).expect("the sidewalk");
        let p = far.at(h.t);
        assert!((p.z - scene.curb_height(p.x, p.y)).abs() < 1e-6, "{p:?}");
        assert!(p.y < -53.75 && p.y > -56.25, "{p:?}");
    }

    #[test]
    fn the_one_piece_shortcut_finds_the_same_ground_hits_as_cutting_at_every_edge() {
        let scene = Scene::campus(Layout::default());
        let mut rng = SplitMix::new(11);
        let mut hits = 0;
        for _ in 0..20_000 {
            // Rays from sensor heights near the road's edges, in every direction.
            let s = rng.range(0.0, scene.layout.centerline.length());
            let (x, y, _, _) = scene
                .layout
                .centerline
                .offset(rng.range(-6.0, 6.0))
                .point_at(s);
            let ray = Ray {
                origin: Vector3::new(x, y, rng.range(0.16, 2.5)),
                dir: Vector3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 0.3),
                )
                .normalize(),
            };
            let a = scene.cast_ground_with(&ray, 100.0, true);
            let b = scene.cast_ground_with(&ray, 100.0, false);
            match (a, b) {
                (Some(a), Some(b)) => {
                    hits += 1;
                    assert!((a.t - b.t).abs() < 1e-9, "{a:?} {b:?}");
                    assert_eq!(a.class, b.class);
                }
                (None, None) => {}
                _ => panic!("{ray:?}: {a:?} vs {b:?}"),
            }
        }
        assert!(hits > 10_000, "{hits}");
    }

    #[test]
    fn where_the_width_steps_a_curb_face_runs_across_the_road_edge() {
        let scene = Scene::campus(Layout::default());
        // On the southern side the road is 8 m wide west of x = 0 and 7.5 m east of it:
        // 3.9 m out from the centre line is road to the west, raised sidewalk to the east.
        let ray = Ray {
            origin: Vector3::new(-2.0, -53.9, 0.05),
            dir: Vector3::x(),
        };
        assert_eq!(scene.ground(-1.0, -53.9), Ground::Road);
        assert_eq!(scene.ground(1.0, -53.9), Ground::Sidewalk);
        let h = scene.cast(&ray, &[], 100.0).expect("the step's face");
        assert!((h.t - 2.0).abs() < 1e-9, "{h:?}");
        assert_eq!(h.class, Class::Sidewalk);
        assert!((h.normal + Vector3::x()).norm() < 1e-6, "{h:?}");
        // Coming down onto the road beside the step hits the road plane exactly.
        let down = Ray {
            origin: Vector3::new(-0.5, -53.9, 1.0),
            dir: Vector3::new(0.1, 0.0, -1.0).normalize(),
        };
        let h = scene.cast(&down, &[], 100.0).expect("the road");
        assert_eq!(h.class, Class::Road);
        assert!(down.at(h.t).z.abs() < 1e-9);
    }

    #[test]
    fn curbs_are_8_to_15_cm_high() {
        let scene = Scene::campus(Layout::default());
        let inner = scene.curb_height(0.0, 0.0);
        let outer = scene.curb_height(0.0, 100.0);
        assert!((inner - 0.09).abs() < 1e-12 && (outer - 0.14).abs() < 1e-12);
        for h in [inner, outer] {
            assert!((CURB_M.0..=CURB_M.1).contains(&h));
        }
    }
}
