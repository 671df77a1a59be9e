//! roadtruth's own kernels (crate::kernels: `PRelu`, `ConvTranspose` with stride = kernel)
//! against ONNX Runtime's: the same values, bit for bit, on the tiny PRelu model (every pixel,
//! both signs, a negative slope), on the tiny upsampling model (every output pixel, 24-channel
//! sums of pseudo-random weights) and on ESPNet with real KITTI images; and the nodes really
//! run on them.

mod support;

use image::{Rgb, RgbImage};
use roadtruth_segmentation::fixtures::{
    TINY_HEIGHT, TINY_WIDTH, tiny_prelu_inputs, tiny_prelu_logits, write_tiny_prelu_model,
    write_tiny_upsample_model,
};
use roadtruth_segmentation::{Manifest, OnnxSegmenter, Probe, RuntimeOptions};

/// Both kinds of session: (roadtruth's kernels, ONNX Runtime's only).
fn sessions(manifest: &Manifest, options: &RuntimeOptions) -> (OnnxSegmenter, OnnxSegmenter) {
    let own = OnnxSegmenter::new(manifest, options).expect("session with roadtruth's kernels");
    let ort = OnnxSegmenter::new(
        manifest,
        &RuntimeOptions {
            ort_kernels_only: true,
            ..options.clone()
        },
    )
    .expect("session with ONNX Runtime's kernels");
    (own, ort)
}

/// How many of the probed values differ in their bits, and the first that does.
fn differences(own: &[Vec<f32>], ort: &[Vec<f32>]) -> (usize, Option<String>) {
    let mut count = 0;
    let mut first = None;
    for (p, (a, b)) in own.iter().zip(ort).enumerate() {
        assert_eq!(a.len(), b.len());
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            if x.to_bits() != y.to_bits() {
                count += 1;
                first.get_or_insert_with(|| format!("pixel {p} class {k}: {x} against {y}"));
            }
        }
    }
    (count, first)
}

#[test]
fn the_tiny_prelu_model_gives_onnx_runtimes_values_bit_for_bit_at_every_pixel() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest =
        Manifest::load(&write_tiny_prelu_model(dir.path()).expect("model")).expect("manifest");
    let (mut own, mut ort) = sessions(&manifest, &options);
    assert_eq!(
        own.own_kernel_nodes(),
        1,
        "the PRelu node runs on roadtruth's kernel"
    );
    assert_eq!(ort.own_kernel_nodes(), 0);
    // A colour per pixel, at the model's own size (no resize): both signs in both classes.
    let colour = |x: u32, y: u32| [(x * 8) as u8, (y * 16) as u8, ((x * 5 + y * 3) % 64) as u8];
    let img = RgbImage::from_fn(TINY_WIDTH, TINY_HEIGHT, |x, y| Rgb(colour(x, y)));
    let pixels: Vec<(u32, u32)> = (0..TINY_HEIGHT)
        .flat_map(|r| (0..TINY_WIDTH).map(move |c| (r, c)))
        .collect();
    let probe = Probe {
        pixels: pixels.clone(),
    };
    let (own_map, own_scores) = own.classify_probed(&img, &probe).expect("runs");
    let (ort_map, ort_scores) = ort.classify_probed(&img, &probe).expect("runs");
    assert_eq!(
        differences(&own_scores, &ort_scores),
        (0, None),
        "values differ"
    );
    assert_eq!(own_map, ort_map);
    let mut negative = [0usize; 2];
    for (&(r, c), got) in pixels.iter().zip(&own_scores) {
        let want = tiny_prelu_logits(colour(c, r));
        for k in 0..2 {
            assert!(
                (got[k] - want[k]).abs() < 1e-6,
                "pixel ({r}, {c}) class {k}: {} against the closed form {}",
                got[k],
                want[k]
            );
            if tiny_prelu_inputs(colour(c, r))[k] < 0.0 {
                negative[k] += 1;
            }
        }
    }
    assert!(
        negative[0] > 0 && negative[1] > 0,
        "negative inputs (the slope's side) in both classes: {negative:?}"
    );
}

#[test]
fn the_tiny_upsampling_model_gives_onnx_runtimes_values_bit_for_bit_at_every_output_pixel() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest =
        Manifest::load(&write_tiny_upsample_model(dir.path()).expect("model")).expect("manifest");
    let (mut own, mut ort) = sessions(&manifest, &options);
    assert_eq!(
        own.own_kernel_nodes(),
        1,
        "the ConvTranspose runs on roadtruth's kernel"
    );
    assert_eq!(ort.own_kernel_nodes(), 0);
    let img = RgbImage::from_fn(TINY_WIDTH, TINY_HEIGHT, |x, y| {
        Rgb([(x * 8) as u8, (y * 16) as u8, ((x * 5 + y * 3) % 256) as u8])
    });
    // Every pixel of the 64 × 32 output: all four kernel positions of every input pixel.
    let pixels: Vec<(u32, u32)> = (0..2 * TINY_HEIGHT)
        .flat_map(|r| (0..2 * TINY_WIDTH).map(move |c| (r, c)))
        .collect();
    let probe = Probe { pixels };
    let (own_map, own_scores) = own.classify_probed(&img, &probe).expect("runs");
    let (ort_map, ort_scores) = ort.classify_probed(&img, &probe).expect("runs");
    assert_eq!(own.last_output_shape(), [1, 2, 32, 64]);
    assert!(
        own_scores.iter().flatten().all(|v| v.is_finite()),
        "every output pixel was probed"
    );
    assert_eq!(
        differences(&own_scores, &ort_scores),
        (0, None),
        "values differ"
    );
    assert_eq!(own_map, ort_map);
    let road = own_map.ids.iter().filter(|&&id| id == 0).count();
    assert!(
        road > 0 && road < own_map.ids.len(),
        "both classes occur: {road} road"
    );
}

#[test]
fn espnet_gives_the_same_logits_on_roadtruths_kernels_as_on_onnx_runtimes() {
    let (Some(manifest), Some(options), Some(images)) = (
        support::espnet("p2_q8"),
        support::runtime(),
        support::kitti_images(),
    ) else {
        return;
    };
    let (mut own, mut ort) = sessions(&manifest, &options);
    // 20 PRelu and two of the three ConvTranspose (the third feeds a BatchNormalization,
    // which ONNX Runtime folds into it).
    assert_eq!(
        own.own_kernel_nodes(),
        22,
        "ESPNet's PRelu and ConvTranspose nodes run on roadtruth's kernels"
    );
    assert_eq!(ort.own_kernel_nodes(), 0);
    // A grid of 2 × 2 output pixels over the whole 1024 × 512 map, every class at each: the
    // last layer's 2 × 2 ConvTranspose gives each of the four its own weights.
    let probe = Probe {
        pixels: (0..16)
            .flat_map(|r| (0..32).map(move |c| (r * 32 + 6, c * 32 + 10)))
            .flat_map(|(r, c)| [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)])
            .collect(),
    };
    for path in images.iter().take(2) {
        let rgb = image::open(path).expect("image").to_rgb8();
        let (own_map, own_scores) = own.classify_probed(&rgb, &probe).expect("runs");
        let (ort_map, ort_scores) = ort.classify_probed(&rgb, &probe).expect("runs");
        assert_eq!(
            differences(&own_scores, &ort_scores),
            (0, None),
            "{}: logits differ",
            path.display()
        );
        assert!(
            own_map == ort_map,
            "{}: the class maps differ at {} pixels",
            path.display(),
            own_map
                .ids
                .iter()
                .zip(&ort_map.ids)
                .filter(|(a, b)| a != b)
                .count()
        );
    }
}
