//! The moving-block bootstrap of a mean (Künsch 1989): a replicate strings together
//! ⌈n / l⌉ blocks of l consecutive frames, each starting anywhere in the series, so the
//! dependence inside a block survives the resampling; the spread of the replicates' means is
//! the uncertainty of the series' mean.
//!
//! Two finite-sample corrections, both standard: the replicates' deviations from their own
//! expectation are scaled by √(n / (n − l)), the unbiasing factor of overlapping batch means
//! (the block means' spread is taken about their own mean, not the true one: Meketon &
//! Schmeiser 1984), and by t(df) / z with df = 1.5 (n / l − 1), the degrees of freedom of that
//! variance estimate, so an interval from few blocks is as wide as its few blocks warrant.

use rand::{RngExt as _, SeedableRng as _};
use rand_pcg::Pcg64;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF as _, Normal, StudentsT};

use crate::Params;
use crate::dependence::Dependence;

/// A closed interval of the same unit as its estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Interval {
    pub lower: f64,
    pub upper: f64,
}

impl Interval {
    /// Whether the interval holds `v`.
    #[must_use]
    pub fn contains(&self, v: f64) -> bool {
        self.lower <= v && v <= self.upper
    }

    /// Whether the two intervals share a point.
    #[must_use]
    pub fn overlaps(&self, other: &Self) -> bool {
        self.lower <= other.upper && other.lower <= self.upper
    }
}

/// A mean of frames in time order with its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Estimate {
    /// Frames in the series.
    pub n: usize,
    pub mean: f64,
    /// The interval at [`Params::confidence`]; none for fewer than 2 frames.
    pub interval: Option<Interval>,
    /// How many independent frames the series is worth (1..=n).
    pub effective_n: f64,
    /// Frames per bootstrap block.
    pub block_len: usize,
}

/// The mean of `x` (scores in time order) with its moving-block bootstrap interval; none when
/// `x` is empty.
#[must_use]
pub fn estimate_mean(x: &[f64], params: &Params) -> Option<Estimate> {
    let dependence = Dependence::of(x);
    let mut out = bootstrap(&[x], dependence.block_len, params);
    let interval = out.pop()?;
    Some(Estimate {
        n: x.len(),
        mean: mean(x)?,
        interval,
        effective_n: dependence.effective_n,
        block_len: dependence.block_len,
    })
}

/// The mean of `scores` and the share of frames in each of `classes` classes (see
/// [`estimate_shares`]) from one resampling: the same blocks for all, so they cost one pass.
#[must_use]
pub fn estimate_mean_and_shares(
    scores: &[f64],
    class_of: &[usize],
    classes: usize,
    params: &Params,
) -> Option<(Estimate, Vec<Estimate>)> {
    if scores.is_empty() || scores.len() != class_of.len() {
        return None;
    }
    let dependence = Dependence::of(scores);
    let indicators = indicators(class_of, classes);
    let mut series: Vec<&[f64]> = vec![scores];
    series.extend(indicators.iter().map(Vec::as_slice));
    let mut intervals = bootstrap(&series, dependence.block_len, params).into_iter();
    let mean = Estimate {
        n: scores.len(),
        mean: mean(scores)?,
        interval: intervals.next()?,
        effective_n: dependence.effective_n,
        block_len: dependence.block_len,
    };
    Some((mean, shares_of(&indicators, intervals, &dependence)))
}

/// One 0/1 series per class.
fn indicators(class_of: &[usize], classes: usize) -> Vec<Vec<f64>> {
    (0..classes)
        .map(|c| {
            class_of
                .iter()
                .map(|&k| if k == c { 1.0 } else { 0.0 })
                .collect()
        })
        .collect()
}

/// The shares' estimates from their indicators and intervals. Their effective n and block
/// length are the scores' (`dependence`): one memory for all, and no autocorrelation of each
/// indicator to pay for (the region statistics compute this on every request).
fn shares_of(
    indicators: &[Vec<f64>],
    intervals: impl Iterator<Item = Option<Interval>>,
    dependence: &Dependence,
) -> Vec<Estimate> {
    indicators
        .iter()
        .zip(intervals)
        .map(|(x, interval)| Estimate {
            n: x.len(),
            mean: mean(x).unwrap_or(0.0),
            interval,
            effective_n: dependence.effective_n,
            block_len: dependence.block_len,
        })
        .collect()
}

/// The share of frames (0–1) in each of `classes` classes, where `class_of[i]` is frame i's
/// class in time order (values ≥ `classes` count in none). One block length and effective n,
/// the scores' (`scores`, the same frames; the indicator of a rare band says little about the
/// memory), and the same resampled blocks for every class. None when there are no frames.
#[must_use]
pub fn estimate_shares(
    scores: &[f64],
    class_of: &[usize],
    classes: usize,
    params: &Params,
) -> Option<Vec<Estimate>> {
    if class_of.is_empty() || scores.len() != class_of.len() {
        return None;
    }
    let dependence = Dependence::of(scores);
    let indicators = indicators(class_of, classes);
    let series: Vec<&[f64]> = indicators.iter().map(Vec::as_slice).collect();
    let intervals = bootstrap(&series, dependence.block_len, params);
    Some(shares_of(&indicators, intervals.into_iter(), &dependence))
}

fn mean(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
}

/// The intervals of the means of `series` (all of one length n, in time order) from the same
/// resampled blocks of `block_len` frames.
fn bootstrap(series: &[&[f64]], block_len: usize, params: &Params) -> Vec<Option<Interval>> {
    let n = series.first().map_or(0, |s| s.len());
    if n < 2 || params.replicates < 2 || series.iter().any(|s| s.len() != n) {
        return series.iter().map(|_| None).collect();
    }
    let l = block_len.clamp(1, n);
    let starts = n - l + 1;
    let blocks = n.div_ceil(l);
    // Each block's mean, and their mean: the replicates' exact expectation.
    let block_means: Vec<Vec<f64>> = series
        .iter()
        .map(|s| {
            let mut sum: f64 = s[..l].iter().sum();
            let mut means = Vec::with_capacity(starts);
            means.push(sum / l as f64);
            for i in 1..starts {
                sum += s[i + l - 1] - s[i - 1];
                means.push(sum / l as f64);
            }
            means
        })
        .collect();
    let centres: Vec<f64> = block_means
        .iter()
        .map(|m| m.iter().sum::<f64>() / m.len() as f64)
        .collect();
    let mut rng = Pcg64::seed_from_u64(params.seed);
    let mut deviations: Vec<Vec<f64>> = vec![Vec::with_capacity(params.replicates); series.len()];
    let mut sums = vec![0.0; series.len()];
    for _ in 0..params.replicates {
        sums.fill(0.0);
        for _ in 0..blocks {
            let start = rng.random_range(0..starts);
            for (sum, means) in sums.iter_mut().zip(&block_means) {
                *sum += means[start];
            }
        }
        for ((d, sum), centre) in deviations.iter_mut().zip(&sums).zip(&centres) {
            d.push(sum / blocks as f64 - centre);
        }
    }
    let scale = scale(n, l, params.confidence);
    let alpha = (1.0 - params.confidence).clamp(0.0, 1.0);
    series
        .iter()
        .zip(deviations)
        .map(|(s, mut d)| {
            let (q_lo, q_hi) = quantiles(&mut d, alpha / 2.0, 1.0 - alpha / 2.0);
            let m = mean(s)?;
            let (lo, hi) = s
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            // A mean lies within its frames' range: so does its interval.
            Some(Interval {
                lower: (m + scale * q_lo).clamp(lo, hi),
                upper: (m + scale * q_hi).clamp(lo, hi),
            })
        })
        .collect()
}

/// The two finite-sample corrections of the module's doc.
fn scale(n: usize, l: usize, confidence: f64) -> f64 {
    let obm = if n > l {
        (n as f64 / (n - l) as f64).sqrt()
    } else {
        1.0
    };
    let df = 1.5 * (n as f64 / l as f64 - 1.0);
    let p = 0.5 + confidence.clamp(0.0, 1.0) / 2.0;
    let z = Normal::standard().inverse_cdf(p);
    let t = StudentsT::new(0.0, 1.0, df.max(1.0)).map_or(z, |t| t.inverse_cdf(p));
    if z > 0.0 { obm * t / z } else { obm }
}

/// The `a` and `b` quantiles (a ≤ b) of `v` by linear interpolation between order statistics
/// (R's type 7), found by selection rather than a sort (`v` is reordered). `v` is not empty.
fn quantiles(v: &mut [f64], a: f64, b: f64) -> (f64, f64) {
    let last = v.len() - 1;
    // The order statistics at and after position `at`; everything after `k` is ≥ v[k] once
    // k is selected, so the next one is the least of the rest.
    let mut at = |q: f64, v: &mut [f64]| {
        let at = q.clamp(0.0, 1.0) * last as f64;
        let k = at.floor() as usize;
        let (_, &mut lo, rest) = v.select_nth_unstable_by(k, f64::total_cmp);
        let hi = rest.iter().copied().min_by(f64::total_cmp).unwrap_or(lo);
        lo + (at - k as f64) * (hi - lo)
    };
    let upper = at(b, v);
    (at(a, v), upper)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_scores_and_seed_give_the_same_interval_and_another_seed_another() {
        let x: Vec<f64> = (0..300).map(|i| 90.0 + f64::from(i % 17) * 0.3).collect();
        let p = Params::default();
        let a = estimate_mean(&x, &p).expect("frames");
        let b = estimate_mean(&x, &p).expect("frames");
        assert_eq!(a, b);
        let other = estimate_mean(&x, &Params { seed: 7, ..p }).expect("frames");
        assert_ne!(a.interval, other.interval);
        let i = a.interval.expect("300 frames");
        assert!(i.lower < a.mean && a.mean < i.upper, "{a:?}");
    }

    #[test]
    fn one_frame_has_a_mean_and_no_interval_and_none_has_nothing() {
        let one = estimate_mean(&[88.0], &Params::default()).expect("a frame");
        assert!(
            (one.mean - 88.0).abs() < 1e-12 && one.interval.is_none(),
            "{one:?}"
        );
        assert!(estimate_mean(&[], &Params::default()).is_none());
    }

    #[test]
    fn band_shares_sum_to_one_and_each_interval_holds_its_share() {
        let classes: Vec<usize> = (0..400).map(|i| (i / 25) % 4).collect();
        let scores: Vec<f64> = classes.iter().map(|&c| 80.0 + 5.0 * c as f64).collect();
        let shares = estimate_shares(&scores, &classes, 4, &Params::default()).expect("frames");
        let total: f64 = shares.iter().map(|s| s.mean).sum();
        assert!((total - 1.0).abs() < 1e-9);
        for s in &shares {
            let i = s.interval.expect("400 frames");
            assert!(i.contains(s.mean) && i.upper > i.lower, "{s:?}");
            assert!((0.0..=1.0).contains(&i.lower) && i.upper <= 1.0, "{s:?}");
        }
    }
}
