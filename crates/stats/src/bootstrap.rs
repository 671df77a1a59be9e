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

/// The replicates of one resampling: per series, each replicate's mean and the replicates'
/// exact expectation (the mean of every block's mean).
struct Resampled {
    replicates: Vec<Vec<f64>>,
    centres: Vec<f64>,
    /// The finite-sample corrections ([`scale`]) and the tail probability of each side.
    scale: f64,
    tail: f64,
}

impl Resampled {
    /// `series` (all of one length n, in time order) resampled in the same blocks of
    /// `block_len` frames; none for fewer than 2 frames or replicates.
    fn of(series: &[&[f64]], block_len: usize, params: &Params) -> Option<Self> {
        let n = series.first().map_or(0, |s| s.len());
        if n < 2 || params.replicates < 2 || series.iter().any(|s| s.len() != n) {
            return None;
        }
        let l = block_len.clamp(1, n);
        let starts = n - l + 1;
        let blocks = n.div_ceil(l);
        // Every block's mean per series, laid out by block start (`block_means[start * k + j]`
        // is series j's block at `start`), so a drawn block adds one contiguous row of k means.
        let k = series.len();
        let mut block_means = vec![0.0; starts * k];
        let mut centres = Vec::with_capacity(k);
        for (j, s) in series.iter().enumerate() {
            let mut sum: f64 = s[..l].iter().sum();
            let mut total = 0.0;
            for start in 0..starts {
                if start > 0 {
                    sum += s[start + l - 1] - s[start - 1];
                }
                let mean = sum / l as f64;
                block_means[start * k + j] = mean;
                total += mean;
            }
            centres.push(total / starts as f64);
        }
        let mut rng = Pcg64::seed_from_u64(params.seed);
        let mut replicates = vec![Vec::with_capacity(params.replicates); k];
        let mut sums = vec![0.0; k];
        for _ in 0..params.replicates {
            sums.fill(0.0);
            for _ in 0..blocks {
                let start = rng.random_range(0..starts);
                let row = &block_means[start * k..(start + 1) * k];
                for (sum, mean) in sums.iter_mut().zip(row) {
                    *sum += mean;
                }
            }
            for (r, sum) in replicates.iter_mut().zip(&sums) {
                r.push(sum / blocks as f64);
            }
        }
        Some(Self {
            replicates,
            centres,
            scale: scale(n, l, params.confidence),
            tail: (1.0 - params.confidence).clamp(0.0, 1.0) / 2.0,
        })
    }

    /// The interval of `estimate` from replicate deviations, within `range` (a mean lies
    /// within its frames' range: so does its interval).
    fn interval(
        &self,
        estimate: f64,
        mut deviations: Vec<f64>,
        range: (f64, f64),
    ) -> Option<Interval> {
        if deviations.is_empty() {
            return None;
        }
        let (q_lo, q_hi) = quantiles(&mut deviations, self.tail, 1.0 - self.tail);
        Some(Interval {
            lower: (estimate + self.scale * q_lo).clamp(range.0, range.1),
            upper: (estimate + self.scale * q_hi).clamp(range.0, range.1),
        })
    }

    /// The interval of series `i`'s mean.
    fn mean_interval(&self, i: usize, s: &[f64]) -> Option<Interval> {
        let centre = self.centres[i];
        let deviations = self.replicates[i].iter().map(|r| r - centre).collect();
        self.interval(mean(s)?, deviations, range(s.iter().copied())?)
    }

    /// The interval of the ratio of series `num`'s and `den`'s means (a class's mean score:
    /// its scores summed over its frames' count); replicates without the class count in none.
    fn ratio_interval(
        &self,
        num: usize,
        den: usize,
        estimate: f64,
        range: (f64, f64),
    ) -> Option<Interval> {
        let centre = self.centres[num] / self.centres[den];
        let deviations = self.replicates[num]
            .iter()
            .zip(&self.replicates[den])
            .filter(|(_, d)| **d > 0.0)
            .map(|(n, d)| n / d - centre)
            .collect();
        self.interval(estimate, deviations, range)
    }
}

fn range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    v.fold(None, |r, x| {
        let (a, b) = r.unwrap_or((x, x));
        Some((a.min(x), b.max(x)))
    })
}

/// The intervals of the means of `series` (all of one length n, in time order) from the same
/// resampled blocks of `block_len` frames.
fn bootstrap(series: &[&[f64]], block_len: usize, params: &Params) -> Vec<Option<Interval>> {
    let Some(resampled) = Resampled::of(series, block_len, params) else {
        return series.iter().map(|_| None).collect();
    };
    series
        .iter()
        .enumerate()
        .map(|(i, s)| resampled.mean_interval(i, s))
        .collect()
}

/// The mean, the band shares and the means of groups of frames, from one resampling.
#[derive(Debug, Clone, PartialEq)]
pub struct Breakdown {
    pub mean: Estimate,
    /// One per class of [`estimate_breakdown`]'s `class_of`.
    pub shares: Vec<Estimate>,
    /// One per group; none for a group without frames.
    pub groups: Vec<Option<Estimate>>,
}

/// [`estimate_mean_and_shares`] and the mean score of each group of frames (`groups[g][i]`:
/// frame i is in group g, e.g. a condition class), all from the same blocks of the whole
/// series: a group's mean is resampled as the ratio of its frames' summed scores to their
/// count, so its interval keeps the drive's time structure and costs no resampling of its own.
/// A group's effective n is its frames over the scores' integrated autocorrelation time.
#[must_use]
pub fn estimate_breakdown(
    scores: &[f64],
    class_of: &[usize],
    classes: usize,
    groups: &[Vec<bool>],
    params: &Params,
) -> Option<Breakdown> {
    let n = scores.len();
    if n == 0 || class_of.len() != n || groups.iter().any(|g| g.len() != n) {
        return None;
    }
    let dependence = Dependence::of(scores);
    let indicators = indicators(class_of, classes);
    let parts: Vec<[Vec<f64>; 2]> = groups
        .iter()
        .map(|g| {
            [
                scores
                    .iter()
                    .zip(g)
                    .map(|(s, &i)| if i { *s } else { 0.0 })
                    .collect(),
                g.iter().map(|&i| if i { 1.0 } else { 0.0 }).collect(),
            ]
        })
        .collect();
    let mut series: Vec<&[f64]> = vec![scores];
    series.extend(indicators.iter().map(Vec::as_slice));
    series.extend(parts.iter().flat_map(|[a, b]| [a.as_slice(), b.as_slice()]));
    let resampled = Resampled::of(&series, dependence.block_len, params);
    let interval = |i: usize| resampled.as_ref()?.mean_interval(i, series[i]);
    let mean = Estimate {
        n,
        mean: self::mean(scores)?,
        interval: interval(0),
        effective_n: dependence.effective_n,
        block_len: dependence.block_len,
    };
    let shares = shares_of(&indicators, (1..=classes).map(interval), &dependence);
    let first = 1 + classes;
    let groups = groups
        .iter()
        .enumerate()
        .map(|(g, member)| {
            let inside = || {
                scores
                    .iter()
                    .zip(member)
                    .filter(|(_, i)| **i)
                    .map(|(s, _)| *s)
            };
            let frames = inside().count();
            let estimate = inside().sum::<f64>() / frames.max(1) as f64;
            let range = range(inside())?;
            Some(Estimate {
                n: frames,
                mean: estimate,
                interval: resampled.as_ref().and_then(|r| {
                    r.ratio_interval(first + 2 * g, first + 2 * g + 1, estimate, range)
                }),
                effective_n: (frames as f64 / dependence.integrated_time).clamp(1.0, frames as f64),
                block_len: dependence.block_len,
            })
        })
        .collect();
    Some(Breakdown {
        mean,
        shares,
        groups,
    })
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
    let at = |q: f64, v: &mut [f64]| {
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
    fn a_groups_mean_is_its_frames_mean_and_its_interval_holds_it() {
        let scores: Vec<f64> = (0..600).map(|i| 85.0 + f64::from(i % 50) * 0.2).collect();
        let classes: Vec<usize> = scores.iter().map(|&s| usize::from(s < 90.0)).collect();
        let early: Vec<bool> = (0..600).map(|i| i < 200).collect();
        let all = vec![true; 600];
        let none = vec![false; 600];
        let b = estimate_breakdown(
            &scores,
            &classes,
            2,
            &[early, all, none],
            &Params::default(),
        )
        .expect("frames");
        let plain = estimate_mean(&scores, &Params::default()).expect("frames");
        assert_eq!(b.mean, plain, "the mean is estimate_mean's");
        let first = b.groups[0].expect("frames");
        let want = scores[..200].iter().sum::<f64>() / 200.0;
        assert!(
            (first.mean - want).abs() < 1e-9 && first.n == 200,
            "{first:?}"
        );
        let i = first.interval.expect("200 frames");
        assert!(i.contains(first.mean) && i.lower < i.upper, "{first:?}");
        let every = b.groups[1].expect("frames");
        assert!((every.mean - plain.mean).abs() < 1e-9, "{every:?}");
        assert!(b.groups[2].is_none());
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
