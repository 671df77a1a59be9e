//! Imaging conditions of a frame (SPEC §4 step 10): exposure, shadows on the road, where the
//! sun stands relative to the camera, and a suggested condition class.
//!
//! # Luma
//! Every luma here is Rec.601 (`Y = 0.299 R + 0.587 G + 0.114 B`) on the 8-bit gamma-encoded
//! values, 0–255: the luma JPEG itself stores, so it is what a camera's auto-exposure clipped.
//!
//! # Suggested class
//! With the defaults of [`ConditionParams`], checked in this order:
//! 1. [`SuggestedCondition::DirectSunlight`]: the sun is in the camera's view (its direction
//!    within the field of view widened by `sun_fov_margin_deg` = 5° on every side) and at
//!    least `min_sun_elevation_deg` = 0° above the horizon. Glare causes the exposure problems
//!    it comes with, so this wins over poor exposure.
//! 2. [`SuggestedCondition::PoorExposure`]: more than `poor_over_exposed_fraction` = 10 % of
//!    the pixels at luma ≥ `over_exposed_luma` = 250, or more than
//!    `poor_under_exposed_fraction` = 30 % at luma ≤ `under_exposed_luma` = 8, or a mean luma
//!    below `poor_min_mean_luma` = 50 or above `poor_max_mean_luma` = 200.
//! 3. [`SuggestedCondition::GoodQuality`] otherwise.
//!
//! # Shadow class
//! From the luma of the pixels the lidar calls road (at least `min_shadow_samples` = 200 of
//! them, else unclassified): [`ShadowClass::Strong`] when the p10–p90 spread is at least
//! `strong_shadow_spread` = 60 and the bimodality (Otsu's between-class variance over the total
//! variance: 2/π ≈ 0.64 for one Gaussian mode, → 1 for two separated modes) at least
//! `strong_shadow_bimodality` = 0.80; [`ShadowClass::Moderate`] when the spread is at least
//! `moderate_shadow_spread` = 30; [`ShadowClass::None`] otherwise.
//!
//! A road wholly in shade has little spread, so the spread calls it `none`. Where the frame
//! has the sun's direction in the lidar frame (time, GNSS place and heading, a vehicle frame;
//! the sun at least `shade_min_sun_elevation_deg` = 2° up) the lidar geometry decides it
//! ([`crate::shade`]: up to `shade_samples` = 200 road points in the image marched towards the
//! sun over a height map of the reference scan). With at least `min_shade_samples` = 50
//! samples, and unless the spread says `strong`, the class is [`ShadowClass::Full`] when
//! - at least `full_shade_share` = 80 % of the samples are in shade, or
//! - at least `uniform_shade_share` = 50 % are, and the image shows the rest lit alike: the
//!   median luma of the samples in sun is less than `min_sun_contrast` = 1.25 times that of
//!   the samples in shade (at least `min_contrast_samples` = 20 on each side). What the lidar
//!   misses (a building above its field of view or beyond its range) shades the rest.
//!
//! Frames without the sun's direction, with the sun too low or without a road plane keep the
//! spread's class. The geometry cannot tell cloud from sun, nor a roof over the road from a
//! building's shade: both are `full` where the blockers stand.

use roadtruth_types::Stamp;
use serde::{Deserialize, Serialize};

/// Thresholds of the condition measures (documented in the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConditionParams {
    /// A pixel with luma at or above this is over-exposed (clipped white). Default 250.
    pub over_exposed_luma: f64,
    /// A pixel with luma at or below this is under-exposed (crushed black). Default 8.
    pub under_exposed_luma: f64,
    /// Poor exposure above this fraction of over-exposed pixels. Default 0.10.
    pub poor_over_exposed_fraction: f64,
    /// Poor exposure above this fraction of under-exposed pixels. Default 0.30.
    pub poor_under_exposed_fraction: f64,
    /// Poor exposure below this mean luma. Default 50.
    pub poor_min_mean_luma: f64,
    /// Poor exposure above this mean luma. Default 200.
    pub poor_max_mean_luma: f64,
    /// The sun counts as in view this many degrees outside the field of view too (flare from
    /// a sun just outside the frame). Default 5°.
    pub sun_fov_margin_deg: f64,
    /// Direct sunlight only when the sun stands at least this high. Default 0°.
    pub min_sun_elevation_deg: f64,
    /// Fewer lidar road pixels than this leave the shadow class unknown. Default 200.
    pub min_shadow_samples: usize,
    /// Moderate shadows from this p10–p90 luma spread on. Default 30.
    pub moderate_shadow_spread: f64,
    /// Strong shadows from this p10–p90 luma spread on (with the bimodality below). Default 60.
    pub strong_shadow_spread: f64,
    /// Strong shadows need at least this bimodality (Otsu ratio, 0–1). Default 0.80.
    pub strong_shadow_bimodality: f64,
    /// A road with at least this share of its lidar shade samples in shade is wholly in shade
    /// ([`ShadowClass::Full`]). Default 0.80.
    pub full_shade_share: f64,
    /// A road with at least this share in shade is wholly in shade too when the image shows
    /// no contrast between the samples in sun and in shade (less than `min_sun_contrast`):
    /// what the geometry puts in sun is as dark as its shade, shaded by what the lidar does
    /// not see (above its field of view, beyond its range). Default 0.50.
    pub uniform_shade_share: f64,
    /// Fewer shade samples than this leave the geometry out of the shadow class. Default 50.
    pub min_shade_samples: usize,
    /// The road samples the geometry puts in sun are lit unlike those it puts in shade from
    /// this median luma ratio on. Default 1.25.
    pub min_sun_contrast: f64,
    /// The contrast is measured only with at least this many samples on each side (else the
    /// frame's image neither confirms nor denies direct sun). Default 20.
    pub min_contrast_samples: usize,
    /// Side of a height map cell (m). Default 1.
    pub shade_cell_m: f64,
    /// The height map reaches this far from the lidar on each axis (m). Default 80.
    pub shade_range_m: f64,
    /// Road points marched towards the sun per frame, at most. Default 200.
    pub shade_samples: usize,
    /// A cell blocks the sun when it stands this much above the sun ray (m). Default 0.3.
    pub shade_clearance_m: f64,
    /// Returns within this many degrees of the scan's highest elevation angle came from the
    /// top beam: their column is taken to continue upward. Default 1°.
    pub shade_top_beam_margin_deg: f64,
    /// No shade geometry with the sun lower than this over the road plane. Default 2°.
    pub shade_min_sun_elevation_deg: f64,
}

impl Default for ConditionParams {
    fn default() -> Self {
        Self {
            over_exposed_luma: 250.0,
            under_exposed_luma: 8.0,
            poor_over_exposed_fraction: 0.10,
            poor_under_exposed_fraction: 0.30,
            poor_min_mean_luma: 50.0,
            poor_max_mean_luma: 200.0,
            sun_fov_margin_deg: 5.0,
            min_sun_elevation_deg: 0.0,
            min_shadow_samples: 200,
            moderate_shadow_spread: 30.0,
            strong_shadow_spread: 60.0,
            strong_shadow_bimodality: 0.80,
            full_shade_share: 0.80,
            uniform_shade_share: 0.50,
            min_shade_samples: 50,
            min_sun_contrast: 1.25,
            min_contrast_samples: 20,
            shade_cell_m: 1.0,
            shade_range_m: 80.0,
            shade_samples: 200,
            shade_clearance_m: 0.3,
            shade_top_beam_margin_deg: 1.0,
            shade_min_sun_elevation_deg: 2.0,
        }
    }
}

/// Where the sun stands, seen from a place on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SunPosition {
    /// Degrees above the horizon, atmospheric refraction included.
    pub elevation_deg: f64,
    /// Degrees from north, clockwise, in [0, 360).
    pub azimuth_deg: f64,
}

/// The air the sunlight comes through, for SPA's refraction correction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Atmosphere {
    /// Annual mean local pressure in hPa (= mbar).
    pub pressure_hpa: f64,
    /// Annual mean local temperature in °C.
    pub temperature_c: f64,
}

impl Atmosphere {
    /// The standard atmosphere at an altitude: 15 °C and the barometric formula's pressure
    /// (1013.25 hPa at sea level, 813 hPa at 1830 m).
    #[must_use]
    pub fn standard_at(altitude_m: f64) -> Self {
        let base = (1.0 - 2.255_77e-5 * altitude_m.clamp(-500.0, 20_000.0)).max(0.05);
        Self {
            pressure_hpa: 1013.25 * base.powf(5.255_88),
            temperature_c: 15.0,
        }
    }
}

const NS_PER_DAY: i64 = 86_400 * 1_000_000_000;
/// Julian date of the Unix epoch, 1970-01-01 00:00 UTC.
const JD_UNIX_EPOCH: f64 = 2_440_587.5;

/// NREL SPA topocentric sun position (Reda & Andreas 2004) with a standard atmosphere at the
/// altitude and ΔT estimated for the date (about 69 s in the 2020s; an error of a second moves
/// the sun by 0.004°). `None` when SPA rejects the input (latitude outside ±90°, non-finite
/// values, a date outside −2000…6000).
#[must_use]
pub fn sun_position(
    stamp: Stamp,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
) -> Option<SunPosition> {
    let decimal_year = 1970.0 + stamp.seconds_f64() / (365.2425 * 86_400.0);
    let delta_t_s = solar_positioning::delta_t::estimate(decimal_year).ok()?;
    sun_position_with(
        stamp,
        latitude_deg,
        longitude_deg,
        altitude_m,
        Atmosphere::standard_at(altitude_m),
        delta_t_s,
    )
}

/// [`sun_position`] with the atmosphere and ΔT (TT − UT1, seconds) given, as SPA's paper does.
#[must_use]
pub fn sun_position_with(
    stamp: Stamp,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
    atmosphere: Atmosphere,
    delta_t_s: f64,
) -> Option<SunPosition> {
    use solar_positioning::{Location, RefractionCorrection, SolarPositions, time::JulianDate};
    // Days and the rest apart, so the nanoseconds survive the conversion to f64.
    let days = stamp.ns().div_euclid(NS_PER_DAY) as f64;
    let rest = stamp.ns().rem_euclid(NS_PER_DAY) as f64 / NS_PER_DAY as f64;
    let jd = JulianDate::new(JD_UNIX_EPOCH + days + rest, delta_t_s).ok()?;
    let refraction =
        RefractionCorrection::new(atmosphere.pressure_hpa, atmosphere.temperature_c).ok()?;
    let location = Location {
        latitude: latitude_deg,
        longitude: longitude_deg,
    };
    let p = SolarPositions::new()
        .at_from_julian(jd, location, altitude_m, Some(refraction))
        .ok()?;
    Some(SunPosition {
        elevation_deg: p.elevation_angle(),
        azimuth_deg: p.azimuth(),
    })
}

/// Rec.601 luma of an 8-bit RGB pixel, 0–255.
#[must_use]
pub fn luma(p: image::Rgb<u8>) -> f64 {
    let [r, g, b] = p.0;
    // `0.299 r + 0.587 g + 0.114 b`, each product looked up: the same sums, bit for bit.
    LUMA_R[usize::from(r)] + LUMA_G[usize::from(g)] + LUMA_B[usize::from(b)]
}

/// `weight · v` for every byte value `v`.
const fn luma_table(weight: f64) -> [f64; 256] {
    let mut table = [0.0; 256];
    let mut v = 0;
    while v < 256 {
        table[v] = weight * v as f64;
        v += 1;
    }
    table
}

const LUMA_R: [f64; 256] = luma_table(0.299);
const LUMA_G: [f64; 256] = luma_table(0.587);
const LUMA_B: [f64; 256] = luma_table(0.114);

/// How bright the whole image is, and how much of it is clipped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Exposure {
    /// Mean Rec.601 luma, 0–255.
    pub mean_luma: f64,
    /// Fraction of pixels at luma ≥ `over_exposed_luma`.
    pub over_exposed_fraction: f64,
    /// Fraction of pixels at luma ≤ `under_exposed_luma`.
    pub under_exposed_fraction: f64,
}

/// Exposure of the whole image (all zero for an empty image).
#[must_use]
pub fn exposure(rgb: &image::RgbImage, params: &ConditionParams) -> Exposure {
    // Every second row and column: a quarter of the pixels give the same statistics to well
    // under a percent and cost a quarter of the time, every frame.
    let (mut sum, mut over, mut under, mut n) = (0.0, 0_usize, 0_usize, 0_usize);
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    if let Some(raw) = rgb.as_raw().get(..w * h * 3)
        && w > 0
    {
        // Row slices, and the first of each pair of pixels: no per-pixel bounds arithmetic.
        for row in raw.chunks_exact(w * 3).step_by(2) {
            for pair in row.chunks(6) {
                let y = luma(image::Rgb([pair[0], pair[1], pair[2]]));
                sum += y;
                over += usize::from(y >= params.over_exposed_luma);
                under += usize::from(y <= params.under_exposed_luma);
                n += 1;
            }
        }
    }
    if n == 0 {
        return Exposure {
            mean_luma: 0.0,
            over_exposed_fraction: 0.0,
            under_exposed_fraction: 0.0,
        };
    }
    let n = n as f64;
    Exposure {
        mean_luma: sum / n,
        over_exposed_fraction: over as f64 / n,
        under_exposed_fraction: under as f64 / n,
    }
}

/// The spread of luma over the road: shadows across the road make it wide and bimodal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShadowSpread {
    /// 10th percentile of road luma (integer luma levels).
    pub luma_p10: f64,
    /// 90th percentile of road luma.
    pub luma_p90: f64,
    /// `luma_p90 − luma_p10`.
    pub spread: f64,
    /// Otsu's between-class variance over the total variance, 0–1 (0 for a constant road):
    /// about 0.64 for one Gaussian mode, 0.75 for a uniform spread, → 1 for two separate modes.
    pub bimodality: f64,
    /// Road pixels measured (those inside the image).
    pub samples: usize,
}

/// Luma spread over the pixels the lidar calls road (`road_pixels` are (u, v) of
/// `TruthImage::ROAD` pixels; those outside `rgb` are skipped). `None` when none is inside.
#[must_use]
pub fn shadow_spread(rgb: &image::RgbImage, road_pixels: &[(u32, u32)]) -> Option<ShadowSpread> {
    let mut histogram = [0_usize; 256];
    let mut samples = 0_usize;
    for &(u, v) in road_pixels {
        if let Some(&p) = rgb.get_pixel_checked(u, v) {
            histogram[luma(p).round().clamp(0.0, 255.0) as usize] += 1;
            samples += 1;
        }
    }
    if samples == 0 {
        return None;
    }
    let luma_p10 = percentile(&histogram, samples, 0.10);
    let luma_p90 = percentile(&histogram, samples, 0.90);
    Some(ShadowSpread {
        luma_p10,
        luma_p90,
        spread: luma_p90 - luma_p10,
        bimodality: otsu_ratio(&histogram, samples),
        samples,
    })
}

/// The smallest level whose cumulative count reaches `q` of `n`.
fn percentile(histogram: &[usize; 256], n: usize, q: f64) -> f64 {
    let target = ((q * n as f64).ceil() as usize).max(1);
    let mut cumulative = 0;
    for (level, &count) in histogram.iter().enumerate() {
        cumulative += count;
        if cumulative >= target {
            return level as f64;
        }
    }
    255.0
}

/// Otsu's criterion η = max σ²_between / σ²_total over all thresholds.
fn otsu_ratio(histogram: &[usize; 256], n: usize) -> f64 {
    let n = n as f64;
    let mean = histogram
        .iter()
        .enumerate()
        .map(|(l, &c)| l as f64 * c as f64)
        .sum::<f64>()
        / n;
    let total_var = histogram
        .iter()
        .enumerate()
        .map(|(l, &c)| (l as f64 - mean).powi(2) * c as f64)
        .sum::<f64>()
        / n;
    if total_var <= f64::EPSILON {
        return 0.0;
    }
    let (mut w0, mut sum0, mut best) = (0.0, 0.0, 0.0_f64);
    for (level, &count) in histogram.iter().enumerate() {
        w0 += count as f64 / n;
        sum0 += level as f64 * count as f64 / n;
        let w1 = 1.0 - w0;
        if w0 <= 0.0 || w1 <= 1e-12 {
            continue;
        }
        let mu0 = sum0 / w0;
        let mu1 = (mean - sum0) / w1;
        best = best.max(w0 * w1 * (mu0 - mu1).powi(2));
    }
    (best / total_var).clamp(0.0, 1.0)
}

/// Shadows across the road, as the recording's manual conditions name them, and a road wholly
/// in shade (which the manual conditions do not name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShadowClass {
    None,
    Moderate,
    Strong,
    /// The road (nearly) wholly in shade: little luma spread, so the spread says nothing; the
    /// lidar geometry puts it in the shade of what stands between it and the sun.
    Full,
}

/// What the lidar geometry says of the road's shade ([`crate::shade::road_shade`]), with the
/// image's check that there is direct sun at all.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RoadShade {
    /// Road samples in the image (those outside it are skipped).
    pub samples: usize,
    /// Share of them the geometry puts in shade, 0–1.
    pub shaded_share: f64,
    /// Median luma of the samples in sun over that of the samples in shade; `None` with fewer
    /// than `min_contrast_samples` on either side.
    pub sun_contrast: Option<f64>,
}

/// The geometry's shade of the road samples inside `rgb`, with the luma contrast between the
/// samples it puts in sun and those it puts in shade. `None` when no sample is inside.
#[must_use]
pub fn road_shade(
    rgb: &image::RgbImage,
    samples: &[crate::shade::ShadeSample],
    params: &ConditionParams,
) -> Option<RoadShade> {
    let (mut sun, mut shade) = ([0_usize; 256], [0_usize; 256]);
    let (mut n_sun, mut n_shade) = (0_usize, 0_usize);
    for s in samples {
        let Some(&p) = rgb.get_pixel_checked(s.u, s.v) else {
            continue;
        };
        let level = luma(p).round().clamp(0.0, 255.0) as usize;
        if s.shaded {
            shade[level] += 1;
            n_shade += 1;
        } else {
            sun[level] += 1;
            n_sun += 1;
        }
    }
    let n = n_sun + n_shade;
    if n == 0 {
        return None;
    }
    let enough = params.min_contrast_samples.max(1);
    let sun_contrast = (n_sun >= enough && n_shade >= enough).then(|| {
        let lit = percentile(&sun, n_sun, 0.5);
        let dark = percentile(&shade, n_shade, 0.5);
        lit.max(0.5) / dark.max(0.5)
    });
    Some(RoadShade {
        samples: n,
        shaded_share: n_shade as f64 / n as f64,
        sun_contrast,
    })
}

/// The condition class the measures suggest (thresholds in the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuggestedCondition {
    GoodQuality,
    PoorExposure,
    DirectSunlight,
}

/// Where the camera looks and how wide.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraView {
    /// Azimuth of the optical axis, degrees from north, clockwise.
    pub heading_deg: f64,
    /// Elevation of the optical axis above the horizon, degrees (up is positive).
    pub pitch_deg: f64,
    /// Full horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Full vertical field of view, degrees.
    pub vfov_deg: f64,
}

impl CameraView {
    /// The view of a pinhole camera with focal lengths `fx`, `fy` (pixels) over an image of
    /// `width` × `height` pixels, its principal point assumed central.
    #[must_use]
    pub fn from_pinhole(
        heading_deg: f64,
        pitch_deg: f64,
        fx: f64,
        fy: f64,
        width: u32,
        height: u32,
    ) -> Self {
        let fov = |size: u32, f: f64| 2.0 * (f64::from(size) / (2.0 * f)).atan().to_degrees();
        Self {
            heading_deg,
            pitch_deg,
            hfov_deg: fov(width, fx),
            vfov_deg: fov(height, fy),
        }
    }

    /// True when the direction (azimuth from north, elevation) falls inside the pinhole
    /// frustum widened by `margin_deg` on every side (camera roll taken as zero).
    #[must_use]
    pub fn sees(&self, azimuth_deg: f64, elevation_deg: f64, margin_deg: f64) -> bool {
        let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        let (h, p) = (self.heading_deg.to_radians(), self.pitch_deg.to_radians());
        // East-north-up unit vectors of the direction and of the camera's axes.
        let d = [a.sin() * e.cos(), a.cos() * e.cos(), e.sin()];
        let forward = [h.sin() * p.cos(), h.cos() * p.cos(), p.sin()];
        let right = [h.cos(), -h.sin(), 0.0];
        let up = [-h.sin() * p.sin(), -h.cos() * p.sin(), p.cos()];
        let dot = |x: [f64; 3]| x[0] * d[0] + x[1] * d[1] + x[2] * d[2];
        let z = dot(forward);
        if z <= 0.0 {
            return false;
        }
        let horizontal = dot(right).atan2(z).to_degrees().abs();
        let vertical = dot(up).atan2(z).to_degrees().abs();
        horizontal <= self.hfov_deg / 2.0 + margin_deg
            && vertical <= self.vfov_deg / 2.0 + margin_deg
    }
}

/// Every condition measure of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Conditions {
    pub exposure: Exposure,
    /// `None` when no lidar road pixel lies in the image.
    pub shadow: Option<ShadowSpread>,
    /// `None` without a place, or when SPA rejects it.
    pub sun: Option<SunPosition>,
    /// Sun azimuth − camera heading, degrees in (−180, 180]; `None` without sun or camera.
    pub sun_azimuth_relative_deg: Option<f64>,
    /// `None` without sun or camera.
    pub sun_in_view: Option<bool>,
    /// The lidar geometry's shade of the road; `None` without it (no sun direction, no road
    /// plane, no sample in the image).
    pub road_shade: Option<RoadShade>,
    /// `None` with fewer than `min_shadow_samples` lidar road pixels.
    pub shadow_class: Option<ShadowClass>,
    pub suggested: SuggestedCondition,
}

/// Wraps an angle in degrees into (−180, 180].
#[must_use]
pub fn wrap_deg(angle: f64) -> f64 {
    let a = angle.rem_euclid(360.0);
    if a > 180.0 { a - 360.0 } else { a }
}

/// All condition measures of a frame. `road_pixels` are the (u, v) of the lidar road pixels;
/// `place` = (latitude °, longitude °, altitude m) when known; `camera` where the camera looks.
/// Without the lidar geometry's shade: [`conditions_with_shade`] with none.
#[must_use]
pub fn conditions(
    rgb: &image::RgbImage,
    road_pixels: &[(u32, u32)],
    stamp: Stamp,
    place: Option<(f64, f64, f64)>,
    camera: Option<CameraView>,
    params: &ConditionParams,
) -> Conditions {
    conditions_with_shade(rgb, road_pixels, None, stamp, place, camera, params)
}

/// [`conditions`] with the road samples the lidar geometry put in sun or shade
/// ([`crate::shade::road_shade`]), for a road wholly in shade ([`ShadowClass::Full`]).
#[must_use]
pub fn conditions_with_shade(
    rgb: &image::RgbImage,
    road_pixels: &[(u32, u32)],
    shade_samples: Option<&[crate::shade::ShadeSample]>,
    stamp: Stamp,
    place: Option<(f64, f64, f64)>,
    camera: Option<CameraView>,
    params: &ConditionParams,
) -> Conditions {
    let exposure = exposure(rgb, params);
    let shadow = shadow_spread(rgb, road_pixels);
    let sun = place.and_then(|(lat, lon, alt)| sun_position(stamp, lat, lon, alt));
    let sun_azimuth_relative_deg = sun
        .zip(camera)
        .map(|(s, c)| wrap_deg(s.azimuth_deg - c.heading_deg));
    let sun_in_view = sun
        .zip(camera)
        .map(|(s, c)| c.sees(s.azimuth_deg, s.elevation_deg, params.sun_fov_margin_deg));
    let road_shade = shade_samples.and_then(|s| road_shade(rgb, s, params));
    // A road wholly in shade: the geometry says so, or puts at least half of it in shade and
    // the image shows the rest as dark (lit alike: the geometry missed what shades the rest).
    let wholly_shaded = road_shade.is_some_and(|r| {
        r.samples >= params.min_shade_samples
            && (r.shaded_share >= params.full_shade_share
                || (r.shaded_share >= params.uniform_shade_share
                    && r.sun_contrast.is_some_and(|c| c < params.min_sun_contrast)))
    });
    let shadow_class = shadow
        .filter(|s| s.samples >= params.min_shadow_samples)
        .map(|s| {
            if s.spread >= params.strong_shadow_spread
                && s.bimodality >= params.strong_shadow_bimodality
            {
                ShadowClass::Strong
            } else if wholly_shaded {
                ShadowClass::Full
            } else if s.spread >= params.moderate_shadow_spread {
                ShadowClass::Moderate
            } else {
                ShadowClass::None
            }
        });
    let sun_up = sun.is_some_and(|s| s.elevation_deg >= params.min_sun_elevation_deg);
    let poorly_exposed = exposure.over_exposed_fraction > params.poor_over_exposed_fraction
        || exposure.under_exposed_fraction > params.poor_under_exposed_fraction
        || exposure.mean_luma < params.poor_min_mean_luma
        || exposure.mean_luma > params.poor_max_mean_luma;
    let suggested = if sun_up && sun_in_view == Some(true) {
        SuggestedCondition::DirectSunlight
    } else if poorly_exposed {
        SuggestedCondition::PoorExposure
    } else {
        SuggestedCondition::GoodQuality
    };
    Conditions {
        exposure,
        shadow,
        sun,
        sun_azimuth_relative_deg,
        sun_in_view,
        road_shade,
        shadow_class,
        suggested,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luma_is_the_rec601_sum_bit_for_bit() {
        for r in (0..=255u8).step_by(3) {
            for g in (0..=255u8).step_by(5) {
                for b in [0, 1, 77, 128, 254, 255] {
                    let direct = 0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b);
                    assert_eq!(luma(image::Rgb([r, g, b])).to_bits(), direct.to_bits());
                }
            }
        }
    }

    #[test]
    fn exposure_measures_every_second_pixel_of_every_second_row() {
        let params = ConditionParams::default();
        for (w, h) in [(7, 5), (8, 6), (1, 1), (0, 3)] {
            let mut x = 5u32;
            let rgb = image::RgbImage::from_fn(w, h, |_, _| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                let b = (x >> 16).to_le_bytes();
                image::Rgb([b[0], b[1], b[0] ^ b[1]])
            });
            let (mut sum, mut over, mut under, mut n) = (0.0, 0, 0, 0);
            for v in (0..h).step_by(2) {
                for u in (0..w).step_by(2) {
                    let y = luma(*rgb.get_pixel(u, v));
                    sum += y;
                    over += usize::from(y >= params.over_exposed_luma);
                    under += usize::from(y <= params.under_exposed_luma);
                    n += 1;
                }
            }
            let e = exposure(&rgb, &params);
            let n = n.max(1) as f64;
            assert_eq!(e.mean_luma.to_bits(), (sum / n).to_bits(), "{w}×{h}");
            assert_eq!(
                e.over_exposed_fraction.to_bits(),
                (over as f64 / n).to_bits(),
                "{w}×{h}"
            );
            assert_eq!(
                e.under_exposed_fraction.to_bits(),
                (under as f64 / n).to_bits(),
                "{w}×{h}"
            );
        }
    }

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        assert!((wrap_deg(180.0) - 180.0).abs() < 1e-12);
        assert!((wrap_deg(-180.0) - 180.0).abs() < 1e-12);
        assert!((wrap_deg(190.0) + 170.0).abs() < 1e-12);
        assert!((wrap_deg(-350.0) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn the_standard_atmosphere_thins_with_altitude() {
        assert!((Atmosphere::standard_at(0.0).pressure_hpa - 1013.25).abs() < 1e-9);
        let denver = Atmosphere::standard_at(1830.14).pressure_hpa;
        assert!((denver - 813.0).abs() < 2.0, "{denver}");
    }

    #[test]
    fn a_pinhole_view_has_the_expected_field_of_view() {
        let v = CameraView::from_pinhole(0.0, 0.0, 721.5, 721.5, 1242, 375);
        assert!((v.hfov_deg - 81.4).abs() < 0.1, "{v:?}");
        assert!((v.vfov_deg - 29.1).abs() < 0.1, "{v:?}");
    }
}
