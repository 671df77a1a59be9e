//! Fleet-scale throughput on simulated drives, where the truth of where the vehicle was is
//! exact: frame sampling by distance (uniform points, one frame per stop), and inference only
//! where there is truth (a drive whose lidar and GNSS drop out for a stretch, scored by a tiny
//! ONNX model through the manifest path, which counts its runs).

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use roadtruth_evaluate::{EvalOptions, Event, RuntimeOptions, evaluate};
use roadtruth_pipeline::params::SampleParams;
use roadtruth_pipeline::{Params, Unscored};
use roadtruth_simulator::drive::{Params as SimParams, Simulator, write_drive};
use roadtruth_simulator::output::Format;

#[path = "../../../tests/support/skip.rs"]
mod skip;

fn simulate(dir: &Path, params: &SimParams) -> PathBuf {
    let path = dir.join("drive.mcap");
    write_drive(params, &path, Format::Mcap, &mut |_| {}).expect("simulated");
    path
}

/// Seconds since the drive's start of a frame stamp.
fn drive_s(params: &SimParams, stamp_ns: i64) -> f64 {
    (stamp_ns - params.start_unix_ns) as f64 * 1e-9
}

#[test]
fn every_m_2_on_a_drive_with_a_10_s_stop_gives_frames_2_m_apart_and_one_in_the_stop() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut sim_params = SimParams {
        seconds: 32.0,
        width: 320,
        height: 200,
        camera_hz: 10.0,
        moving_car: false,
        ..SimParams::default()
    };
    sim_params.driving.stop_s = 10.0;
    let drive = simulate(dir.path(), &sim_params);
    let sim = Simulator::new(sim_params.clone()).expect("plan");

    // Where the vehicle stands still (exact, from the planned trajectory), after it set off.
    let stopped: Vec<f64> = (100..3200)
        .map(|i| f64::from(i) * 0.01)
        .filter(|&t| sim.trajectory.state(t).speed_m_s == 0.0)
        .collect();
    let (stop_from, stop_to) = (stopped[0], stopped[stopped.len() - 1]);
    assert!(
        (stop_to - stop_from - 10.0).abs() < 0.1,
        "a 10 s stop: {stop_from}–{stop_to}"
    );

    let options = EvalOptions {
        params: Params {
            sample: SampleParams {
                every_m: 2.0,
                ..SampleParams::default()
            },
            ..Params::default()
        },
        ..EvalOptions::new("label-topic:/segmentation/truth".parse().expect("model"))
    };
    let mut kept: Vec<(u64, f64)> = Vec::new();
    let summary = evaluate(&drive, &options, &mut |e| {
        if let Event::Frame { record, .. } = e {
            kept.push((record.index, drive_s(&sim_params, record.stamp_ns)));
        }
    })
    .expect("evaluates");

    let s = &summary.sampling;
    assert_eq!(s.rule, "every_m");
    assert!((s.value - 2.0).abs() < 1e-12, "{}", s.value);
    assert_eq!(
        summary.frames_total,
        kept.len(),
        "sampled-out frames are not rows"
    );
    assert_eq!(s.frames_kept as usize, kept.len());
    assert!((summary.provenance.sample.every_m - 2.0).abs() < 1e-12);

    let in_stop: Vec<_> = kept
        .iter()
        .filter(|(_, t)| (stop_from..=stop_to).contains(t))
        .collect();
    assert_eq!(in_stop.len(), 1, "one frame during the stop: {in_stop:?}");
    let seen_in_stop = (stop_to - stop_from) * sim_params.camera_hz;
    println!(
        "stop {stop_from:.2}–{stop_to:.2} s: 1 frame kept of about {seen_in_stop:.0} ({:?})",
        in_stop[0]
    );

    // Distances along the lane (exact) between kept frames, the stop frame left out.
    let arc = |t: f64| sim.trajectory.state(t).s_m;
    let moving: Vec<f64> = kept
        .iter()
        .filter(|(_, t)| !(stop_from..=stop_to).contains(t))
        .map(|&(_, t)| arc(t))
        .collect();
    let first = kept[0].1;
    let last = kept[kept.len() - 1].1;
    let distance = arc(last) - arc(first);
    let intervals = (moving.len() - 1) as f64;
    let expected = distance / 2.0;
    println!(
        "{} frames kept of {} over {distance:.1} m: {intervals} intervals, {expected:.1} expected, \
         mean {:.3} m apart",
        kept.len(),
        s.frames_seen,
        distance / intervals
    );
    assert!(
        (intervals - expected).abs() <= 0.1 * expected,
        "{intervals} intervals over {distance:.1} m"
    );
    assert!(
        (distance / intervals - 2.0).abs() <= 0.2,
        "mean spacing {:.3} m",
        distance / intervals
    );
    // No gap is more than one frame's travel past 2 m (12 m/s at 10 Hz: 1.2 m).
    let worst = moving
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(0.0_f64, f64::max);
    assert!(worst <= 2.0 + 1.3, "largest gap {worst:.2} m");
}

/// The drive at `src` without the lidar's (both clouds) and the GNSS's messages in `gap` (s
/// of log time from the first message), copied record by record.
fn drop_out(src: &Path, dst: &Path, gap: std::ops::Range<f64>) -> usize {
    let bytes = std::fs::read(src).expect("read");
    let file = std::fs::File::create(dst).expect("create");
    let mut writer = mcap::Writer::new(BufWriter::new(file)).expect("writer");
    let mut start = None;
    let mut dropped = 0;
    for message in mcap::MessageStream::new(&bytes).expect("mcap") {
        let message = message.expect("message");
        let t0 = *start.get_or_insert(message.log_time);
        let t = (message.log_time - t0) as f64 * 1e-9;
        let topic = message.channel.topic.as_str();
        if (topic.starts_with("/lidar/") || topic == "/gnss/fix") && gap.contains(&t) {
            dropped += 1;
            continue;
        }
        writer.write(&message).expect("write");
    }
    writer.finish().expect("finish");
    dropped
}

#[test]
fn the_model_is_called_exactly_for_the_frames_that_can_be_scored() {
    if let Err(e) = roadtruth_segmentation::runtime::resolve_library(None) {
        skip::skip_or_fail(e);
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let sim_params = SimParams {
        seconds: 8.0,
        width: 480,
        height: 302,
        moving_car: false,
        ..SimParams::default()
    };
    let full = simulate(dir.path(), &sim_params);
    let drive = dir.path().join("dropout.mcap");
    let dropped = drop_out(&full, &drive, 3.0..5.5);
    assert!(dropped > 20, "{dropped} messages dropped");
    let manifest_path =
        roadtruth_segmentation::fixtures::write_tiny_model(dir.path()).expect("tiny");
    let runtime = RuntimeOptions {
        intra_threads: 1,
        ..RuntimeOptions::default()
    };
    let options = EvalOptions {
        runtime: runtime.clone(),
        ..EvalOptions::new(
            format!("onnx:{}", manifest_path.display())
                .parse()
                .expect("model"),
        )
    };
    let min = Params::default().score.min_lidar_road_pixels;
    let (mut scoreable, mut predicted, mut frames, mut no_scan) = (0u64, 0u64, 0u64, 0u64);
    let mut mismatches = Vec::new();
    let summary = evaluate(&drive, &options, &mut |e| {
        if let Event::Frame {
            truth,
            record,
            prediction,
            ..
        } = e
        {
            frames += 1;
            let can = truth.unscored.is_none()
                && truth.truth.is_some()
                && truth.quality.lidar_road_pixels >= min;
            scoreable += u64::from(can);
            predicted += u64::from(prediction.is_some());
            no_scan += u64::from(record.unscored == Some(Unscored::NoScan));
            if can != prediction.is_some() {
                mismatches.push((record.index, can, record.unscored));
            }
        }
    })
    .expect("evaluates");
    println!(
        "{frames} frames: {scoreable} scoreable, {} sent to the model, {no_scan} without a scan, \
         unscored {:?}",
        summary.frames_sent_to_model, summary.unscored_by_reason
    );
    assert!(
        mismatches.is_empty(),
        "predicted ≠ scoreable: {mismatches:?}"
    );
    assert_eq!(summary.frames_sent_to_model, scoreable);
    assert_eq!(predicted, scoreable);
    assert!(
        scoreable > 0 && scoreable < frames,
        "{scoreable} of {frames}"
    );
    // 2.5 s without lidar at 5 Hz: the frames in it have no scan.
    assert!(no_scan >= 8, "{no_scan} frames without a scan");
    assert_eq!(
        summary.frames_scored as u64, scoreable,
        "the tiny model finds road"
    );
    // The sessions count their own runs: the process's sessions of the model ran exactly
    // those frames.
    let manifest = roadtruth_segmentation::Manifest::load(&manifest_path).expect("manifest");
    let session = roadtruth_segmentation::shared_segmenter(&manifest, &runtime).expect("session");
    let runs = session.images_run();
    assert_eq!(runs, scoreable, "images run by the session");
}
