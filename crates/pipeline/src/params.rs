//! Every number of the pipeline, with its default (SPEC §4: "numbers written as defaults are
//! parameters"). Read from TOML; `roadtruth eval --print-default-params` writes the defaults.

use serde::{Deserialize, Serialize};

/// All parameters, one table per step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub sensor: SensorParams,
    pub deskew: DeskewParams,
    pub clean: CleanParams,
    pub walk: WalkParams,
    pub accumulate: AccumulateParams,
    pub project: ProjectParams,
    pub score: ScoreParams,
    pub conditions: crate::conditions::ConditionParams,
    pub geolocation: crate::geolocate::GeolocateParams,
    pub overlay: crate::overlay::OverlayParams,
    /// Which frames are evaluated at all; left out of the TOML (and so of the params hash)
    /// while it keeps every frame.
    #[serde(skip_serializing_if = "SampleParams::keeps_every_frame")]
    pub sample: SampleParams,
}

/// Frame sampling: which camera frames an evaluation looks at. Frames sampled out are not
/// evaluated and are not rows. At most one rule is on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SampleParams {
    /// Every n-th camera frame, by frame index (1: all).
    pub every: u64,
    /// A frame each time the vehicle has travelled another this many metres (0: off), plus one
    /// frame when it comes to a stop, so a stop gives one frame, not one per period.
    pub every_m: f64,
    /// A frame each time another this many seconds have passed since the first frame (0: off).
    pub every_s: f64,
    /// Below this speed (m/s, over the time since the previous frame) the vehicle is stopped,
    /// for `every_m`.
    pub stopped_below_m_s: f64,
}

impl Default for SampleParams {
    fn default() -> Self {
        Self {
            every: 1,
            every_m: 0.0,
            every_s: 0.0,
            stopped_below_m_s: 0.1,
        }
    }
}

impl SampleParams {
    /// True when no rule is on: every frame is evaluated.
    #[must_use]
    pub fn keeps_every_frame(&self) -> bool {
        self.every <= 1 && self.every_m == 0.0 && self.every_s == 0.0
    }
}

/// How the lidar is interpreted (step 1 and 4). `auto` picks a profile from the ring count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorParams {
    /// `auto`, or a profile name: `vlp16`, `vlp32`, `hdl32`, `hdl64`, `os64`, `os128`.
    pub profile: String,
    /// Number of the lowest rings walked; 0 takes the profile's.
    pub ground_rings: usize,
    /// Ring numbering: `auto` (sorted by measured elevation), `bottom_up` (0 lowest), `top_down`.
    pub ring_order: String,
    /// Sweep period (s), used when points carry no time.
    pub sweep_period_s: f64,
    /// Rotation direction seen from above, for time from azimuth: `clockwise` (Velodyne, Ouster).
    pub rotation: String,
    /// Azimuth (° from the lidar's x axis, counter-clockwise) the sweep's stamp refers to, for
    /// time from azimuth. KITTI's synced scans are stamped when the lidar faces forward (0°).
    pub stamp_azimuth_deg: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            profile: "auto".into(),
            ground_rings: 0,
            ring_order: "auto".into(),
            sweep_period_s: 0.1,
            rotation: "clockwise".into(),
            stamp_azimuth_deg: 0.0,
        }
    }
}

/// Step 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeskewParams {
    pub enabled: bool,
    /// Largest gap between odometry samples interpolated across (s).
    pub max_pose_gap_s: f64,
}

impl Default for DeskewParams {
    fn default() -> Self {
        Self {
            enabled: true,
            max_pose_gap_s: 0.5,
        }
    }
}

/// Step 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CleanParams {
    /// Statistical outlier removal.
    pub outliers: bool,
    /// Neighbours along the ring on each side.
    pub neighbours_along: usize,
    /// A point is an outlier when its mean neighbour distance (relative to its range) exceeds
    /// μ + n·σ of the scan's.
    pub n_sigma: f64,
    /// Median filter of range along each ring.
    pub median: bool,
    /// Window of the median filter (odd).
    pub median_window: usize,
}

impl Default for CleanParams {
    fn default() -> Self {
        Self {
            outliers: true,
            neighbours_along: 2,
            n_sigma: 3.0,
            median: true,
            median_window: 5,
        }
    }
}

/// Where the walk starts on each ring (step 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathModel {
    /// The recorded poses over the next seconds (the vehicle drove there).
    RecordedFuture,
    /// The paper's constant-turn circle R = v/ω from the current velocity and yaw rate.
    ConstantTurn,
}

/// Step 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WalkParams {
    pub path: PathModel,
    /// How far ahead the recorded path is followed (s).
    pub lookahead_s: f64,
    /// Stop where the direction of the ring changes by more than this between the segments
    /// before and after a point (°).
    pub max_angle_change_deg: f64,
    /// Length of those segments (m): single points are too noisy to give a direction.
    pub segment_m: f64,
    /// … and at least this fraction of the ring's range: on far rings neighbouring returns are
    /// centimetres apart, and range noise would bend a short segment by tens of degrees.
    pub segment_per_range: f64,
    /// A height step of at least this above or below the road just walked is a curb (m).
    pub curb_height_m: f64,
    /// Points the road height is averaged over, behind the walk's head.
    pub height_window: usize,
    /// A horizontal gap larger than this between neighbours ends the walk (m).
    pub max_gap_m: f64,
    /// Road points this close to where a walk stopped are left unlabelled: at a boundary a few
    /// centimetres of pose or calibration error move a point across it (m).
    pub edge_margin_m: f64,
    /// Beyond the stop point, this much of the ring is labelled non-road (m of arc).
    pub non_road_extent_m: f64,
    /// The walk gives up after this much road on one side (m of arc).
    pub max_walk_m: f64,
    /// … or this far round from its start (°): what lies behind the vehicle never reaches a
    /// forward camera, and the walk there only adds risk.
    pub max_azimuth_deg: f64,
    /// A ring's start point more than this off the scan's ground plane (or, without a plane,
    /// above the lowest ring start) is not on the road (something stands in the path), and
    /// the ring is not walked from there (m).
    pub start_height_tolerance_m: f64,
    /// Half the width of the lane ahead (m): where the walk from the path's crossing is
    /// blocked, the ring is seeded again on the ground within this distance of the path;
    /// `ego_lane_coverage` is measured over it.
    pub lane_half_width_m: f64,
    /// A seed beside an obstacle, and its neighbours, lie this close to the ground plane (m).
    pub seed_height_tolerance_m: f64,
    /// Where the path ahead is too short to reach a ring (slow, stopped, the end of a
    /// recording), it is extended along the heading, bending with the yaw rate of the
    /// recorded path's last `heading_window_s` seconds while the vehicle moves.
    pub heading_window_s: f64,
    /// The ego-lane check (`ego_lane_coverage`) looks at the ground from this range …
    pub lane_check_from_m: f64,
    /// … to this range (m), or to the first obstacle in the lane.
    pub lane_check_to_m: f64,
    /// Returns nearer than this (horizontally, m) may be the vehicle's own body (KITTI's
    /// roof-mounted HDL-64E sees parts of its car within 2.7 m): they are not obstacles.
    pub own_body_m: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        Self {
            path: PathModel::RecordedFuture,
            lookahead_s: 4.0,
            max_angle_change_deg: 35.0,
            segment_m: 0.25,
            segment_per_range: 0.02,
            curb_height_m: 0.05,
            height_window: 6,
            max_gap_m: 0.6,
            edge_margin_m: 0.1,
            non_road_extent_m: 4.0,
            max_walk_m: 25.0,
            max_azimuth_deg: 75.0,
            start_height_tolerance_m: 0.2,
            lane_half_width_m: 1.5,
            seed_height_tolerance_m: 0.08,
            heading_window_s: 1.0,
            lane_check_from_m: 5.0,
            lane_check_to_m: 25.0,
            own_body_m: 2.7,
        }
    }
}

/// Step 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccumulateParams {
    pub past_scans: usize,
    pub future_scans: usize,
    /// Edge of the de-duplication voxel (m); 0 turns de-duplication off.
    pub voxel_m: f64,
}

impl Default for AccumulateParams {
    fn default() -> Self {
        Self {
            past_scans: 20,
            future_scans: 5,
            voxel_m: 0.05,
        }
    }
}

/// Which intrinsics project into the image (step 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intrinsics {
    /// `raw` for ordinary cameras; `rectified` for KITTI recordings (whose images are
    /// rectified although CameraInfo carries the raw K and D, as kitti2bag writes them).
    Auto,
    /// K with the distortion coefficients D (the image is the raw camera image).
    Raw,
    /// The rectified projection P (the image is already rectified; D is ignored).
    Rectified,
}

/// Step 6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProjectParams {
    pub intrinsics: Intrinsics,
    /// Points nearer to the camera than this are not projected (m).
    pub min_depth_m: f64,
    /// The occlusion test.
    pub occlusion: bool,
    /// A point is hidden when a surface at least this much nearer covers its pixel (m), plus
    /// `occlusion_margin_rel` of its depth.
    pub occlusion_margin_m: f64,
    pub occlusion_margin_rel: f64,
    /// Points this far above the road (m) are surfaces that can hide what is behind them.
    pub occluder_height_m: f64,
    /// Returns up to this high above the road also hide the strip below them, down to the
    /// road (m).
    pub occluder_foot_max_m: f64,
    /// Radius of the patch a lidar return stands for in the depth buffer (m), at most: about
    /// the spacing of a VLP-16's neighbouring rings on a surface 10 m away, so a wall leaves no
    /// gaps.
    pub occluder_size_m: f64,
    /// … and otherwise this many of the sensor's angular steps (between rings, or between
    /// returns along a ring, whichever is wider) at the return's range: a dense lidar's
    /// returns on a car a few metres ahead are centimetres apart, and a fixed patch would hide
    /// the road beside the car.
    pub occluder_size_steps: f64,
    /// Cell size of the depth buffer (px).
    pub depth_cell_px: u32,
    /// Largest time between a camera frame and its nearest scan (s).
    pub max_scan_offset_s: f64,
}

impl Default for ProjectParams {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::Auto,
            min_depth_m: 0.5,
            occlusion: true,
            occlusion_margin_m: 0.1,
            occlusion_margin_rel: 0.02,
            occluder_height_m: 0.15,
            occluder_foot_max_m: 1.5,
            occluder_size_m: 0.35,
            occluder_size_steps: 1.5,
            depth_cell_px: 4,
            max_scan_offset_s: 0.06,
        }
    }
}

/// Step 8.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoreParams {
    /// A frame with fewer lidar road pixels is unscored.
    pub min_lidar_road_pixels: usize,
    /// The same without odometry, when a frame has only its own scan (a VLP-16 sweep covers a
    /// few hundred pixels; its quality fields say it was scored alone).
    pub min_lidar_road_pixels_single_scan: usize,
    /// Lower bounds (%) of bands 1, 2 and 3; below the last is band 4.
    pub band_thresholds_pct: [f64; 3],
}

impl Default for ScoreParams {
    fn default() -> Self {
        Self {
            min_lidar_road_pixels: 500,
            min_lidar_road_pixels_single_scan: 150,
            band_thresholds_pct: [95.0, 90.0, 85.0],
        }
    }
}

/// A params file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    #[error("params: {0}")]
    Toml(#[from] toml::de::Error),
    #[error("params: {field} = {value}: {why}")]
    Invalid {
        field: &'static str,
        value: String,
        why: &'static str,
    },
}

impl Params {
    /// Parses a TOML params file; unknown keys and impossible values are errors naming them.
    pub fn from_toml(text: &str) -> Result<Self, ParamsError> {
        let params: Self = toml::from_str(text)?;
        params.validate()?;
        Ok(params)
    }

    /// The defaults as TOML, every key written out.
    #[must_use]
    pub fn default_toml() -> String {
        let mut text = toml::to_string_pretty(&Self::default()).unwrap_or_default();
        // `sample` is skipped while it keeps every frame; the defaults still show it.
        let sample = toml::to_string_pretty(&SampleParams::default()).unwrap_or_default();
        text.push_str("\n[sample]\n");
        text.push_str(&sample);
        text
    }

    /// Checks the values that would make a step meaningless.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let bad = |field, value: String, why| Err(ParamsError::Invalid { field, value, why });
        if self.clean.median_window.is_multiple_of(2) {
            return bad(
                "clean.median_window",
                self.clean.median_window.to_string(),
                "must be odd",
            );
        }
        if self.sensor.sweep_period_s.is_nan() || self.sensor.sweep_period_s <= 0.0 {
            return bad(
                "sensor.sweep_period_s",
                self.sensor.sweep_period_s.to_string(),
                "must be > 0",
            );
        }
        if !["auto", "bottom_up", "top_down"].contains(&self.sensor.ring_order.as_str()) {
            return bad(
                "sensor.ring_order",
                self.sensor.ring_order.clone(),
                "must be auto, bottom_up or top_down",
            );
        }
        if !["clockwise", "counter_clockwise"].contains(&self.sensor.rotation.as_str()) {
            return bad(
                "sensor.rotation",
                self.sensor.rotation.clone(),
                "must be clockwise or counter_clockwise",
            );
        }
        if crate::sensor::SensorProfile::named(&self.sensor.profile).is_none()
            && self.sensor.profile != "auto"
        {
            return bad(
                "sensor.profile",
                self.sensor.profile.clone(),
                "unknown profile (auto, vlp16, vlp32, hdl32, hdl64, os64, os128)",
            );
        }
        if self.walk.segment_m.is_nan()
            || self.walk.segment_m <= 0.0
            || self.walk.max_gap_m.is_nan()
            || self.walk.max_gap_m <= 0.0
        {
            return bad(
                "walk.segment_m",
                self.walk.segment_m.to_string(),
                "segment_m and max_gap_m must be > 0",
            );
        }
        if self.project.depth_cell_px == 0 {
            return bad("project.depth_cell_px", "0".into(), "must be ≥ 1");
        }
        let sample = &self.sample;
        for (field, value) in [
            ("sample.every_m", sample.every_m),
            ("sample.every_s", sample.every_s),
            ("sample.stopped_below_m_s", sample.stopped_below_m_s),
        ] {
            if !value.is_finite() || value < 0.0 {
                return bad(field, value.to_string(), "must be a number ≥ 0");
            }
        }
        if sample.every == 0 {
            return bad(
                "sample.every",
                "0".into(),
                "must be ≥ 1 (1 keeps every frame)",
            );
        }
        let rules = [sample.every > 1, sample.every_m > 0.0, sample.every_s > 0.0];
        if rules.iter().filter(|on| **on).count() > 1 {
            return bad(
                "sample",
                format!(
                    "every = {}, every_m = {}, every_s = {}",
                    sample.every, sample.every_m, sample.every_s
                ),
                "at most one of every, every_m and every_s may be on",
            );
        }
        let [b1, b2, b3] = self.score.band_thresholds_pct;
        if !(b1 >= b2 && b2 >= b3) {
            return bad(
                "score.band_thresholds_pct",
                format!("{:?}", self.score.band_thresholds_pct),
                "must be descending",
            );
        }
        Ok(())
    }

    /// Band (1–4) of a validation percentage.
    #[must_use]
    pub fn band(&self, validation_pct: f64) -> u8 {
        let [b1, b2, b3] = self.score.band_thresholds_pct;
        if validation_pct >= b1 {
            1
        } else if validation_pct >= b2 {
            2
        } else if validation_pct >= b3 {
            3
        } else {
            4
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_params_round_trip_through_toml() {
        let text = Params::default_toml();
        assert!(text.contains("past_scans = 20"), "{text}");
        assert!(text.contains("voxel_m = 0.05"));
        assert!(
            text.contains("[sample]") && text.contains("every_m = 0.0"),
            "{text}"
        );
        assert_eq!(Params::from_toml(&text).expect("parses"), Params::default());
    }

    #[test]
    fn sampling_that_keeps_every_frame_leaves_the_params_hash_text_alone() {
        let text = toml::to_string(&Params::default()).expect("toml");
        assert!(
            !text.contains("[sample]") && !text.contains("every_m"),
            "{text}"
        );
        let sampled = Params {
            sample: SampleParams {
                every_m: 2.0,
                ..SampleParams::default()
            },
            ..Params::default()
        };
        let text = toml::to_string(&sampled).expect("toml");
        assert!(
            text.contains("[sample]") && text.contains("every_m = 2.0"),
            "{text}"
        );
        let err = Params::from_toml("[sample]\nevery_m = -1\n").expect_err("negative");
        assert!(err.to_string().contains("sample.every_m"), "{err}");
        let err = Params::from_toml("[sample]\nevery = 0\n").expect_err("zero");
        assert!(err.to_string().contains("sample.every"), "{err}");
    }

    #[test]
    fn an_unknown_key_or_an_impossible_value_is_named() {
        let err = Params::from_toml("[walk]\nmax_angle = 3\n").expect_err("unknown key");
        assert!(err.to_string().contains("max_angle"), "{err}");
        let err = Params::from_toml("[clean]\nmedian_window = 4\n").expect_err("even window");
        assert!(err.to_string().contains("clean.median_window"), "{err}");
    }

    #[test]
    fn bands_follow_the_thresholds() {
        let p = Params::default();
        assert_eq!(
            [p.band(95.0), p.band(94.9), p.band(85.0), p.band(84.9)],
            [1, 2, 3, 4]
        );
    }
}
