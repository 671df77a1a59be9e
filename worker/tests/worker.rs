//! The worker against a real PostgreSQL + PostGIS and real object stores: results equal the
//! offline evaluation, the local and S3 stores give identical bytes, bad input fails its own
//! job, and retries end in `failed` with the error kept.

use std::path::{Path, PathBuf};
use std::time::Duration;

#[path = "../../tests/support/skip.rs"]
mod skip;

use roadtruth_evaluate::{EvalOptions, Event, Model as ModelSpec};
use roadtruth_objects::{ObjectKey, Objects};
use roadtruth_pipeline::params::Params;
use roadtruth_store::{QueueConfig, Store};
use roadtruth_worker::evaluate::frame_row;
use roadtruth_worker::submit;
use roadtruth_worker::{Outcome, Worker, WorkerConfig};
use serde_json::Value;
use sqlx::PgPool;

const TRUTH: &str = "/segmentation/truth";

/// A short simulated drive (5 Hz camera: 5 frames a second).
fn simulate(dir: &Path, seconds: f64, seed: u64) -> PathBuf {
    let path = dir.join(format!("drive-{seed}.mcap"));
    let params = roadtruth_simulator::drive::Params {
        seconds,
        seed,
        ..roadtruth_simulator::drive::Params::default()
    };
    roadtruth_simulator::drive::write_drive(
        &params,
        &path,
        roadtruth_simulator::output::Format::Mcap,
        &mut |_| {},
    )
    .expect("drive simulated");
    path
}

fn worker(store: &Store, objects: &Objects, scratch: &Path) -> Worker {
    let mut config = WorkerConfig::new(scratch.to_owned());
    config.queue = QueueConfig {
        lease: Duration::from_secs(30),
        backoff: Duration::from_millis(50),
        max_backoff: Duration::from_secs(1),
    };
    config.overlay_every = 2;
    Worker::new(store.clone(), objects.clone(), config)
}

/// Stores the drive with the truth model and runs its two jobs (index, evaluate).
async fn evaluate_in_service(
    store: &Store,
    objects: &Objects,
    drive: &Path,
    scratch: &Path,
) -> uuid::Uuid {
    let (recording, _) = submit::recording(store, objects, drive, None, &[])
        .await
        .expect("recording stored");
    let (model, _) = submit::model(store, objects, &ModelSpec::LabelTopic(TRUTH.into()), None)
        .await
        .expect("model stored");
    let (evaluation, _) = submit::evaluation(store, &recording, &model, &Params::default())
        .await
        .expect("evaluation queued");
    let worker = worker(store, objects, scratch);
    assert_eq!(
        worker.run_next().await.expect("claim"),
        Some(Outcome::Succeeded),
        "index"
    );
    assert_eq!(
        worker.run_next().await.expect("claim"),
        Some(Outcome::Succeeded),
        "evaluate"
    );
    assert_eq!(worker.run_next().await.expect("claim"), None);
    evaluation.id
}

/// Numbers equal up to the last bits jsonb may drop; everything else exactly.
fn same(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0),
        _ => a == b,
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_evaluation_by_the_worker_stores_exactly_what_offline_eval_computes(pool: PgPool) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let drive = tokio::task::spawn_blocking({
        let dir = tmp.path().to_owned();
        move || simulate(&dir, 6.0, 1)
    })
    .await
    .expect("simulated");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let id = evaluate_in_service(&store, &objects, &drive, &tmp.path().join("scratch")).await;

    let offline = tokio::task::spawn_blocking({
        let drive = drive.clone();
        move || {
            let mut rows = Vec::new();
            let options = EvalOptions::new(ModelSpec::LabelTopic(TRUTH.into()));
            let summary = roadtruth_evaluate::evaluate(&drive, &options, &mut |e| {
                if let Event::Frame { record, .. } = e {
                    rows.push(frame_row(record));
                }
            })
            .expect("offline evaluation");
            (rows, summary)
        }
    })
    .await
    .expect("offline");
    let (rows, summary) = offline;
    let stored = store.frames(id, None, 100_000).await.expect("frames");
    assert_eq!(stored.len(), rows.len());
    assert!(rows.len() >= 25, "{} frames", rows.len());
    for (s, o) in stored.iter().zip(&rows) {
        for (k, v) in o {
            assert!(
                same(&s[k], v),
                "frame {} field {k}: stored {} offline {v}",
                o["frame_index"],
                s[k]
            );
        }
        let index = o["frame_index"].as_u64().expect("index");
        if index % 2 == 0 {
            let key = s["overlay_key"]
                .as_str()
                .expect("an overlay on every 2nd frame");
            let jpeg = objects
                .get_bytes(&ObjectKey::new(key).expect("key"))
                .await
                .expect("overlay stored");
            assert_eq!(&jpeg[..2], &[0xFF, 0xD8], "a JPEG");
        } else {
            assert!(s["overlay_key"].is_null());
        }
    }
    let e = store.evaluation(id).await.expect("get").expect("exists");
    assert_eq!(e.status, "succeeded");
    assert_eq!(e.frames_done, rows.len() as i64);
    assert_eq!(e.frames_total, Some(rows.len() as i64));
    let details = store
        .evaluation_details(id)
        .await
        .expect("details")
        .expect("row");
    let stored_summary = details.summary.expect("summary");
    assert!(same(
        &stored_summary["mean_validation_pct"],
        &serde_json::json!(summary.mean_validation_pct)
    ));
    assert_eq!(
        stored_summary["frames_scored"],
        serde_json::json!(summary.frames_scored)
    );
    assert_eq!(
        details.provenance.expect("provenance")["calibration_hash"],
        serde_json::json!(summary.provenance.calibration_hash)
    );
}

/// Frames, overlays and summary of an evaluation, with what names the evaluation removed.
async fn results(
    store: &Store,
    objects: &Objects,
    id: uuid::Uuid,
) -> (Vec<Value>, Vec<Vec<u8>>, Value) {
    let mut frames = store.frames(id, None, 100_000).await.expect("frames");
    let mut overlays = Vec::new();
    for f in &mut frames {
        if let Some(key) = f["overlay_key"].as_str() {
            overlays.push(
                objects
                    .get_bytes(&ObjectKey::new(key).expect("key"))
                    .await
                    .expect("overlay")
                    .to_vec(),
            );
        }
        f["overlay_key"] = Value::Null;
    }
    let summary = store
        .evaluation_details(id)
        .await
        .expect("details")
        .expect("row")
        .summary
        .expect("summary");
    (frames, overlays, summary)
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn the_same_evaluation_on_a_local_directory_and_on_s3_gives_identical_results(pool: PgPool) {
    let Some(moto) = roadtruth_objects::moto::MotoServer::start().expect("moto") else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let drive = tokio::task::spawn_blocking({
        let dir = tmp.path().to_owned();
        move || simulate(&dir, 5.0, 2)
    })
    .await
    .expect("simulated");
    let store = Store::from_pool(pool);
    let local =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("local");
    let id = evaluate_in_service(&store, &local, &drive, &tmp.path().join("scratch-a")).await;
    let on_disk = results(&store, &local, id).await;
    // The same content again would be the same recording: remove it (and its evaluation).
    sqlx::query("DELETE FROM recordings")
        .execute(store.pool())
        .await
        .expect("cleared");

    let s3 = moto
        .objects(&moto.url(roadtruth_objects::moto::BUCKET))
        .expect("s3");
    assert!(
        s3.local_path(&ObjectKey::new("x").expect("key")).is_none(),
        "really remote"
    );
    let id = evaluate_in_service(&store, &s3, &drive, &tmp.path().join("scratch-b")).await;
    let in_s3 = results(&store, &s3, id).await;
    let listed = s3
        .list(&ObjectKey::new("recordings").expect("key"))
        .await
        .expect("list");
    assert_eq!(listed.len(), 1, "the recording is in the bucket");
    assert_eq!(on_disk.0, in_s3.0, "frame rows");
    assert!(!on_disk.1.is_empty());
    assert_eq!(on_disk.1, in_s3.1, "overlay bytes");
    assert_eq!(on_disk.2, in_s3.2, "summaries");
    assert!(
        std::fs::read_dir(tmp.path().join("scratch-b"))
            .expect("scratch")
            .next()
            .is_none(),
        "downloads removed after the jobs"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_corrupt_recording_fails_its_index_job_with_the_readers_error_and_changes_nothing_else(
    pool: PgPool,
) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let bad = tmp.path().join("bad.bag");
    let mut bytes = b"#ROSBAG V2.0\n".to_vec();
    bytes.extend((0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
    std::fs::write(&bad, &bytes).expect("bad bag");
    let (recording, _) = submit::recording(&store, &objects, &bad, None, &[])
        .await
        .expect("stored");
    let worker = worker(&store, &objects, &tmp.path().join("scratch"));
    let outcome = worker.run_next().await.expect("claim").expect("a job");
    let Outcome::Failed { error, retrying } = outcome else {
        panic!("expected a failure, got {outcome:?}");
    };
    assert!(!retrying, "bad content is not retried");
    assert!(
        error.starts_with("bad.bag: "),
        "names the recording, not a local path: {error}"
    );
    assert!(
        !error.contains(&tmp.path().display().to_string()),
        "{error}"
    );
    let r = store
        .recording(recording.id)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(r.status, "failed");
    assert_eq!(r.error.as_deref(), Some(error.as_str()));
    let jobs = store.jobs_of(Some(recording.id), None).await.expect("jobs");
    assert_eq!(jobs.len(), 1);
    assert_eq!(jobs[0].attempts, 1);
    assert_eq!(
        store.job_counts().await.expect("counts"),
        vec![("failed".to_owned(), 1)]
    );
    assert_eq!(
        store
            .frames(uuid::Uuid::nil(), None, 10)
            .await
            .expect("frames")
            .len(),
        0
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_recording_whose_object_is_missing_is_retried_three_times_then_failed_with_the_error(
    pool: PgPool,
) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let file = tmp.path().join("drive.bag");
    std::fs::write(&file, b"placeholder, removed below").expect("file");
    let (recording, _) = submit::recording(&store, &objects, &file, None, &[])
        .await
        .expect("stored");
    objects
        .delete_prefix(&ObjectKey::new(recording.object_key.clone()).expect("key"))
        .await
        .expect("object removed");
    let worker = worker(&store, &objects, &tmp.path().join("scratch"));
    let mut outcomes = Vec::new();
    for _ in 0..10 {
        match worker.run_next().await.expect("claim") {
            Some(o) => outcomes.push(o),
            None if outcomes.len() >= 3 => break,
            None => tokio::time::sleep(Duration::from_millis(60)).await,
        }
    }
    let retrying: Vec<bool> = outcomes
        .iter()
        .map(|o| matches!(o, Outcome::Failed { retrying: true, .. }))
        .collect();
    assert_eq!(retrying, vec![true, true, false], "{outcomes:?}");
    let job = &store.jobs_of(Some(recording.id), None).await.expect("jobs")[0];
    assert_eq!(
        (job.attempts, job.status),
        (3, roadtruth_store::JobStatus::Failed)
    );
    let error = job.last_error.clone().expect("error kept");
    assert!(error.contains("is not in the object store"), "{error}");
    let r = store
        .recording(recording.id)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(
        (r.status.as_str(), r.error.as_deref()),
        ("failed", Some(error.as_str()))
    );
}

fn shared_kitti() -> Option<PathBuf> {
    let root = std::env::var_os("ROADTRUTH_SHARED_DATA").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"),
        PathBuf::from,
    );
    let drive = root.join("kitti/raw/2011_09_26_drive_0052_sync");
    if drive.is_dir() {
        Some(drive)
    } else {
        skip::skip_or_fail(format_args!("{} is absent", drive.display()));
        None
    }
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).expect("copy");
        }
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_folder_recording_with_a_broken_image_succeeds_with_that_frame_unscored_and_counted(
    pool: PgPool,
) {
    let Some(kitti) = shared_kitti() else { return };
    let tmp = tempfile::tempdir().expect("tempdir");
    let copy = tmp.path().join("2011_09_26_drive_0052_sync");
    copy_tree(&kitti, &copy);
    std::fs::write(copy.join("image_02/data/0000000003.png"), b"not a png").expect("broken image");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let (recording, _) = submit::recording(&store, &objects, &copy, None, &[])
        .await
        .expect("stored");
    assert!(recording.is_folder);
    // A label folder calling the lower half of every image road (what matters here is which
    // frames score, not how well).
    let labels = tmp.path().join("labels");
    std::fs::create_dir_all(&labels).expect("labels");
    for i in 0..9 {
        let png = image::GrayImage::from_fn(124, 38, |_, y| image::Luma([u8::from(y < 19)]));
        png.save(labels.join(format!("{i:010}.png")))
            .expect("label png");
    }
    let (model, _) = submit::model(&store, &objects, &ModelSpec::LabelDir(labels), None)
        .await
        .expect("model");
    let (evaluation, _) = submit::evaluation(&store, &recording, &model, &Params::default())
        .await
        .expect("queued");
    let worker = worker(&store, &objects, &tmp.path().join("scratch"));
    assert_eq!(
        worker.run_next().await.expect("claim"),
        Some(Outcome::Succeeded)
    );
    let outcome = worker.run_next().await.expect("claim");
    assert_eq!(outcome, Some(Outcome::Succeeded));
    let e = store
        .evaluation(evaluation.id)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(e.status, "succeeded");
    let frames = store
        .frames(evaluation.id, None, 100)
        .await
        .expect("frames");
    assert_eq!(frames.len(), 9);
    assert_eq!(frames[3]["unscored_reason"], "no_image");
    assert!(e.warnings >= 1, "warnings {}", e.warnings);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_sampled_evaluation_stores_a_frame_per_2_m_and_one_in_a_10_s_stop(pool: PgPool) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut sim = roadtruth_simulator::drive::Params {
        seconds: 32.0,
        width: 320,
        height: 200,
        camera_hz: 10.0,
        moving_car: false,
        ..roadtruth_simulator::drive::Params::default()
    };
    sim.driving.stop_s = 10.0;
    let drive = tmp.path().join("stop.mcap");
    tokio::task::spawn_blocking({
        let (sim, drive) = (sim.clone(), drive.clone());
        move || {
            roadtruth_simulator::drive::write_drive(
                &sim,
                &drive,
                roadtruth_simulator::output::Format::Mcap,
                &mut |_| {},
            )
        }
    })
    .await
    .expect("joined")
    .expect("simulated");
    let plan = roadtruth_simulator::drive::Simulator::new(sim.clone()).expect("plan");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let (recording, _) = submit::recording(&store, &objects, &drive, None, &[])
        .await
        .expect("recording stored");
    let (model, _) = submit::model(&store, &objects, &ModelSpec::LabelTopic(TRUTH.into()), None)
        .await
        .expect("model stored");
    // What `POST /evaluations {"sampling": {"every_m": 2}}` stores.
    let mut params = Params::default();
    params.sample.every_m = 2.0;
    let (evaluation, _) = submit::evaluation(&store, &recording, &model, &params)
        .await
        .expect("evaluation queued");
    let worker = worker(&store, &objects, &tmp.path().join("scratch"));
    for job in ["index", "evaluate"] {
        assert_eq!(
            worker.run_next().await.expect("claim"),
            Some(Outcome::Succeeded),
            "{job}"
        );
    }
    let rows = store
        .frames(evaluation.id, None, 100_000)
        .await
        .expect("frames");
    let summary = store
        .evaluation_details(evaluation.id)
        .await
        .expect("details")
        .expect("row")
        .summary
        .expect("summary");
    assert_eq!(
        summary["sampling"]["frames_kept"].as_u64(),
        Some(rows.len() as u64),
        "{}",
        summary["sampling"]
    );
    let t: Vec<f64> = rows
        .iter()
        .map(|r| (r["stamp_ns"].as_i64().expect("stamp") - sim.start_unix_ns) as f64 * 1e-9)
        .collect();
    let stopped: Vec<f64> = (100..3200)
        .map(|i| f64::from(i) * 0.01)
        .filter(|&t| plan.trajectory.state(t).speed_m_s == 0.0)
        .collect();
    let stop = stopped[0]..=stopped[stopped.len() - 1];
    assert_eq!(
        t.iter().filter(|t| stop.contains(t)).count(),
        1,
        "one frame in the stop"
    );
    let arc: Vec<f64> = t
        .iter()
        .filter(|t| !stop.contains(t))
        .map(|&t| plan.trajectory.state(t).s_m)
        .collect();
    let distance = arc[arc.len() - 1] - arc[0];
    let intervals = (arc.len() - 1) as f64;
    assert!(
        (intervals - distance / 2.0).abs() <= 0.1 * distance / 2.0,
        "{intervals} intervals over {distance:.1} m"
    );
    let e = store
        .evaluation(evaluation.id)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(e.frames_done, rows.len() as i64);
}

/// Stores `drive` with a label-topic model of `topic`, runs its index job and then its
/// evaluate job; returns the evaluation and the evaluate job's outcome.
async fn evaluate_topic(
    store: &Store,
    objects: &Objects,
    drive: &Path,
    topic: &str,
    scratch: &Path,
) -> (uuid::Uuid, Outcome) {
    let (recording, _) = submit::recording(store, objects, drive, None, &[])
        .await
        .expect("recording stored");
    let (model, _) = submit::model(store, objects, &ModelSpec::LabelTopic(topic.into()), None)
        .await
        .expect("model stored");
    let (evaluation, _) = submit::evaluation(store, &recording, &model, &Params::default())
        .await
        .expect("evaluation queued");
    let worker = worker(store, objects, scratch);
    assert_eq!(
        worker.run_next().await.expect("claim"),
        Some(Outcome::Succeeded),
        "index"
    );
    let outcome = worker.run_next().await.expect("claim").expect("a job");
    (evaluation.id, outcome)
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_label_topic_the_recording_lacks_fails_its_evaluation_at_once_naming_the_topics(
    pool: PgPool,
) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let drive = tokio::task::spawn_blocking({
        let dir = tmp.path().to_owned();
        move || simulate(&dir, 2.0, 3)
    })
    .await
    .expect("simulated");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let (id, outcome) = evaluate_topic(
        &store,
        &objects,
        &drive,
        "/segmentation/shadowblind",
        &tmp.path().join("scratch"),
    )
    .await;
    let Outcome::Failed { error, retrying } = outcome else {
        panic!("a typo must fail the evaluation, got {outcome:?}");
    };
    assert!(!retrying, "bad input is not retried");
    assert!(
        error.contains("label topic /segmentation/shadowblind is not in the recording")
            && error.contains("/segmentation/truth")
            && error.contains("did you mean /segmentation/shadow_blind?"),
        "{error}"
    );
    let e = store.evaluation(id).await.expect("get").expect("exists");
    assert_eq!(e.status, "failed");
    assert_eq!(e.error.as_deref(), Some(error.as_str()));
    assert_eq!(store.frames(id, None, 10).await.expect("frames").len(), 0);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_recording_without_a_lidar_topic_fails_naming_the_api_field_not_a_cli_flag(pool: PgPool) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let drive = tokio::task::spawn_blocking({
        let dir = tmp.path().to_owned();
        move || simulate(&dir, 2.0, 4)
    })
    .await
    .expect("simulated");
    // Cut short before its first cloud: it indexes (a truncated MCAP is read linearly) but
    // has no lidar.
    let bytes = std::fs::read(&drive).expect("read");
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..4096.min(bytes.len())]).expect("write");
    let store = Store::from_pool(pool);
    let objects =
        Objects::from_url(&tmp.path().join("objects").display().to_string()).expect("objects");
    let (_, outcome) =
        evaluate_topic(&store, &objects, &cut, TRUTH, &tmp.path().join("scratch")).await;
    let Outcome::Failed { error, retrying } = outcome else {
        panic!("expected a failure, got {outcome:?}");
    };
    assert!(!retrying);
    assert!(
        error.contains("no lidar topic found") && error.contains("summary.roles"),
        "{error}"
    );
    assert!(
        !error.contains("--"),
        "no CLI flag in a service error: {error}"
    );
}
