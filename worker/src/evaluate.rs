//! The `evaluate` job: the offline evaluation (`roadtruth-evaluate`) run for a stored
//! evaluation, its frames written to the database in batches as they come, overlays into the
//! object store, progress updated after every batch, and the summary stored at the end.
//!
//! The pipeline runs on its own thread pool (blocking work); this task only moves its frames
//! on, so the stream never waits for the database longer than a batch.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use bytes::Bytes;
use roadtruth_evaluate::{EvalError, EvalOptions, Event, FrameRecord};
use roadtruth_objects::ObjectKey;
use roadtruth_pipeline::params::Params;
use roadtruth_store::evaluations::Finished;
use roadtruth_store::{ClaimedJob, FrameRow};
use tokio::sync::mpsc;
use uuid::Uuid;

use crate::fetch::{self, Scratch};
use crate::job::Stop;
use crate::{JobError, Worker};

/// Frames waiting between the pipeline and the database writer (back-pressure beyond).
const CHANNEL_FRAMES: usize = 256;
/// A batch is written at least this often, however few frames it has.
const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// One finished frame on its way to the database.
struct Frame {
    row: FrameRow,
    index: u64,
    scored: bool,
    overlay: Option<Vec<u8>>,
}

/// Where an evaluation's overlay of frame `index` is stored.
#[must_use]
pub fn overlay_key(evaluation: Uuid, index: u64) -> String {
    format!("evaluations/{evaluation}/overlays/{index:06}.jpg")
}

/// A frame's record as a database row (the `frames.csv` fields).
#[must_use]
pub fn frame_row(record: &FrameRecord) -> FrameRow {
    record
        .fields()
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect()
}

pub(crate) async fn run(worker: &Worker, job: &ClaimedJob, stop: &Stop) -> Result<(), JobError> {
    let id = job.evaluation_id.ok_or_else(|| {
        JobError::Permanent(format!("evaluate job {} names no evaluation", job.id))
    })?;
    let store = &worker.store;
    let evaluation = store
        .evaluation(id)
        .await?
        .ok_or_else(|| gone("the row", id))?;
    let details = store
        .evaluation_details(id)
        .await?
        .ok_or_else(|| gone("the row", id))?;
    let recording = store
        .recording(evaluation.recording_id)
        .await?
        .ok_or_else(|| gone("the recording", id))?;
    let model = store
        .model(evaluation.model_id)
        .await?
        .ok_or_else(|| gone("the model", id))?;
    let params: Params = serde_json::from_value(details.params)
        .map_err(|e| JobError::Permanent(format!("the stored params are invalid: {e}")))?;

    let scratch = Scratch::create(&worker.config.scratch_dir, job)?;
    let path = fetch::recording(&worker.objects, &scratch, &recording).await?;
    let spec = fetch::model(&worker.objects, &scratch, &model).await?;
    let stored_summary = store
        .recording_details(recording.id)
        .await?
        .and_then(|(summary, _)| summary);
    // Sampled by distance or time, how many frames will be rows is known only at the end.
    let frames_total = stored_summary
        .as_ref()
        .and_then(camera_count)
        .and_then(|n| match &params.sample {
            s if s.keeps_every_frame() => Some(n),
            s if s.every_m == 0.0 && s.every_s == 0.0 => {
                let every = i64::try_from(s.every.max(1)).unwrap_or(i64::MAX);
                Some((n + every - 1) / every)
            }
            _ => None,
        });
    store.start_evaluation(id, frames_total).await?;

    let mut options = EvalOptions::new(spec);
    options.params = params;
    options.overlay_every = worker.config.overlay_every;
    options.runtime = worker.config.runtime.clone();
    options.cancel = Some(stop.flag());
    // The index job read the whole recording for its summary; reading it again would cost a
    // second pass over every chunk. An unreadable stored summary (an older version's) is
    // recomputed instead.
    options.summary = stored_summary.and_then(|value| known_summary(value, &recording));
    let (tx, mut rx) = mpsc::channel::<Frame>(CHANNEL_FRAMES);
    let recording_path = path.clone();
    let recording_name = recording.name.clone();
    // One past the last frame index seen (frame indices are sparse when sampled).
    let frames_end = std::sync::Arc::new(std::sync::atomic::AtomicI64::new(0));
    let frames_end_in = std::sync::Arc::clone(&frames_end);
    let recording_id = recording.id;
    // The stream runs on a blocking thread of its own, not on a rayon thread: it waits for
    // chunk decompression and frame batches that run on the (global) rayon pool, which the
    // jobs of this process share.
    let pipeline = tokio::task::spawn_blocking(move || {
        roadtruth_evaluate::evaluate(&recording_path, &options, &mut |event| {
            if let Event::Frame {
                record, overlay, ..
            } = event
            {
                let end = i64::try_from(record.index)
                    .unwrap_or(i64::MAX)
                    .saturating_add(1);
                frames_end_in.fetch_max(end, std::sync::atomic::Ordering::Relaxed);
                // A closed channel means the writer gave up; the stop flag ends the run.
                let _ = tx.blocking_send(Frame {
                    row: frame_row(record),
                    index: record.index,
                    scored: record.scores.is_some(),
                    overlay: overlay.map(<[u8]>::to_vec),
                });
            }
        })
        .map_err(|e| eval_error(&e, &recording_path, &recording_name, recording_id))
    });

    let written = write_frames(worker, id, &mut rx, stop).await;
    if written.is_err() {
        // Stop the pipeline before reporting; it checks the flag at every message.
        stop.flag().store(true, std::sync::atomic::Ordering::SeqCst);
    }
    drop(rx);
    let summary = pipeline
        .await
        .map_err(|e| JobError::Permanent(format!("the pipeline panicked: {e}")))?;
    let (done, scored) = written?;
    let mut summary = summary?;
    if stop.is_set() {
        return Err(JobError::Stopped);
    }
    summary.provenance.recording = format!("{} (sha256 {})", recording.name, recording.sha256);
    summary.provenance.model = format!("{} ({})", model.name, model.kind);
    let unscored = i64::try_from(summary.frames_total - summary.frames_scored).unwrap_or(i64::MAX);
    let skipped = i64::try_from(summary.messages_skipped).unwrap_or(i64::MAX);
    let provenance = serde_json::to_value(&summary.provenance)
        .map_err(|e| JobError::Permanent(format!("provenance: {e}")))?;
    let summary_json =
        serde_json::to_value(&summary).map_err(|e| JobError::Permanent(format!("summary: {e}")))?;
    let finished = Finished {
        frames_total: i64::try_from(summary.frames_total).unwrap_or(i64::MAX),
        frames_end: frames_end.load(std::sync::atomic::Ordering::Relaxed),
        frames_scored: i64::try_from(summary.frames_scored).unwrap_or(i64::MAX),
        warnings: unscored.saturating_add(skipped),
        summary: summary_json,
        provenance,
    };
    debug_assert_eq!(
        (done, scored),
        (finished.frames_total, finished.frames_scored)
    );
    if store.finish_evaluation(job, &finished).await? {
        Ok(())
    } else {
        Err(JobError::Stopped)
    }
}

/// Moves frames from the pipeline into the database a batch at a time; overlays go to the
/// object store first, so a row never names an overlay that is not stored. Returns the frames
/// written and how many were scored.
async fn write_frames(
    worker: &Worker,
    evaluation: Uuid,
    rx: &mut mpsc::Receiver<Frame>,
    stop: &Stop,
) -> Result<(i64, i64), JobError> {
    let batch_size = worker.config.batch_frames.max(1);
    let mut batch: Vec<FrameRow> = Vec::with_capacity(batch_size);
    let mut uploads = tokio::task::JoinSet::new();
    let (mut done, mut scored) = (0i64, 0i64);
    let mut last_flush = Instant::now();
    loop {
        // Wait for the next frame, but not past the next flush.
        let (frame, closed) = tokio::select! {
            f = rx.recv() => { let closed = f.is_none(); (f, closed) }
            () = tokio::time::sleep(FLUSH_EVERY) => (None, false),
        };
        if let Some(mut frame) = frame {
            if let Some(jpeg) = frame.overlay.take() {
                let key = overlay_key(evaluation, frame.index);
                let object = ObjectKey::new(key.clone())
                    .map_err(|e| JobError::Permanent(format!("overlay key {key}: {e}")))?;
                let objects = worker.objects.clone();
                uploads.spawn(async move { objects.put_bytes(&object, Bytes::from(jpeg)).await });
                frame
                    .row
                    .insert("overlay_key".into(), serde_json::Value::String(key));
            }
            done += 1;
            scored += i64::from(frame.scored);
            batch.push(frame.row);
        }
        let due = batch.len() >= batch_size || last_flush.elapsed() >= FLUSH_EVERY || closed;
        if due && !batch.is_empty() {
            while let Some(upload) = uploads.join_next().await {
                upload.map_err(|e| JobError::Transient(format!("overlay upload: {e}")))??;
            }
            write_batch(worker, evaluation, &batch).await?;
            worker
                .store
                .evaluation_progress(evaluation, done, scored)
                .await?;
            batch.clear();
            last_flush = Instant::now();
        }
        if closed || stop.is_set() {
            while let Some(upload) = uploads.join_next().await {
                upload.map_err(|e| JobError::Transient(format!("overlay upload: {e}")))??;
            }
            return Ok((done, scored));
        }
    }
}

/// Writes one batch, retrying while the database is away (a restart), for about a lease.
async fn write_batch(
    worker: &Worker,
    evaluation: Uuid,
    batch: &[FrameRow],
) -> Result<(), JobError> {
    let give_up = Instant::now() + worker.config.queue.lease;
    let mut wait = Duration::from_millis(200);
    loop {
        match worker.store.write_frames(evaluation, batch).await {
            Ok(_) => return Ok(()),
            Err(e) if e.is_transient() && Instant::now() < give_up => {
                tracing::warn!("writing frames failed ({e}); retrying in {wait:?}");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(Duration::from_secs(5));
            }
            Err(e) => return Err(e.into()),
        }
    }
}

fn gone(what: &'static str, evaluation: Uuid) -> JobError {
    JobError::Permanent(format!(
        "{what} of evaluation {evaluation} no longer exists"
    ))
}

/// The stored summary as the evaluation needs it, or `None` (recomputed then) when it does not
/// parse or describes another file than the one fetched.
fn known_summary(
    value: serde_json::Value,
    recording: &roadtruth_store::Recording,
) -> Option<roadtruth_recording::Summary> {
    match serde_json::from_value::<roadtruth_recording::Summary>(value) {
        Ok(summary) if i64::try_from(summary.size_bytes).ok() == Some(recording.size_bytes) => {
            Some(summary)
        }
        Ok(_) => None,
        Err(e) => {
            tracing::info!(recording = %recording.id, "the stored summary does not parse ({e}); reading it again");
            None
        }
    }
}

/// How many camera frames the indexed summary counted.
fn camera_count(summary: &serde_json::Value) -> Option<i64> {
    let camera = summary["roles"]["camera"]["image"].as_str()?;
    summary["topics"]
        .as_array()?
        .iter()
        .find(|t| t["name"].as_str() == Some(camera))
        .and_then(|t| t["count"].as_i64())
}

/// An evaluation's error as the job's error, in the service's terms (the API's fields, not the
/// CLI's flags).
fn eval_error(e: &EvalError, path: &std::path::Path, name: &str, recording: Uuid) -> JobError {
    let mut message = e.to_string().replace(&path.display().to_string(), name);
    if let EvalError::NoRole { .. } = e {
        // The service takes every role from the recording's indexed summary; there is no field
        // to name a topic instead.
        let _ = write!(
            message,
            " in the recording's indexed summary (`summary.roles` of GET /api/v1/recordings/{recording})"
        );
    }
    match e {
        EvalError::Cancelled => JobError::Stopped,
        EvalError::Recording(r) => crate::index::recording_error(r, path, name),
        // A missing runtime library is the machine's fault; another worker may have it.
        EvalError::Model(m) if m.is_environment() => JobError::Transient(message),
        EvalError::Output { .. } => JobError::Transient(message),
        EvalError::Model(_) | EvalError::Missing { .. } | EvalError::NoRole { .. } => {
            JobError::Permanent(message)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recording_of(size_bytes: i64) -> roadtruth_store::Recording {
        roadtruth_store::Recording {
            id: Uuid::nil(),
            name: "drive.mcap".into(),
            format: Some("mcap".into()),
            size_bytes,
            sha256: String::new(),
            object_key: "recordings/x".into(),
            is_folder: false,
            status: "indexed".into(),
            error: None,
            start_time: None,
            end_time: None,
            duration_s: None,
            tags: Vec::new(),
            conditions: serde_json::json!({}),
            owner: None,
            created_at: chrono::Utc::now(),
        }
    }

    #[test]
    fn the_index_jobs_summary_is_reused_as_the_evaluations_and_its_track_comes_from_the_same_pass()
    {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("drive.mcap");
        let params = roadtruth_simulator::drive::Params {
            seconds: 5.0,
            ..roadtruth_simulator::drive::Params::default()
        };
        roadtruth_simulator::drive::write_drive(
            &params,
            &path,
            roadtruth_simulator::output::Format::Mcap,
            &mut |_| {},
        )
        .expect("drive simulated");
        let indexed = crate::index::index_file(&path, "drive.mcap").expect("indexed");
        let size = i64::try_from(std::fs::metadata(&path).expect("size").len()).expect("size");

        // What the evaluation would compute itself, and what it gets from the stored JSON.
        let recording = roadtruth_recording::Recording::open(&path).expect("open");
        let own = roadtruth_recording::Summary::of(
            &recording,
            roadtruth_recording::summary::SummaryParams::default(),
        )
        .expect("summary");
        let reused = known_summary(indexed.summary.clone(), &recording_of(size))
            .expect("the stored summary is reused");
        assert_eq!(reused.topics, own.topics);
        assert_eq!(reused.roles, own.roles);
        assert_eq!(reused.message_count, own.message_count);
        // A summary of another file (another size) is not taken.
        assert!(known_summary(indexed.summary, &recording_of(size + 1)).is_none());

        // The track: the GNSS role's fixes, read in the summary's own pass.
        let gnss = own.roles.gnss.as_deref().expect("a GNSS topic");
        let fixes: Vec<(f64, f64)> = recording
            .messages(&recording.select(&[gnss]))
            .filter_map(|m| match m.expect("message").payload {
                roadtruth_recording::Payload::Gnss(f) => Some((f.longitude_deg, f.latitude_deg)),
                _ => None,
            })
            .collect();
        assert!(fixes.len() >= 4, "{} fixes", fixes.len());
        assert_eq!(indexed.track, crate::index::thin(&fixes));
    }
}
