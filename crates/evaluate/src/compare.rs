//! Two evaluations of the same recording, frame by frame: the paired comparison of their
//! scores on the frames both scored, overall and per condition class (`roadtruth-stats`).

use std::collections::{BTreeMap, HashMap};

use roadtruth_stats::{Difference, Params};
use serde::Serialize;

use crate::record::FrameRecord;
use crate::summary::condition_classes;

/// b against a: differences are b − a, so `better` means b scores higher.
#[derive(Debug, Clone, Serialize)]
pub struct ModelComparison {
    /// Over every frame both scored; none when they share no scored frame.
    pub overall: Option<Difference>,
    /// Per condition class of a's frame (`suggested_condition=…`, `shadow_class=…`).
    pub by_condition: BTreeMap<String, Difference>,
}

/// The paired comparison of `b` against `a`, frames matched by index, in index order.
#[must_use]
pub fn compare_records(a: &[FrameRecord], b: &[FrameRecord], params: &Params) -> ModelComparison {
    let b_scores: HashMap<u64, f64> = b
        .iter()
        .filter_map(|r| Some((r.index, r.validation_pct()?)))
        .collect();
    let mut paired: Vec<(&FrameRecord, f64, f64)> = a
        .iter()
        .filter_map(|r| Some((r, r.validation_pct()?, *b_scores.get(&r.index)?)))
        .collect();
    paired.sort_by_key(|(r, _, _)| r.index);
    let overall: Vec<(f64, f64)> = paired.iter().map(|(_, x, y)| (*x, *y)).collect();
    let grouped: Vec<(String, f64, f64)> = paired
        .iter()
        .flat_map(|(r, x, y)| condition_classes(r).into_iter().map(move |c| (c, *x, *y)))
        .collect();
    ModelComparison {
        overall: roadtruth_stats::compare_paired(&overall, params),
        by_condition: roadtruth_stats::compare_groups(&grouped, params),
    }
}
