//! Each refinement earns its place: a street swept by a 16-ring lidar on a vehicle doing
//! 10 m/s while turning at 20°/s, with the sweep's seam straight ahead (so the points the
//! camera sees are the oldest and the newest of the sweep). Turning deskew or outlier removal
//! off shows what it is worth.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use roadtruth_pipeline::params::Params;
use roadtruth_pipeline::poses::PoseTrack;
use roadtruth_pipeline::scan;
use roadtruth_pipeline::walk::label;
use roadtruth_types::{PointCloud, PointXyzi, Stamp};

const SPEED_M_S: f64 = 10.0;
/// Turning right: the sweep (clockwise) meets the rotation, so without deskew the points beside
/// the seam are drawn outwards, across the curbs.
const YAW_RATE_RAD_S: f64 = -20.0 * std::f64::consts::PI / 180.0;
const HALF_WIDTH_M: f64 = 3.5;
const CURB_M: f64 = 0.12;
const LIDAR_HEIGHT_M: f64 = 1.9;

fn odom_from_base(t: f64) -> Isometry3<f64> {
    let r = SPEED_M_S / YAW_RATE_RAD_S;
    let th = YAW_RATE_RAD_S * t;
    Isometry3::from_parts(
        Translation3::new(r * th.sin(), r * (1.0 - th.cos()), 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, th),
    )
}

fn base_from_lidar() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, LIDAR_HEIGHT_M)
}

/// Whether a world point lies on the street: a ring road 7 m wide around the centre of the
/// vehicle's turn, so the road bends with the path.
fn on_street(x: f64, y: f64) -> bool {
    let r = SPEED_M_S / YAW_RATE_RAD_S;
    (x.hypot(y - r) - r.abs()).abs() < HALF_WIDTH_M
}

/// A car standing in the lane ahead, on the path: x, y ranges of its footprint and its height.
const CAR: ([f64; 2], [f64; 2], f64) = ([9.0, 13.0], [-2.4, -0.4], 1.5);

/// Where a ray from `origin` along `dir` enters the car, if it does (slab test).
fn hit_car(origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
    let (xs, ys, h) = CAR;
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for (o, d, lo, hi) in [
        (origin.x, dir.x, xs[0], xs[1]),
        (origin.y, dir.y, ys[0], ys[1]),
        (origin.z, dir.z, 0.0, h),
    ] {
        if d.abs() < 1e-12 {
            if o < lo || o > hi {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo - o) / d, (hi - o) / d);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1).then_some(t0)
}

/// More than 5 cm inside the car's footprint. (A ring grazing the car's rear face a few
/// centimetres up is walked as road; that is the walk's limit, not deskew's, so the face
/// itself is left out.)
fn under_car(x: f64, y: f64) -> bool {
    let (xs, ys, _) = CAR;
    (xs[0] + 0.05..=xs[1]).contains(&x) && (ys[0]..=ys[1]).contains(&y)
}

/// The street (curbs beyond it, and a car ahead when `car`) swept once around t = 0. Returns the cloud and each point's
/// true position in the world.
fn sweep(spurious: bool, car: bool) -> (PointCloud, Vec<Point3<f64>>) {
    let mut cloud = PointCloud {
        stamp: Stamp(0),
        frame_id: "lidar".into(),
        ..PointCloud::default()
    };
    let (mut rings, mut times, mut on_road) = (Vec::new(), Vec::new(), Vec::new());
    let steps = 1800;
    for k in 0..steps {
        // Clockwise from straight ahead: the seam is at the front.
        let az = -std::f64::consts::TAU * f64::from(k) / f64::from(steps);
        let t = -0.05 + 0.1 * f64::from(k) / f64::from(steps);
        let pose = odom_from_base(t) * base_from_lidar();
        for ring in 0..16u16 {
            let el = (-15.0 + 2.0 * f64::from(ring)).to_radians();
            if el >= -0.5f64.to_radians() {
                continue;
            }
            let dir_l = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let origin = pose.translation.vector;
            let dir = pose.rotation * dir_l;
            // Hit the road plane, or the curb-top plane when that point lies beyond a curb.
            let hit_road = origin + dir * (-origin.z / dir.z);
            let ground = if on_street(hit_road.x, hit_road.y) {
                hit_road
            } else {
                origin + dir * ((CURB_M - origin.z) / dir.z)
            };
            let hit = match hit_car(&origin, &dir) {
                Some(t) if car && t < (ground - origin).norm() => origin + dir * t,
                _ => ground,
            };
            if (hit - origin).norm() > 40.0 {
                continue;
            }
            let p = pose.inverse() * Point3::from(hit);
            let mut push = |q: &Point3<f64>, world: Point3<f64>| {
                cloud.points.push(PointXyzi {
                    x: q.x as f32,
                    y: q.y as f32,
                    z: q.z as f32,
                    intensity: 0.0,
                });
                rings.push(ring);
                times.push(t as f32);
                on_road.push(world);
            };
            push(&p, Point3::from(hit));
            // Spurious returns (leaves, spray) in front on the lowest rings: three at a time,
            // a metre up, in the middle of the lane.
            if spurious && ring < 3 && k % 60 < 3 && (az.sin().abs() < 0.5) && az.cos() > 0.0 {
                let q = Point3::from(p.coords * 0.6 + Vector3::new(0.0, 0.0, 0.6));
                push(&q, pose * q);
            }
        }
    }
    cloud.ring = Some(rings);
    cloud.time_offset_s = Some(times);
    (cloud, on_road)
}

fn track() -> PoseTrack {
    let mut track = PoseTrack::new();
    for i in -200..1200 {
        let t = f64::from(i) * 0.005;
        track.push(Stamp((t * 1e9) as i64), odom_from_base(t));
    }
    track
}

/// Road-labelled points: how many, and the fraction whose position as the pipeline has it
/// (at the sweep's stamp) lies on the road in the world, not under the car.
fn road_labels(params: &Params, spurious: bool, car: bool) -> (usize, f64) {
    let params = &Params {
        sensor: roadtruth_pipeline::params::SensorParams {
            profile: "vlp16".into(),
            ..params.sensor.clone()
        },
        ..params.clone()
    };
    let (cloud, _) = sweep(spurious, car);
    let track = track();
    let s = scan::process(&cloud, &base_from_lidar(), Some(&track), params).expect("has rings");
    let world_from_lidar = odom_from_base(0.0) * base_from_lidar();
    let mut n = 0;
    let mut inside = 0;
    for (p, l) in s.points.iter().zip(&s.labels) {
        if *l != label::ROAD {
            continue;
        }
        // Only the camera's side matters: in front of the vehicle.
        if p[0] <= 0.0 || p[1].abs() > p[0] {
            continue;
        }
        let w = world_from_lidar * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        n += 1;
        inside += usize::from(on_street(w.x, w.y) && !under_car(w.x, w.y));
    }
    (n, inside as f64 / n.max(1) as f64)
}

/// Largest distance between where the pipeline puts a sweep's points (at its stamp) and where
/// they really are, over the points in front of the vehicle.
fn position_error(params: &Params) -> f64 {
    let (cloud, hits) = sweep(false, false);
    let track = track();
    let mut params = params.clone();
    params.clean.outliers = false;
    params.clean.median = false;
    let s = scan::process(&cloud, &base_from_lidar(), Some(&track), &params).expect("has rings");
    let lidar_from_world = (odom_from_base(0.0) * base_from_lidar()).inverse();
    s.points
        .iter()
        .zip(&hits)
        .filter(|(p, _)| p[0] > 0.0 && p[1].abs() < p[0])
        .map(|(p, hit)| {
            let expect = lidar_from_world * hit;
            (Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) - expect.coords).norm()
        })
        .fold(0.0, f64::max)
}

#[test]
fn without_deskew_road_labels_slide_under_the_car_ahead() {
    let on = position_error(&Params::default());
    let mut params = Params::default();
    params.deskew.enabled = false;
    let off = position_error(&params);
    // With a car ahead, the road in front of its bumper is what deskew keeps off the car.
    let (n_on, precision_on) = road_labels(&Params::default(), false, true);
    let (n_off, precision_off) = road_labels(&params, false, true);
    println!(
        "largest position error in front: {on:.4} m deskewed, {off:.4} m not; road points {n_on} ({precision_on:.4} on the road) vs {n_off} ({precision_off:.4})"
    );
    assert!(on < 0.01, "{on}");
    assert!(off > 0.5, "{off}");
    assert!(precision_on >= 0.99, "{precision_on}");
    assert!(
        precision_off < precision_on - 0.01,
        "{precision_off} vs {precision_on}"
    );
}

#[test]
fn without_outlier_removal_spurious_returns_break_the_walk() {
    let clean = road_labels(&Params::default(), false, false);
    let with = road_labels(&Params::default(), true, false);
    let mut params = Params::default();
    params.clean.outliers = false;
    let without = road_labels(&params, true, false);
    println!(
        "road points in front: clean sweep {}, with spurious returns {} (outlier removal on), {} (off)",
        clean.0, with.0, without.0
    );
    assert!(
        with.0 as f64 >= 0.95 * clean.0 as f64,
        "{with:?} vs {clean:?}"
    );
    assert!(
        (without.0 as f64) < 0.8 * clean.0 as f64,
        "{without:?} vs {clean:?}"
    );
}
