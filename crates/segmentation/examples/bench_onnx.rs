//! Images per second of an ONNX manifest on a set of images, preprocessing included (decode is
//! not: images are decoded once up front, as the Python counterpart does).
//!
//! `cargo run --release -p roadtruth-segmentation --example bench_onnx -- MANIFEST --threads 2
//! --passes 3 IMAGE...` prints one JSON line.
#![allow(clippy::print_stdout, reason = "the benchmark's output")]

use std::path::PathBuf;
use std::time::Instant;

use roadtruth_segmentation::{Manifest, OnnxSegmenter, RuntimeOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let manifest = PathBuf::from(
        args.next()
            .ok_or("usage: bench_onnx MANIFEST [--threads N] [--passes N] IMAGE...")?,
    );
    let (mut threads, mut passes, mut images) = (2usize, 2usize, Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => threads = args.next().ok_or("--threads N")?.parse()?,
            "--passes" => passes = args.next().ok_or("--passes N")?.parse()?,
            _ => images.push(image::open(&a)?.to_rgb8()),
        }
    }
    if images.is_empty() {
        return Err("no images".into());
    }
    let m = Manifest::load(&manifest)?;
    let mut seg = OnnxSegmenter::new(
        &m,
        &RuntimeOptions {
            intra_threads: threads,
            ..RuntimeOptions::default()
        },
    )?;
    for img in images.iter().take(2) {
        seg.segment(img)?;
    }
    let (mut pre, mut inf, mut post) = (0.0, 0.0, 0.0);
    let started = Instant::now();
    for _ in 0..passes {
        for img in &images {
            seg.segment(img)?;
            let t = seg.last_timings();
            pre += t.preprocess.as_secs_f64();
            inf += t.inference.as_secs_f64();
            post += t.postprocess.as_secs_f64();
        }
    }
    let secs = started.elapsed().as_secs_f64();
    let n = (passes * images.len()) as f64;
    println!(
        "{{\"side\":\"rust\",\"images\":{n},\"images_per_s\":{:.4},\"ms_per_image\":{:.1},\"preprocess_ms\":{:.1},\"inference_ms\":{:.1},\"postprocess_ms\":{:.1}}}",
        n / secs,
        1e3 * secs / n,
        1e3 * pre / n,
        1e3 * inf / n,
        1e3 * post / n
    );
    Ok(())
}
