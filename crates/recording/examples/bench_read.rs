//! Reads every message of a recording through [`Recording`] and prints one JSON line of
//! throughput, for `scripts/bench.sh` (which runs `scripts/bench_rosbags.py` beside it).
//!
//! Without `--typed` the payloads stay serialized (zero-copy [`Bytes`]); with `--typed` every
//! payload is decoded into its typed value (clouds into `Vec<PointXyzi>`; images stay
//! compressed bytes). Decompression runs on the global rayon pool as the reader does by
//! default (`--threads N` sizes it; the default is the number of cores).
//!
//! ```text
//! bench_read PATH [--typed] [--threads N]
//! {"path":"…","bytes":…,"messages":…,"seconds":…,"mb_per_s":…,"msgs_per_s":…,"points":…}
//! ```
//! MB are 10⁶ bytes of the recording on disk (all files of a folder); the time includes
//! opening and indexing.
#![allow(
    clippy::print_stdout,
    clippy::print_stderr,
    reason = "a command-line example prints its one result line"
)]

use std::process::ExitCode;
use std::time::Instant;

use roadtruth_recording::{Body, Payload, Recording};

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
    let mut threads = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--typed" => typed = true,
            "--threads" => {
                threads = Some(args.next().ok_or("--threads needs a value")?.parse()?);
            }
            _ if path.is_none() => path = Some(a),
            other => return Err(format!("unexpected argument {other}").into()),
        }
    }
    let path = path.ok_or("usage: bench_read PATH [--typed] [--threads N]")?;
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;

    let started = Instant::now();
    let recording = Recording::open(&path)?;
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
    let warnings = recording.warnings();
    if !warnings.is_empty() {
        return Err(format!("the reader reported warnings: {warnings:?}").into());
    }
    let bytes = recording.info().size_bytes;
    let line = serde_json::json!({
        "reader": "roadtruth",
        "typed": typed,
        "path": path,
        "bytes": bytes,
        "messages": counts.messages,
        "seconds": seconds,
        "mb_per_s": bytes as f64 / 1e6 / seconds,
        "msgs_per_s": counts.messages as f64 / seconds,
        "points": counts.points,
        "payload_bytes": counts.payload_bytes,
        "threads": threads,
    });
    println!("{line}");
    Ok(())
}
