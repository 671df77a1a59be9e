//! The front camera by ray casting: Lambert shading under the real sun with shadow rays, a
//! clear sky, lamps in the car park, veiling glare when the sun is in or near the view, and an
//! auto-exposure that adapts slowly and has a limited range, so the paper's failure conditions
//! appear by themselves: over-exposure in bright sun, glare when the sun is low ahead, a dark
//! car park, and a washed-out image for a second after leaving it.
//!
//! Each frame also gives the exact class of every pixel and three "model" label images with
//! documented failure modes:
//! - `shadow_blind`: road pixels in strong shadow (sun above 5°, the point shadowed, and the
//!   sunlit version at least twice as bright) are labelled sidewalk (1): the classic
//!   failure of a model trained on overcast days.
//! - `overexposure_blind`: road pixels whose rendered colour is saturated (every channel
//!   ≥ 250) are labelled sidewalk (1).
//! - `boundary_noise`: road pixels within [`BOUNDARY_PX`] pixels (Chebyshev distance) of a
//!   non-road pixel of the truth are labelled sidewalk (1) with probability [`BOUNDARY_FLIP`],
//!   decided by `Noise::uniform(Stream::BoundaryNoise, frame × width × height + pixel)`: a
//!   model with ragged road edges. Its expected road recall over a frame is
//!   `1 − BOUNDARY_FLIP × (road pixels in the band) / (road pixels)`, and it has no false
//!   road, so its precision is 1. Pixels on the image border see no boundary beyond it.
//!
//! Everything else in every variant equals the truth, so a frame's expected score is known.
//!
//! Radiometry is in arbitrary linear units: a white surface facing a high sun receives 1.5,
//! the clear sky adds up to 0.35; the exposure multiplies radiance, the result is clipped to
//! [0, 1], gamma-encoded (1/2.2) and quantised to 8 bits.

use nalgebra::{Isometry3, Vector3};
use rayon::prelude::*;

use crate::classes::Class;
use crate::geo::SunPosition;
use crate::raycast::{Ray, Solid};
use crate::rig::Pinhole;
use crate::rng::{Noise, Stream};
use crate::scene::Scene;

/// Exposure and noise of the camera.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraParams {
    /// Mean exposed luminance the auto-exposure aims for over the lower 60 % of the image.
    pub target_luma: f64,
    /// Fraction of the (log) exposure error corrected per frame (slow adaptation).
    pub adaptation: f64,
    /// The exposure range the sensor can reach.
    pub min_exposure: f64,
    pub max_exposure: f64,
    /// σ of the read noise (linear, after exposure).
    pub read_noise: f64,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            target_luma: 0.3,
            adaptation: 0.15,
            min_exposure: 0.3,
            max_exposure: 12.0,
            read_noise: 0.004,
        }
    }
}

/// Numbers about one rendered frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct FrameStats {
    /// The exposure the frame was taken with.
    pub exposure: f64,
    /// Mean 8-bit luma of the image.
    pub mean_luma: f64,
    /// Fraction of pixels with every channel ≥ 250.
    pub overexposed: f64,
    /// Fraction of road pixels in strong shadow (what `shadow_blind` misses).
    pub shadowed_road: f64,
    /// Fraction of road pixels under the car park's roof: no direct sun, but dark rather than
    /// in strong shadow (lit by the sky at 3 % and the lamps), so not in `shadowed_road`.
    pub covered_road: f64,
    /// Fraction of road pixels that are saturated (what `overexposure_blind` misses).
    pub overexposed_road: f64,
    /// Fraction of pixels that are road.
    pub road: f64,
    /// The sun is visible from the camera.
    pub sun_visible: bool,
    /// The exposure the auto-exposure chooses for the next frame.
    pub next_exposure: f64,
}

/// One rendered frame: rgb8 rows and mono8 label images, each `width × height`.
#[derive(Debug, Clone)]
pub struct Frame {
    pub rgb: Vec<u8>,
    pub truth: Vec<u8>,
    pub shadow_blind: Vec<u8>,
    pub overexposure_blind: Vec<u8>,
    pub boundary_noise: Vec<u8>,
    pub stats: FrameStats,
}

#[derive(Clone, Copy, Default)]
struct Sample {
    radiance: [f32; 3],
    class: u8,
    strong_shadow: bool,
    /// Under the car park's roof.
    covered: bool,
}

const SUN_DISK_RAD: f64 = 0.0047;

/// Sunlight and skylight for a sun position: (sun irradiance, sky irradiance).
fn light_levels(sun: &SunPosition) -> (f64, f64) {
    let s = sun.elevation_deg.to_radians().sin();
    // Dimmer and redder near the horizon, nothing below it.
    let sun_e = 1.5 * (s * 4.0).clamp(0.0, 1.0);
    let sky_e = 0.35 * (0.15 + 0.85 * (s * 3.0 + 0.2).clamp(0.0, 1.0));
    (sun_e, sky_e)
}

fn sky_radiance(dir: &Vector3<f64>, sun_dir: &Vector3<f64>, sky_e: f64) -> [f64; 3] {
    let up = dir.z.max(0.0);
    let horizon = (1.0 - up).powi(3);
    let k = sky_e / 0.35;
    let mut c = [
        k * (0.10 + 0.30 * horizon),
        k * (0.18 + 0.28 * horizon),
        k * (0.42 + 0.18 * horizon),
    ];
    // The bright aureole around the sun.
    let cos_a = dir.dot(sun_dir).clamp(-1.0, 1.0);
    let aureole = 0.6 * k * ((cos_a - 1.0) * 8.0).exp();
    for v in &mut c {
        *v += aureole;
    }
    c
}

/// Renders one frame seen from `world_from_camera` (optical frame) with `exposure`, or, for
/// the first frame, with the exposure the auto-exposure would settle on (`None`).
#[must_use]
#[allow(
    clippy::too_many_arguments,
    reason = "the scene, the light and the camera"
)]
pub fn render(
    scene: &Scene,
    camera: &Pinhole,
    world_from_camera: &Isometry3<f64>,
    moving: &[Solid],
    sun: &SunPosition,
    exposure: Option<f64>,
    params: &CameraParams,
    noise: &Noise,
    frame_index: u64,
) -> Frame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let sun_dir = sun.direction_enu();
    let (sun_e, sky_e) = light_levels(sun);
    let origin = world_from_camera.translation.vector;
    let sun_visible = sun_e > 0.0
        && !scene.occluded(
            &Ray {
                origin,
                dir: sun_dir,
            },
            moving,
            1e4,
        );
    let mut samples = vec![Sample::default(); w * h];
    samples.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        for (u, out) in row.iter_mut().enumerate() {
            let d = (world_from_camera.rotation * camera.ray(u as f64, v as f64)).normalize();
            let ray = Ray { origin, dir: d };
            *out = shade(scene, moving, &ray, &sun_dir, sun_e, sky_e);
            if sun_visible {
                // Veiling glare from the lens: strong near the sun, a wide weak halo.
                // The chord length stands in for the angle: the same near the sun, where it matters.
                let angle = (2.0 * (1.0 - d.dot(&sun_dir))).max(0.0).sqrt();
                // Each term is dropped where it falls below 10⁻⁵ of full scale.
                let core = if angle < 0.6 {
                    3.0 * (-angle / 0.04).exp()
                } else {
                    0.0
                };
                let halo = if angle < 3.5 {
                    0.12 * (-angle / 0.35).exp()
                } else {
                    0.0
                };
                let g = (core + halo) as f32;
                for c in &mut out.radiance {
                    *c += g;
                }
            }
        }
    });
    // Auto-exposure: meter the lower 60 % of the image, where the road is.
    let meter_from = h * 2 / 5;
    let metered = samples[meter_from * w..]
        .iter()
        .map(|s| luma(s.radiance))
        .sum::<f64>()
        / ((h - meter_from) * w).max(1) as f64;
    let clamp_e = |e: f64| e.clamp(params.min_exposure, params.max_exposure);
    let e = exposure.unwrap_or_else(|| clamp_e(params.target_luma / metered.max(1e-9)));
    let next = clamp_e(e * (params.target_luma / (metered * e).max(1e-9)).powf(params.adaptation));
    let gamma = gamma_table();
    let mut rgb = vec![0u8; w * h * 3];
    rgb.par_chunks_mut(w * 3).enumerate().for_each(|(v, row)| {
        for u in 0..w {
            let p = v * w + u;
            let s = samples[p];
            for c in 0..3 {
                let x = f64::from(s.radiance[c]) * e;
                let sigma = params.read_noise + 0.01 * x.max(0.0).sqrt();
                let i = (frame_index * (w * h) as u64 + p as u64) * 3 + c as u64;
                let x = (x + sigma * noise.gaussian_fast(Stream::CameraPixel, i)).clamp(0.0, 1.0);
                // x is in [0, 1]: adding ½ and truncating rounds.
                row[u * 3 + c] = gamma[(x * GAMMA_MAX + 0.5) as usize];
            }
        }
    });
    let truth: Vec<u8> = samples.iter().map(|s| s.class).collect();
    let road = Class::Road.id();
    let miss = Class::Sidewalk.id();
    let shadow_blind: Vec<u8> = samples
        .iter()
        .map(|s| {
            if s.class == road && s.strong_shadow {
                miss
            } else {
                s.class
            }
        })
        .collect();
    let saturated = |p: usize| rgb[p * 3..p * 3 + 3].iter().all(|&c| c >= 250);
    let overexposure_blind: Vec<u8> = (0..w * h)
        .map(|p| {
            if truth[p] == road && saturated(p) {
                miss
            } else {
                truth[p]
            }
        })
        .collect();
    let n = (w * h).max(1) as f64;
    #[allow(clippy::naive_bytecount, reason = "once per frame; not worth a crate")]
    let road_px = truth.iter().filter(|&&c| c == road).count();
    let shadowed = samples
        .iter()
        .filter(|s| s.class == road && s.strong_shadow)
        .count();
    let covered = samples
        .iter()
        .filter(|s| s.class == road && s.covered)
        .count();
    let saturated_road = (0..w * h)
        .filter(|&p| truth[p] == road && saturated(p))
        .count();
    let of_road = |count: usize| {
        if road_px == 0 {
            0.0
        } else {
            count as f64 / road_px as f64
        }
    };
    let stats = FrameStats {
        exposure: e,
        mean_luma: rgb
            .chunks_exact(3)
            .map(|c| luma([f32::from(c[0]), f32::from(c[1]), f32::from(c[2])]))
            .sum::<f64>()
            / n,
        overexposed: (0..w * h).filter(|&p| saturated(p)).count() as f64 / n,
        shadowed_road: of_road(shadowed),
        covered_road: of_road(covered),
        overexposed_road: of_road(saturated_road),
        road: road_px as f64 / n,
        sun_visible,
        next_exposure: next,
    };
    let boundary_noise = boundary_noise(&truth, w, h, noise, frame_index);
    Frame {
        rgb,
        truth,
        shadow_blind,
        overexposure_blind,
        boundary_noise,
        stats,
    }
}

/// How far (pixels, Chebyshev) from a road/non-road boundary the `boundary_noise` model errs.
pub const BOUNDARY_PX: usize = 3;
/// The probability that the `boundary_noise` model labels a road pixel in that band sidewalk.
pub const BOUNDARY_FLIP: f64 = 0.5;

/// For each pixel of a `w × h` label image: is a non-road pixel within [`BOUNDARY_PX`]
/// (Chebyshev distance)? A separable dilation of the non-road mask: rows, then columns.
#[must_use]
pub fn near_non_road(truth: &[u8], w: usize, h: usize) -> Vec<bool> {
    let road = Class::Road.id();
    let k = BOUNDARY_PX;
    let mut rows = vec![false; w * h];
    for v in 0..h {
        let line = &truth[v * w..(v + 1) * w];
        for u in 0..w {
            let (a, b) = (u.saturating_sub(k), (u + k + 1).min(w));
            rows[v * w + u] = line[a..b].iter().any(|&c| c != road);
        }
    }
    let mut out = vec![false; w * h];
    for v in 0..h {
        let (a, b) = (v.saturating_sub(k), (v + k + 1).min(h));
        for u in 0..w {
            out[v * w + u] = (a..b).any(|r| rows[r * w + u]);
        }
    }
    out
}

/// The `boundary_noise` model's labels for frame `frame_index` (see the module docs).
#[must_use]
pub fn boundary_noise(
    truth: &[u8],
    w: usize,
    h: usize,
    noise: &Noise,
    frame_index: u64,
) -> Vec<u8> {
    let road = Class::Road.id();
    let miss = Class::Sidewalk.id();
    let near = near_non_road(truth, w, h);
    let base = frame_index * (w * h) as u64;
    truth
        .iter()
        .zip(&near)
        .enumerate()
        .map(|(p, (&c, &near))| {
            if c == road
                && near
                && noise.uniform(Stream::BoundaryNoise, base + p as u64) < BOUNDARY_FLIP
            {
                miss
            } else {
                c
            }
        })
        .collect()
}

/// Gamma encoding (1/2.2) by table: 2¹⁶ steps keep the dark end exact to one code value.
const GAMMA_MAX: f64 = 65_535.0;

fn gamma_table() -> &'static [u8] {
    static TABLE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=GAMMA_MAX as usize)
            .map(|i| (255.0 * (i as f64 / GAMMA_MAX).powf(1.0 / 2.2)).round() as u8)
            .collect()
    })
}

fn luma(c: [f32; 3]) -> f64 {
    0.2126 * f64::from(c[0]) + 0.7152 * f64::from(c[1]) + 0.0722 * f64::from(c[2])
}

fn shade(
    scene: &Scene,
    moving: &[Solid],
    ray: &Ray,
    sun_dir: &Vector3<f64>,
    sun_e: f64,
    sky_e: f64,
) -> Sample {
    let Some(hit) = scene.cast(ray, moving, 2000.0) else {
        let mut c = sky_radiance(&ray.dir, sun_dir, sky_e);
        if sun_e > 0.0 && ray.dir.dot(sun_dir) > SUN_DISK_RAD.cos() {
            c = [40.0; 3];
        }
        return Sample {
            radiance: c.map(|v| v as f32),
            class: Class::Sky.id(),
            strong_shadow: false,
            covered: false,
        };
    };
    let p = ray.at(hit.t);
    let n = hit.normal;
    let covered = scene.in_car_park(&p);
    let cos_sun = n.dot(sun_dir);
    let direct = if sun_e > 0.0 && cos_sun > 0.0 {
        sun_e * cos_sun
    } else {
        0.0
    };
    // Under the roof the sun never reaches: no shadow ray needed.
    let lit = direct > 0.0
        && !covered
        && !scene.occluded(
            &Ray {
                origin: p + n * 1e-4,
                dir: *sun_dir,
            },
            moving,
            1e4,
        );
    let ambient = sky_e * (0.6 + 0.4 * n.z) * if covered { 0.03 } else { 1.0 };
    let mut lamps = 0.0;
    if covered {
        for l in &scene.lamps {
            let to = l - p;
            let d2 = to.norm_squared();
            if d2 < 400.0 {
                lamps += 0.3 * (n.dot(&to) / d2.sqrt()).max(0.0) / d2.max(0.25);
            }
        }
    }
    let e = ambient + lamps + if lit { direct } else { 0.0 };
    let strong_shadow = !lit && !covered && sun_e > 0.0 && direct > ambient;
    Sample {
        radiance: hit.albedo.map(|a| (f64::from(a) * e) as f32),
        class: hit.class.id(),
        strong_shadow: strong_shadow && sun_elevation_ok(sun_dir),
        covered,
    }
}

/// Shadows count as strong only with the sun above 5°.
fn sun_elevation_ok(sun_dir: &Vector3<f64>) -> bool {
    sun_dir.z > 5.0_f64.to_radians().sin()
}
