//! A spinning lidar by ray casting, each firing cast from the sensor's pose at its own time, so
//! the sweep carries the vehicle's motion as a real one does (the pipeline's deskew must undo
//! it). Four models ([`LidarModel`]), all at 10 Hz:
//!
//! | model | beams | elevations | azimuth step | `ring` numbering |
//! | --- | --- | --- | --- | --- |
//! | `vlp16` (default) | 16 | −15° … +15°, 2° apart | 0.2° (1,800 columns) | 0 = lowest (Velodyne driver) |
//! | `hdl32` | 32 | −30.67° … +10.67°, 1.333° apart | 0.25° (1,440) | 0 = lowest (Velodyne driver) |
//! | `hdl64` | 64 | +2.0° … −8.33° (32, 1/3° apart), −8.83° … −24.8° (32, 0.515° apart) | 0.3° (1,200) | 0 = lowest (Velodyne driver) |
//! | `os64` | 64 | +22.5° … −22.5°, 45/63° apart | 0.3516° (1,024) | 0 = HIGHEST (Ouster: channel 0 at the top) |
//!
//! Points are in the sensor's frame *at their firing time* (what a Velodyne driver
//! publishes), ordered by firing. `time` is seconds after the scan's stamp (the sweep's first
//! firing, so 0 ≤ time < 0.1); the Velodyne models fire their lasers one after another within a
//! column, the Ouster fires a column's 64 channels at once. Returns closer than 0.9 m or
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

/// The lidar's make and model: its beams, columns and ring numbering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LidarModel {
    /// Velodyne VLP-16.
    #[default]
    Vlp16,
    /// Velodyne HDL-32E.
    Hdl32,
    /// Velodyne HDL-64E.
    Hdl64,
    /// Ouster OS-64 (rings numbered top-down).
    Os64,
}

/// One laser: its elevation (°) and the `ring` the sensor's driver gives its points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    pub elevation_deg: f64,
    pub ring: u16,
}

impl LidarModel {
    /// The lasers in firing order.
    #[must_use]
    pub fn beams(self) -> Vec<Beam> {
        match self {
            Self::Vlp16 => ELEVATIONS_DEG
                .iter()
                .map(|&e| Beam {
                    elevation_deg: e,
                    ring: f64::midpoint(e, 15.0).round() as u16,
                })
                .collect(),
            // Fired interleaved as the HDL-32E does: −30.67, −9.33, −29.33, −8.00, …
            Self::Hdl32 => (0..32u16)
                .map(|i| {
                    let ring = if i % 2 == 0 { i / 2 } else { 16 + i / 2 };
                    Beam {
                        elevation_deg: -30.67 + f64::from(ring) * (41.34 / 31.0),
                        ring,
                    }
                })
                .collect(),
            // The upper and lower blocks' lasers alternately.
            Self::Hdl64 => (0..64u16)
                .map(|i| {
                    let k = f64::from(i / 2);
                    let (elevation_deg, ring) = if i % 2 == 0 {
                        (2.0 - k * (10.33 / 31.0), 63 - i / 2)
                    } else {
                        (-8.83 - k * ((24.8 - 8.83) / 31.0), 31 - i / 2)
                    };
                    Beam {
                        elevation_deg,
                        ring,
                    }
                })
                .collect(),
            Self::Os64 => (0..64u16)
                .map(|ring| Beam {
                    elevation_deg: 22.5 - f64::from(ring) * (45.0 / 63.0),
                    ring,
                })
                .collect(),
        }
    }

    /// Firings (columns) per revolution.
    #[must_use]
    pub const fn columns(self) -> usize {
        match self {
            Self::Vlp16 => COLUMNS,
            Self::Hdl32 => 1440,
            Self::Hdl64 => 1200,
            Self::Os64 => 1024,
        }
    }

    /// Time between two lasers of one column (s).
    #[must_use]
    pub const fn laser_step_s(self) -> f64 {
        match self {
            Self::Vlp16 => LASER_STEP_S,
            Self::Hdl32 => 1.152e-6,
            Self::Hdl64 => 0.7e-6,
            Self::Os64 => 0.0,
        }
    }

    /// The model's name as the CLI spells it.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Vlp16 => "vlp16",
            Self::Hdl32 => "hdl32",
            Self::Hdl64 => "hdl64",
            Self::Os64 => "os64",
        }
    }
}

/// Noise and limits of the lidar.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LidarParams {
    /// The sensor model: beams, columns, ring numbering (default VLP-16).
    #[serde(default)]
    pub model: LidarModel,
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
            model: LidarModel::Vlp16,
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

/// The reflectivity of zebra-crossing paint (glass beads: far brighter than asphalt).
pub const PAINT_REFLECTIVITY: f64 = 100.0;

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
/// for the noise; `moving_car` puts the lead car and the car cutting in in the scene (see
/// [`Trajectory::traffic`]: queues' cars take their place).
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
    let beams = params.model.beams();
    let n_cols = params.model.columns();
    let n_beams = beams.len() as u64;
    let laser_step_s = params.model.laser_step_s();
    let columns: Vec<Vec<Return>> = (0..n_cols)
        .into_par_iter()
        .map(|col| {
            let mut out = Vec::with_capacity(beams.len());
            // Clockwise seen from above, starting behind the vehicle.
            let azimuth = std::f64::consts::PI - std::f64::consts::TAU * col as f64 / n_cols as f64;
            let (sa, ca) = azimuth.sin_cos();
            for (laser, beam) in beams.iter().enumerate() {
                let elev = &beam.elevation_deg;
                let dt = SWEEP_S * col as f64 / n_cols as f64 + laser_step_s * laser as f64;
                let t = start_s + dt;
                let world_from_lidar = traj.pose(t) * rig.base_from_lidar;
                let (se, ce) = elev.to_radians().sin_cos();
                let dir_l = Vector3::new(ce * ca, ce * sa, se);
                let ray = Ray {
                    origin: world_from_lidar.translation.vector,
                    dir: world_from_lidar.rotation * dir_l,
                };
                let traffic = traj.traffic(t, moving_car);
                let Some(hit) = scene.cast(&ray, traffic.as_slice(), params.max_range_m) else {
                    continue;
                };
                let i = (index * n_cols as u64 + col as u64) * n_beams + laser as u64;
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
                let rho = if hit.paint {
                    PAINT_REFLECTIVITY
                } else {
                    reflectivity(hit.class)
                };
                let intensity = (rho * (0.3 + 0.7 * cos_inc)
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
                    ring: beam.ring,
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
