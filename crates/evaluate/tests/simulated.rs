//! Evaluations of a 60 s simulated drive (curbs, parked cars, a car cutting in, a car park,
//! low sun), where the truth is exact: the simulator labels every lidar point and every pixel.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use roadtruth_evaluate::{EvalOptions, EvalSummary, Event, FrameRecord, evaluate};
use roadtruth_pipeline::{FrameTruth, Params, TruthImage};
use roadtruth_simulator::drive::Params as SimParams;
use roadtruth_stats::Verdict;
use roadtruth_types::RoadMask;

mod support;

/// The 60 s drive, simulated once for all the tests; `ROADTRUTH_TEST_DRIVE` names an
/// existing drive instead.
fn drive() -> &'static Path {
    static DRIVE: OnceLock<PathBuf> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let params = SimParams {
            seconds: 60.0,
            ..SimParams::default()
        };
        support::shared_drive("simulated-60s", "ROADTRUTH_TEST_DRIVE", &params).path
    })
}

fn run(
    model: &str,
    params: Params,
    use_odometry: bool,
    on_frame: &mut dyn FnMut(&FrameTruth, &FrameRecord, Option<&RoadMask>),
) -> EvalSummary {
    let options = EvalOptions {
        params,
        use_odometry,
        ..EvalOptions::new(model.parse().expect("model"))
    };
    evaluate(drive(), &options, &mut |e| {
        if let Event::Frame {
            truth,
            record,
            prediction,
            ..
        } = e
        {
            on_frame(truth, record, prediction);
        }
    })
    .expect("evaluated")
}

/// Per frame: every lidar road pixel and whether the exact label image calls it road.
type LidarRoad = HashMap<u64, Vec<(usize, bool)>>;

/// Runs the exact label topic as the model and measures the lidar truth against it.
fn exact_run(params: Params) -> (EvalSummary, LidarRoad, [usize; 4]) {
    let mut lidar_road: LidarRoad = HashMap::new();
    // road labels truly road, road labels, non-road labels truly not road, non-road labels
    let mut tally = [0usize; 4];
    let summary = run(
        "label-topic:/segmentation/truth",
        params,
        true,
        &mut |truth, _, exact| {
            let (Some(t), Some(m)) = (&truth.truth, exact) else {
                return;
            };
            let mut road = Vec::new();
            for (i, (l, e)) in t.data.iter().zip(&m.data).enumerate() {
                match *l {
                    TruthImage::ROAD => {
                        tally[0] += usize::from(*e == RoadMask::ROAD);
                        tally[1] += 1;
                        road.push((i, *e == RoadMask::ROAD));
                    }
                    TruthImage::NOT_ROAD => {
                        tally[2] += usize::from(*e != RoadMask::ROAD);
                        tally[3] += 1;
                    }
                    _ => {}
                }
            }
            lidar_road.insert(truth.index, road);
        },
    );
    (summary, lidar_road, tally)
}

fn fraction(a: usize, b: usize) -> f64 {
    a as f64 / b.max(1) as f64
}

#[test]
fn lidar_labels_are_right_and_the_exact_model_scores_99_percent() {
    let (summary, _, [road_ok, road, non_ok, non]) = exact_run(Params::default());
    let (road_precision, non_road_precision) = (fraction(road_ok, road), fraction(non_ok, non));
    println!(
        "{} frames, {} scored | lidar road pixels {road}: {:.4} truly road | lidar non-road pixels {non}: {:.4} truly not road",
        summary.frames_total, summary.frames_scored, road_precision, non_road_precision
    );
    assert!(road_precision >= 0.99, "{road_precision}");
    assert!(non_road_precision >= 0.95, "{non_road_precision}");
    let at_99: usize = summary.histogram[99];
    println!(
        "exact model: mean {:?} p10 {:?}; {at_99} of {} scored frames at ≥ 99 %",
        summary.mean_validation_pct, summary.p10_validation_pct, summary.frames_scored
    );
    assert!(summary.frames_scored >= 290, "{}", summary.frames_scored);
    assert!(at_99 as f64 >= 0.95 * summary.frames_scored as f64);
}

#[test]
fn a_failure_mode_model_scores_what_the_exact_truth_says_within_a_point() {
    let (_, lidar_road, _) = exact_run(Params::default());
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    run(
        "label-topic:/segmentation/shadow_blind",
        Params::default(),
        true,
        &mut |truth, record, _| {
            let (Some(pct), Some(road)) = (record.validation_pct(), lidar_road.get(&truth.index))
            else {
                return;
            };
            let Some(_) = &truth.truth else { return };
            // The same lidar road pixels, judged by the exact label image instead of the lidar.
            let truly: Vec<usize> = road.iter().filter(|(_, r)| *r).map(|(i, _)| *i).collect();
            let Some(model) = shadow_blind_mask(truth) else {
                return;
            };
            let hit = truly
                .iter()
                .filter(|&&i| model.data[i] == RoadMask::ROAD)
                .count();
            let exact = 100.0 * fraction(hit, truly.len());
            worst = worst.max((pct - exact).abs());
            compared += 1;
        },
    );
    println!("{compared} frames compared, largest |pipeline − exact| = {worst:.3} points");
    assert!(compared >= 200, "{compared}");
    assert!(worst <= 1.0, "{worst}");
}

/// The shadow-blind label image of a frame, read from the drive by its stamp.
fn shadow_blind_mask(truth: &FrameTruth) -> Option<RoadMask> {
    static MASKS: OnceLock<HashMap<i64, RoadMask>> = OnceLock::new();
    let masks = MASKS.get_or_init(|| {
        let rec = roadtruth_recording::Recording::open(drive()).expect("opens");
        let selected = rec.select(&["/segmentation/shadow_blind"]);
        rec.messages(&selected)
            .filter_map(|m| match m.ok()?.payload {
                roadtruth_recording::Payload::Image(i) => {
                    let mask = roadtruth_segmentation::label_image_to_mask(
                        &i,
                        &roadtruth_segmentation::LabelRule::default(),
                    )
                    .ok()?;
                    Some((i.stamp.ns(), mask))
                }
                _ => None,
            })
            .collect()
    });
    masks.get(&truth.stamp.ns()).cloned()
}

#[test]
fn road_labels_land_on_the_car_ahead_without_the_occlusion_test_and_no_worse_with_deskew() {
    let (on, _, [ok_on, n_on, _, _]) = exact_run(Params::default());
    let mut no_deskew = Params::default();
    no_deskew.deskew.enabled = false;
    let (off, _, [ok_off, n_off, _, _]) = exact_run(no_deskew);
    println!(
        "deskew on: road labels {:.4} truly road, p10 {:?} | off: {:.4}, p10 {:?}",
        fraction(ok_on, n_on),
        on.p10_validation_pct,
        fraction(ok_off, n_off),
        off.p10_validation_pct
    );
    // On this drive the camera looks where the sweep is mid-way, so deskew changes little
    // here (0.9997 both ways; p10 99.960 with, 99.958 without); crates/pipeline/tests/
    // refinements.rs measures it where it matters. Here it must not make the labels worse.
    let (precision_on, precision_off) = (fraction(ok_on, n_on), fraction(ok_off, n_off));
    assert!(
        precision_on >= precision_off - 1e-4,
        "deskew lowers the road labels' precision: {precision_on:.5} vs {precision_off:.5}"
    );
    let (p10_on, p10_off) = (
        on.p10_validation_pct.expect("scored frames"),
        off.p10_validation_pct.expect("scored frames"),
    );
    assert!(
        p10_on >= p10_off,
        "deskew lowers the p10 score: {p10_on:.4} vs {p10_off:.4}"
    );
    assert!(precision_on > 0.999, "{precision_on}");

    // The car cutting in (8–11 s) and then driving ahead: without the occlusion test, road
    // points seen behind it land on its pixels.
    let mut no_occlusion = Params::default();
    no_occlusion.project.occlusion = false;
    let (_, _, [ok_occ, n_occ, _, _]) = exact_run(no_occlusion);
    let wrong_on = n_on - ok_on;
    let wrong_off = n_occ - ok_occ;
    println!(
        "road labels on non-road pixels: {wrong_on} with the occlusion test, {wrong_off} without"
    );
    assert!(wrong_off > 3 * wrong_on.max(1), "{wrong_off} vs {wrong_on}");
}

#[test]
fn without_odometry_each_frame_is_scored_from_its_own_scan_and_says_so() {
    let mut frames = 0;
    let mut alone = 0;
    let summary = run(
        "label-topic:/segmentation/truth",
        Params::default(),
        false,
        &mut |_, record, _| {
            frames += 1;
            let q = &record.quality;
            alone += usize::from(
                q.pose_source == Some(roadtruth_pipeline::poses::PoseSource::None)
                    && q.scans_accumulated == 1
                    && !q.deskewed,
            );
        },
    );
    println!(
        "without odometry: {} of {} frames scored, mean {:?}, unscored {:?}",
        summary.frames_scored,
        summary.frames_total,
        summary.mean_validation_pct,
        summary.unscored_by_reason
    );
    assert_eq!(alone, frames);
    assert!(summary.frames_scored as f64 >= 0.9 * frames as f64);
    assert!(summary.mean_validation_pct.unwrap_or(0.0) > 98.0);
}

/// The exact label image moved `px` pixels to the right (the left `px` columns not road):
/// a model that misplaces the road by a known amount.
fn shifted(mask: &RoadMask, px: usize) -> RoadMask {
    let (w, h) = (mask.width as usize, mask.height as usize);
    let mut data = vec![RoadMask::NOT_ROAD; w * h];
    for v in 0..h {
        data[v * w + px..(v + 1) * w].copy_from_slice(&mask.data[v * w..(v + 1) * w - px]);
    }
    RoadMask {
        width: mask.width,
        height: mask.height,
        data,
    }
}

#[test]
fn paired_comparisons_find_a_shifted_model_worse_itself_no_different_and_shadow_blind_worse_in_shade()
 {
    // A road 40 px to the right of where it is: the lidar road pixels within 40 px of the
    // road's left edge become misses (about 9 points of validation % on this drive).
    const SHIFT_PX: usize = 40;
    let params = Params::default();
    let (mut exact, mut moved) = (Vec::new(), Vec::new());
    run(
        "label-topic:/segmentation/truth",
        params.clone(),
        true,
        &mut |truth, record, prediction| {
            exact.push(record.clone());
            let mut m = record.clone();
            if let (Some(t), Some(p), Some(_)) = (&truth.truth, prediction, &record.scores) {
                m.scores = roadtruth_pipeline::score::score(t, &shifted(p, SHIFT_PX), &params).ok();
            }
            moved.push(m);
        },
    );
    let mut blind = Vec::new();
    run(
        "label-topic:/segmentation/shadow_blind",
        params.clone(),
        true,
        &mut |_, record, _| blind.push(record.clone()),
    );
    let stats = roadtruth_stats::Params::default();
    let show = |name: &str, d: &roadtruth_stats::Difference| {
        let i = d.estimate.interval.expect("frames");
        println!(
            "{name}: {:+.2} points ({:+.2} to {:+.2}, ~{:.0} effective of {} frames): {}",
            d.estimate.mean,
            i.lower,
            i.upper,
            d.estimate.effective_n,
            d.estimate.n,
            d.verdict.as_str()
        );
    };

    let shift = roadtruth_evaluate::compare_records(&exact, &moved, &stats);
    let shifted = shift.overall.expect("frames both scored");
    show(&format!("road shifted {SHIFT_PX} px vs exact"), &shifted);
    let same = roadtruth_evaluate::compare_records(&exact, &exact, &stats);
    let itself = same.overall.expect("frames both scored");
    show("exact vs itself", &itself);
    let shade = roadtruth_evaluate::compare_records(&exact, &blind, &stats);
    for (class, d) in &shade.by_condition {
        show(&format!("shadow_blind vs exact, {class}"), d);
    }

    assert_eq!(shifted.verdict, Verdict::Worse);
    assert!(shifted.estimate.mean < -0.2, "{shifted:?}");
    assert_eq!(itself.verdict, Verdict::NoDetectableDifference);
    // The shaded classes are flagged, the road wholly in shade (`full`, from the lidar
    // geometry) among them. (The `none` frames still lose on average, with an interval that
    // reaches 0; the test does not ask anything of them.)
    for class in [
        "shadow_class=strong",
        "shadow_class=moderate",
        "shadow_class=full",
    ] {
        assert_eq!(shade.by_condition[class].verdict, Verdict::Worse, "{class}");
    }
}
