//! Scoring (SPEC §4 step 8): the model's Road class against the lidar truth, over the pixels
//! the lidar labelled. A frame that cannot be scored says why; it is never 0 %.

use roadtruth_types::RoadMask;
use serde::Serialize;

use crate::params::Params;
use crate::truth::TruthImage;

/// Why a frame has no score.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Unscored {
    /// The image could not be read (missing or undecodable).
    NoImage,
    /// The model gave no answer for this frame (no label image, inference failed).
    NoPrediction,
    /// Odometry was expected but there is no pose at the frame's time.
    NoPose,
    /// No lidar scan near the frame's time.
    NoScan,
    /// No CameraInfo before the frame.
    NoCameraInfo,
    /// The camera and the lidar are not connected by transforms.
    NoCalibration,
    /// The scan has no ring ids.
    NoRings,
    /// Fewer lidar road pixels than `score.min_lidar_road_pixels`.
    TooFewLidarRoadPixels,
}

impl Unscored {
    /// The reason as written into results.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::NoImage => "no_image",
            Self::NoPrediction => "no_prediction",
            Self::NoPose => "no_pose",
            Self::NoScan => "no_scan",
            Self::NoCameraInfo => "no_camera_info",
            Self::NoCalibration => "no_calibration",
            Self::NoRings => "no_rings",
            Self::TooFewLidarRoadPixels => "too_few_lidar_road_pixels",
        }
    }

    /// Every reason, for reports.
    pub const ALL: [Self; 8] = [
        Self::NoImage,
        Self::NoPrediction,
        Self::NoPose,
        Self::NoScan,
        Self::NoCameraInfo,
        Self::NoCalibration,
        Self::NoRings,
        Self::TooFewLidarRoadPixels,
    ];
}

/// The metrics of one scored frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    /// 100 × |predicted road ∩ lidar road| / |lidar road| (the paper's metric).
    pub validation_pct: f64,
    /// TP / (TP + FP) over the labelled pixels; `None` when nothing was predicted road there.
    pub road_precision: Option<f64>,
    /// TP / (TP + FP + FN).
    pub road_iou: f64,
    /// FP / |lidar non-road|; `None` without lidar non-road pixels.
    pub fp_rate: Option<f64>,
    /// 1: ≥ 95 %, 2: 90–95 %, 3: 85–90 %, 4: < 85 % (thresholds are parameters).
    pub band: u8,
    pub true_positive: usize,
    pub false_negative: usize,
    pub false_positive: usize,
    pub true_negative: usize,
    /// Labelled pixels where the model abstained (ignore classes); counted nowhere else.
    pub ignored: usize,
}

/// Scores a prediction against the truth. A mask of another size than the image is sampled
/// at the corresponding pixel (nearest).
pub fn score(
    truth: &TruthImage,
    prediction: &RoadMask,
    params: &Params,
) -> Result<Scores, Unscored> {
    if prediction.width == 0 || prediction.height == 0 {
        return Err(Unscored::NoPrediction);
    }
    let (tw, th) = (truth.width as usize, truth.height as usize);
    let (mw, mh) = (prediction.width as usize, prediction.height as usize);
    let same = tw == mw && th == mh;
    let (mut tp, mut fn_, mut fp, mut tn, mut ignored) = (0usize, 0usize, 0usize, 0usize, 0usize);
    let mut tally = |t: u8, p: u8| match (t, p) {
        (TruthImage::UNKNOWN, _) => {}
        (_, RoadMask::IGNORED) => ignored += 1,
        (TruthImage::ROAD, RoadMask::ROAD) => tp += 1,
        (TruthImage::ROAD, _) => fn_ += 1,
        (_, RoadMask::ROAD) => fp += 1,
        _ => tn += 1,
    };
    if same {
        // Pixel for pixel, the lidar's pixels only (most of the image is unknown).
        truth.for_each_known(|k, t| {
            if let Some(&p) = prediction.data.get(k) {
                tally(t, p);
            }
        });
    } else {
        for v in 0..th {
            let mv = v * mh / th;
            for u in 0..tw {
                let t = truth.data[v * tw + u];
                if t != TruthImage::UNKNOWN {
                    tally(t, prediction.data[mv * mw + u * mw / tw]);
                }
            }
        }
    }
    if tp + fn_ < params.score.min_lidar_road_pixels.max(1) {
        return Err(Unscored::TooFewLidarRoadPixels);
    }
    let ratio = |a: usize, b: usize| (b > 0).then(|| a as f64 / b as f64);
    let validation_pct = 100.0 * tp as f64 / (tp + fn_) as f64;
    Ok(Scores {
        validation_pct,
        road_precision: ratio(tp, tp + fp),
        road_iou: tp as f64 / (tp + fp + fn_) as f64,
        fp_rate: ratio(fp, fp + tn),
        band: params.band(validation_pct),
        true_positive: tp,
        false_negative: fn_,
        false_positive: fp,
        true_negative: tn,
        ignored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_metrics_count_the_labelled_pixels_only() {
        let mut truth = TruthImage::new(100, 20);
        let mut mask = RoadMask::new(100, 20);
        // 1000 lidar road pixels (rows 0–9), 900 of them predicted road.
        truth.data[..1000].fill(TruthImage::ROAD);
        mask.data[..900].fill(RoadMask::ROAD);
        // 500 lidar non-road pixels, 50 predicted road, 10 ignored.
        truth.data[1000..1500].fill(TruthImage::NOT_ROAD);
        mask.data[1000..1050].fill(RoadMask::ROAD);
        mask.data[1050..1060].fill(RoadMask::IGNORED);
        // Unknown pixels predicted road count for nothing.
        mask.data[1500..].fill(RoadMask::ROAD);
        let s = score(&truth, &mask, &Params::default()).expect("scored");
        assert_eq!(
            (
                s.true_positive,
                s.false_negative,
                s.false_positive,
                s.true_negative,
                s.ignored
            ),
            (900, 100, 50, 440, 10)
        );
        assert!((s.validation_pct - 90.0).abs() < 1e-12);
        assert_eq!(s.band, 2);
        assert!((s.road_precision.expect("some road predicted") - 900.0 / 950.0).abs() < 1e-12);
        assert!((s.road_iou - 900.0 / 1050.0).abs() < 1e-12);
        assert!((s.fp_rate.expect("non-road present") - 50.0 / 490.0).abs() < 1e-12);
    }

    #[test]
    fn too_few_lidar_road_pixels_is_unscored_not_zero() {
        let mut truth = TruthImage::new(10, 10);
        truth.data[..99].fill(TruthImage::ROAD);
        let mask = RoadMask::new(10, 10);
        assert_eq!(
            score(&truth, &mask, &Params::default()),
            Err(Unscored::TooFewLidarRoadPixels)
        );
    }

    #[test]
    fn a_half_resolution_mask_is_sampled_at_the_matching_pixel() {
        let mut truth = TruthImage::new(40, 40);
        truth.data.fill(TruthImage::ROAD);
        let mut mask = RoadMask::new(20, 20);
        mask.data[..200].fill(RoadMask::ROAD); // top half
        let s = score(&truth, &mask, &Params::default()).expect("scored");
        assert!((s.validation_pct - 50.0).abs() < 1e-12);
    }
}
