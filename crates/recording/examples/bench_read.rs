//! Reads every message of a recording through [`Recording`] and prints one JSON line of
//! throughput, for `scripts/bench.sh` (which runs `scripts/bench_rosbags.py` beside it).
//!
//! Without `--typed` the payloads stay serialized (zero-copy `Bytes`); with `--typed` every
//! payload is decoded into its typed value (clouds into `Vec<PointXyzi>`; images stay
//! compressed bytes), as the recording holds it — like `rosbags`' deserializer, which is what
//! this is measured against. `--derive-rings` adds what `Recording::open` does by default:
//! ring ids for clouds that arrive without them. Decompression runs on the global rayon pool
//! as the reader does by default (`--threads N` sizes it; the default is the number of cores).
//!
//! ```text
//! bench_read PATH [--typed] [--derive-rings] [--threads N]
//! {"path":"…","bytes":…,"messages":…,"seconds":…,"mb_per_s":…,"msgs_per_s":…,"points":…,
//!  "rss_anon_peak_kb":…}
//! ```
//! MB are 10⁶ bytes of the recording on disk (all files of a folder); the time includes
//! opening and indexing. `rss_anon_peak_kb` is the largest anonymous resident memory seen by
//! a sampler thread (every 2 ms): unlike `/usr/bin/time`'s peak RSS it leaves out the pages of
//! the memory-mapped file, which the kernel can drop at any time.
#![allow(
    clippy::print_stdout,
    clippy::print_stderr,
    reason = "a command-line example prints its one result line"
)]

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use roadtruth_recording::{Body, OpenOptions, Payload, Recording};

struct Counts {
    messages: u64,
    points: u64,
    /// Payload bytes touched, so the untyped loop cannot be optimised away.
    payload_bytes: u64,
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench_read: {e}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut path = None;
    let mut typed = false;
    let mut derive_rings = false;
    let mut threads = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--typed" => typed = true,
            "--derive-rings" => derive_rings = true,
            "--threads" => {
                threads = Some(args.next().ok_or("--threads needs a value")?.parse()?);
            }
            _ if path.is_none() => path = Some(a),
            other => return Err(format!("unexpected argument {other}").into()),
        }
    }
    let path = path.ok_or("usage: bench_read PATH [--typed] [--derive-rings] [--threads N]")?;
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;

    let sampler = AnonSampler::start();
    let started = Instant::now();
    let options = OpenOptions {
        derive_missing_rings: derive_rings,
        ..OpenOptions::default()
    };
    let recording = Recording::open_with(&path, &options)?;
    let selected = vec![true; recording.channels().len()];
    let mut counts = Counts {
        messages: 0,
        points: 0,
        payload_bytes: 0,
    };
    if typed {
        for message in recording.messages(&selected) {
            let message = message?;
            counts.messages += 1;
            match &message.payload {
                Payload::PointCloud(cloud) => counts.points += cloud.points.len() as u64,
                Payload::CompressedImage(image) => counts.payload_bytes += image.data.len() as u64,
                Payload::Image(image) => counts.payload_bytes += image.data.len() as u64,
                _ => {}
            }
        }
    } else {
        for message in recording.raw_messages(&selected) {
            let message = message?;
            counts.messages += 1;
            if let Body::Raw(bytes) = &message.body {
                counts.payload_bytes += bytes.len() as u64;
            }
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    let rss_anon_peak_kb = sampler.stop();
    let warnings = recording.warnings();
    if !warnings.is_empty() {
        return Err(format!("the reader reported warnings: {warnings:?}").into());
    }
    let bytes = recording.info().size_bytes;
    let line = serde_json::json!({
        "reader": "roadtruth",
        "typed": typed,
        "derive_rings": derive_rings,
        "path": path,
        "bytes": bytes,
        "messages": counts.messages,
        "seconds": seconds,
        "mb_per_s": bytes as f64 / 1e6 / seconds,
        "msgs_per_s": counts.messages as f64 / seconds,
        "points": counts.points,
        "payload_bytes": counts.payload_bytes,
        "threads": threads,
        "rss_anon_peak_kb": rss_anon_peak_kb,
    });
    println!("{line}");
    Ok(())
}

/// Samples `RssAnon` of `/proc/self/status` every 2 ms on its own thread, keeping the peak.
struct AnonSampler {
    stop: Arc<AtomicBool>,
    peak_kb: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl AnonSampler {
    fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let peak_kb = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, peak_kb) = (Arc::clone(&stop), Arc::clone(&peak_kb));
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    peak_kb.fetch_max(rss_anon_kb().unwrap_or(0), Ordering::Relaxed);
                    std::thread::sleep(Duration::from_millis(2));
                }
            })
        };
        Self {
            stop,
            peak_kb,
            thread: Some(thread),
        }
    }

    /// Stops sampling; the peak in kB (0 where `/proc` is unavailable).
    fn stop(mut self) -> u64 {
        self.peak_kb
            .fetch_max(rss_anon_kb().unwrap_or(0), Ordering::Relaxed);
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.peak_kb.load(Ordering::Relaxed)
    }
}

fn rss_anon_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("RssAnon:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
