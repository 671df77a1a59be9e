//! Golden values: run the manifest on a constant-colour image and compare the input tensor, the
//! logits, the argmax histogram and the road fraction with an independent reference, naming the
//! preprocessing step that explains a difference.

use image::{Rgb, RgbImage};
use serde::Serialize;

use crate::SegError;
use crate::manifest::{ChannelOrder, GoldenCase, InputSpec, Layout, Step, apply_steps};
use crate::onnx::{OnnxSegmenter, Probe};

/// One disagreement with a golden case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoldenFinding {
    /// The manifest field (or `model`) that explains the difference.
    pub field: String,
    pub message: String,
}

/// The result of one golden case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoldenReport {
    pub case: String,
    pub passed: bool,
    /// Input tensor value per tensor channel, as the manifest produces it.
    pub input_values: [f32; 3],
    /// Largest absolute logit difference over the listed pixels.
    pub max_logit_diff: Option<f32>,
    /// `[class, pixels]` of the argmax map (classes with pixels only).
    pub argmax_histogram: Vec<[u64; 2]>,
    pub road_fraction_bottom_half: f64,
    pub findings: Vec<GoldenFinding>,
}

/// Road fractions below this on a real image mean the model sees garbage: the signature of a
/// scale error (a missing `divide = 255`, or no mean/std), per the ESPNet MANIFEST.md.
pub const NEAR_ZERO_ROAD_FRACTION: f64 = 0.005;

/// A warning when a real road image gives almost no road, which points at the value steps.
#[must_use]
pub fn road_fraction_warning(road_fraction: f64) -> Option<String> {
    (road_fraction < NEAR_ZERO_ROAD_FRACTION).then(|| {
        format!(
            "the road fraction is {:.2} % on this image: near zero is the signature of a wrong value scale \
             (a missing `{{ divide = 255 }}` in input.normalize, or a missing mean/std); a wrong channel order \
             does not show here, the golden values catch it",
            100.0 * road_fraction
        )
    })
}

/// The tensor value per channel the steps make of a constant colour.
fn channel_values(order: ChannelOrder, steps: &[Step], fill_rgb: [u8; 3]) -> [f32; 3] {
    std::array::from_fn(|c| apply_steps(steps, c, f32::from(fill_rgb[order.source_channel(c)])))
}

fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

/// Which single change of the manifest's preprocessing makes `fill_rgb` give `expected`:
/// `None` when it already does, else the field and what to change.
#[must_use]
pub fn diagnose_input(
    input: &InputSpec,
    fill_rgb: [u8; 3],
    expected: [f32; 3],
    tol: f32,
) -> Option<GoldenFinding> {
    let order = input.channel_order;
    let steps = &input.normalize;
    let got = channel_values(order, steps, fill_rgb);
    if close(got, expected, tol) {
        return None;
    }
    let found = |field: String, message: String| Some(GoldenFinding { field, message });
    let swapped = order.swapped();
    if close(channel_values(swapped, steps, fill_rgb), expected, tol) {
        return found(
            "input.channel_order".into(),
            format!(
                "is \"{}\" but the golden input tensor matches \"{}\" (the model takes channel 0 = {})",
                order.name(),
                swapped.name(),
                if swapped == ChannelOrder::Bgr {
                    "blue"
                } else {
                    "red"
                }
            ),
        );
    }
    let reversed: Vec<Step> = steps.iter().map(|s| s.reversed()).collect();
    if close(channel_values(swapped, &reversed, fill_rgb), expected, tol) {
        return found(
            "input.channel_order".into(),
            format!(
                "is \"{}\" but the golden input tensor matches \"{}\" (with every per-channel normalize list in that order too)",
                order.name(),
                swapped.name()
            ),
        );
    }
    for (i, s) in steps.iter().enumerate() {
        let mut v = steps.clone();
        v[i] = s.reversed();
        if close(channel_values(order, &v, fill_rgb), expected, tol) {
            return found(
                format!("input.normalize[{i}]"),
                format!(
                    "`{s}` lists its per-channel values in the wrong order; the golden input matches `{}`",
                    s.reversed()
                ),
            );
        }
    }
    for (i, s) in steps.iter().enumerate() {
        let mut v = steps.clone();
        v.remove(i);
        if close(channel_values(order, &v, fill_rgb), expected, tol) {
            return found(
                format!("input.normalize[{i}]"),
                format!(
                    "`{s}` is not part of the model's preprocessing; the golden input matches without it"
                ),
            );
        }
    }
    for k in [255.0f32, 127.5] {
        for (op, step) in [
            ("divide", Step::Divide([k; 3])),
            ("multiply", Step::Multiply([k; 3])),
        ] {
            for pos in (0..=steps.len()).rev() {
                let mut v = steps.clone();
                v.insert(pos, step);
                if close(channel_values(order, &v, fill_rgb), expected, tol) {
                    return found(
                        "input.normalize".into(),
                        format!(
                            "a `{{ {op} = {k} }}` step is missing (as step {pos}); the golden input matches with it"
                        ),
                    );
                }
            }
        }
    }
    let c = (0..3)
        .max_by(|&a, &b| {
            (got[a] - expected[a])
                .abs()
                .total_cmp(&(got[b] - expected[b]).abs())
        })
        .unwrap_or(0);
    found(
        "input.normalize".into(),
        format!(
            "input tensor channel {c} is {} where the golden value is {}; no single change of channel_order or of one normalize step explains it",
            got[c], expected[c]
        ),
    )
}

/// Runs every golden case of the segmenter's manifest.
pub fn check_golden(seg: &mut OnnxSegmenter) -> Result<Vec<GoldenReport>, SegError> {
    let cases = seg.manifest().golden.clone();
    cases.iter().map(|case| check_case(seg, case)).collect()
}

fn check_case(seg: &mut OnnxSegmenter, case: &GoldenCase) -> Result<GoldenReport, SegError> {
    let input = seg.manifest().input.clone();
    let tol = case.tolerances(seg.device());
    let road_ids = seg.manifest().output.road_ids.clone();
    let img = RgbImage::from_pixel(input.width, input.height, Rgb(case.fill_rgb));
    let tensor = seg.input_tensor(&img)?;
    let plane = input.width as usize * input.height as usize;
    let input_values: [f32; 3] = std::array::from_fn(|c| match input.layout {
        Layout::Nchw => tensor[c * plane],
        Layout::Nhwc => tensor[c],
    });
    let mut findings = Vec::new();
    let mut input_ok = true;
    if let Some(expected) = case.input_values
        && !close(input_values, expected, tol.input)
    {
        input_ok = false;
        findings.extend(diagnose_input(&input, case.fill_rgb, expected, tol.input));
    }
    let probe = Probe {
        pixels: case.logits.iter().map(|l| (l.row, l.col)).collect(),
    };
    let (map, scores) = seg.classify_probed(&img, &probe)?;
    let downstream = if input_ok {
        "the input tensor matches, so the ONNX file or runtime differs from the reference's"
    } else {
        "follows from the input difference above"
    };
    let mut max_logit_diff = None;
    for (want, got) in case.logits.iter().zip(&scores) {
        if want.values.len() != got.len() {
            findings.push(GoldenFinding {
                field: "output.classes".into(),
                message: format!(
                    "the golden logits at ({}, {}) list {} classes, the model gives {}",
                    want.row,
                    want.col,
                    want.values.len(),
                    got.len()
                ),
            });
            continue;
        }
        let d = want
            .values
            .iter()
            .zip(got)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        max_logit_diff = Some(max_logit_diff.map_or(d, |m: f32| m.max(d)));
        if d.is_nan() || d > tol.logit {
            findings.push(GoldenFinding {
                field: if input_ok { "model".into() } else { "output".into() },
                message: format!(
                    "logits at (row {}, col {}) differ from the golden values by up to {d:.4} (tolerance {}); {downstream}",
                    want.row, want.col, tol.logit
                ),
            });
        }
    }
    let hist = map.histogram();
    let total = map.ids.len().max(1) as f64;
    let argmax_histogram: Vec<[u64; 2]> = hist
        .iter()
        .enumerate()
        .filter(|&(_, &n)| n > 0)
        .map(|(k, &n)| [k as u64, n])
        .collect();
    if !case.argmax_histogram.is_empty() {
        let want = |k: u64| {
            case.argmax_histogram
                .iter()
                .find(|e| e[0] == k)
                .map_or(0, |e| e[1])
        };
        let classes = case
            .argmax_histogram
            .iter()
            .map(|e| e[0])
            .chain(argmax_histogram.iter().map(|e| e[0]));
        let worst = classes
            .map(|k| {
                let got = hist.get(k as usize).copied().unwrap_or(0);
                (k, want(k), got)
            })
            .max_by_key(|&(_, w, g)| w.abs_diff(g));
        if let Some((k, w, g)) =
            worst.filter(|&(_, w, g)| w.abs_diff(g) as f64 / total > tol.histogram)
        {
            findings.push(GoldenFinding {
                field: if input_ok { "model".into() } else { "output".into() },
                message: format!("argmax class {k} has {g} pixels where the golden histogram has {w}; {downstream}"),
            });
        }
    }
    let road_fraction_bottom_half = map.road_fraction_bottom_half(&road_ids);
    if let Some(want) = case.road_fraction_bottom_half
        && (road_fraction_bottom_half - want).abs() > tol.road_fraction
    {
        {
            findings.push(GoldenFinding {
                field: if input_ok { "output.road_ids".into() } else { "output".into() },
                message: format!(
                    "road fraction of the bottom half is {road_fraction_bottom_half:.4} where the golden value is {want:.4}{}",
                    if input_ok { " (are the road ids right?)" } else { "; follows from the input difference above" }
                ),
            });
        }
    }
    Ok(GoldenReport {
        case: case.name.clone(),
        passed: findings.is_empty() && input_ok,
        input_values,
        max_logit_diff,
        argmax_histogram,
        road_fraction_bottom_half,
        findings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::ResizeMethod;

    fn espnet_like(order: ChannelOrder, normalize: Vec<Step>) -> InputSpec {
        InputSpec {
            name: "input".into(),
            width: 4,
            height: 2,
            layout: Layout::Nchw,
            channel_order: order,
            resize: ResizeMethod::Bilinear,
            normalize,
        }
    }

    const MEAN: [f32; 3] = [72.392_31, 82.908_936, 73.158_4];
    const STD: [f32; 3] = [45.319_22, 46.152_893, 44.914_833];

    fn right() -> Vec<Step> {
        vec![
            Step::Subtract(MEAN),
            Step::Divide(STD),
            Step::Divide([255.0; 3]),
        ]
    }

    #[test]
    fn the_right_preprocessing_has_nothing_to_diagnose() {
        let fill = [200, 100, 50];
        let expected = channel_values(ChannelOrder::Bgr, &right(), fill);
        assert_eq!(
            diagnose_input(
                &espnet_like(ChannelOrder::Bgr, right()),
                fill,
                expected,
                1e-6
            ),
            None
        );
    }

    #[test]
    fn rgb_for_a_bgr_model_is_named_as_the_channel_order() {
        let fill = [200, 100, 50];
        let expected = channel_values(ChannelOrder::Bgr, &right(), fill);
        let f = diagnose_input(
            &espnet_like(ChannelOrder::Rgb, right()),
            fill,
            expected,
            1e-6,
        )
        .expect("differs");
        assert_eq!(f.field, "input.channel_order");
        let reordered: Vec<Step> = right().iter().map(|s| s.reversed()).collect();
        let f = diagnose_input(
            &espnet_like(ChannelOrder::Rgb, reordered),
            fill,
            expected,
            1e-6,
        )
        .expect("differs");
        assert_eq!(f.field, "input.channel_order");
    }

    #[test]
    fn a_missing_divide_by_255_is_named_as_a_missing_step() {
        let fill = [128, 128, 128];
        let expected = channel_values(ChannelOrder::Bgr, &right(), fill);
        let f = diagnose_input(
            &espnet_like(ChannelOrder::Bgr, right()[..2].to_vec()),
            fill,
            expected,
            1e-6,
        )
        .expect("differs");
        assert_eq!(f.field, "input.normalize");
        assert!(
            f.message.contains("divide = 255") && f.message.contains("step 2"),
            "{}",
            f.message
        );
    }
}
