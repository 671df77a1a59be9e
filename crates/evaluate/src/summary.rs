//! `summary.json`: the evaluation at a glance — counts, bands, the distribution of scores,
//! why frames went unscored, and the provenance that makes it reproducible.

use std::collections::BTreeMap;
use std::path::Path;

use roadtruth_pipeline::{Params, Unscored};
use roadtruth_stats::{Estimate, Interval};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::record::FrameRecord;
use crate::{EvalOptions, Roles};

/// What the numbers came from.
#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    pub roadtruth_version: &'static str,
    pub recording: String,
    pub model: String,
    /// sha256 of the params as TOML (the defaults included).
    pub params_hash: String,
    /// sha256 identifying the model (label source name, or manifest + weights).
    pub model_hash: String,
    /// sha256 of the camera calibration (CameraInfo) and the fixed transforms the frames were
    /// projected with.
    pub calibration_hash: String,
    pub topics: BTreeMap<&'static str, Option<String>>,
    /// Which frames were evaluated (also inside the params hash when any rule is on).
    pub sample: roadtruth_pipeline::params::SampleParams,
    /// The execution provider an ONNX model ran on (`cpu`, `cuda`, …); `null` for labels.
    pub device: Option<&'static str>,
}

impl Provenance {
    pub(crate) fn new(
        path: &Path,
        options: &EvalOptions,
        model: &crate::model::OpenModel,
        roles: &Roles,
        calibration: &str,
    ) -> Self {
        let name = options.model.to_string();
        let model_hash = model
            .identity()
            .map_or_else(|| sha256(name.as_bytes()), str::to_owned);
        let topics: BTreeMap<&'static str, Option<String>> = [
            ("lidar", Some(roles.lidar.clone())),
            ("camera", Some(roles.camera.clone())),
            ("camera_info", roles.camera_info.clone()),
            ("odometry", roles.odometry.clone()),
            ("gnss", roles.gnss.clone()),
        ]
        .into_iter()
        .collect();
        Self {
            roadtruth_version: env!("CARGO_PKG_VERSION"),
            recording: path.display().to_string(),
            model_hash,
            model: name,
            params_hash: params_hash(&options.params),
            calibration_hash: sha256(calibration.as_bytes()),
            topics,
            sample: options.params.sample.clone(),
            device: model.device().map(crate::Device::name),
        }
    }
}

/// The params hash of `summary.json` (sha256 of the params as TOML, defaults included), so
/// the service names an evaluation's params the same way.
#[must_use]
pub fn params_hash(params: &Params) -> String {
    sha256(toml::to_string(params).unwrap_or_default().as_bytes())
}

/// sha256 as lowercase hex.
#[must_use]
pub fn sha256(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    Sha256::digest(bytes)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// The summary of an evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalSummary {
    pub frames_total: usize,
    pub frames_scored: usize,
    pub mean_validation_pct: Option<f64>,
    /// The 95 % interval of the mean: moving-block bootstrap over the frames in time order
    /// (`roadtruth-stats`); none for fewer than 2 scored frames.
    pub mean_validation_pct_ci: Option<Interval>,
    /// How many independent frames the scored frames are worth (their autocorrelation
    /// taken out); none when nothing is scored.
    pub effective_frames: Option<f64>,
    /// Frames per block of that bootstrap.
    pub ci_block_frames: Option<usize>,
    pub median_validation_pct: Option<f64>,
    pub p10_validation_pct: Option<f64>,
    pub mean_road_precision: Option<f64>,
    pub mean_road_iou: Option<f64>,
    /// Scored frames per band, keys "1"–"4".
    pub band_counts: BTreeMap<String, usize>,
    /// The share (0–1) of scored frames in each band with its 95 % interval, keys "1"–"4".
    pub band_shares: BTreeMap<String, Share>,
    /// Per condition class (`suggested_condition=…`, `shadow_class=…`): its scored frames'
    /// mean with interval and effective n.
    pub by_condition: BTreeMap<String, ClassMean>,
    /// Scored frames per 1 % bin: `histogram[i]` counts i ≤ pct < i + 1 (100 % in the last).
    pub histogram: Vec<usize>,
    pub unscored_by_reason: BTreeMap<&'static str, usize>,
    /// The scored frames with the lowest scores (index, stamp, pct), worst first.
    pub worst_frames: Vec<(u64, i64, f64)>,
    /// Geolocated scored frames in cells of about 100 m (0.001°), lowest mean first (10 at most).
    pub worst_regions: Vec<Region>,
    /// Messages of the recording that could not be decoded and were skipped.
    pub messages_skipped: usize,
    /// Which frames were evaluated: the frames sampled out are not in `frames_total`.
    pub sampling: crate::SamplingSummary,
    /// Frames sent to the model: only frames whose truth can be scored are.
    pub frames_sent_to_model: u64,
    pub provenance: Provenance,
}

/// A share of frames with its interval.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Share {
    pub share: f64,
    pub ci: Option<Interval>,
}

/// The mean of a class of frames with its interval.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ClassMean {
    pub frames: usize,
    pub mean_validation_pct: f64,
    pub mean_validation_pct_ci: Option<Interval>,
    pub effective_frames: f64,
}

impl From<Estimate> for ClassMean {
    fn from(e: Estimate) -> Self {
        Self {
            frames: e.n,
            mean_validation_pct: e.mean,
            mean_validation_pct_ci: e.interval,
            effective_frames: e.effective_n,
        }
    }
}

/// The condition classes of a frame, as `field=value` (the dashboard's condition filter):
/// its suggested condition and its shadow class, when known.
#[must_use]
pub fn condition_classes(record: &FrameRecord) -> Vec<String> {
    record
        .conditions
        .iter()
        .filter(|(name, _)| matches!(*name, "suggested_condition" | "shadow_class"))
        .filter_map(|(name, value)| Some(format!("{name}={}", value.as_str()?)))
        .collect()
}

/// The intervals of the summary: the mean's, the band shares' and each condition class's,
/// from the scored frames in time order.
struct Intervals {
    mean: Option<Estimate>,
    band_shares: BTreeMap<String, Share>,
    by_condition: BTreeMap<String, ClassMean>,
}

fn intervals(records: &[FrameRecord], params: &Params) -> Intervals {
    let stats = roadtruth_stats::Params::default();
    let mut scored: Vec<&FrameRecord> = records
        .iter()
        .filter(|r| r.validation_pct().is_some())
        .collect();
    scored.sort_by_key(|r| r.index);
    let pcts: Vec<f64> = scored.iter().filter_map(|r| r.validation_pct()).collect();
    let bands: Vec<usize> = pcts
        .iter()
        .map(|&p| usize::from(params.band(p)) - 1)
        .collect();
    let classes: Vec<Vec<String>> = scored.iter().map(|r| condition_classes(r)).collect();
    let mut names: Vec<&str> = classes.iter().flatten().map(String::as_str).collect();
    names.sort_unstable();
    names.dedup();
    let groups: Vec<Vec<bool>> = names
        .iter()
        .map(|name| {
            classes
                .iter()
                .map(|c| c.iter().any(|x| x.as_str() == *name))
                .collect()
        })
        .collect();
    let Some(b) = roadtruth_stats::estimate_breakdown(&pcts, &bands, 4, &groups, &stats) else {
        return Intervals {
            mean: None,
            band_shares: BTreeMap::new(),
            by_condition: BTreeMap::new(),
        };
    };
    let mean = Some(b.mean);
    let band_shares = b
        .shares
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            (
                (i + 1).to_string(),
                Share {
                    share: e.mean,
                    ci: e.interval,
                },
            )
        })
        .collect();
    let by_condition = names
        .iter()
        .zip(b.groups)
        .filter_map(|(name, e)| Some(((*name).to_owned(), e?.into())))
        .collect();
    Intervals {
        mean,
        band_shares,
        by_condition,
    }
}

/// A cell of the map and the frames scored in it.
#[derive(Debug, Clone, Serialize)]
pub struct Region {
    /// Centre of the cell.
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub frames: usize,
    pub mean_validation_pct: f64,
}

fn worst_regions(records: &[FrameRecord]) -> Vec<Region> {
    const CELL_DEG: f64 = 0.001;
    let mut cells: BTreeMap<(i64, i64), (usize, f64)> = BTreeMap::new();
    for r in records {
        if let (Some(p), Some(pct)) = (&r.position, r.validation_pct()) {
            let key = (
                (p.latitude_deg / CELL_DEG).floor() as i64,
                (p.longitude_deg / CELL_DEG).floor() as i64,
            );
            let cell = cells.entry(key).or_default();
            cell.0 += 1;
            cell.1 += pct;
        }
    }
    let mut regions: Vec<Region> = cells
        .into_iter()
        .map(|((la, lo), (n, sum))| Region {
            latitude_deg: (la as f64 + 0.5) * CELL_DEG,
            longitude_deg: (lo as f64 + 0.5) * CELL_DEG,
            frames: n,
            mean_validation_pct: sum / n as f64,
        })
        .collect();
    regions.sort_by(|a, b| a.mean_validation_pct.total_cmp(&b.mean_validation_pct));
    regions.truncate(10);
    regions
}

impl EvalSummary {
    /// Aggregates the records.
    #[must_use]
    pub fn of(records: &[FrameRecord], params: &Params, provenance: Provenance) -> Self {
        let mut pcts: Vec<f64> = records
            .iter()
            .filter_map(FrameRecord::validation_pct)
            .collect();
        pcts.sort_by(f64::total_cmp);
        let n = pcts.len();
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        // The one percentile of roadtruth (also region statistics' and comparisons').
        let quantile = |q: f64| roadtruth_types::quantile(&pcts, q);
        let mut band_counts: BTreeMap<String, usize> =
            (1..=4).map(|b| (b.to_string(), 0)).collect();
        let mut histogram = vec![0usize; 100];
        for &p in &pcts {
            *band_counts.entry(params.band(p).to_string()).or_default() += 1;
            histogram[(p.floor() as usize).min(99)] += 1;
        }
        let mut unscored_by_reason: BTreeMap<&'static str, usize> = BTreeMap::new();
        for r in records {
            if let Some(reason) = r.unscored {
                *unscored_by_reason.entry(reason.as_str()).or_default() += 1;
            }
        }
        let precisions: Vec<f64> = records
            .iter()
            .filter_map(|r| r.scores.as_ref()?.road_precision)
            .collect();
        let ious: Vec<f64> = records
            .iter()
            .filter_map(|r| Some(r.scores.as_ref()?.road_iou))
            .collect();
        let mut worst: Vec<(u64, i64, f64)> = records
            .iter()
            .filter_map(|r| Some((r.index, r.stamp_ns, r.validation_pct()?)))
            .collect();
        worst.sort_by(|a, b| a.2.total_cmp(&b.2));
        worst.truncate(10);
        let intervals = intervals(records, params);
        Self {
            frames_total: records.len(),
            frames_scored: n,
            mean_validation_pct: mean(&pcts),
            mean_validation_pct_ci: intervals.mean.and_then(|e| e.interval),
            effective_frames: intervals.mean.map(|e| e.effective_n),
            ci_block_frames: intervals.mean.map(|e| e.block_len),
            median_validation_pct: quantile(0.5),
            p10_validation_pct: quantile(0.1),
            mean_road_precision: mean(&precisions),
            mean_road_iou: mean(&ious),
            band_counts,
            band_shares: intervals.band_shares,
            by_condition: intervals.by_condition,
            histogram,
            unscored_by_reason,
            worst_frames: worst,
            worst_regions: worst_regions(records),
            messages_skipped: 0,
            sampling: crate::SamplingSummary::default(),
            frames_sent_to_model: 0,
            provenance,
        }
    }

    /// Unscored frames with `reason`.
    #[must_use]
    pub fn unscored(&self, reason: Unscored) -> usize {
        self.unscored_by_reason
            .get(reason.as_str())
            .copied()
            .unwrap_or(0)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use roadtruth_pipeline::frame::Quality;
    use roadtruth_pipeline::score::Scores;

    /// A scored record of `pct` (the other fields as a blank frame has them).
    pub(crate) fn scored(index: u64, pct: f64) -> FrameRecord {
        FrameRecord {
            index,
            stamp_ns: i64::try_from(index).expect("small"),
            scores: Some(Scores {
                validation_pct: pct,
                road_precision: None,
                road_iou: pct / 100.0,
                fp_rate: None,
                band: 1,
                true_positive: 0,
                false_negative: 0,
                false_positive: 0,
                true_negative: 0,
                ignored: 0,
            }),
            unscored: None,
            quality: Quality::default(),
            position: None,
            position_source: "none",
            conditions: Vec::new(),
        }
    }

    pub(crate) fn provenance() -> Provenance {
        Provenance {
            roadtruth_version: "test",
            recording: String::new(),
            model: String::new(),
            params_hash: String::new(),
            model_hash: String::new(),
            calibration_hash: String::new(),
            topics: BTreeMap::new(),
            sample: roadtruth_pipeline::params::SampleParams::default(),
            device: None,
        }
    }

    #[test]
    #[allow(
        clippy::float_cmp,
        reason = "the quantiles of these scores are exact in binary"
    )]
    fn summary_percentiles_are_the_interpolated_ones_of_region_statistics() {
        let records: Vec<FrameRecord> = [40.0, 10.0, 30.0, 20.0]
            .into_iter()
            .enumerate()
            .map(|(i, p)| scored(i as u64, p))
            .collect();
        let s = EvalSummary::of(&records, &Params::default(), provenance());
        // percentile_cont of {10, 20, 30, 40}: the median 25, not the "higher" 30.
        assert_eq!(s.median_validation_pct, Some(25.0));
        assert!((s.p10_validation_pct.expect("p10") - 13.0).abs() < 1e-12);
    }
}
