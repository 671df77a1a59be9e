//! The `index` job: read a new recording once, store its summary (the same one `roadtruth
//! inspect` prints) and its GNSS track.

use std::collections::BTreeMap;
use std::path::Path;

use roadtruth_recording::summary::SummaryParams;
use roadtruth_recording::{Recording, RecordingError, Summary};
use roadtruth_store::ClaimedJob;
use roadtruth_store::recordings::Indexed;

use crate::fetch::{self, Scratch};
use crate::job::Stop;
use crate::{JobError, Worker};

/// Track points closer than this to the previous one are dropped (m).
pub const TRACK_SPACING_M: f64 = 2.0;
/// At most this many track points are kept (spacing grows on longer drives).
pub const MAX_TRACK_POINTS: usize = 20_000;

pub(crate) async fn run(worker: &Worker, job: &ClaimedJob, stop: &Stop) -> Result<(), JobError> {
    let id = job
        .recording_id
        .ok_or_else(|| JobError::Permanent(format!("index job {} names no recording", job.id)))?;
    let store = &worker.store;
    let recording = store
        .recording(id)
        .await?
        .ok_or_else(|| JobError::Permanent(format!("recording {id} no longer exists")))?;
    store.set_recording_indexing(id).await?;
    let scratch = Scratch::create(&worker.config.scratch_dir, job)?;
    let path = fetch::recording(&worker.objects, &scratch, &recording).await?;
    let name = recording.name.clone();
    let indexed = tokio::task::spawn_blocking(move || index_file(&path, &name))
        .await
        .map_err(|e| JobError::Permanent(format!("indexing panicked: {e}")))??;
    if stop.is_set() {
        return Err(JobError::Stopped);
    }
    if store.finish_index(job, &indexed).await? {
        Ok(())
    } else {
        Err(JobError::Stopped)
    }
}

/// A reader's error as the job's error: bad content is permanent, an unreadable file may pass.
/// The local path (a scratch folder or the object store's) is replaced by the recording's name.
pub(crate) fn recording_error(e: &RecordingError, path: &Path, name: &str) -> JobError {
    let message = e.to_string().replace(&path.display().to_string(), name);
    match e {
        RecordingError::Io { .. } => JobError::Transient(message),
        _ => JobError::Permanent(message),
    }
}

/// Reads the whole recording: summary, counts, warnings, and the GNSS track.
pub fn index_file(path: &Path, name: &str) -> Result<Indexed, JobError> {
    let recording = Recording::open(path).map_err(|e| recording_error(&e, path, name))?;
    let params = SummaryParams {
        max_seconds: None,
        ..SummaryParams::default()
    };
    // One pass: the summary decodes every GNSS fix anyway; keep them by topic, and take the
    // track from the topic the summary then names as the GNSS role.
    let mut fixes: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let summary = Summary::of_with(&recording, params, &mut |_| {}, &mut |topic, fix| {
        if fix.status != roadtruth_types::FixStatus::NoFix
            && fix.latitude_deg.is_finite()
            && fix.longitude_deg.is_finite()
        {
            fixes
                .entry(topic.to_owned())
                .or_default()
                .push((fix.longitude_deg, fix.latitude_deg));
        }
    })
    .map_err(|e| recording_error(&e, path, name))?;
    let track = summary
        .roles
        .gnss
        .as_deref()
        .and_then(|gnss| fixes.remove(gnss))
        .unwrap_or_default();
    let mut value = serde_json::to_value(&summary)
        .map_err(|e| JobError::Permanent(format!("summary of {name}: {e}")))?;
    value["path"] = serde_json::Value::String(name.to_owned());
    Ok(Indexed {
        format: summary.format.clone(),
        summary: value,
        track: thin(&track),
        start_ns: summary.start_ns,
        end_ns: summary.end_ns,
        duration_s: summary.duration_s,
    })
}

/// Keeps points at least [`TRACK_SPACING_M`] apart, and at most [`MAX_TRACK_POINTS`].
pub(crate) fn thin(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut spacing = TRACK_SPACING_M;
    loop {
        let mut kept: Vec<(f64, f64)> = Vec::new();
        for &p in points {
            let far = kept.last().is_none_or(|&q| metres_between(p, q) >= spacing);
            if far {
                kept.push(p);
            }
        }
        if let (Some(&last), Some(&kept_last)) = (points.last(), kept.last())
            && last != kept_last
        {
            kept.push(last);
        }
        if kept.len() <= MAX_TRACK_POINTS {
            return kept;
        }
        spacing *= 2.0;
    }
}

/// Equirectangular distance between (lon, lat) points, good to a fraction of a percent at
/// these spacings.
fn metres_between(a: (f64, f64), b: (f64, f64)) -> f64 {
    const EARTH_RADIUS_M: f64 = 6_371_008.8;
    let lat = (0.5 * (a.1 + b.1)).to_radians();
    let dx = (a.0 - b.0).to_radians() * lat.cos();
    let dy = (a.1 - b.1).to_radians();
    EARTH_RADIUS_M * dx.hypot(dy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_keeps_points_two_metres_apart_and_its_last_point() {
        // Steps of 1.0008 m north (9e-6° of latitude).
        let points: Vec<(f64, f64)> = (0..=10)
            .map(|i| (151.0, -33.0 + f64::from(i) * 9.0e-6))
            .collect();
        let kept = thin(&points);
        assert_eq!(kept.len(), 6, "{kept:?}");
        assert_eq!(kept.first(), points.first());
        assert_eq!(kept.last(), points.last());
    }
}
