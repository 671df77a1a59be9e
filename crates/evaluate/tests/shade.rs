//! The shadow classes of a 09:00 simulated drive (a low winter sun: stretches of road wholly
//! in the shade of the buildings, stretches half in shade and stretches in sun) against the
//! simulator's own shadow truth per frame (`FrameStats::shadowed_road`: the share of road
//! pixels in strong shadow).
//!
//! Both tests fail today and are ignored until a rule classifies a road wholly in shade
//! (issue 26): the shadow class comes from the spread of road luma alone, and a road wholly
//! in shade has little spread. Run them with `--run-ignored all`.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::HashMap;
use std::sync::OnceLock;

use roadtruth_evaluate::{EvalOptions, EvalSummary, Event, FrameRecord, evaluate};
use roadtruth_simulator::drive::Params as SimParams;

mod support;

/// From this share of shadowed road pixels on, a frame's road is wholly in shade.
const FULL_SHADE: f64 = 0.9;
/// Up to this share a frame's road has no shadow.
const SUN: f64 = 0.02;
/// The least share of agreeing frames in each of the two groups.
const MIN_AGREEMENT: f64 = 0.9;

fn drive() -> &'static support::Drive {
    static DRIVE: OnceLock<support::Drive> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let params = SimParams {
            seconds: 60.0,
            start_unix_ns: 1_781_478_000_000_000_000, // 2026-06-15T09:00:00+10:00
            // Half the default size: the classes need only the lidar road pixels.
            width: 480,
            height: 302,
            ..SimParams::default()
        };
        support::shared_drive("shade-0900-60s", "ROADTRUTH_TEST_SHADE_DRIVE", &params)
    })
}

fn shadow_blind() -> (EvalSummary, Vec<FrameRecord>) {
    let options = EvalOptions::new(
        "label-topic:/segmentation/shadow_blind"
            .parse()
            .expect("model"),
    );
    let mut records = Vec::new();
    let summary = evaluate(&drive().path, &options, &mut |e| {
        if let Event::Frame { record, .. } = e {
            records.push(record.clone());
        }
    })
    .expect("evaluated");
    (summary, records)
}

fn shadow_class(record: &FrameRecord) -> Option<String> {
    record
        .conditions
        .iter()
        .find(|(name, _)| *name == "shadow_class")
        .and_then(|(_, v)| v.as_str().map(str::to_owned))
}

#[test]
#[ignore = "fails: no rule classifies a road wholly in shade yet (issue 26)"]
fn the_shadow_classes_agree_with_the_simulators_shadow_truth() {
    let truth: HashMap<i64, f64> = drive().shadowed_road.iter().copied().collect();
    assert!(!truth.is_empty(), "no shadow truth next to the drive");
    let (_, records) = shadow_blind();
    // (frames, agreeing) for road wholly in shade, partly in shade, in sun.
    let (mut full, mut partial, mut sun) = ((0, 0), (0, 0), (0, 0));
    let mut table: HashMap<(&str, String), usize> = HashMap::new();
    for r in &records {
        let (Some(&shadowed), Some(class)) = (truth.get(&r.stamp_ns), shadow_class(r)) else {
            continue;
        };
        let group = if shadowed >= FULL_SHADE {
            full.0 += 1;
            full.1 += usize::from(class != "none");
            "full shade"
        } else if shadowed <= SUN {
            sun.0 += 1;
            sun.1 += usize::from(class == "none");
            "sun"
        } else {
            partial.0 += 1;
            partial.1 += usize::from(class != "none");
            "partial shade"
        };
        *table.entry((group, class)).or_default() += 1;
    }
    let mut rows: Vec<_> = table.into_iter().collect();
    rows.sort();
    for ((group, class), n) in rows {
        println!("{group:>13} (truth) → shadow_class={class}: {n} frames");
    }
    let rate = |(n, ok): (usize, usize)| ok as f64 / n.max(1) as f64;
    println!(
        "road wholly in shade (shadowed_road ≥ {FULL_SHADE}): {} of {} classed as shadow ({:.1} %)",
        full.1,
        full.0,
        100.0 * rate(full)
    );
    println!(
        "road in sun (shadowed_road ≤ {SUN}): {} of {} classed none ({:.1} %)",
        sun.1,
        sun.0,
        100.0 * rate(sun)
    );
    println!(
        "road partly in shade: {} of {} classed as shadow ({:.1} %)",
        partial.1,
        partial.0,
        100.0 * rate(partial)
    );
    // The drive has every kind of stretch, else the rates say nothing.
    assert!(
        full.0 >= 20 && sun.0 >= 10 && partial.0 >= 10,
        "{full:?} {sun:?} {partial:?}"
    );
    assert!(rate(full) >= MIN_AGREEMENT, "full shade: {full:?}");
    assert!(rate(sun) >= MIN_AGREEMENT, "sun: {sun:?}");
}

#[test]
#[ignore = "fails: no rule classifies a road wholly in shade yet (issue 26)"]
fn shadow_blinds_worst_class_is_a_shadow_class() {
    let (summary, _) = shadow_blind();
    let shadow: Vec<_> = summary
        .by_condition
        .iter()
        .filter(|(class, _)| class.starts_with("shadow_class="))
        .collect();
    for (class, m) in &shadow {
        println!(
            "shadow_blind {class}: {:.2} % over {} frames",
            m.mean_validation_pct, m.frames
        );
    }
    let worst = shadow
        .iter()
        .min_by(|a, b| a.1.mean_validation_pct.total_cmp(&b.1.mean_validation_pct))
        .expect("shadow classes");
    assert_ne!(worst.0.as_str(), "shadow_class=none", "{shadow:?}");
}
