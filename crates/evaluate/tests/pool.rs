//! The lidar truth does not depend on thread timing: scans are processed and truth images drawn
//! on the rayon pool, and what a frame is built from (which scans, where it goes out in the
//! stream) is fixed by the stream alone. A pool of two threads (one of them the reading
//! thread, so the jobs run one at a time) and a pool of six finish the same jobs in very
//! different orders; their frames must be the same to the last pixel, and each built from all
//! the scans it can use.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::path::Path;

use roadtruth_evaluate::{EvalOptions, Event, evaluate};
use roadtruth_simulator::drive::{Params as SimParams, StopParams, write_drive};
use roadtruth_simulator::output::Format;

/// Per frame: its index, a hash of its truth image, whether it was scored, and how many scans
/// its truth was accumulated from.
type Frames = Vec<(u64, u64, bool, usize)>;

/// frames.csv and [`Frames`], evaluated on a pool of `threads`.
fn run(drive: &Path, out: &Path, threads: usize) -> (String, Frames) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    let options = EvalOptions {
        out_dir: Some(out.to_path_buf()),
        overlay_every: 0,
        ..EvalOptions::new("label-topic:/segmentation/truth".parse().expect("model"))
    };
    let mut truths = Vec::new();
    pool.install(|| {
        evaluate(drive, &options, &mut |e| {
            if let Event::Frame { truth, record, .. } = e {
                let mut h = DefaultHasher::new();
                truth.truth.as_ref().map(|t| &t.data).hash(&mut h);
                truths.push((
                    truth.index,
                    h.finish(),
                    record.scores.is_some(),
                    truth.quality.scans_accumulated,
                ));
            }
        })
    })
    .expect("evaluated");
    let csv = std::fs::read_to_string(out.join("frames.csv")).expect("frames.csv");
    (csv, truths)
}

#[test]
fn the_truth_is_the_same_on_pools_of_two_and_six_threads_and_has_all_its_scans() {
    let dir = tempfile::tempdir().expect("tempdir");
    // A stop in the middle: scans bunch up in flight differently while the vehicle stands.
    let sim = SimParams {
        seconds: 10.0,
        width: 480,
        height: 302,
        stops: StopParams {
            at_s: Some(4.0),
            for_s: 3.0,
            ..StopParams::default()
        },
        ..SimParams::default()
    };
    let drive = dir.path().join("drive.mcap");
    write_drive(&sim, &drive, Format::Mcap, &mut |_| {}).expect("simulated");
    let (two, truths_two) = run(&drive, &dir.path().join("two"), 2);
    let (six, truths_six) = run(&drive, &dir.path().join("six"), 6);
    let scored = truths_two.iter().filter(|t| t.2).count();
    assert!(
        truths_two.len() >= 40 && scored >= 30,
        "{} frames, {scored} scored",
        truths_two.len()
    );
    assert_eq!(truths_two, truths_six, "truth images, pool of 2 against 6");
    // A frame waits for the scans it can use, not for every scan in flight: one well inside
    // the drive has all its past and future scans (20 + its own + 5 by default), whichever
    // frame of the stream it went out beside.
    let accumulated: Vec<(u64, usize)> = truths_six
        .iter()
        .filter(|t| (12..=44).contains(&t.0))
        .map(|t| (t.0, t.3))
        .collect();
    assert!(
        accumulated.iter().all(|&(_, n)| n == 26),
        "frames 12-44 accumulate 26 scans: {accumulated:?}"
    );
    assert_eq!(two, six, "frames.csv, pool of 2 against 6");
}
