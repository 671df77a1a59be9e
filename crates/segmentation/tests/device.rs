//! Execution providers and batches: the tiny ONNX model of `fixtures` through the manifest
//! path on the CPU, the errors for a provider the library does not have, `auto`'s fallback,
//! and ESPNet's golden values on CUDA where a CUDA device is present.

#![allow(clippy::print_stdout, reason = "reports images/s")]

mod support;

use std::time::Instant;

use image::{Rgb, RgbImage};
use roadtruth_segmentation::fixtures::{TINY_HEIGHT, TINY_WIDTH, tiny_logits, write_tiny_model};
use roadtruth_segmentation::golden::check_golden;
use roadtruth_segmentation::{Device, Manifest, OnnxSegmenter, Probe, RuntimeOptions};

fn tiny(dir: &std::path::Path) -> Manifest {
    Manifest::load(&write_tiny_model(dir).expect("tiny model")).expect("tiny manifest")
}

#[test]
fn the_tiny_model_passes_its_golden_case_on_the_cpu_through_the_manifest() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest = tiny(dir.path());
    let mut seg = OnnxSegmenter::new(&manifest, &options).expect("session");
    assert_eq!(seg.device(), Device::Cpu);
    assert!(seg.graph().dynamic_batch, "{:?}", seg.graph());
    let reports = check_golden(&mut seg).expect("golden");
    assert!(reports.iter().all(|r| r.passed), "{reports:#?}");
    // The logits are the closed form, read back from the graph.
    let fill = [200, 10, 20];
    let img = RgbImage::from_pixel(TINY_WIDTH, TINY_HEIGHT, Rgb(fill));
    let probe = Probe {
        pixels: vec![(3, 5)],
    };
    let (map, scores) = seg.classify_probed(&img, &probe).expect("runs");
    let want = tiny_logits(fill);
    assert!((scores[0][0] - want[0]).abs() < 1e-5 && (scores[0][1] - want[1]).abs() < 1e-5);
    assert!(map.ids.iter().all(|&id| id == 0), "R + 0.5 > G + B: road");
    assert_eq!(seg.images_run(), 2);
}

#[test]
fn a_batch_of_four_gives_the_masks_of_four_single_runs_in_one_call() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest = tiny(dir.path());
    let mut seg = OnnxSegmenter::new(&manifest, &options).expect("session");
    // Road where the image is dark, not road where it is bright; a different split each.
    let images: Vec<RgbImage> = (0..4u32)
        .map(|k| {
            RgbImage::from_fn(64, 32, |x, _| {
                if x < 8 + 12 * k {
                    Rgb([40, 40, 40])
                } else {
                    Rgb([200, 200, 200])
                }
            })
        })
        .collect();
    let refs: Vec<&RgbImage> = images.iter().collect();
    let mut tensor = Vec::new();
    OnnxSegmenter::fill_batch(&manifest, &refs, &mut tensor).expect("fill");
    let batched = seg.classify_prepared(&tensor, 4).expect("batch");
    assert_eq!(seg.last_timings().images, 4, "one call for the four");
    let single: Vec<_> = refs
        .iter()
        .map(|img| seg.classify_batch(&[img]).expect("single").remove(0))
        .collect();
    assert_eq!(batched, single);
    let road: Vec<usize> = batched
        .iter()
        .map(|m| m.ids.iter().filter(|&&id| id == 0).count())
        .collect();
    assert!(road.windows(2).all(|w| w[0] < w[1]), "{road:?}");
    assert_eq!(seg.images_run(), 8);
}

#[test]
fn an_explicit_gpu_device_that_the_library_lacks_names_what_to_install() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest = tiny(dir.path());
    // Load the library first, to ask it what it has.
    OnnxSegmenter::new(&manifest, &options).expect("cpu session");
    for (device, hint) in [
        (Device::Cuda, "onnxruntime-gpu"),
        (Device::TensorRt, "onnxruntime-gpu"),
        (Device::OpenVino, "onnxruntime-openvino"),
    ] {
        if device.compiled_in().expect("providers") {
            support::not_here(format_args!(
                "{device}: the library has {}",
                device.provider_name()
            ));
            continue;
        }
        let e = OnnxSegmenter::new(
            &manifest,
            &RuntimeOptions {
                device,
                ..options.clone()
            },
        )
        .expect_err("no such provider");
        let msg = e.to_string();
        assert!(e.is_environment(), "{msg}");
        assert!(
            msg.contains(&format!("--device {device}"))
                && msg.contains(device.provider_name())
                && msg.contains(hint)
                && msg.contains("ROADTRUTH_ORT_LIBRARY"),
            "{msg}"
        );
    }
}

#[test]
fn auto_takes_the_cpu_when_the_library_has_no_gpu_provider() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest = tiny(dir.path());
    OnnxSegmenter::new(&manifest, &options).expect("cpu session");
    let gpu = [Device::Cuda, Device::OpenVino]
        .into_iter()
        .any(|d| d.compiled_in().expect("providers"));
    let seg = OnnxSegmenter::new(
        &manifest,
        &RuntimeOptions {
            device: Device::Auto,
            ..options
        },
    )
    .expect("auto never fails for want of a GPU");
    if gpu {
        support::not_here(format_args!(
            "this library has a GPU provider; auto chose {}",
            seg.device()
        ));
        return;
    }
    assert_eq!(seg.device(), Device::Cpu);
}

#[test]
fn espnet_golden_values_hold_on_cuda_where_a_cuda_device_is_present() {
    let Some(options) = support::runtime() else {
        return;
    };
    let Some(manifest) = support::espnet("p2_q8") else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    OnnxSegmenter::new(&tiny(dir.path()), &options).expect("cpu session");
    if !Device::Cuda.compiled_in().expect("providers") {
        support::not_here(format_args!(
            "the ONNX Runtime library has no CUDAExecutionProvider (install {})",
            Device::Cuda.install_hint()
        ));
        return;
    }
    let cuda = RuntimeOptions {
        device: Device::Cuda,
        ..options
    };
    let mut seg = match OnnxSegmenter::new(&manifest, &cuda) {
        Ok(seg) => seg,
        Err(e) => {
            support::not_here(format_args!("no usable CUDA device: {e}"));
            return;
        }
    };
    let reports = check_golden(&mut seg).expect("golden");
    assert!(reports.iter().all(|r| r.passed), "{reports:#?}");
    let Some(images) = support::kitti_images() else {
        return;
    };
    let rgbs: Vec<RgbImage> = images
        .iter()
        .map(|p| image::open(p).expect("image").to_rgb8())
        .collect();
    for rgb in rgbs.iter().take(2) {
        seg.segment(rgb).expect("warm-up");
    }
    let started = Instant::now();
    for rgb in &rgbs {
        seg.segment(rgb).expect("runs");
    }
    let per_s = rgbs.len() as f64 / started.elapsed().as_secs_f64();
    println!(
        "ESPNet p2_q8 on CUDA: golden values hold; {per_s:.1} images/s over {} images",
        rgbs.len()
    );
}
