//! The shadow classes of a 09:00 simulated drive (a low winter sun: stretches of road wholly
//! in the shade of the buildings, stretches half in shade, stretches under the car park's
//! roof) against the simulator's own truth per frame (`FrameStats::shadowed_road`: the share
//! of road pixels in strong shadow; `FrameStats::covered_road`: the share under the roof).
//!
//! Before issue 26 the shadow class came from the spread of road luma alone, and a road wholly
//! in shade has little spread: 18 of its 166 frames were a shadow class, and `shadow: none`
//! was `shadow_blind`'s worst class.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::HashMap;
use std::sync::OnceLock;

use roadtruth_evaluate::{EvalOptions, EvalSummary, Event, FrameRecord, evaluate};
use roadtruth_simulator::drive::Params as SimParams;

mod support;

/// From this share of shadowed road pixels on, a frame's road is wholly in shade.
const FULL_SHADE: f64 = 0.9;
/// Up to this share a frame's road is (nearly) all in sun. No frame of this drive is outside
/// the car park with less than 2 % of its road in shade (poles, trees and parked cars shade a
/// few percent), so "in sun" allows a tenth.
const SUN: f64 = 0.1;
/// From this share of road pixels under the car park's roof on, a frame is "covered": no
/// direct sun, but dark rather than in strong shadow in the simulator's truth. The pipeline
/// cannot tell a roof from a building's shade (both block the sun): these frames are shown,
/// not checked.
const COVERED: f64 = 0.02;
/// The least share of agreeing frames in each of the two checked groups.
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
fn the_shadow_classes_agree_with_the_simulators_shadow_truth() {
    let truth: HashMap<i64, (f64, f64)> = drive()
        .shadowed_road
        .iter()
        .map(|&(stamp, shadowed, covered)| (stamp, (shadowed, covered)))
        .collect();
    assert!(!truth.is_empty(), "no shade truth next to the drive");
    let (_, records) = shadow_blind();
    // (frames, agreeing): road wholly in shade (a shadow class), road in sun (not `full`).
    let (mut full, mut sun, mut sun_none) = ((0, 0), (0, 0), 0);
    let mut table: HashMap<(&str, String), usize> = HashMap::new();
    for r in &records {
        let (Some(&(shadowed, covered)), Some(class)) = (truth.get(&r.stamp_ns), shadow_class(r))
        else {
            continue;
        };
        let group = if covered >= COVERED {
            "covered"
        } else if shadowed >= FULL_SHADE {
            full.0 += 1;
            full.1 += usize::from(class != "none");
            "full shade"
        } else if shadowed <= SUN {
            sun.0 += 1;
            sun.1 += usize::from(class != "full");
            sun_none += usize::from(class == "none");
            "sun"
        } else {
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
        "road in sun (shadowed_road ≤ {SUN}): {} of {} not classed full ({:.1} %), {sun_none} none",
        sun.1,
        sun.0,
        100.0 * rate(sun)
    );
    // The drive has both kinds of stretch, else the rates say nothing.
    assert!(full.0 >= 20 && sun.0 >= 10, "{full:?} {sun:?}");
    assert!(rate(full) >= MIN_AGREEMENT, "full shade: {full:?}");
    assert!(rate(sun) >= MIN_AGREEMENT, "sun: {sun:?}");
}

#[test]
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
