//! Frames per second of the pipeline alone (decode to scores, no inference) and its memory over
//! a drive: runs [`evaluate`] on a recording with the label images inside it as the model
//! (`label-topic:/segmentation/truth` by default), no output folder, no overlays, default params
//! (20 past + 5 future scans). Prints one JSON line: frames, scored, scans, seconds,
//! frames_per_s, peak RSS (`VmHWM`) and `VmRSS` / `RssAnon` / `RssFile` samples every
//! `--sample-every` frames, so "flat memory" can be read off the first, middle and last samples.
//!
//! `--phases` first times, on the same recording, the parts `evaluate` is made of that can be
//! timed from outside: opening + the `Summary` pass, and one read-and-decode pass over the
//! topics the evaluation reads (per topic). The rest of the evaluation's time is the engine,
//! label-to-mask, scoring and conditions.
//!
//! `cargo run --release -p roadtruth-evaluate --example bench_pipeline -- DRIVE [--phases]
//! [--sample-every N] [--model SPEC]`
#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use roadtruth_evaluate::{EvalOptions, Event, evaluate};
use roadtruth_pipeline::Params;
use roadtruth_recording::summary::SummaryParams;
use roadtruth_recording::{Recording, Summary};
use serde_json::json;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut drive = None;
    let mut phases = false;
    let mut sample_every = 100u64;
    let mut model = "label-topic:/segmentation/truth".to_owned();
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--phases" => phases = true,
            "--sample-every" => {
                sample_every = args.next().ok_or("--sample-every needs N")?.parse()?;
            }
            "--model" => model = args.next().ok_or("--model needs a spec")?,
            _ if drive.is_none() => drive = Some(arg),
            _ => return Err(format!("unexpected argument {arg}").into()),
        }
    }
    let drive =
        drive.ok_or("usage: bench_pipeline DRIVE [--phases] [--sample-every N] [--model SPEC]")?;
    let path = Path::new(&drive);
    let sample_every = sample_every.max(1);

    let phase_report = if phases {
        Some(time_phases(path, &model)?)
    } else {
        None
    };

    let options = EvalOptions {
        params: Params::default(),
        use_odometry: true,
        ..EvalOptions::new(model.parse()?)
    };
    let mut frames = 0u64;
    let mut scored = 0u64;
    let mut samples = Vec::new();
    let mut first_frame_s = None;
    let began = Instant::now();
    samples.push(sample(0, began.elapsed()));
    let summary = evaluate(path, &options, &mut |event| match event {
        Event::Started { .. } => {}
        Event::Frame { record, .. } => {
            frames += 1;
            if record.scores.is_some() {
                scored += 1;
            }
            if frames == 1 {
                first_frame_s = Some(began.elapsed().as_secs_f64());
            }
            if frames.is_multiple_of(sample_every) {
                samples.push(sample(frames, began.elapsed()));
            }
        }
    })?;
    let seconds = began.elapsed().as_secs_f64();
    let main_cpu_s = cpu_seconds("/proc/thread-self/stat");
    let process_cpu_s = cpu_seconds("/proc/self/stat");
    samples.push(sample(frames, began.elapsed()));
    // The evaluation's own summary covers its first seconds only; the counts of the whole
    // drive come from a full summary, read after the clock stopped.
    let (expected, scans) = drive_counts(path)?;

    let rss: Vec<u64> = samples.iter().map(|s| s.vm_rss_kb).collect();
    let pick = |i: usize| samples.get(i).map(Sample::json);
    let line = json!({
        "drive": drive,
        "model": model,
        "frames": frames,
        "frames_expected": expected,
        "scored": scored,
        "scans": scans,
        "seconds": seconds,
        "frames_per_s": frames as f64 / seconds,
        "first_frame_s": first_frame_s,
        "main_thread_cpu_s": main_cpu_s,
        "process_cpu_s": process_cpu_s,
        "frames_per_main_thread_cpu_s": main_cpu_s.map(|c| frames as f64 / c),
        "mean_validation_pct": summary.mean_validation_pct,
        "frames_scored_by_summary": summary.frames_scored,
        "vm_hwm_kb": status_kb("VmHWM:"),
        "rss_samples": samples.len(),
        "rss_first": pick(0),
        "rss_middle": pick(samples.len() / 2),
        "rss_last": pick(samples.len().saturating_sub(1)),
        "rss_max_kb": rss.iter().max(),
        "rss_anon_max_kb": samples.iter().map(|s| s.rss_anon_kb).max(),
        "rss_series_kb": rss,
        "phases": phase_report,
    });
    println!("{line}");
    Ok(())
}

/// Camera frames and lidar scans of the whole drive.
fn drive_counts(path: &Path) -> Result<(u64, u64), Box<dyn std::error::Error>> {
    let summary = Summary::of(&Recording::open(path)?, SummaryParams::default())?;
    let count = |topic: Option<&str>| {
        topic
            .and_then(|name| summary.topics.iter().find(|t| t.name == name))
            .map_or(0, |t| t.count)
    };
    let camera = summary.roles.camera.as_ref().map(|c| c.image.as_str());
    Ok((count(camera), count(summary.roles.lidar.as_deref())))
}

/// Opens + summarises, then reads and decodes every message the evaluation would read, once.
fn time_phases(path: &Path, model: &str) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let began = Instant::now();
    let recording = Recording::open(path)?;
    let summary = Summary::of(&recording, SummaryParams::default())?;
    let summary_s = began.elapsed().as_secs_f64();

    let roles = &summary.roles;
    let mut topics: Vec<&str> = Vec::new();
    topics.extend(roles.lidar.as_deref());
    if let Some(c) = &roles.camera {
        topics.push(&c.image);
        topics.extend(c.camera_info.as_deref());
    }
    topics.extend(roles.odometry.as_deref());
    topics.extend(roles.gnss.as_deref());
    topics.extend(roles.tf.iter().map(String::as_str));
    topics.extend(model.strip_prefix("label-topic:"));
    let selected = recording.select(&topics);

    // Each `next()` reads and decodes one message; its time goes to that message's topic.
    let mut per_topic: BTreeMap<String, (u64, Duration)> = BTreeMap::new();
    let began = Instant::now();
    let mut messages = recording.messages(&selected);
    loop {
        let t0 = Instant::now();
        let Some(message) = messages.next() else {
            break;
        };
        let took = t0.elapsed();
        let topic = match &message {
            Ok(m) => m.topic.to_string(),
            Err(_) => "(error)".to_owned(),
        };
        let entry = per_topic.entry(topic).or_default();
        entry.0 += 1;
        entry.1 += took;
    }
    let decode_s = began.elapsed().as_secs_f64();
    let per_topic: serde_json::Map<String, serde_json::Value> = per_topic
        .into_iter()
        .map(|(topic, (count, took))| {
            (
                topic,
                json!({ "messages": count, "seconds": took.as_secs_f64() }),
            )
        })
        .collect();
    Ok(json!({
        "open_and_summary_s": summary_s,
        "read_and_decode_s": decode_s,
        "read_and_decode_by_topic": per_topic,
    }))
}

/// Memory at one point of the run.
struct Sample {
    frames: u64,
    elapsed: Duration,
    vm_rss_kb: u64,
    rss_anon_kb: u64,
    rss_file_kb: u64,
}

impl Sample {
    fn json(&self) -> serde_json::Value {
        json!({
            "frames": self.frames,
            "t_s": self.elapsed.as_secs_f64(),
            "vm_rss_kb": self.vm_rss_kb,
            "rss_anon_kb": self.rss_anon_kb,
            "rss_file_kb": self.rss_file_kb,
        })
    }
}

fn sample(frames: u64, elapsed: Duration) -> Sample {
    Sample {
        frames,
        elapsed,
        vm_rss_kb: status_kb("VmRSS:").unwrap_or(0),
        rss_anon_kb: status_kb("RssAnon:").unwrap_or(0),
        rss_file_kb: status_kb("RssFile:").unwrap_or(0),
    }
}

/// User + system CPU time of a `/proc/.../stat` (thread or process) in seconds: on a shared
/// machine, frames per CPU second of the evaluating thread is what survives the load.
fn cpu_seconds(stat: &str) -> Option<f64> {
    let text = std::fs::read_to_string(stat).ok()?;
    // Fields after the parenthesised command name, which may itself hold spaces; utime and
    // stime are fields 14 and 15 of proc(5), in USER_HZ ticks (100 per second on Linux).
    let (_, rest) = text.rsplit_once(')')?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    Some(ticks as f64 / 100.0)
}

/// One `kB` field of `/proc/self/status` (`None` where `/proc` is unavailable).
fn status_kb(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
