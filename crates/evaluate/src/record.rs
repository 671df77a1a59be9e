//! One frame's result: scores or the reason there are none, truth quality, position and
//! conditions. Its fields are listed once ([`FrameRecord::fields`]) and written from that list
//! into `frames.csv` and `frames.geojson`, so the two never disagree.

use roadtruth_pipeline::frame::Quality;
use roadtruth_pipeline::{FrameTruth, Scores, Unscored};
use serde_json::{Value, json};

/// Where a frame was.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Position {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub altitude_m: f64,
    pub heading_deg: Option<f64>,
}

/// Everything known about one frame.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    pub index: u64,
    pub stamp_ns: i64,
    pub scores: Option<Scores>,
    pub unscored: Option<Unscored>,
    pub quality: Quality,
    pub position: Option<Position>,
    /// `gnss`, `dead_reckoning` or `none`.
    pub position_source: &'static str,
    /// Condition fields, as (name, value), in the order they are written.
    pub conditions: Vec<(&'static str, Value)>,
}

impl FrameRecord {
    /// A record with the truth's quality and nothing scored yet.
    #[must_use]
    pub fn new(truth: &FrameTruth) -> Self {
        Self {
            index: truth.index,
            stamp_ns: truth.stamp.ns(),
            scores: None,
            unscored: truth.unscored,
            quality: truth.quality.clone(),
            position: None,
            position_source: "none",
            conditions: Vec::new(),
        }
    }

    /// Takes the frame's position (step 11).
    pub fn locate(&mut self, located: &roadtruth_pipeline::geolocate::Located) {
        use roadtruth_pipeline::geolocate::PositionSource;
        self.position_source = match located.source {
            PositionSource::Gnss => "gnss",
            PositionSource::DeadReckoning => "dead_reckoning",
            PositionSource::None => "none",
        };
        self.position = located
            .position()
            .map(|(latitude_deg, longitude_deg, altitude_m)| Position {
                latitude_deg,
                longitude_deg,
                altitude_m,
                heading_deg: located.heading_deg,
            });
    }

    /// Validation percentage when scored.
    #[must_use]
    pub fn validation_pct(&self) -> Option<f64> {
        self.scores.as_ref().map(|s| s.validation_pct)
    }

    /// The names of [`FrameRecord::fields`] of a finished frame, in order: the CSV header,
    /// also of an evaluation without frames.
    #[must_use]
    pub fn field_names() -> Vec<&'static str> {
        let blank = Self {
            index: 0,
            stamp_ns: 0,
            scores: None,
            unscored: None,
            quality: Quality::default(),
            position: None,
            position_source: "none",
            conditions: Vec::new(),
        };
        let mut names: Vec<&'static str> = blank.fields().into_iter().map(|(n, _)| n).collect();
        names.extend(CONDITION_FIELDS);
        names
    }

    /// Every field, named as in the CSV header and the GeoJSON properties.
    #[must_use]
    pub fn fields(&self) -> Vec<(&'static str, Value)> {
        let s = self.scores.as_ref();
        let q = &self.quality;
        let p = self.position.as_ref();
        let mut f = vec![
            ("frame_index", json!(self.index)),
            ("stamp_ns", json!(self.stamp_ns)),
            ("lat", json!(p.map(|p| p.latitude_deg))),
            ("lon", json!(p.map(|p| p.longitude_deg))),
            ("altitude_m", json!(p.map(|p| p.altitude_m))),
            ("heading_deg", json!(p.and_then(|p| p.heading_deg))),
            ("position_source", json!(self.position_source)),
            ("validation_pct", json!(s.map(|s| s.validation_pct))),
            ("road_precision", json!(s.and_then(|s| s.road_precision))),
            ("road_iou", json!(s.map(|s| s.road_iou))),
            ("fp_rate", json!(s.and_then(|s| s.fp_rate))),
            ("band", json!(s.map(|s| s.band))),
            (
                "unscored_reason",
                json!(self.unscored.map(Unscored::as_str)),
            ),
            ("true_positive", json!(s.map(|s| s.true_positive))),
            ("false_negative", json!(s.map(|s| s.false_negative))),
            ("false_positive", json!(s.map(|s| s.false_positive))),
            ("true_negative", json!(s.map(|s| s.true_negative))),
            ("lidar_road_pixels", json!(q.lidar_road_pixels)),
            ("lidar_non_road_pixels", json!(q.lidar_non_road_pixels)),
            ("rings_used", json!(q.rings_used)),
            ("scans_accumulated", json!(q.scans_accumulated)),
            ("lower_half_coverage", json!(q.lower_half_coverage)),
            (
                "pose_source",
                json!(
                    q.pose_source
                        .map(roadtruth_pipeline::poses::PoseSource::as_str)
                ),
            ),
            ("deskewed", json!(q.deskewed)),
            ("largest_pose_gap_s", json!(q.largest_pose_gap_s)),
            ("scan_offset_s", json!(q.scan_offset_s)),
            ("occluded_points", json!(q.occluded_points)),
            (
                "path_source",
                json!(
                    q.path_source
                        .map(roadtruth_pipeline::scan::PathSource::as_str)
                ),
            ),
            (
                "forward_source",
                json!(
                    q.forward_source
                        .map(roadtruth_pipeline::scan::ForwardSource::as_str)
                ),
            ),
            ("ego_lane_coverage", json!(q.ego_lane_coverage)),
        ];
        f.extend(self.conditions.iter().cloned());
        f
    }
}

/// The condition fields every finished frame carries (step 10), in their order.
pub const CONDITION_FIELDS: [&str; 11] = [
    "mean_luma",
    "over_exposed_fraction",
    "under_exposed_fraction",
    "shadow_spread",
    "shadow_bimodality",
    "shadow_class",
    "sun_elevation_deg",
    "sun_azimuth_deg",
    "sun_azimuth_relative_deg",
    "sun_in_view",
    "suggested_condition",
];

/// A field value as CSV text (RFC 4180 quoting where needed; null is empty).
#[must_use]
pub fn csv_value(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) if s.contains([',', '"', '\n']) => {
            format!("\"{}\"", s.replace('"', "\"\""))
        }
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}
