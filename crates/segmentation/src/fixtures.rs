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
    let onnx = dir.join("tiny_prelu.onnx");
    std::fs::write(&onnx, tiny_prelu_onnx(&[2, 1, 1])).map_err(io(&onnx))?;
    let tiny = write_tiny_model(dir)?;
    let text = std::fs::read_to_string(&tiny).map_err(io(&tiny))?;
    let cut = text.find("[[golden]]").unwrap_or(text.len());
    let manifest = text[..cut]
        .replace("name = \"tiny\"", "name = \"tiny_prelu\"")
        .replace("onnx = \"tiny.onnx\"", "onnx = \"tiny_prelu.onnx\"");
    let path = dir.join("tiny_prelu.toml");
    std::fs::write(&path, manifest).map_err(io(&path))?;
    Ok(path)
}

fn tiny_graph(bias: [f32; 2], prelu: Option<&[i64]>) -> Vec<u8> {
    // Conv weights [2, 3, 1, 1] and bias [2].
    let weights: [f32; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0];
    let tensor = |name: &str, dims: &[i64], values: &[f32]| {
        let mut t = Vec::new();
        for &d in dims {
            varint_field(&mut t, 1, d as u64);
        }
        varint_field(&mut t, 2, 1); // FLOAT
        bytes_field(&mut t, 8, name.as_bytes());
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        bytes_field(&mut t, 9, &raw);
        t
    };
    let value_info = |name: &str, channels: i64| {
        let mut shape = Vec::new();
        let dim_param = |p: &str| {
            let mut d = Vec::new();
            bytes_field(&mut d, 2, p.as_bytes());
            d
        };
        let dim_value = |v: i64| {
            let mut d = Vec::new();
            varint_field(&mut d, 1, v as u64);
            d
        };
        bytes_field(&mut shape, 1, &dim_param("batch"));
        for v in [channels, i64::from(TINY_HEIGHT), i64::from(TINY_WIDTH)] {
            bytes_field(&mut shape, 1, &dim_value(v));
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
    };
    let node = |inputs: &[&str], output: &str, name: &str, op: &str| {
        let mut node = Vec::new();
        for input in inputs {
            bytes_field(&mut node, 1, input.as_bytes());
        }
        bytes_field(&mut node, 2, output.as_bytes());
        bytes_field(&mut node, 3, name.as_bytes());
        bytes_field(&mut node, 4, op.as_bytes());
        node
    };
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
    let mut opset = Vec::new();
    bytes_field(&mut opset, 1, b"");
    varint_field(&mut opset, 2, 13);
    let mut model = Vec::new();
    varint_field(&mut model, 1, 8); // ir_version
    bytes_field(&mut model, 2, b"roadtruth");
    bytes_field(&mut model, 7, &graph);
    bytes_field(&mut model, 8, &opset);
    model
}
