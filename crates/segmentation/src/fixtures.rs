//! A tiny ONNX model and its manifest, written in a few bytes, for tests and benchmarks that
//! need a real graph run through the real manifest path without a real network.
//!
//! The graph is one 1×1 convolution of a `[N, 3, 16, 32]` float input (N dynamic) into two
//! classes: class 0 ("road") scores `R + 0.5`, class 1 scores `G + B`, on values divided by
//! 255. So grey darker than 127.5 is road, and a constant colour's logits have a closed form
//! (its golden case). The ONNX protobuf is written by hand: ModelProto fields as `onnx.proto`
//! numbers them (IR version 8, opset 13).

use std::path::{Path, PathBuf};

use crate::SegError;
use crate::proto::{bytes_field, varint_field};

/// The tiny model's input width and height.
pub const TINY_WIDTH: u32 = 32;
pub const TINY_HEIGHT: u32 = 16;

/// The tiny model's logits for a constant colour: `[R/255 + 0.5, (G + B)/255]`.
#[must_use]
pub fn tiny_logits(rgb: [u8; 3]) -> [f32; 2] {
    let [r, g, b] = rgb.map(|v| f32::from(v) / 255.0);
    [r + 0.5, g + b]
}

/// Writes `tiny.onnx` and `tiny.toml` (its manifest, with a golden case) into `dir`; returns
/// the manifest's path.
pub fn write_tiny_model(dir: &Path) -> Result<PathBuf, SegError> {
    let onnx = dir.join("tiny.onnx");
    std::fs::write(&onnx, tiny_onnx()).map_err(io(&onnx))?;
    let fill = [10u8, 20, 30];
    let [l0, l1] = tiny_logits(fill);
    let input = fill.map(|v| f32::from(v) / 255.0);
    let pixels = TINY_WIDTH * TINY_HEIGHT;
    let manifest = format!(
        r#"# A 1×1 convolution into 2 classes (roadtruth_segmentation::fixtures): road = R + 0.5 > G + B.
name = "tiny"
onnx = "tiny.onnx"

[input]
name = "input"
width = {TINY_WIDTH}
height = {TINY_HEIGHT}
layout = "NCHW"
channel_order = "RGB"
resize = "bilinear"
normalize = [{{ divide = 255 }}]

[output]
name = "logits"
kind = "logits"
layout = "NCHW"
classes = 2
road_ids = [0]

[[golden]]
name = "constant colour 10,20,30 (closed form)"
fill_rgb = [10, 20, 30]
input_values = [{}, {}, {}]
logits = [{{ row = 0, col = 0, values = [{l0}, {l1}] }}]
argmax_histogram = [[0, {pixels}]]
road_fraction_bottom_half = 1.0

[golden.providers.cuda]
logit_tolerance = 0.01
"#,
        input[0], input[1], input[2]
    );
    let path = dir.join("tiny.toml");
    std::fs::write(&path, manifest).map_err(io(&path))?;
    Ok(path)
}

/// An I/O error on `path`, for `map_err`.
fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SegError {
    let path = path.to_path_buf();
    move |source| SegError::Io { path, source }
}

/// The ONNX bytes of the tiny model.
#[must_use]
pub fn tiny_onnx() -> Vec<u8> {
    tiny_graph([0.5, 0.0], None)
}

/// The per-class slopes of the tiny PRelu model: one positive, one negative.
pub const TINY_PRELU_SLOPES: [f32; 2] = [0.25, -1.5];

/// The tiny PRelu model's logits for a constant colour: `PRelu([R/255 − 0.25, (G + B)/255 −
/// 0.75], TINY_PRELU_SLOPES)`, so both signs occur over the colours.
#[must_use]
pub fn tiny_prelu_logits(rgb: [u8; 3]) -> [f32; 2] {
    let pre = tiny_prelu_inputs(rgb);
    [0, 1].map(|k| {
        let v = pre[k];
        if v > 0.0 { v } else { v * TINY_PRELU_SLOPES[k] }
    })
}

/// What the tiny PRelu model's `PRelu` receives for a constant colour: `[R/255 − 0.25,
/// (G + B)/255 − 0.75]`.
#[must_use]
pub fn tiny_prelu_inputs(rgb: [u8; 3]) -> [f32; 2] {
    let [r, g, b] = rgb.map(|v| f32::from(v) / 255.0);
    [r - 0.25, g + b - 0.75]
}

/// The ONNX bytes of the tiny model with a `PRelu` after its convolution (bias −0.25, −0.75),
/// its slope an initializer of shape `slope_dims` (`[2, 1, 1]`: one per class, as PyTorch
/// exports `nn.PReLU(2)`).
#[must_use]
pub fn tiny_prelu_onnx(slope_dims: &[i64]) -> Vec<u8> {
    tiny_graph([-0.25, -0.75], Some(slope_dims))
}

/// Writes `tiny_prelu.onnx` (slope `[2, 1, 1]`) and `tiny_prelu.toml` (the tiny manifest
/// without golden cases) into `dir`; returns the manifest's path.
pub fn write_tiny_prelu_model(dir: &Path) -> Result<PathBuf, SegError> {
    write_variant(dir, "tiny_prelu", &tiny_prelu_onnx(&[2, 1, 1]))
}

/// Writes `NAME.onnx` and `NAME.toml`, the tiny model's manifest without its golden cases, for
/// a variant of the tiny model with the same input and classes.
fn write_variant(dir: &Path, name: &str, onnx_bytes: &[u8]) -> Result<PathBuf, SegError> {
    let onnx = dir.join(format!("{name}.onnx"));
    std::fs::write(&onnx, onnx_bytes).map_err(io(&onnx))?;
    let tiny = write_tiny_model(dir)?;
    let text = std::fs::read_to_string(&tiny).map_err(io(&tiny))?;
    let cut = text.find("[[golden]]").unwrap_or(text.len());
    let manifest = text[..cut]
        .replace("name = \"tiny\"", &format!("name = \"{name}\""))
        .replace("onnx = \"tiny.onnx\"", &format!("onnx = \"{name}.onnx\""));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, manifest).map_err(io(&path))?;
    Ok(path)
}

fn tiny_graph(bias: [f32; 2], prelu: Option<&[i64]>) -> Vec<u8> {
    // Conv weights [2, 3, 1, 1] and bias [2].
    let weights: [f32; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0];
    let (h, w) = (i64::from(TINY_HEIGHT), i64::from(TINY_WIDTH));
    let value_info = |name: &str, channels: i64| value_info(name, [channels, h, w]);
    let node =
        |inputs: &[&str], output: &str, name: &str, op: &str| node(inputs, output, name, op, &[]);
    let mut graph = Vec::new();
    let conv_out = if prelu.is_some() { "pre" } else { "logits" };
    bytes_field(
        &mut graph,
        1,
        &node(&["input", "W", "B"], conv_out, "conv", "Conv"),
    );
    if prelu.is_some() {
        bytes_field(
            &mut graph,
            1,
            &node(&["pre", "slope"], "logits", "act", "PRelu"),
        );
    }
    bytes_field(&mut graph, 2, b"tiny");
    bytes_field(&mut graph, 5, &tensor("W", &[2, 3, 1, 1], &weights));
    bytes_field(&mut graph, 5, &tensor("B", &[2], &bias));
    if let Some(dims) = prelu {
        bytes_field(&mut graph, 5, &tensor("slope", dims, &TINY_PRELU_SLOPES));
    }
    bytes_field(&mut graph, 11, &value_info("input", 3));
    bytes_field(&mut graph, 12, &value_info("logits", 2));
    model(&graph)
}

/// A model of `graph` (IR version 8, opset 13).
fn model(graph: &[u8]) -> Vec<u8> {
    let mut opset = Vec::new();
    bytes_field(&mut opset, 1, b"");
    varint_field(&mut opset, 2, 13);
    let mut model = Vec::new();
    varint_field(&mut model, 1, 8); // ir_version
    bytes_field(&mut model, 2, b"roadtruth");
    bytes_field(&mut model, 7, graph);
    bytes_field(&mut model, 8, &opset);
    model
}

/// A float `TensorProto` (dims, data_type FLOAT, name, raw_data).
fn tensor(name: &str, dims: &[i64], values: &[f32]) -> Vec<u8> {
    let mut t = Vec::new();
    for &d in dims {
        varint_field(&mut t, 1, d as u64);
    }
    varint_field(&mut t, 2, 1); // FLOAT
    bytes_field(&mut t, 8, name.as_bytes());
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    bytes_field(&mut t, 9, &raw);
    t
}

/// A float tensor's `ValueInfoProto` of shape `[batch, dims…]` (`batch` a dim_param).
fn value_info(name: &str, dims: [i64; 3]) -> Vec<u8> {
    let mut shape = Vec::new();
    let mut batch = Vec::new();
    bytes_field(&mut batch, 2, b"batch");
    bytes_field(&mut shape, 1, &batch);
    for v in dims {
        let mut d = Vec::new();
        varint_field(&mut d, 1, v as u64);
        bytes_field(&mut shape, 1, &d);
    }
    let mut tensor_type = Vec::new();
    varint_field(&mut tensor_type, 1, 1); // FLOAT
    bytes_field(&mut tensor_type, 2, &shape);
    let mut type_proto = Vec::new();
    bytes_field(&mut type_proto, 1, &tensor_type);
    let mut vi = Vec::new();
    bytes_field(&mut vi, 1, name.as_bytes());
    bytes_field(&mut vi, 2, &type_proto);
    vi
}

/// A `NodeProto` of the default domain with integer-list attributes.
fn node(inputs: &[&str], output: &str, name: &str, op: &str, ints: &[(&str, &[i64])]) -> Vec<u8> {
    let mut node = Vec::new();
    for input in inputs {
        bytes_field(&mut node, 1, input.as_bytes());
    }
    bytes_field(&mut node, 2, output.as_bytes());
    bytes_field(&mut node, 3, name.as_bytes());
    bytes_field(&mut node, 4, op.as_bytes());
    for (attribute, values) in ints {
        let mut a = Vec::new();
        bytes_field(&mut a, 1, attribute.as_bytes());
        for &v in *values {
            varint_field(&mut a, 8, v as u64);
        }
        varint_field(&mut a, 20, 7); // INTS
        bytes_field(&mut node, 5, &a);
    }
    node
}

/// Channels between the tiny upsampling model's convolution and its `ConvTranspose`.
pub const TINY_UPSAMPLE_CHANNELS: usize = 24;

/// A pseudo-random weight in (−1, 1), the same on every machine.
fn weight(k: usize) -> f32 {
    let v = (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
    (v as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
}

/// The ONNX bytes of the tiny upsampling model: a 1×1 convolution of the tiny model's
/// `[N, 3, 16, 32]` input into [`TINY_UPSAMPLE_CHANNELS`] channels, then a `ConvTranspose`
/// with a 2×2 kernel, stride 2 and a bias into two classes at `[N, 2, 32, 64]`, with
/// `attributes` (name, values) added to the `ConvTranspose`; pseudo-random weights, so that
/// the order of the sums shows in the last bits. `then` puts one more node after it
/// (`BatchNormalization` with constant statistics, or `Relu`) before the logits.
#[must_use]
pub fn tiny_upsample_onnx(attributes: &[(&str, &[i64])], then: Option<&str>) -> Vec<u8> {
    let c = TINY_UPSAMPLE_CHANNELS;
    let (h, w) = (i64::from(TINY_HEIGHT), i64::from(TINY_WIDTH));
    let conv_w: Vec<f32> = (0..c * 3).map(weight).collect();
    let conv_b: Vec<f32> = (0..c).map(|k| weight(k + 1000) * 0.5).collect();
    let up_w: Vec<f32> = (0..c * 2 * 4).map(|k| weight(k + 2000)).collect();
    let up_b = [0.125f32, -0.375];
    let mut strides: Vec<(&str, &[i64])> = vec![("strides", &[2, 2])];
    strides.extend_from_slice(attributes);
    let up_out = if then.is_some() { "up" } else { "logits" };
    let mut graph = Vec::new();
    bytes_field(
        &mut graph,
        1,
        &node(&["input", "W", "B"], "mid", "conv", "Conv", &[]),
    );
    bytes_field(
        &mut graph,
        1,
        &node(
            &["mid", "UW", "UB"],
            up_out,
            "up",
            "ConvTranspose",
            &strides,
        ),
    );
    match then {
        Some("BatchNormalization") => bytes_field(
            &mut graph,
            1,
            &node(
                &["up", "scale", "shift", "mean", "var"],
                "logits",
                "bn",
                "BatchNormalization",
                &[],
            ),
        ),
        Some(op) => bytes_field(&mut graph, 1, &node(&["up"], "logits", "then", op, &[])),
        None => {}
    }
    bytes_field(&mut graph, 2, b"tiny_upsample");
    bytes_field(&mut graph, 5, &tensor("W", &[c as i64, 3, 1, 1], &conv_w));
    bytes_field(&mut graph, 5, &tensor("B", &[c as i64], &conv_b));
    bytes_field(&mut graph, 5, &tensor("UW", &[c as i64, 2, 2, 2], &up_w));
    bytes_field(&mut graph, 5, &tensor("UB", &[2], &up_b));
    if then == Some("BatchNormalization") {
        for (name, v) in [
            ("scale", [1.5f32, 0.75]),
            ("shift", [0.1, -0.2]),
            ("mean", [0.05, 0.3]),
            ("var", [2.0, 0.5]),
        ] {
            bytes_field(&mut graph, 5, &tensor(name, &[2], &v));
        }
    }
    bytes_field(&mut graph, 11, &value_info("input", [3, h, w]));
    bytes_field(&mut graph, 12, &value_info("logits", [2, 2 * h, 2 * w]));
    model(&graph)
}

/// Writes `tiny_upsample.onnx` ([`tiny_upsample_onnx`] without extra attributes or node) and
/// `tiny_upsample.toml` (the tiny manifest without golden cases) into `dir`; returns the
/// manifest's path.
pub fn write_tiny_upsample_model(dir: &Path) -> Result<PathBuf, SegError> {
    write_variant(dir, "tiny_upsample", &tiny_upsample_onnx(&[], None))
}
