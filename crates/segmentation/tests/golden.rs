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
