//! Several ONNX sessions at once (`--sessions N`): frames are run side by side, each by
//! whichever session is free, and come out in frame order with the same answers as one session
//! gives. The tiny model of `roadtruth_segmentation::fixtures` (road = R + 0.5 > G + B, pixel
//! by pixel) makes each frame's prediction depend on its own image, so a frame given another
//! frame's answer, or written out of order, changes frames.csv.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::path::Path;

use roadtruth_evaluate::{EvalOptions, RuntimeOptions, evaluate};
use roadtruth_simulator::drive::{Params as SimParams, write_drive};
use roadtruth_simulator::output::Format;

#[path = "../../../tests/support/skip.rs"]
mod skip;

/// frames.csv of an evaluation of `drive` with `sessions` sessions of the model, and the
/// frames each session ran.
fn frames_csv(drive: &Path, manifest: &Path, out: &Path, sessions: usize) -> (String, Vec<u64>) {
    let runtime = RuntimeOptions {
        intra_threads: 1,
        sessions,
        ..RuntimeOptions::default()
    };
    let model = format!("onnx:{}", manifest.display())
        .parse()
        .expect("model");
    let options = EvalOptions {
        runtime: runtime.clone(),
        out_dir: Some(out.to_path_buf()),
        overlay_every: 0,
        ..EvalOptions::new(model)
    };
    // Held across the evaluation, so that the process's cache hands it this very pool.
    let m = roadtruth_segmentation::Manifest::load(manifest).expect("manifest");
    let pool = roadtruth_segmentation::shared_segmenter(&m, &runtime).expect("sessions");
    assert_eq!(pool.len(), sessions, "sessions in the pool");
    let before = pool.images_run_per_session();
    let summary = evaluate(drive, &options, &mut |_| {}).expect("evaluates");
    let ran: Vec<u64> = pool
        .images_run_per_session()
        .iter()
        .zip(&before)
        .map(|(a, b)| a - b)
        .collect();
    assert_eq!(
        ran.iter().sum::<u64>(),
        summary.frames_sent_to_model,
        "every frame sent ran once"
    );
    let csv = std::fs::read_to_string(out.join("frames.csv")).expect("frames.csv");
    (csv, ran)
}

#[test]
fn frames_csv_is_the_same_with_one_session_and_with_three() {
    if let Err(e) = roadtruth_segmentation::runtime::resolve_library(None) {
        skip::skip_or_fail(e);
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let sim = SimParams {
        seconds: 8.0,
        width: 480,
        height: 302,
        ..SimParams::default()
    };
    let drive = dir.path().join("drive.mcap");
    write_drive(&sim, &drive, Format::Mcap, &mut |_| {}).expect("simulated");
    let manifest =
        roadtruth_segmentation::fixtures::write_tiny_model(dir.path()).expect("tiny model");
    // Frames are finished on the rayon pool: give it more threads than this machine may have
    // cores, so that the three sessions do run at once.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .expect("pool");
    let (one, ran_one) = pool.install(|| frames_csv(&drive, &manifest, &dir.path().join("one"), 1));
    let (three, ran_three) =
        pool.install(|| frames_csv(&drive, &manifest, &dir.path().join("three"), 3));
    println!("frames run per session: {ran_one:?} with one, {ran_three:?} with three");
    assert!(
        ran_three.iter().all(|&n| n > 0),
        "each of the three sessions ran frames: {ran_three:?}"
    );
    // The frames' scores differ (else a frame given another's answer would not show).
    let rows: Vec<&str> = one.lines().skip(1).collect();
    let header: Vec<&str> = one.lines().next().expect("header").split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "validation_pct")
        .expect("a validation_pct column");
    let mut scores: Vec<&str> = rows
        .iter()
        .filter_map(|r| r.split(',').nth(col))
        .filter(|v| !v.is_empty())
        .collect();
    scores.sort_unstable();
    scores.dedup();
    assert!(
        scores.len() >= 5,
        "{} frames, {} distinct scores",
        rows.len(),
        scores.len()
    );
    assert_eq!(one, three, "frames.csv with 1 and with 3 sessions");
}
