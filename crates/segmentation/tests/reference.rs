//! Rust against an independent Python reference (onnxruntime + numpy, same manifest): the road
//! masks on the KITTI images agree on ≥ 99 % of pixels.
#![allow(
    clippy::print_stdout,
    reason = "per-image agreement is the test's report"
)]

mod support;

use std::process::Command;

use roadtruth_segmentation::OnnxSegmenter;

fn agree(variant: &str) {
    let (Some(m), Some(opts), Some(images), Some(py)) = (
        support::espnet(variant),
        support::runtime(),
        support::kitti_images(),
        support::python(),
    ) else {
        return;
    };
    let out = tempfile::tempdir().expect("tempdir");
    // The reference reads the same manifest; write it with the resolved ONNX path.
    let manifest = out.path().join("manifest.toml");
    let text = std::fs::read_to_string(&m.path).expect("manifest");
    let text = text.replace(
        &format!("onnx = \"../../shared/data/models/espnet_cityscapes/espnet_{variant}.onnx\""),
        &format!("onnx = {:?}", m.onnx.display().to_string()),
    );
    std::fs::write(&manifest, text).expect("write manifest");
    let status = Command::new(&py)
        .arg(support::repo().join("scripts/reference/espnet_reference.py"))
        .arg(&manifest)
        .arg("--out")
        .arg(out.path())
        .args(&images)
        .status()
        .expect("python runs");
    assert!(status.success(), "the reference failed");
    let mut seg = OnnxSegmenter::new(&m, &opts).expect("session");
    let mut worst = 1.0f64;
    for path in &images {
        let rgb = image::open(path).expect("image").to_rgb8();
        let ours = seg.segment(&rgb).expect("segment");
        let stem = path.file_stem().expect("stem").to_string_lossy();
        let theirs = image::open(out.path().join(format!("{stem}.mask.png")))
            .expect("reference mask")
            .to_luma8();
        assert_eq!((theirs.width(), theirs.height()), (ours.width, ours.height));
        let same = ours
            .data
            .iter()
            .zip(theirs.as_raw())
            .filter(|(a, b)| a == b)
            .count();
        let agreement = same as f64 / ours.data.len() as f64;
        println!(
            "{variant} {stem}: agreement {:.4} %, road fraction ours {:.4}",
            100.0 * agreement,
            ours.road_fraction()
        );
        worst = worst.min(agreement);
    }
    println!(
        "{variant}: worst agreement over {} images {:.4} %",
        images.len(),
        100.0 * worst
    );
    assert!(worst >= 0.99, "agreement {worst}");
}

#[test]
fn espnet_p2_q8_masks_match_the_python_reference_on_kitti() {
    agree("p2_q8");
}

#[test]
fn espnet_p2_q3_masks_match_the_python_reference_on_kitti() {
    agree("p2_q3");
}
