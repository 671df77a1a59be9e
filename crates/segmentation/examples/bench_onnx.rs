//! Images per second of an ONNX manifest on a set of images, preprocessing included (decode is
//! not: images are decoded once up front, as the Python counterpart does). With `--sessions N`
//! the images are run by N sessions at once (a [`SessionPool`], one thread per session taking
//! the next image), as `roadtruth eval --sessions N` runs them: the model alone.
//!
//! `cargo run --release -p roadtruth-segmentation --example bench_onnx -- MANIFEST --threads 2
//! [--sessions 1] --passes 3 IMAGE...` prints one JSON line (CPU seconds from /proc/self/stat).
#![allow(clippy::print_stdout, reason = "the benchmark's output")]

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use roadtruth_segmentation::{Manifest, RuntimeOptions, SessionPool, Timings};

/// User + system seconds of this process so far (clock ticks of 1/100 s, Linux's `USER_HZ`).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|v| v.parse().unwrap_or(0.0))
        .collect();
    // utime and stime are fields 14 and 15 of the whole line, 12 and 13 after the name.
    (f.get(11).unwrap_or(&0.0) + f.get(12).unwrap_or(&0.0)) / 100.0
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: bench_onnx MANIFEST [--threads N] [--sessions N] [--passes N] IMAGE...";
    let manifest = PathBuf::from(args.next().ok_or(usage)?);
    let (mut threads, mut sessions, mut passes, mut images) = (2usize, 1usize, 2usize, Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => threads = args.next().ok_or("--threads N")?.parse()?,
            "--sessions" => sessions = args.next().ok_or("--sessions N")?.parse()?,
            "--passes" => passes = args.next().ok_or("--passes N")?.parse()?,
            _ => images.push(image::open(&a)?.to_rgb8()),
        }
    }
    if images.is_empty() {
        return Err("no images".into());
    }
    let m = Manifest::load(&manifest)?;
    let pool = SessionPool::new(
        &m,
        &RuntimeOptions {
            intra_threads: threads,
            sessions,
            intra_spinning: RuntimeOptions::spinning_from_env(),
            ort_kernels_only: RuntimeOptions::ort_kernels_only_from_env(),
            ..RuntimeOptions::default()
        },
        sessions,
    )?;
    // Warm every session up.
    pool.each(|s| s.segment(&images[0]).map(|_| ()))?;
    let n = passes * images.len();
    let next = AtomicUsize::new(0);
    let (cpu0, started) = (cpu_s(), Instant::now());
    let totals = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..pool.len())
            .map(|_| {
                scope.spawn(|| {
                    let mut t = Timings::default();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            return Ok::<_, roadtruth_segmentation::SegError>(t);
                        }
                        let last = pool.with(|s| {
                            s.segment(&images[i % images.len()])
                                .map(|_| s.last_timings())
                        })?;
                        t.preprocess += last.preprocess;
                        t.inference += last.inference;
                        t.postprocess += last.postprocess;
                        t.images += 1;
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("a worker panicked"))
            .collect::<Result<Vec<_>, _>>()
    })?;
    let secs = started.elapsed().as_secs_f64();
    let cpu = cpu_s() - cpu0;
    let sum = |f: fn(&Timings) -> Duration| totals.iter().map(f).sum::<Duration>().as_secs_f64();
    let nf = n as f64;
    println!(
        "{{\"side\":\"rust\",\"sessions\":{},\"intra_threads\":{threads},\"images\":{n},\"images_per_s\":{:.4},\"ms_per_image\":{:.1},\"cpu_s_per_image\":{:.3},\"preprocess_ms\":{:.1},\"inference_ms\":{:.1},\"postprocess_ms\":{:.1}}}",
        pool.len(),
        nf / secs,
        1e3 * secs / nf,
        cpu / nf,
        1e3 * sum(|t| t.preprocess) / nf,
        1e3 * sum(|t| t.inference) / nf,
        1e3 * sum(|t| t.postprocess) / nf
    );
    Ok(())
}
