//! The exported labels of a 60 s simulated drive against the evaluation and against the
//! simulator's exact truth (every lidar point and every pixel labelled).

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use roadtruth_evaluate::{EvalOptions, Event, FrameRecord, evaluate};
use roadtruth_labels::{DatasetCard, FrameOutcome, LabelOptions, export};
use roadtruth_recording::{Payload, Recording};
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params as SimParams, write_drive};
use roadtruth_simulator::output::Format;

/// The 60 s drive, simulated once per test run (the same file and protocol as
/// crates/evaluate/tests/simulated.rs): the first test to get here writes it into the target's
/// temp dir, the others wait for it. `ROADTRUTH_TEST_DRIVE` names an existing drive instead.
fn drive() -> &'static Path {
    static DRIVE: OnceLock<PathBuf> = OnceLock::new();
    DRIVE.get_or_init(|| {
        if let Some(p) = std::env::var_os("ROADTRUTH_TEST_DRIVE") {
            return PathBuf::from(p);
        }
        let run = std::os::unix::process::parent_id();
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
        let path = dir.join(format!("simulated-60s-{run}.mcap"));
        let lock = dir.join(format!("simulated-60s-{run}.lock"));
        for _ in 0..600 {
            if path.is_file() {
                return path;
            }
            if std::fs::File::create_new(&lock).is_ok() {
                let partial = dir.join(format!(
                    "simulated-60s-seed1.{}.partial",
                    std::process::id()
                ));
                let params = SimParams {
                    seconds: 60.0,
                    ..SimParams::default()
                };
                write_drive(&params, &partial, Format::Mcap, &mut |_| {}).expect("simulated");
                std::fs::rename(&partial, &path).expect("in place");
                let _ = std::fs::remove_file(&lock);
                return path;
            }
            std::thread::sleep(std::time::Duration::from_millis(500));
        }
        panic!(
            "timed out waiting for {} (remove {} if a run was killed)",
            path.display(),
            lock.display()
        );
    })
}

fn export_drive(points: bool) -> (tempfile::TempDir, PathBuf, DatasetCard, Vec<FrameOutcome>) {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("dataset");
    let options = LabelOptions {
        points,
        ..LabelOptions::new(out.clone())
    };
    let mut frames = Vec::new();
    let card = export(drive(), &options, &mut |f| frames.push(f.clone())).expect("exported");
    (tmp, out, card, frames)
}

fn eval_records(model: &str) -> (usize, BTreeMap<u64, FrameRecord>) {
    let options = EvalOptions::new(model.parse().expect("model"));
    let mut records = BTreeMap::new();
    let summary = evaluate(drive(), &options, &mut |e| {
        if let Event::Frame { record, .. } = e {
            records.insert(record.index, record.clone());
        }
    })
    .expect("evaluated");
    (summary.frames_total, records)
}

#[test]
fn exported_labels_read_back_as_a_model_score_100_pct_and_count_the_evaluations_truth_pixels() {
    let (_tmp, out, card, frames) = export_drive(false);
    let (total, exact) = eval_records("label-topic:/segmentation/truth");
    assert_eq!(card.frames_total as usize, total, "the same frames as eval");
    assert!(card.frames_written > 100, "{card:?}");

    let written: Vec<&FrameOutcome> = frames.iter().filter(|f| f.skipped.is_none()).collect();
    assert_eq!(written.len() as u64, card.frames_written);
    // Written exactly where the evaluation with the exact labels scores, with its truth's
    // pixel counts.
    let scored: Vec<u64> = exact
        .values()
        .filter(|r| r.scores.is_some())
        .map(|r| r.index)
        .collect();
    assert_eq!(
        written.iter().map(|f| f.index).collect::<Vec<_>>(),
        scored,
        "frames written vs frames eval scored"
    );
    for f in &written {
        let r = &exact[&f.index];
        let p = f.pixels.expect("pixel counts");
        assert_eq!(
            (p.road as usize, p.non_road as usize),
            (r.quality.lidar_road_pixels, r.quality.lidar_non_road_pixels),
            "frame {}",
            f.index
        );
    }
    for f in frames.iter().filter(|f| f.skipped.is_some()) {
        assert_eq!(
            f.skipped,
            exact[&f.index]
                .unscored
                .map(roadtruth_pipeline::score::Unscored::as_str),
            "frame {}: skipped for the reason eval leaves it unscored",
            f.index
        );
    }

    // The labels as a model: they agree with themselves on every scored frame.
    let (_, own) = eval_records(&format!("label-dir:{}", out.join("labels").display()));
    let own_scored: Vec<&FrameRecord> = own.values().filter(|r| r.scores.is_some()).collect();
    assert_eq!(own_scored.len() as u64, card.frames_written);
    for r in &own_scored {
        assert_eq!(r.validation_pct(), Some(100.0), "frame {}", r.index);
    }
    let sum = |f: fn(&FrameRecord) -> usize| own_scored.iter().map(|r| f(r)).sum::<usize>();
    assert_eq!(
        card.label_pixels.road as usize,
        sum(|r| r.quality.lidar_road_pixels)
    );
    assert_eq!(
        card.label_pixels.non_road as usize,
        sum(|r| r.quality.lidar_non_road_pixels)
    );
    println!(
        "{} frames, {} written, {} scored by their own labels at 100 %, road px {}, non-road px {}",
        card.frames_total,
        card.frames_written,
        own_scored.len(),
        card.label_pixels.road,
        card.label_pixels.non_road
    );
}

fn read_u32(path: &Path) -> Vec<u32> {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

#[test]
fn on_the_60s_drive_exported_point_labels_agree_with_the_simulators_point_truth() {
    let (_tmp, out, card, frames) = export_drive(true);
    // The simulator's class of every point, by scan stamp.
    let recording = Recording::open(drive()).expect("recording");
    let selected = recording.select(&["/lidar/truth"]);
    let mut truth: HashMap<i64, Vec<u8>> = HashMap::new();
    for m in recording.messages(&selected) {
        if let Payload::PointCloud(c) = m.expect("message").payload {
            truth.insert(
                c.stamp.ns(),
                c.points.iter().map(|p| p.intensity as u8).collect(),
            );
        }
    }
    let (road, sidewalk) = (Class::Road.id(), Class::Sidewalk.id());
    // labelled 40 / of which road; labelled 48 / of which sidewalk or curb.
    let mut counts = [0usize; 4];
    let mut scans = 0usize;
    let mut seen = std::collections::HashSet::new();
    for f in frames.iter().filter(|f| f.skipped.is_none()) {
        let stamp = f.reference_scan_stamp_ns.expect("reference stamp");
        if !seen.insert(stamp) {
            continue;
        }
        let classes = truth
            .get(&stamp)
            .expect("a truth cloud for the reference scan");
        let name = format!("{:010}", f.index);
        let labels = read_u32(&out.join(format!("points/lidar/{name}.label")));
        let bin = std::fs::metadata(out.join(format!("points/lidar/{name}.bin")))
            .expect("bin")
            .len();
        assert_eq!(
            labels.len(),
            classes.len(),
            "frame {}: one label per point",
            f.index
        );
        assert_eq!(bin, 16 * labels.len() as u64);
        let camera = read_u32(&out.join(format!("points/camera/{name}.label")));
        assert_eq!(camera.len(), f.points_camera);
        assert!(camera.iter().all(|l| [0, 40, 48].contains(l)));
        scans += 1;
        for (l, c) in labels.iter().zip(classes) {
            match l & 0xFFFF {
                40 => {
                    counts[0] += 1;
                    counts[1] += usize::from(*c == road);
                }
                48 => {
                    counts[2] += 1;
                    counts[3] += usize::from(*c == sidewalk);
                }
                0 => {}
                other => panic!("frame {}: label {other} is not 0, 40 or 48", f.index),
            }
        }
    }
    let road_precision = counts[1] as f64 / counts[0] as f64 * 100.0;
    let curb_precision = counts[3] as f64 / counts[2] as f64 * 100.0;
    println!(
        "{scans} reference scans of {} frames written: {} points labelled road, {road_precision:.3} % road in truth; {} labelled curb/sidewalk, {curb_precision:.2} % sidewalk/curb in truth; camera-frame points {}",
        card.frames_written, counts[0], counts[2], card.points_camera
    );
    assert!(scans > 100);
    assert!(
        counts[2] > 1000,
        "too few curb labels to judge: {}",
        counts[2]
    );
    assert!(
        road_precision >= 99.0,
        "road precision {road_precision:.3} %"
    );
    assert!(
        curb_precision >= 90.0,
        "curb precision {curb_precision:.2} %"
    );
}
