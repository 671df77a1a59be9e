//! The interval's promise, checked where the truth is known: AR(1) score series
//! x(t) = μ + φ (x(t−1) − μ) + e(t) with e ~ N(0, 1) and a known mean μ. A 95 % interval
//! must hold μ in 93–97 % of 1,000 series (the binomial spread of 1,000 trials at 95 % is
//! ±0.7 points) for φ = 0, 0.5 and 0.9; the naive i.i.d. interval, mean ± 1.96 s / √n, must
//! visibly not for φ = 0.9, where 5,000 frames are worth only ~270 independent ones.

#![allow(clippy::print_stdout, reason = "prints both coverage rates")]

use rand::SeedableRng as _;
use rand_distr::{Distribution as _, Normal};
use rand_pcg::Pcg64;
use roadtruth_stats::{Params, estimate_mean};

const SERIES: usize = 1000;
/// 500 s at 10 Hz: long enough that φ = 0.9 leaves ~30 blocks to resample.
const FRAMES: usize = 5000;
const TRUE_MEAN: f64 = 90.0;

struct Coverage {
    block: f64,
    naive: f64,
    /// Mean interval width over the width of the true standard error's ±1.96.
    width_ratio: f64,
    median_effective_n: f64,
    median_block_len: usize,
}

fn coverage(phi: f64) -> Coverage {
    let mut rng = Pcg64::seed_from_u64(2026 + (phi * 100.0) as u64);
    let noise = Normal::new(0.0, 1.0).expect("unit normal");
    // The mean of n frames of AR(1) with unit innovations has sd 1 / (√n (1 − φ)).
    let true_se = 1.0 / ((FRAMES as f64).sqrt() * (1.0 - phi));
    let (mut block_hits, mut naive_hits, mut widths) = (0usize, 0usize, 0.0);
    let mut effective = Vec::with_capacity(SERIES);
    let mut blocks = Vec::with_capacity(SERIES);
    for s in 0..SERIES {
        // Start in the stationary distribution: no burn-in needed.
        let mut dev = noise.sample(&mut rng) / (1.0 - phi * phi).sqrt();
        let x: Vec<f64> = (0..FRAMES)
            .map(|_| {
                let v = TRUE_MEAN + dev;
                dev = phi * dev + noise.sample(&mut rng);
                v
            })
            .collect();
        let params = Params {
            seed: s as u64,
            ..Params::default()
        };
        let e = estimate_mean(&x, &params).expect("frames");
        let i = e.interval.expect("5,000 frames");
        block_hits += usize::from(i.contains(TRUE_MEAN));
        widths += (i.upper - i.lower) / (2.0 * 1.96 * true_se);
        let n = x.len() as f64;
        let sd = (x.iter().map(|v| (v - e.mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        naive_hits += usize::from((e.mean - TRUE_MEAN).abs() <= 1.96 * sd / n.sqrt());
        effective.push(e.effective_n);
        blocks.push(e.block_len);
    }
    effective.sort_by(f64::total_cmp);
    blocks.sort_unstable();
    Coverage {
        block: block_hits as f64 / SERIES as f64,
        naive: naive_hits as f64 / SERIES as f64,
        width_ratio: widths / SERIES as f64,
        median_effective_n: effective[SERIES / 2],
        median_block_len: blocks[SERIES / 2],
    }
}

#[test]
fn the_95_percent_interval_holds_the_true_mean_of_ar1_series_and_the_naive_one_does_not() {
    let mut failures = Vec::new();
    for phi in [0.0, 0.5, 0.9] {
        let c = coverage(phi);
        println!(
            "AR(1) φ = {phi}: the moving-block 95 % interval holds the mean in {:.1} % of \
             {SERIES} series of {FRAMES} frames, the naive i.i.d. one in {:.1} % (width {:.3} \
             of the true ±1.96 se, median effective n {:.0}, block {} frames)",
            100.0 * c.block,
            100.0 * c.naive,
            c.width_ratio,
            c.median_effective_n,
            c.median_block_len
        );
        if !(0.93..=0.97).contains(&c.block) {
            failures.push(format!("φ = {phi}: moving-block coverage {}", c.block));
        }
        if phi >= 0.9 && c.naive > 0.8 {
            failures.push(format!(
                "φ = {phi}: naive coverage {} is not visibly short",
                c.naive
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}
