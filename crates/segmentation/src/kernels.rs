//! roadtruth's own CPU kernels for ONNX operators that ONNX Runtime's CPU provider runs slowly,
//! and the rewrite of a model's graph that hands those nodes to them.
//!
//! Two operators:
//! - `PRelu`. ONNX Runtime 1.31's CPU `PRelu` goes through its generic broadcasting
//!   path: on ESPNet it takes 2.2 ns an element where its `Add` and `BatchNormalization` take
//!   0.6–0.8, and PRelu is a fifth of the whole run (BENCHMARKS.md, issue 24). The kernel here
//!   computes the same expression, `x > 0 ? x : x * slope`, element by element in the same `f32`
//!   arithmetic (one multiply, one rounding), so its output is bit-identical, and spreads the
//!   planes over the session's intra-op threads.
//! - `ConvTranspose` with stride = kernel ([`conv_transpose`]): the same values as ONNX
//!   Runtime's, without its column buffer the size of the output (42 MB on ESPNet's last layer).
//!
//! The rewrite ([`rewrite`]) is a minimal walk of the model's protobuf: it moves each top-level
//! node these kernels compute exactly into the domain [`DOMAIN`] and imports that domain: a
//! `PRelu` whose slope is an initializer of one value per channel (or a single value); a 2-D
//! `ConvTranspose` whose weight is an initializer of at most
//! [`conv_transpose::MAX_INPUT_CHANNELS`] input channels, with strides equal to its kernel, one
//! group, no dilation, padding or output padding. Every other byte of the model is copied as it
//! is; a model without such nodes is not touched.

use std::ops::RangeInclusive;
use std::sync::{Mutex, PoisonError};

use ort::operator::{
    BoxedKernel, ComputeContext, KernelContext, Operator, OperatorDomain, OperatorInput,
    OperatorOutput, ShapeInferenceContext,
};
use ort::value::TensorElementType;

use crate::proto::{Field, bytes_field, parse, read_varint, varint_field};

pub mod conv_transpose;

/// The operator domain of roadtruth's kernels.
pub const DOMAIN: &str = "ai.roadtruth";

/// The domain holding every kernel of this module, to register on a session builder.
pub fn domain() -> ort::Result<OperatorDomain> {
    OperatorDomain::new(DOMAIN)?
        .add(PRelu)?
        .add(conv_transpose::ConvTranspose)
}

/// `PRelu` (ONNX opset 16 semantics) for a slope of one value per channel of an `N×C×…`
/// input, or a single value.
struct PRelu;

impl Operator for PRelu {
    type Kernel<'attr> = BoxedKernel<'attr>;

    fn name(&self) -> &'static str {
        "PRelu"
    }

    fn versions(&self) -> RangeInclusive<u32> {
        1..=1
    }

    fn inputs(&self) -> impl IntoIterator<Item = OperatorInput> {
        [
            OperatorInput::required(TensorElementType::Float32),
            OperatorInput::required(TensorElementType::Float32),
        ]
    }

    fn outputs(&self) -> impl IntoIterator<Item = OperatorOutput> {
        [OperatorOutput::required(TensorElementType::Float32)]
    }

    fn infer_shape(&self, ctx: &mut ShapeInferenceContext) -> ort::Result<()> {
        let inputs = ctx.inputs();
        match inputs.first() {
            Some(x) => ctx.set_output(0, x),
            None => Err(ort::Error::new("PRelu has no input")),
        }
    }

    fn create_kernel<'attr>(&self, _: &KernelContext<'attr>) -> ort::Result<Self::Kernel<'attr>> {
        Ok(Box::new(|ctx: &ComputeContext| prelu(ctx)))
    }
}

fn prelu(ctx: &ComputeContext) -> ort::Result<()> {
    let missing = || ort::Error::new("PRelu: an input is missing");
    let x_value = ctx.input(0)?.ok_or_else(missing)?;
    let slope_value = ctx.input(1)?.ok_or_else(missing)?;
    let (shape, x) = x_value.try_extract_tensor::<f32>()?;
    let (slope_shape, slope) = slope_value.try_extract_tensor::<f32>()?;
    let dims: Vec<i64> = shape.to_vec();
    let channels = channels_of(&dims, slope_shape, slope.len()).ok_or_else(|| {
        ort::Error::new(format!(
            "PRelu: a slope of shape {:?} for an input of shape {dims:?} is not one value per \
             channel (the graph rewrite should not have chosen this node)",
            slope_shape.to_vec()
        ))
    })?;
    let mut out = ctx
        .output(0, dims.clone())?
        .ok_or_else(|| ort::Error::new("PRelu: no output"))?;
    let (_, y) = out.try_extract_tensor_mut::<f32>()?;
    if y.len() != x.len() {
        return Err(ort::Error::new("PRelu: the output is not the input's size"));
    }
    if x.is_empty() {
        return Ok(());
    }
    let plane = if channels == 1 {
        x.len()
    } else {
        dims[2..].iter().product::<i64>() as usize
    };
    // One plane (image n, channel c) per task; each task locks only its own plane.
    let planes: Vec<Mutex<(&[f32], &mut [f32])>> = x
        .chunks(plane)
        .zip(y.chunks_mut(plane))
        .map(Mutex::new)
        .collect();
    let run = |i: usize| {
        let s = slope[i % channels];
        let mut guard = planes[i].lock().unwrap_or_else(PoisonError::into_inner);
        let (x, y) = &mut *guard;
        for (v, &u) in y.iter_mut().zip(x.iter()) {
            *v = if u > 0.0 { u } else { u * s };
        }
    };
    if planes.len() == 1 {
        run(0);
        Ok(())
    } else {
        ctx.par_for(planes.len(), planes.len(), run)
    }
}

/// Channels the slope gives a value for: 1 for a single value, C when the slope's shape,
/// aligned to the input's last axes, is C at the channel axis (1) and 1 everywhere else.
fn channels_of(x: &[i64], slope: &[i64], slope_len: usize) -> Option<usize> {
    if slope_len == 1 {
        return Some(1);
    }
    if x.len() < 2 || slope.len() > x.len() {
        return None;
    }
    let offset = x.len() - slope.len();
    let c = x[1];
    for (k, &d) in slope.iter().enumerate() {
        let axis = k + offset;
        let want = if axis == 1 { c } else { 1 };
        if d != want {
            return None;
        }
    }
    (offset <= 1 && c as usize == slope_len).then_some(slope_len)
}

/// Moves every top-level node that roadtruth's kernels compute exactly (the module's
/// documentation says which) into [`DOMAIN`], and imports the domain. Returns the model and the
/// number of nodes moved, or `None` when the model has no such node, keeps weights in external
/// files, or is not a protobuf this walk understands, so the caller loads the file unchanged.
#[must_use]
pub fn rewrite(model: &[u8]) -> Option<(Vec<u8>, usize)> {
    let fields = parse(model)?;
    let graph_at = fields.iter().position(|f| f.number == 7 && f.is_len())?;
    let graph = parse(fields[graph_at].bytes)?;
    // Weights in external files are found relative to the model's path, which a model loaded
    // from memory does not have: such a model is loaded from its file, unchanged.
    let external = graph
        .iter()
        .filter(|f| f.number == 5 && f.is_len())
        .any(|f| {
            parse(f.bytes).is_none_or(|t| t.iter().any(|g| g.number == 14 && g.varint == Some(1)))
        });
    if external {
        return None;
    }
    // The float initializers (TensorProto: dims 1, data_type 2 = FLOAT, name 8) and their dims.
    let initializers: Vec<Initializer<'_>> = graph
        .iter()
        .filter(|f| f.number == 5 && f.is_len())
        .filter_map(|f| {
            let t = parse(f.bytes)?;
            let name = t.iter().find(|g| g.number == 8 && g.is_len())?.bytes;
            let float = t
                .iter()
                .find(|g| g.number == 2)
                .is_some_and(|g| g.varint == Some(1));
            Some(Initializer {
                name,
                dims: varints(&t, 1)?,
            })
            .filter(|_| float)
        })
        .collect();
    let fused_later = fused_inputs(&graph);
    let mut moved = 0;
    let mut new_graph = Vec::with_capacity(fields[graph_at].bytes.len() + 64);
    for f in &graph {
        if f.number == 1
            && f.is_len()
            && let Some(node) = moved_node(f.bytes, &initializers, &fused_later)
        {
            moved += 1;
            bytes_field(&mut new_graph, 1, &node);
            continue;
        }
        new_graph.extend_from_slice(f.raw);
    }
    if moved == 0 {
        return None;
    }
    let mut out = Vec::with_capacity(model.len() + 64);
    for (i, f) in fields.iter().enumerate() {
        if i == graph_at {
            bytes_field(&mut out, 7, &new_graph);
        } else {
            out.extend_from_slice(f.raw);
        }
    }
    let mut opset = Vec::new();
    bytes_field(&mut opset, 1, DOMAIN.as_bytes());
    varint_field(&mut opset, 2, 1);
    bytes_field(&mut out, 8, &opset);
    Some((out, moved))
}

/// A float initializer of the graph: its name and dims.
struct Initializer<'a> {
    name: &'a [u8],
    dims: Vec<u64>,
}

/// Operators that ONNX Runtime's graph optimiser folds into the convolution producing their
/// input (`ConvBnFusion` takes `ConvTranspose` too; the others are `Conv` fusions today, kept
/// here so that a future ONNX Runtime folding them into a `ConvTranspose` changes nothing).
/// A `ConvTranspose` feeding one of them stays on ONNX Runtime: moved, it would compute the
/// unfused values (BENCHMARKS.md: ESPNet's `up_l2` then differed in the last bit).
const FUSED_INTO_PRODUCER: [&[u8]; 13] = [
    b"BatchNormalization",
    b"Add",
    b"Sub",
    b"Mul",
    b"Div",
    b"Sum",
    b"Relu",
    b"LeakyRelu",
    b"Sigmoid",
    b"Tanh",
    b"Clip",
    b"HardSigmoid",
    b"HardSwish",
];

/// The inputs of every top-level node whose operator is in [`FUSED_INTO_PRODUCER`].
fn fused_inputs<'a>(graph: &[Field<'a>]) -> Vec<&'a [u8]> {
    graph
        .iter()
        .filter(|f| f.number == 1 && f.is_len())
        .filter_map(|f| parse(f.bytes))
        .filter(|node| {
            node.iter()
                .find(|g| g.number == 4 && g.is_len())
                .is_some_and(|op| FUSED_INTO_PRODUCER.contains(&op.bytes))
        })
        .flat_map(|node| {
            node.into_iter()
                .filter(|g| g.number == 1 && g.is_len())
                .map(|g| g.bytes)
        })
        .collect()
}

/// The node, moved into [`DOMAIN`], when it is a node of the default domain that one of
/// roadtruth's kernels computes exactly; `fused_later` are the tensors ONNX Runtime may fold
/// into their producer ([`fused_inputs`]).
fn moved_node(
    node: &[u8],
    initializers: &[Initializer<'_>],
    fused_later: &[&[u8]],
) -> Option<Vec<u8>> {
    let fields = parse(node)?;
    let op = fields.iter().find(|f| f.number == 4 && f.is_len())?.bytes;
    let domain = fields
        .iter()
        .find(|f| f.number == 7 && f.is_len())
        .map_or(&b""[..], |f| f.bytes);
    if !(domain.is_empty() || domain == b"ai.onnx") {
        return None;
    }
    let inputs: Vec<&[u8]> = fields
        .iter()
        .filter(|f| f.number == 1 && f.is_len())
        .map(|f| f.bytes)
        .collect();
    let initializer = |name: &[u8]| initializers.iter().find(|i| i.name == name);
    let ours = match op {
        b"PRelu" => {
            inputs.len() == 2 && initializer(inputs[1]).is_some_and(|i| per_channel_dims(&i.dims))
        }
        b"ConvTranspose" => {
            let output = fields.iter().find(|f| f.number == 2 && f.is_len());
            conv_transpose::exact_here()
                && (2..=3).contains(&inputs.len())
                && output.is_some_and(|o| !fused_later.contains(&o.bytes))
                && initializer(inputs[1]).is_some_and(|w| stride_is_kernel(&fields, &w.dims))
        }
        _ => false,
    };
    if !ours {
        return None;
    }
    let mut out = Vec::with_capacity(node.len() + DOMAIN.len() + 2);
    for f in fields.iter().filter(|f| f.number != 7) {
        out.extend_from_slice(f.raw);
    }
    bytes_field(&mut out, 7, DOMAIN.as_bytes());
    Some(out)
}

/// The values of a repeated integer field, packed or not; `None` where one is malformed.
fn varints(fields: &[Field<'_>], number: u64) -> Option<Vec<u64>> {
    let mut out = Vec::new();
    for f in fields.iter().filter(|f| f.number == number) {
        if let Some(v) = f.varint {
            out.push(v);
            continue;
        }
        // Packed: the values one after another in one length-delimited field.
        let mut at = f.bytes;
        while !at.is_empty() {
            let (v, rest) = read_varint(at)?;
            out.push(v);
            at = rest;
        }
    }
    Some(out)
}

/// Whether a slope's dims are a scalar, `[1]`, or `[C, 1, 1]` (one value per channel of an
/// `N×C×H×W` input, as PyTorch exports `nn.PReLU(C)`).
fn per_channel_dims(dims: &[u64]) -> bool {
    let single = dims.is_empty() || dims == [1];
    let per_channel = dims.len() == 3 && dims[1..].iter().all(|&d| d == 1);
    single || per_channel
}

/// Whether a `ConvTranspose` node (its fields) with a weight of `dims` is one the kernel
/// computes exactly: a 2-D weight `[Cin, Cout, kH, kW]` of at most
/// [`conv_transpose::MAX_INPUT_CHANNELS`] input channels, `strides` equal to the kernel, and
/// every other attribute absent or at its default (one group, no dilation, no padding, no
/// output padding, `auto_pad` NOTSET). Any other attribute (`output_shape`) keeps the node on
/// ONNX Runtime.
fn stride_is_kernel(node: &[Field<'_>], dims: &[u64]) -> bool {
    let &[cin, _, kh, kw] = dims else {
        return false;
    };
    if cin == 0 || cin > conv_transpose::MAX_INPUT_CHANNELS || kh == 0 || kw == 0 {
        return false;
    }
    let mut strides = false;
    for attribute in node.iter().filter(|f| f.number == 5 && f.is_len()) {
        // AttributeProto: name 1, i 3, s 4, ints 8.
        let Some(a) = parse(attribute.bytes) else {
            return false;
        };
        let Some(name) = a.iter().find(|g| g.number == 1 && g.is_len()) else {
            return false;
        };
        let ints = varints(&a, 8);
        let int = a.iter().find(|g| g.number == 3).and_then(|g| g.varint);
        let ok = match name.bytes {
            b"strides" => {
                strides = true;
                ints.as_deref() == Some(&[kh, kw][..])
            }
            b"kernel_shape" => ints.as_deref() == Some(&[kh, kw][..]),
            b"group" => int == Some(1),
            b"dilations" => ints.is_some_and(|v| v.len() == 2 && v.iter().all(|&d| d == 1)),
            b"pads" => ints.is_some_and(|v| v.len() == 4 && v.iter().all(|&d| d == 0)),
            b"output_padding" => ints.is_some_and(|v| v.len() == 2 && v.iter().all(|&d| d == 0)),
            b"auto_pad" => a
                .iter()
                .find(|g| g.number == 4)
                .is_some_and(|g| g.bytes == b"NOTSET"),
            _ => false,
        };
        if !ok {
            return false;
        }
    }
    strides
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{tiny_onnx, tiny_prelu_onnx, tiny_upsample_onnx};

    /// (op_type, domain) of the graph's nodes, and the model's opset imports.
    fn nodes_and_opsets(model: &[u8]) -> (Vec<(String, String)>, Vec<String>) {
        let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
        let fields = parse(model).expect("model parses");
        let graph = fields.iter().find(|f| f.number == 7).expect("graph");
        let nodes = parse(graph.bytes)
            .expect("graph parses")
            .iter()
            .filter(|f| f.number == 1)
            .map(|n| {
                let n = parse(n.bytes).expect("node parses");
                let get = |k| {
                    n.iter()
                        .find(|f| f.number == k)
                        .map_or(String::new(), |f| text(f.bytes))
                };
                (get(4), get(7))
            })
            .collect();
        let opsets = fields
            .iter()
            .filter(|f| f.number == 8)
            .map(|o| text(parse(o.bytes).expect("opset parses")[0].bytes))
            .collect();
        (nodes, opsets)
    }

    #[test]
    fn a_per_channel_prelu_moves_into_roadtruths_domain_and_nothing_else_changes() {
        let model = tiny_prelu_onnx(&[2, 1, 1]);
        let (rewritten, moved) = rewrite(&model).expect("rewritten");
        assert_eq!(moved, 1);
        let (nodes, opsets) = nodes_and_opsets(&rewritten);
        assert_eq!(
            nodes,
            [
                ("Conv".to_string(), String::new()),
                ("PRelu".to_string(), DOMAIN.to_string())
            ]
        );
        assert_eq!(opsets, ["", DOMAIN]);
        // Every other field is copied: the rewrite adds the domain's bytes and nothing more.
        let (before, _) = nodes_and_opsets(&model);
        assert_eq!(before[1], ("PRelu".to_string(), String::new()));
        let added = 2 + DOMAIN.len() /* node.domain */ + 2 + (2 + DOMAIN.len() + 2) /* opset */;
        assert_eq!(rewritten.len(), model.len() + added);
    }

    #[test]
    fn a_model_without_a_per_channel_prelu_is_left_alone() {
        assert!(rewrite(&tiny_onnx()).is_none(), "no PRelu");
        // [2] broadcasts over the last axis (width), not the channels.
        assert!(rewrite(&tiny_prelu_onnx(&[2])).is_none());
        assert!(rewrite(&tiny_prelu_onnx(&[1, 2, 1, 1])).is_none());
        // Not a protobuf: a truncated model.
        let model = tiny_prelu_onnx(&[2, 1, 1]);
        assert!(rewrite(&model[..model.len() - 3]).is_none());
        assert!(rewrite(b"\xff\xff\xff").is_none());
        // Weights in an external file (TensorProto.data_location = EXTERNAL): loaded from the
        // file, where ONNX Runtime finds them.
        let mut tensor = Vec::new();
        for d in [2u64, 1, 1] {
            varint_field(&mut tensor, 1, d);
        }
        varint_field(&mut tensor, 2, 1);
        bytes_field(&mut tensor, 8, b"slope");
        varint_field(&mut tensor, 14, 1);
        let mut node = Vec::new();
        for f in [(1, &b"x"[..]), (1, b"slope"), (2, b"y"), (4, b"PRelu")] {
            bytes_field(&mut node, f.0, f.1);
        }
        let mut graph = Vec::new();
        bytes_field(&mut graph, 1, &node);
        bytes_field(&mut graph, 5, &tensor);
        let mut model = Vec::new();
        bytes_field(&mut model, 7, &graph);
        assert!(rewrite(&model).is_none(), "external weights");
        // The same tensor in the file: moved.
        let inline = tensor[..tensor.len() - 2].to_vec();
        let mut graph = Vec::new();
        bytes_field(&mut graph, 1, &node);
        bytes_field(&mut graph, 5, &inline);
        let mut model = Vec::new();
        bytes_field(&mut model, 7, &graph);
        assert_eq!(rewrite(&model).map(|r| r.1), Some(1));
    }

    #[test]
    fn the_kernel_takes_one_slope_per_channel_or_a_single_one() {
        assert_eq!(channels_of(&[1, 16, 8, 8], &[16, 1, 1], 16), Some(16));
        assert_eq!(channels_of(&[1, 16, 8, 8], &[1], 1), Some(1));
        assert_eq!(channels_of(&[1, 16, 8, 8], &[], 1), Some(1));
        assert_eq!(channels_of(&[1, 16, 8, 8], &[16], 16), None);
        assert_eq!(channels_of(&[1, 16, 8, 8], &[8, 1, 1], 8), None);
        assert_eq!(channels_of(&[1, 16, 8, 8], &[1, 16, 1, 1], 16), Some(16));
    }

    #[test]
    fn only_a_conv_transpose_with_stride_equal_to_kernel_and_nothing_fused_after_moves() {
        let moved = |attributes: &[(&str, &[i64])], then| {
            rewrite(&tiny_upsample_onnx(attributes, then)).map_or(0, |r| r.1)
        };
        assert_eq!(moved(&[], None), 1);
        assert_eq!(moved(&[("kernel_shape", &[2, 2])], None), 1);
        assert_eq!(moved(&[("dilations", &[1, 1]), ("pads", &[0; 4])], None), 1);
        assert_eq!(moved(&[("output_padding", &[0, 0])], None), 1);
        let (rewritten, _) = rewrite(&tiny_upsample_onnx(&[], None)).expect("rewritten");
        let (nodes, _) = nodes_and_opsets(&rewritten);
        assert_eq!(
            nodes,
            [
                ("Conv".to_string(), String::new()),
                ("ConvTranspose".to_string(), DOMAIN.to_string())
            ]
        );
        // Windows that overlap, leave gaps, or are dilated, padded or grouped: ONNX Runtime's.
        assert_eq!(moved(&[("kernel_shape", &[3, 3])], None), 0);
        assert_eq!(moved(&[("dilations", &[2, 2])], None), 0);
        assert_eq!(moved(&[("pads", &[0, 0, 1, 1])], None), 0);
        assert_eq!(moved(&[("output_padding", &[1, 1])], None), 0);
        assert_eq!(moved(&[("output_shape", &[32, 64])], None), 0);
        // Folded into the ConvTranspose by ONNX Runtime's optimiser: left there.
        assert_eq!(moved(&[], Some("BatchNormalization")), 0);
        assert_eq!(moved(&[], Some("Relu")), 0);
        // A consumer ONNX Runtime does not fold: moved.
        assert_eq!(moved(&[], Some("Identity")), 1);
    }

    #[test]
    fn strides_other_than_the_kernel_stay_on_onnx_runtime() {
        // The fixture's strides are [2, 2]: a second `strides` attribute [1, 1] makes them
        // disagree with the 2 × 2 kernel (the walk checks every copy).
        let model = tiny_upsample_onnx(&[("strides", &[1, 1])], None);
        assert!(rewrite(&model).is_none());
        // More input channels than MLAS sums in one chain: its partial sums would be added
        // in another order.
        let dims = |cin| [cin, 2, 2, 2];
        let node = parse(b"").expect("empty");
        assert!(!stride_is_kernel(&node, &dims(24)), "no strides attribute");
        let mut strides = Vec::new();
        bytes_field(&mut strides, 1, b"strides");
        varint_field(&mut strides, 8, 2);
        varint_field(&mut strides, 8, 2);
        let mut n = Vec::new();
        bytes_field(&mut n, 5, &strides);
        let node = parse(&n).expect("node");
        assert!(stride_is_kernel(&node, &dims(24)));
        assert!(stride_is_kernel(
            &node,
            &dims(conv_transpose::MAX_INPUT_CHANNELS)
        ));
        assert!(!stride_is_kernel(
            &node,
            &dims(conv_transpose::MAX_INPUT_CHANNELS + 1)
        ));
        assert!(!stride_is_kernel(&node, &[24, 2, 2]), "not 2-D");
    }
}
