//! What the intervals add to one region-statistics request of the API benchmark
//! (scripts/bench_api.sh: 4 evaluations × ~467 frames inside the 500 m polygon): per
//! evaluation the mean with the band shares, and with 5 condition classes as well (one
//! resampling each way, `estimate_breakdown`). Prints
//! the CPU time per request; run with `cargo run --release -p roadtruth-stats --example
//! region_cost`. Not a test: nothing is asserted.

#![allow(clippy::print_stdout, reason = "a benchmark reports on stdout")]

use std::time::Instant;

use roadtruth_stats::{Params, estimate_breakdown, estimate_mean_and_shares};

fn main() {
    const FRAMES: usize = 467;
    const REQUESTS: u32 = 500;
    // Scores that remember, as a drive's do (AR(1), φ = 0.9, from a fixed LCG).
    let (mut v, mut state) = (0.0_f64, 7_u64);
    let scores: Vec<f64> = (0..FRAMES)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            v = 0.9 * v + 3.0 * ((state >> 11) as f64 / (1_u64 << 53) as f64 - 0.5);
            (92.0 + v).clamp(0.0, 100.0)
        })
        .collect();
    let bands: Vec<usize> = scores
        .iter()
        .map(|&p| usize::from(p < 95.0) + usize::from(p < 90.0) + usize::from(p < 85.0))
        .collect();
    let params = Params::default();
    // Five classes: the halves, thirds and fifths of the drive, as a drive's lighting moves.
    let groups: Vec<Vec<bool>> = [2, 3, 5, 5, 2]
        .iter()
        .enumerate()
        .map(|(g, part)| {
            (0..FRAMES)
                .map(|i| (i * part / FRAMES) % 2 == g % 2)
                .collect()
        })
        .collect();
    let time = |with_classes: bool| {
        let began = Instant::now();
        let mut sink = 0.0;
        for _ in 0..REQUESTS {
            for _ in 0..4 {
                if with_classes {
                    if let Some(b) = estimate_breakdown(&scores, &bands, 4, &groups, &params) {
                        sink += b.mean.mean;
                    }
                } else if let Some((m, shares)) =
                    estimate_mean_and_shares(&scores, &bands, 4, &params)
                {
                    sink += m.mean + shares[0].mean;
                }
            }
        }
        (
            began.elapsed().as_secs_f64() * 1e3 / f64::from(REQUESTS),
            sink,
        )
    };
    let (bare, _) = time(false);
    let (classes, _) = time(true);
    println!(
        "per request (4 evaluations × {FRAMES} frames): mean + band shares {bare:.3} ms, \
         with 5 condition classes {classes:.3} ms"
    );
}
