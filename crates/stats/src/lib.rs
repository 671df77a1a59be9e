//! How sure a mean of frame scores is. At 10 Hz neighbouring frames are nearly the same
//! picture, so 300 frames of a 30 s drive are not 300 independent trials: this crate gives a
//! mean of scores **in time order** its 95 % interval by the moving-block bootstrap, the
//! effective number of independent frames behind it, the share of frames per band with
//! intervals, and the paired comparison of two models on the same frames with a verdict.
//!
//! Pure and deterministic: no files, no clock, no global random state; the same scores and the
//! same [`Params::seed`] give the same interval. Used by `roadtruth eval`'s summary, the
//! store's region statistics and Table II, and the API's comparisons. Not for the scores
//! themselves (`roadtruth-pipeline`) nor for where frames are (`roadtruth-store`).
//!
//! Start with [`estimate_mean`] ([`Estimate`]), [`Dependence`] (block length, effective n)
//! and [`compare_paired`] ([`Difference`], [`Verdict`]).

mod bootstrap;
mod dependence;
mod paired;

pub use bootstrap::{
    Breakdown, Estimate, Interval, estimate_breakdown, estimate_mean, estimate_mean_and_shares,
    estimate_shares,
};
pub use dependence::{Dependence, autocorrelation};
pub use paired::{Difference, Verdict, compare_groups, compare_paired};

use serde::{Deserialize, Serialize};

/// The numbers of every interval, with their defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Coverage of every interval (0.95: a 95 % interval).
    pub confidence: f64,
    /// Bootstrap replicates per interval (1,000: the 2.5 % and 97.5 % quantiles then rest on
    /// 25 replicates each).
    pub replicates: usize,
    /// Seed of the bootstrap's random stream (PCG-64, which gives the same stream on every
    /// platform and version).
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            confidence: 0.95,
            replicates: 1000,
            seed: 0x726f_6164_7472_7574, // "roadtrut"
        }
    }
}
