//! The ESPNet manifests' golden values reproduce, and wrong preprocessing is named by step.
#![allow(
    clippy::print_stdout,
    reason = "the measured numbers are the test's report"
)]

mod support;

use roadtruth_segmentation::OnnxSegmenter;
use roadtruth_segmentation::golden::check_golden;
use roadtruth_segmentation::manifest::{ChannelOrder, Step};

fn run_golden(variant: &str) {
    let (Some(m), Some(opts)) = (support::espnet(variant), support::runtime()) else {
        return;
    };
    let mut seg = OnnxSegmenter::new(&m, &opts).expect("session");
    let reports = check_golden(&mut seg).expect("golden run");
    assert_eq!(reports.len(), 2);
    for r in &reports {
        println!(
            "{variant} {}: input {:?}, max logit diff {:?}, histogram {:?}, road (bottom half) {:.4}",
            r.case,
            r.input_values,
            r.max_logit_diff,
            r.argmax_histogram,
            r.road_fraction_bottom_half
        );
        assert!(r.passed, "{variant} {}: {:?}", r.case, r.findings);
        assert!(r.max_logit_diff.expect("logits compared") <= 1e-3);
    }
}

#[test]
fn espnet_p2_q8_reproduces_its_golden_values() {
    run_golden("p2_q8");
}

#[test]
fn espnet_p2_q3_reproduces_its_golden_values() {
    run_golden("p2_q3");
}

#[test]
fn rgb_for_the_bgr_model_passes_grey_but_the_colour_case_names_the_channel_order() {
    let (Some(mut m), Some(opts)) = (support::espnet("p2_q8"), support::runtime()) else {
        return;
    };
    m.input.channel_order = ChannelOrder::Rgb;
    let mut seg = OnnxSegmenter::new(&m, &opts).expect("session");
    let reports = check_golden(&mut seg).expect("golden run");
    assert!(
        reports[0].passed,
        "grey is the same in RGB and BGR: {:?}",
        reports[0].findings
    );
    assert!(!reports[1].passed);
    println!("{:?}", reports[1].findings);
    assert_eq!(reports[1].findings[0].field, "input.channel_order");
}

#[test]
fn a_missing_divide_by_255_is_named_by_the_golden_comparison() {
    let (Some(mut m), Some(opts)) = (support::espnet("p2_q3"), support::runtime()) else {
        return;
    };
    m.input.normalize.retain(|s| *s != Step::Divide([255.0; 3]));
    let mut seg = OnnxSegmenter::new(&m, &opts).expect("session");
    let reports = check_golden(&mut seg).expect("golden run");
    for r in &reports {
        assert!(!r.passed);
        println!("{}: {:?}", r.case, r.findings);
        assert_eq!(r.findings[0].field, "input.normalize");
        assert!(
            r.findings[0].message.contains("divide = 255"),
            "{}",
            r.findings[0].message
        );
    }
}

/// The session layouts `eval` runs (`--sessions N --threads T`, spinning on or off) give the
/// same golden values: two sessions of one intra-op thread each, run at once from two threads.
#[test]
fn espnet_p2_q8_golden_values_hold_in_two_sessions_of_one_thread_run_at_once() {
    let (Some(m), Some(opts)) = (support::espnet("p2_q8"), support::runtime()) else {
        return;
    };
    let options = roadtruth_segmentation::RuntimeOptions {
        intra_threads: 1,
        sessions: 2,
        ..opts
    };
    let pool = roadtruth_segmentation::SessionPool::new(&m, &options, 2).expect("sessions");
    assert_eq!(pool.len(), 2);
    let reports: Vec<_> = std::thread::scope(|s| {
        let runs: Vec<_> = (0..2)
            .map(|_| s.spawn(|| pool.with(|seg| check_golden(seg).expect("golden run"))))
            .collect();
        runs.into_iter()
            .flat_map(|r| r.join().expect("a run panicked"))
            .collect()
    });
    assert_eq!(reports.len(), 4);
    for r in &reports {
        println!("{}: max logit diff {:?}", r.case, r.max_logit_diff);
        assert!(r.passed, "{}: {:?}", r.case, r.findings);
        assert!(r.max_logit_diff.expect("logits compared") <= 1e-3);
    }
    assert!(
        pool.images_run_per_session().iter().all(|&n| n > 0),
        "both sessions ran: {:?}",
        pool.images_run_per_session()
    );
}
