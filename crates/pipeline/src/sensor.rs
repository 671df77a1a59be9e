//! Sensor profiles and ring organisation (SPEC §4 step 1): points grouped by ring, rings ordered
//! by elevation (lowest first, whatever the sensor's numbering), each ring ordered by azimuth
//! and treated as a closed loop, so a walk crosses the sweep's seam like any other point.

use roadtruth_types::PointCloud;

use crate::params::SensorParams;

/// What the pipeline needs to know about a spinning lidar.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorProfile {
    pub name: &'static str,
    pub rings: usize,
    /// The lowest rings that hit the road within the camera's view.
    pub ground_rings: usize,
}

const PROFILES: [SensorProfile; 6] = [
    // The paper's sensor: the 6 lowest of 16 rings (−15° … −5°).
    SensorProfile {
        name: "vlp16",
        rings: 16,
        ground_rings: 6,
    },
    SensorProfile {
        name: "vlp32",
        rings: 32,
        ground_rings: 14,
    },
    SensorProfile {
        name: "hdl32",
        rings: 32,
        ground_rings: 14,
    },
    // KITTI's HDL-64E: the lower block (−24.3° … −8.3°, ground at 3.8–12 m from 1.73 m up)
    // and the upper block's rings below about −3° (ground to ~30 m).
    SensorProfile {
        name: "hdl64",
        rings: 64,
        ground_rings: 44,
    },
    // Ouster OS-64/OS-128 (±22.5°): the rings below about −3°.
    SensorProfile {
        name: "os64",
        rings: 64,
        ground_rings: 26,
    },
    SensorProfile {
        name: "os128",
        rings: 128,
        ground_rings: 52,
    },
];

impl SensorProfile {
    /// A profile by name.
    #[must_use]
    pub fn named(name: &str) -> Option<Self> {
        PROFILES.iter().find(|p| p.name == name).cloned()
    }

    /// The profile for a cloud: the one named in the params, else by ring count (16 → VLP-16,
    /// 32 → HDL-32, 64 → HDL-64E, 128 → OS-128), else a generic one walking the lower 40 %.
    #[must_use]
    pub fn for_cloud(rings: usize, params: &SensorParams) -> Self {
        let mut profile = Self::named(&params.profile).unwrap_or_else(|| match rings {
            16 => PROFILES[0].clone(),
            32 => PROFILES[2].clone(),
            64 => PROFILES[3].clone(),
            128 => PROFILES[5].clone(),
            n => SensorProfile {
                name: "generic",
                rings: n,
                ground_rings: (n * 2 / 5).max(1),
            },
        });
        if params.ground_rings > 0 {
            profile.ground_rings = params.ground_rings;
        }
        profile.ground_rings = profile.ground_rings.min(rings);
        profile
    }
}

impl SensorProfile {
    /// The profile for an organised sweep: as [`Self::for_cloud`], but a 64-ring sensor is
    /// told apart by its elevations — an Ouster OS-64 spans ±22.5° (rings below about −3°
    /// reach the ground), a Velodyne HDL-64E −24.9° … +2° — and any other count walks the
    /// rings below −2°.
    #[must_use]
    pub fn for_rings(rings: &Rings, params: &SensorParams) -> Self {
        let n = rings.rings.len();
        if Self::named(&params.profile).is_some() || params.ground_rings > 0 {
            return Self::for_cloud(n, params);
        }
        let highest = rings.elevation_deg.last().copied().unwrap_or(0.0);
        let below = |deg: f64| rings.elevation_deg.iter().filter(|&&e| e < deg).count();
        match n {
            64 if highest > 10.0 => Self::for_cloud(
                n,
                &SensorParams {
                    profile: "os64".into(),
                    ..params.clone()
                },
            ),
            16 | 32 | 64 | 128 => Self::for_cloud(n, params),
            _ => SensorProfile {
                name: "generic",
                rings: n,
                ground_rings: below(-2.0).max(1).min(n),
            },
        }
    }
}

/// A sweep's points organised by ring.
#[derive(Debug, Clone, Default)]
pub struct Rings {
    /// `rings[k]`: indices into the cloud's points of the k-th lowest ring, by ascending
    /// azimuth (counter-clockwise seen from above).
    pub rings: Vec<Vec<u32>>,
    /// Median elevation of each ring (°), ascending.
    pub elevation_deg: Vec<f64>,
    /// Azimuth of every point (rad, atan2(y, x)), parallel to the cloud's points.
    pub azimuth: Vec<f32>,
}

/// Why a sweep cannot be organised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RingError {
    #[error("the cloud has no ring ids (and none could be derived)")]
    NoRings,
    #[error("the cloud's ring ids are not parallel to its points")]
    RingLength,
}

/// Groups and orders a sweep's points (step 1).
pub fn organise(cloud: &PointCloud, params: &SensorParams) -> Result<Rings, RingError> {
    let ring_ids = cloud.ring.as_ref().ok_or(RingError::NoRings)?;
    if ring_ids.len() != cloud.points.len() {
        return Err(RingError::RingLength);
    }
    let count = cloud.ring_count();
    let mut groups: Vec<Vec<u32>> = vec![Vec::new(); count];
    let azimuth: Vec<f32> = cloud.points.iter().map(|p| atan2(p.y, p.x)).collect();
    for (i, &r) in ring_ids.iter().enumerate() {
        groups[usize::from(r)].push(i as u32);
    }
    let mut rings: Vec<(f64, Vec<u32>)> = groups
        .into_iter()
        .filter(|g| !g.is_empty())
        .map(|g| (median_elevation_deg(cloud, &g), g))
        .collect();
    match params.ring_order.as_str() {
        "bottom_up" => {}
        "top_down" => rings.reverse(),
        _ => rings.sort_by(|a, b| a.0.total_cmp(&b.0)),
    }
    for (_, g) in &mut rings {
        g.sort_by(|&a, &b| azimuth[a as usize].total_cmp(&azimuth[b as usize]));
    }
    Ok(Rings {
        elevation_deg: rings.iter().map(|(e, _)| *e).collect(),
        rings: rings.into_iter().map(|(_, g)| g).collect(),
        azimuth,
    })
}

/// `y.atan2(x)` for finite inputs to within 1e-6 rad (the sign of a zero `y` kept, as the
/// standard library does), for every point of every sweep: libm's `atan2f` cost 3 % of an
/// evaluation. Octant reduction to `atan(t)`, 0 ≤ t ≤ 1, and the polynomial of Abramowitz &
/// Stegun 4.4.49 (error ≤ 2e-8 in exact arithmetic).
#[must_use]
pub fn atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    const A: [f32; 8] = [
        -0.333_331_45,
        0.199_935_51,
        -0.142_089,
        0.106_562_64,
        -0.075_289_64,
        0.042_909_614,
        -0.016_165_737,
        0.002_866_225_7,
    ];
    let (ax, ay) = (x.abs(), y.abs());
    let steep = ay > ax;
    let (lo, hi) = if steep { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        let r = if x.is_sign_negative() { PI } else { 0.0 };
        return r.copysign(y);
    }
    let t = lo / hi;
    let t2 = t * t;
    let poly = A.iter().rev().fold(0.0, |acc, &a| acc * t2 + a);
    let mut r = t + t * t2 * poly;
    if steep {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    r.copysign(y)
}

fn median_elevation_deg(cloud: &PointCloud, indices: &[u32]) -> f64 {
    // A sample is plenty for a median, and keeps organising a 120 k-point sweep cheap.
    let step = (indices.len() / 64).max(1);
    let mut e: Vec<f64> = indices
        .iter()
        .step_by(step)
        .map(|&i| {
            let p = cloud.points[i as usize];
            let h = f64::from(p.x).hypot(f64::from(p.y));
            f64::from(p.z).atan2(h).to_degrees()
        })
        .collect();
    e.sort_by(f64::total_cmp);
    e.get(e.len() / 2).copied().unwrap_or(0.0)
}

/// Each point's time relative to the sweep's stamp (s): the recorded per-point time when
/// present, else estimated from its azimuth, the sweep period and the direction of rotation.
#[must_use]
pub fn point_times(cloud: &PointCloud, rings: &Rings, params: &SensorParams) -> (Vec<f32>, bool) {
    if let Some(t) = &cloud.time_offset_s
        && t.len() == cloud.points.len()
    {
        return (t.clone(), true);
    }
    let omega = std::f32::consts::TAU / params.sweep_period_s as f32;
    let a0 = params.stamp_azimuth_deg.to_radians() as f32;
    let sign = if params.rotation == "clockwise" {
        1.0
    } else {
        -1.0
    };
    let times = rings
        .azimuth
        .iter()
        .map(|&a| sign * wrap_pi(a0 - a) / omega)
        .collect();
    (times, false)
}

/// An angle wrapped into (−π, π].
#[must_use]
pub fn wrap_pi(a: f32) -> f32 {
    // `%` is a libm call; within one turn it would return `a` unchanged, so skip it there.
    let mut a = if a.abs() < std::f32::consts::TAU {
        a
    } else {
        a % std::f32::consts::TAU
    };
    if a > std::f32::consts::PI {
        a -= std::f32::consts::TAU;
    } else if a <= -std::f32::consts::PI {
        a += std::f32::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use roadtruth_types::PointXyzi;

    fn cloud_with(points: &[(f32, f32, f32, u16)]) -> PointCloud {
        PointCloud {
            points: points
                .iter()
                .map(|&(x, y, z, _)| PointXyzi {
                    x,
                    y,
                    z,
                    intensity: 0.0,
                })
                .collect(),
            ring: Some(points.iter().map(|p| p.3).collect()),
            ..PointCloud::default()
        }
    }

    #[test]
    fn rings_are_ordered_by_elevation_whatever_their_numbering() {
        // Ring id 0 is the highest beam here (Ouster numbers top-down).
        let cloud = cloud_with(&[
            (5.0, 0.0, 0.5, 0),
            (5.0, 1.0, 0.5, 0),
            (5.0, 0.0, -1.5, 1),
            (5.0, -1.0, -1.5, 1),
            (5.0, 1.0, -1.5, 1),
        ]);
        let rings = organise(&cloud, &SensorParams::default()).expect("has rings");
        assert_eq!(rings.rings, vec![vec![3, 2, 4], vec![0, 1]]);
        assert!(rings.elevation_deg[0] < rings.elevation_deg[1]);
        let bottom_up = SensorParams {
            ring_order: "bottom_up".into(),
            ..SensorParams::default()
        };
        let rings = organise(&cloud, &bottom_up).expect("has rings");
        assert_eq!(rings.rings[0], vec![0, 1], "taken as numbered");
    }

    #[test]
    fn time_from_azimuth_is_zero_at_the_stamp_azimuth_and_spans_one_period() {
        let cloud = cloud_with(&[(1.0, 0.0, 0.0, 0), (0.0, 1.0, 0.0, 0), (0.0, -1.0, 0.0, 0)]);
        let rings = organise(&cloud, &SensorParams::default()).expect("has rings");
        let (t, recorded) = point_times(&cloud, &rings, &SensorParams::default());
        assert!(!recorded);
        // Clockwise: the left (+y) side is swept a quarter turn before the front.
        assert!(t[0].abs() < 1e-6);
        assert!((t[1] + 0.025).abs() < 1e-6, "{t:?}");
        assert!((t[2] - 0.025).abs() < 1e-6, "{t:?}");
    }

    #[test]
    fn profiles_follow_the_ring_count_unless_named() {
        let p = SensorParams::default();
        assert_eq!(SensorProfile::for_cloud(16, &p).ground_rings, 6);
        assert_eq!(SensorProfile::for_cloud(64, &p).name, "hdl64");
        let named = SensorParams {
            profile: "os64".into(),
            ..p
        };
        assert_eq!(SensorProfile::for_cloud(64, &named).name, "os64");
    }

    #[test]
    fn the_fast_atan2_agrees_with_the_standard_one_everywhere() {
        let mut worst = 0f64;
        for j in 0..20_000 {
            let a = -std::f64::consts::PI + std::f64::consts::TAU * f64::from(j) / 20_000.0;
            for r in [1e-3, 0.7, 13.0, 180.0] {
                let (y, x) = ((r * a.sin()) as f32, (r * a.cos()) as f32);
                let exact = f64::from(y).atan2(f64::from(x));
                let diff = crate::sensor::wrap_pi((f64::from(atan2(y, x)) - exact) as f32);
                worst = worst.max(f64::from(diff.abs()));
            }
        }
        assert!(worst < 1e-6, "worst error {worst:e} rad");
        // The axes, zeros and their signs as the standard library has them.
        for (y, x) in [
            (0.0f32, 1.0f32),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 0.0),
            (-0.0, -0.0),
            (3.0, 3.0),
            (-3.0, -3.0),
        ] {
            let (fast, std) = (atan2(y, x), y.atan2(x));
            assert!(
                (fast - std).abs() < 1e-6 && fast.is_sign_negative() == std.is_sign_negative(),
                "atan2({y}, {x}): {fast} vs {std}"
            );
        }
    }
}
