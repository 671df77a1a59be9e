//! A Velodyne VLP-16 by ray casting: 16 beams from −15° to +15° (2° apart), 0.2° azimuth steps
//! at 10 Hz, each firing cast from the sensor's pose at its own time, so the sweep carries the
//! vehicle's motion as a real one does (the pipeline's deskew must undo it).
//!
//! Points are in the sensor's frame *at their firing time* (what a Velodyne driver
//! publishes), ordered by firing. `time` is seconds after the scan's stamp (the sweep's first
//! firing, so 0 ≤ time < 0.1); `ring` 0 is the lowest beam. Returns closer than 0.9 m or
//! farther than 100 m, rays into the sky and random dropouts give no point.

use nalgebra::Vector3;
use rayon::prelude::*;
use roadtruth_types::{PointCloud, PointXyzi, Stamp};

use crate::classes::Class;
use crate::raycast::Ray;
use crate::rig::Rig;
use crate::rng::{Noise, Stream};
use crate::scene::Scene;
use crate::trajectory::Trajectory;

/// Beam elevations (°) in firing order, as the VLP-16 fires them.
pub const ELEVATIONS_DEG: [f64; 16] = [
    -15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0, -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0,
];
/// Firings per revolution (0.2° apart).
pub const COLUMNS: usize = 1800;
/// One revolution (s).
pub const SWEEP_S: f64 = 0.1;
/// Time between two lasers of one firing sequence (s).
pub const LASER_STEP_S: f64 = 2.304e-6;

/// Noise and limits of the lidar.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LidarParams {
    /// σ of the range noise (m); the VLP-16's datasheet says ±3 cm.
    pub range_noise_m: f64,
    /// Probability that a return is lost, on top of grazing-angle losses.
    pub dropout: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
}

impl Default for LidarParams {
    fn default() -> Self {
        Self {
            range_noise_m: 0.015,
            dropout: 0.01,
            min_range_m: 0.9,
            max_range_m: 100.0,
        }
    }
}

/// One sweep and its truth.
#[derive(Debug, Clone)]
pub struct Scan {
    /// x, y, z, intensity, ring, time, as published on `/lidar/points`.
    pub cloud: PointCloud,
    /// The same points with the true class id (see [`crate::classes`]) as intensity, for
    /// `/lidar/truth`.
    pub truth: PointCloud,
    /// The exact (noise-free) hit of each point in the world frame, for tests.
    pub exact_world: Vec<Vector3<f64>>,
    /// The true class of each point.
    pub classes: Vec<Class>,
}

fn reflectivity(class: Class) -> f64 {
    match class {
        Class::Road => 10.0,
        Class::Sidewalk => 30.0,
        Class::Terrain => 18.0,
        Class::Building => 40.0,
        Class::Vegetation => 22.0,
        Class::Pole => 70.0,
        Class::Car => 55.0,
        Class::Sky => 0.0,
    }
}

struct Return {
    point: PointXyzi,
    ring: u16,
    time_s: f32,
    exact: Vector3<f64>,
    class: Class,
}

/// Sweeps once, starting at drive time `start_s` (stamped `stamp`). `index` numbers the scan
/// for the noise; `moving_car` puts the lead car and the car cutting in in the scene.
#[must_use]
#[allow(
    clippy::too_many_arguments,
    reason = "the scene, the motion and the sensor"
)]
pub fn sweep(
    scene: &Scene,
    traj: &Trajectory,
    rig: &Rig,
    params: &LidarParams,
    noise: &Noise,
    start_s: f64,
    stamp: Stamp,
    index: u64,
    moving_car: bool,
) -> Scan {
    let columns: Vec<Vec<Return>> = (0..COLUMNS)
        .into_par_iter()
        .map(|col| {
            let mut out = Vec::with_capacity(16);
            // Clockwise seen from above, starting behind the vehicle.
            let azimuth =
                std::f64::consts::PI - std::f64::consts::TAU * col as f64 / COLUMNS as f64;
            let (sa, ca) = azimuth.sin_cos();
            for (laser, elev) in ELEVATIONS_DEG.iter().enumerate() {
                let dt = SWEEP_S * col as f64 / COLUMNS as f64 + LASER_STEP_S * laser as f64;
                let t = start_s + dt;
                let world_from_lidar = traj.pose(t) * rig.base_from_lidar;
                let (se, ce) = elev.to_radians().sin_cos();
                let dir_l = Vector3::new(ce * ca, ce * sa, se);
                let ray = Ray {
                    origin: world_from_lidar.translation.vector,
                    dir: world_from_lidar.rotation * dir_l,
                };
                let cars;
                let moving: &[_] = if moving_car {
                    cars = traj.moving_cars(t);
                    &cars
                } else {
                    &[]
                };
                let Some(hit) = scene.cast(&ray, moving, params.max_range_m) else {
                    continue;
                };
                let i = (index * COLUMNS as u64 + col as u64) * 16 + laser as u64;
                let cos_inc = hit.normal.dot(&ray.dir).abs();
                // Grazing returns are weak and often lost.
                let lost = params.dropout + 0.3 * (1.0 - cos_inc).powi(8);
                if noise.uniform(Stream::LidarDropout, i) < lost {
                    continue;
                }
                let range = hit.t + params.range_noise_m * noise.gaussian(Stream::LidarRange, i);
                if range < params.min_range_m || range > params.max_range_m {
                    continue;
                }
                let p = dir_l * range;
                let intensity = (reflectivity(hit.class) * (0.3 + 0.7 * cos_inc)
                    + 2.0 * noise.gaussian(Stream::LidarIntensity, i))
                .clamp(0.0, 255.0)
                .round();
                out.push(Return {
                    point: PointXyzi {
                        x: p.x as f32,
                        y: p.y as f32,
                        z: p.z as f32,
                        intensity: intensity as f32,
                    },
                    ring: ((elev + 15.0) / 2.0).round() as u16,
                    time_s: dt as f32,
                    exact: ray.at(hit.t),
                    class: hit.class,
                });
            }
            out
        })
        .collect();
    let n: usize = columns.iter().map(Vec::len).sum();
    let mut points = Vec::with_capacity(n);
    let mut labels = Vec::with_capacity(n);
    let mut ring = Vec::with_capacity(n);
    let mut time = Vec::with_capacity(n);
    let mut exact_world = Vec::with_capacity(n);
    let mut classes = Vec::with_capacity(n);
    for r in columns.into_iter().flatten() {
        points.push(r.point);
        labels.push(PointXyzi {
            intensity: f32::from(r.class.id()),
            ..r.point
        });
        ring.push(r.ring);
        time.push(r.time_s);
        exact_world.push(r.exact);
        classes.push(r.class);
    }
    let cloud = PointCloud {
        stamp,
        frame_id: FRAME.into(),
        points,
        ring: Some(ring.clone()),
        time_offset_s: Some(time.clone()),
    };
    let truth = PointCloud {
        stamp,
        frame_id: FRAME.into(),
        points: labels,
        ring: Some(ring),
        time_offset_s: Some(time),
    };
    Scan {
        cloud,
        truth,
        exact_world,
        classes,
    }
}

/// The lidar's frame id.
pub const FRAME: &str = "velodyne";
