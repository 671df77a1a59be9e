//! How strongly a series of scores depends on its own past: the autocorrelation, the block
//! length of the bootstrap and the effective sample size.
//!
//! Both come from the sample autocorrelation through the flat-top lag window of Politis &
//! White (2004, "Automatic block-length selection for the dependent bootstrap", with Patton,
//! Politis & White's 2009 correction): the window's lag M is twice the first lag after which
//! K consecutive autocorrelations are insignificant, so a series with no memory uses none and
//! one with a long memory uses as much as it has.

use serde::Serialize;

/// The dependence of one series.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Dependence {
    /// Frames in the series.
    pub n: usize,
    /// The integrated autocorrelation time in frames, 1 + 2 Σ ρ(k) through the flat-top window:
    /// how many frames one independent frame is worth (1 for independent frames).
    pub integrated_time: f64,
    /// n / integrated time, clamped to 1..=n: how many independent frames the series is worth.
    pub effective_n: f64,
    /// Frames per block of the moving-block bootstrap.
    pub block_len: usize,
}

/// The sample autocorrelation ρ(0..=max_lag) (biased estimator: sums over n − k pairs divided
/// by n, as Politis & White use). A constant series has ρ(0) = 1 and every other ρ = 0.
#[must_use]
pub fn autocorrelation(x: &[f64], max_lag: usize) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let centred: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let c0: f64 = centred.iter().map(|v| v * v).sum();
    let mut rho = Vec::with_capacity(max_lag.min(n - 1) + 1);
    rho.push(1.0);
    for k in 1..=max_lag.min(n - 1) {
        if c0 <= f64::EPSILON * mean.abs().max(1.0) * n as f64 {
            rho.push(0.0);
            continue;
        }
        let ck: f64 = centred[..n - k]
            .iter()
            .zip(&centred[k..])
            .map(|(a, b)| a * b)
            .sum();
        rho.push(ck / c0);
    }
    rho
}

/// The flat-top (trapezoid) lag window of Politis & Romano: 1 up to half of M, then linear to
/// 0 at M.
fn flat_top(k: usize, m: usize) -> f64 {
    let t = k as f64 / m as f64;
    if t <= 0.5 {
        1.0
    } else if t < 1.0 {
        2.0 * (1.0 - t)
    } else {
        0.0
    }
}

/// Blocks are at least this many times Σ|k|ρ(k) / Σρ(k) frames long: the moving-block
/// variance of a mean is short by about that ratio over the block length, so they leave it
/// short by at most ~5 % (AR(1) with φ = 0.9: ~190 frames). Politis & White's length, which
/// minimises the variance estimate's error rather than the interval's, undercovers there
/// (91–92 % at 2,000 frames in the coverage test).
const BIAS_BLOCKS: f64 = 20.0;

impl Dependence {
    /// The dependence of `x` (scores in time order).
    #[must_use]
    pub fn of(x: &[f64]) -> Self {
        let n = x.len();
        if n < 3 {
            return Self {
                n,
                integrated_time: 1.0,
                effective_n: n as f64,
                block_len: 1,
            };
        }
        let nf = n as f64;
        let log_n = nf.log10().max(f64::MIN_POSITIVE);
        // K consecutive insignificant lags, and the lags looked at (Politis & White).
        let k_n = (log_n.sqrt().ceil() as usize).max(5);
        let max_lag = (nf.sqrt().ceil() as usize + k_n).min(n - 1);
        let rho = autocorrelation(x, max_lag);
        let threshold = 2.0 * (log_n / nf).sqrt();
        let m_hat = (1..=max_lag)
            .find(|&m| {
                (m..(m + k_n).min(max_lag + 1)).all(|k| rho[k].abs() < threshold)
                    && m + k_n <= max_lag + 1
            })
            .map_or(max_lag.saturating_sub(k_n), |m| m - 1);
        let window = (2 * m_hat.max(1)).min(max_lag);
        let (mut g0, mut g) = (1.0, 0.0);
        for (k, r) in rho.iter().enumerate().take(window + 1).skip(1) {
            let w = flat_top(k, window) * r;
            g0 += 2.0 * w;
            g += 2.0 * k as f64 * w;
        }
        let integrated_time = g0.clamp(1.0 / nf, nf);
        let effective_n = (nf / integrated_time).clamp(1.0, nf);
        // Politis & White's length for the moving-block (circular) bootstrap of a mean,
        // (2 G² / D)^(1/3) n^(1/3) with D = 4/3 g0², kept at least n^(1/3) (a series
        // without memory still gets blocks: they cost nothing in accuracy and make a
        // replicate n / l draws instead of n) and at least BIAS_BLOCKS · G / g0.
        let (pw, bias) = if g0 > 0.0 {
            (
                (1.5 * g * g / (g0 * g0)).cbrt() * nf.cbrt(),
                BIAS_BLOCKS * g.abs() / g0,
            )
        } else {
            (1.0, 1.0)
        };
        let block_len = (pw.max(bias).max(nf.cbrt()).ceil() as usize).clamp(1, (n / 3).max(1));
        Self {
            n,
            integrated_time,
            effective_n,
            block_len,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_series_is_worth_all_its_frames() {
        let d = Dependence::of(&[97.0; 200]);
        assert!((d.effective_n - 200.0).abs() < 1e-9, "{d:?}");
        assert!(
            autocorrelation(&[5.0; 10], 3)
                .iter()
                .skip(1)
                .all(|r| r.abs() < 1e-12)
        );
    }

    #[test]
    fn a_slow_wave_is_worth_few_frames_and_gets_long_blocks() {
        // Period 100 frames over 1,000: about ten independent stretches.
        let x: Vec<f64> = (0..1000)
            .map(|i| 90.0 + (f64::from(i) * std::f64::consts::TAU / 100.0).sin())
            .collect();
        let d = Dependence::of(&x);
        assert!(d.effective_n < 100.0, "{d:?}");
        assert!(d.block_len >= 20, "{d:?}");
    }
}
