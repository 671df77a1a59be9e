//! Evaluations of simulated drives, where the truth is exact (the simulator labels every
//! lidar point and every pixel).

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use roadtruth_evaluate::{EvalOptions, Event, Model, Topics, evaluate};
use roadtruth_pipeline::{Params, TruthImage};
use roadtruth_simulator::drive::{Params as SimParams, write_drive};
use roadtruth_simulator::output::Format;
use roadtruth_types::RoadMask;

/// One drive per test binary, kept in a temp dir for the process's life.
fn drive(seconds: f64) -> &'static Path {
    static DRIVE: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = DRIVE.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("drive.mcap");
        let params = SimParams {
            seconds,
            ..SimParams::default()
        };
        write_drive(&params, &path, Format::Mcap, &mut |_| {}).expect("simulated");
        (dir, path)
    });
    path
}

#[derive(Debug, Default)]
struct Tally {
    frames: usize,
    scored: usize,
    /// Pipeline truth vs the simulator's exact label image.
    road_as_road: usize,
    road_labels: usize,
    non_road_as_non_road: usize,
    non_road_labels: usize,
    pcts: Vec<f64>,
}

fn run(model: &str, params: Params) -> Tally {
    let options = EvalOptions {
        params,
        model: model.parse::<Model>().expect("model"),
        topics: Topics {
            odometry: std::env::var("ROADTRUTH_TEST_ODOM").ok(),
            ..Topics::default()
        },
        // Set ROADTRUTH_EVAL_OUT to keep the results (and every 10th overlay) for a look.
        out_dir: std::env::var_os("ROADTRUTH_EVAL_OUT").map(PathBuf::from),
        overlay_every: 10,
        velodyne_calibration: None,
        runtime: roadtruth_evaluate::RuntimeOptions::default(),
    };
    // The exact truth comes through a second evaluation's predictions: /segmentation/truth.
    let mut tally = Tally::default();
    evaluate(drive(20.0), &options, &mut |e| {
        if let Event::Frame {
            truth,
            record,
            prediction,
        } = e
        {
            tally.frames += 1;
            if let Some(p) = record.validation_pct() {
                tally.scored += 1;
                tally.pcts.push(p);
            }
            if let (Some(t), Some(m)) = (&truth.truth, prediction) {
                count_against(&mut tally, t, m);
            }
        }
    })
    .expect("evaluated");
    tally
}

fn count_against(tally: &mut Tally, truth: &TruthImage, exact: &RoadMask) {
    for (t, m) in truth.data.iter().zip(&exact.data) {
        match *t {
            TruthImage::ROAD => {
                tally.road_labels += 1;
                tally.road_as_road += usize::from(*m == RoadMask::ROAD);
            }
            TruthImage::NOT_ROAD => {
                tally.non_road_labels += 1;
                tally.non_road_as_non_road += usize::from(*m != RoadMask::ROAD);
            }
            _ => {}
        }
    }
}

#[test]
fn the_lidar_labels_agree_with_the_simulators_exact_labels() {
    let t = run("label-topic:/segmentation/truth", Params::default());
    let road = t.road_as_road as f64 / t.road_labels as f64;
    let non_road = t.non_road_as_non_road as f64 / t.non_road_labels as f64;
    println!(
        "frames {} scored {} | road labels {} truly road {:.4} | non-road labels {} truly not road {:.4}",
        t.frames, t.scored, t.road_labels, road, t.non_road_labels, non_road
    );
    let mut sorted = t.pcts.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "validation pct min {:?} p10 {:?}",
        sorted.first(),
        sorted.get(sorted.len() / 10)
    );
    assert!(road >= 0.99, "{road}");
    assert!(non_road >= 0.95, "{non_road}");
}
