//! The pose topics are read ahead of the scans and images (`drive::stream`, a second cursor):
//! a scan finds the poses of its 4 s path look-ahead already in and is processed as it comes,
//! and a frame waits only for its future scans. Read with the scans, ~40 raw sweeps of a
//! 10 Hz lidar and ~55 images waited at once (BENCHMARKS.md, issue 24: ~100 MB of `eval`'s
//! peak on KITTI). Every frame still comes out, with every scan it can use (`tests/pool.rs`).

use std::collections::BTreeMap;

use roadtruth_evaluate::drive::{Consumer, Source, stream};
use roadtruth_evaluate::{EvalError, Topics};
use roadtruth_pipeline::engine::FrameTruth;
use roadtruth_pipeline::params::Params;
use roadtruth_recording::Payload;
use roadtruth_simulator::drive::{Params as SimParams, write_drive};
use roadtruth_simulator::output::Format;

/// Takes every frame as it comes out, with its image; counts them and the most images that
/// waited at once.
#[derive(Default)]
struct Counting {
    frames: usize,
    scored: usize,
    most_images: usize,
}

impl Consumer for Counting {
    fn frames(
        &mut self,
        ready: &mut Vec<FrameTruth>,
        images: &mut BTreeMap<u64, Payload>,
        _finished: bool,
    ) -> Result<(), EvalError> {
        self.most_images = self.most_images.max(images.len());
        for frame in ready.drain(..) {
            self.frames += 1;
            self.scored += usize::from(frame.truth.is_some() && frame.unscored.is_none());
            images.remove(&frame.index);
        }
        Ok(())
    }
}

#[test]
fn with_the_poses_read_ahead_no_scan_waits_for_its_look_ahead_and_frames_wait_a_few_sweeps() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sim = SimParams {
        seconds: 12.0,
        width: 320,
        height: 200,
        camera_hz: 10.0,
        ..SimParams::default()
    };
    let drive = dir.path().join("drive.mcap");
    write_drive(&sim, &drive, Format::Mcap, &mut |_| {}).expect("simulated");
    let params = Params::default();
    let source = Source::open(&drive, &Topics::default(), None, &params, None).expect("opens");
    let mut engine = source.engine(&params, true, false);
    assert!(engine.pose_lookahead_s() >= 4.0, "the drive has odometry");
    let mut counting = Counting::default();
    stream(&source, &mut engine, &[], None, &mut counting).expect("streams");

    let camera_hz = sim.camera_hz;
    assert!(
        counting.frames as f64 >= (sim.seconds - 1.0) * camera_hz,
        "every frame comes out: {}",
        counting.frames
    );
    assert!(
        counting.scored as f64 >= 0.8 * counting.frames as f64,
        "{} of {} scored",
        counting.scored,
        counting.frames
    );
    let (scans, frames) = engine.peak_waiting();
    // A scan is processed when it comes (one may wait while another message is handled).
    assert!(
        scans <= 2,
        "at most {scans} scans waited raw at once (the look-ahead is 40 sweeps)"
    );
    // A frame waits for its future scans and two sweeps more (7 sweeps of 0.1 s by default,
    // and one in hand); its image waits that, and while up to 5 frames are drawn.
    let sweeps = params.accumulate.future_scans as f64 + 3.0;
    let bound = (sweeps * 0.1 * camera_hz).ceil() as usize + 1;
    assert!(
        frames <= bound && counting.most_images <= bound + 5,
        "{frames} frames and {} images waited at once; at most {bound} frames wait {sweeps} \
         sweeps (with the look-ahead's 4 s: {})",
        counting.most_images,
        (4.0 * camera_hz) as usize
    );
}
