//! Two models on the same frames: the per-frame differences (b − a) on the frames both scored,
//! their mean with its moving-block interval, and a verdict at the interval's level. Pairing
//! takes out what the frames share (the same road, light and lidar truth), so a difference far
//! smaller than either model's own interval can still be detected.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::Params;
use crate::bootstrap::{Estimate, estimate_mean};

/// What the interval of a difference b − a says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The whole interval is above 0: b scores higher than a.
    Better,
    /// The whole interval is below 0: b scores lower than a.
    Worse,
    /// The interval holds 0 (or there are too few paired frames for one).
    NoDetectableDifference,
}

impl Verdict {
    /// The verdict's name as the API and summary write it.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Better => "better",
            Self::Worse => "worse",
            Self::NoDetectableDifference => "no_detectable_difference",
        }
    }
}

/// The difference of two models on the frames both scored.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Difference {
    /// The mean of b − a, its interval and effective n (`n` = the frames both scored).
    #[serde(flatten)]
    pub estimate: Estimate,
    pub verdict: Verdict,
}

/// The paired comparison of `pairs` (a's score, b's score), in time order; none when empty.
#[must_use]
pub fn compare_paired(pairs: &[(f64, f64)], params: &Params) -> Option<Difference> {
    let d: Vec<f64> = pairs.iter().map(|(a, b)| b - a).collect();
    let estimate = estimate_mean(&d, params)?;
    let verdict = match estimate.interval {
        Some(i) if i.lower > 0.0 => Verdict::Better,
        Some(i) if i.upper < 0.0 => Verdict::Worse,
        _ => Verdict::NoDetectableDifference,
    };
    Some(Difference { estimate, verdict })
}

/// The paired comparison within each group (a condition class, a region): `pairs` are
/// (group, a's score, b's score) in time order; each group keeps that order.
#[must_use]
pub fn compare_groups<K: Ord + Clone>(
    pairs: &[(K, f64, f64)],
    params: &Params,
) -> BTreeMap<K, Difference> {
    let mut groups: BTreeMap<K, Vec<(f64, f64)>> = BTreeMap::new();
    for (k, a, b) in pairs {
        groups.entry(k.clone()).or_default().push((*a, *b));
    }
    groups
        .into_iter()
        .filter_map(|(k, p)| Some((k, compare_paired(&p, params)?)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_against_itself_shows_no_detectable_difference() {
        let pairs: Vec<(f64, f64)> = (0..200)
            .map(|i| 90.0 + f64::from(i % 9))
            .map(|s| (s, s))
            .collect();
        let d = compare_paired(&pairs, &Params::default()).expect("pairs");
        assert_eq!(d.verdict, Verdict::NoDetectableDifference);
        assert!(d.estimate.mean.abs() < 1e-12, "{d:?}");
    }

    #[test]
    fn a_steady_gain_is_better_and_a_loss_worse_per_group() {
        let pairs: Vec<(&str, f64, f64)> = (0..300)
            .map(|i| {
                let s = 90.0 + f64::from(i % 7);
                match i % 3 {
                    0 => ("gain", s, s + 2.0 + f64::from(i % 2)),
                    1 => ("loss", s, s - 2.0),
                    _ => ("same", s, s),
                }
            })
            .collect();
        let g = compare_groups(&pairs, &Params::default());
        assert_eq!(g["gain"].verdict, Verdict::Better);
        assert_eq!(g["loss"].verdict, Verdict::Worse);
        assert_eq!(g["same"].verdict, Verdict::NoDetectableDifference);
    }
}
