//! roadtruth's own CPU kernels for ONNX operators that ONNX Runtime's CPU provider runs slowly,
//! and the rewrite of a model's graph that hands those nodes to them.
//!
//! Only `PRelu` so far. ONNX Runtime 1.31's CPU `PRelu` goes through its generic broadcasting
//! path: on ESPNet it takes 2.2 ns an element where its `Add` and `BatchNormalization` take
//! 0.6–0.8, and PRelu is a fifth of the whole run (BENCHMARKS.md, issue 24). The kernel here
//! computes the same expression, `x > 0 ? x : x * slope`, element by element in the same `f32`
//! arithmetic (one multiply, one rounding), so its output is bit-identical, and spreads the
//! planes over the session's intra-op threads.
//!
//! The rewrite ([`rewrite_prelu`]) is a minimal walk of the model's protobuf: it moves each
//! top-level `PRelu` node whose slope is an initializer of one value per channel (or a single
//! value) into the domain [`DOMAIN`] and imports that domain. Every other byte of the model is
//! copied as it is; a model without such nodes is not touched.

use std::ops::RangeInclusive;
use std::sync::{Mutex, PoisonError};

use ort::operator::{
    BoxedKernel, ComputeContext, KernelContext, Operator, OperatorDomain, OperatorInput,
    OperatorOutput, ShapeInferenceContext,
};
use ort::value::TensorElementType;

use crate::proto::{Field, bytes_field, parse, read_varint, varint_field};

/// The operator domain of roadtruth's kernels.
pub const DOMAIN: &str = "ai.roadtruth";

/// The domain holding every kernel of this module, to register on a session builder.
pub fn domain() -> ort::Result<OperatorDomain> {
    OperatorDomain::new(DOMAIN)?.add(PRelu)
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

/// Moves every top-level `PRelu` node whose slope is an initializer of one value per channel
/// (shape `[C, 1, 1]`, `[1]` or a scalar) into [`DOMAIN`], and imports the domain. Returns
/// `None` when the model has no such node, keeps weights in external files, or is not a
/// protobuf this walk understands, so the caller loads the file unchanged.
#[must_use]
pub fn rewrite_prelu(model: &[u8]) -> Option<(Vec<u8>, usize)> {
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
    let slopes: Vec<&[u8]> = graph
        .iter()
        .filter(|f| f.number == 5 && f.is_len())
        .filter_map(|f| {
            let t = parse(f.bytes)?;
            let name = t.iter().find(|g| g.number == 8 && g.is_len())?.bytes;
            per_channel_dims(&t).then_some(name)
        })
        .collect();
    let mut moved = 0;
    let mut new_graph = Vec::with_capacity(fields[graph_at].bytes.len() + 64);
    for f in &graph {
        if f.number == 1
            && f.is_len()
            && let Some(node) = moved_node(f.bytes, &slopes)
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

/// The node, moved into [`DOMAIN`], when it is a `PRelu` of the default domain whose slope
/// (its second input) is one of `slopes`.
fn moved_node(node: &[u8], slopes: &[&[u8]]) -> Option<Vec<u8>> {
    let fields = parse(node)?;
    let op = fields.iter().find(|f| f.number == 4 && f.is_len())?.bytes;
    let domain = fields
        .iter()
        .find(|f| f.number == 7 && f.is_len())
        .map_or(&b""[..], |f| f.bytes);
    if op != b"PRelu" || !(domain.is_empty() || domain == b"ai.onnx") {
        return None;
    }
    let inputs: Vec<&[u8]> = fields
        .iter()
        .filter(|f| f.number == 1 && f.is_len())
        .map(|f| f.bytes)
        .collect();
    if inputs.len() != 2 || !slopes.contains(&inputs[1]) {
        return None;
    }
    let mut out = Vec::with_capacity(node.len() + DOMAIN.len() + 2);
    for f in fields.iter().filter(|f| f.number != 7) {
        out.extend_from_slice(f.raw);
    }
    bytes_field(&mut out, 7, DOMAIN.as_bytes());
    Some(out)
}

/// Whether a `TensorProto`'s type is float (field 2 = 1) and its dims (field 1, packed or not)
/// are a scalar, `[1]`, or `[C, 1, 1]` (one value per channel of an `N×C×H×W` input, as
/// PyTorch exports `nn.PReLU(C)`).
fn per_channel_dims(tensor: &[Field<'_>]) -> bool {
    let float = tensor
        .iter()
        .find(|f| f.number == 2)
        .is_some_and(|f| f.varint == Some(1));
    let mut dims = Vec::new();
    for f in tensor.iter().filter(|f| f.number == 1) {
        if let Some(v) = f.varint {
            dims.push(v);
            continue;
        }
        // Packed: the dims one after another in one length-delimited field.
        let mut at = f.bytes;
        while !at.is_empty() {
            let Some((v, rest)) = read_varint(at) else {
                return false;
            };
            dims.push(v);
            at = rest;
        }
    }
    let single = dims.is_empty() || dims == [1];
    let per_channel = dims.len() == 3 && dims[1..].iter().all(|&d| d == 1);
    float && (single || per_channel)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{tiny_onnx, tiny_prelu_onnx};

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
        let (rewritten, moved) = rewrite_prelu(&model).expect("rewritten");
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
        assert!(rewrite_prelu(&tiny_onnx()).is_none(), "no PRelu");
        // [2] broadcasts over the last axis (width), not the channels.
        assert!(rewrite_prelu(&tiny_prelu_onnx(&[2])).is_none());
        assert!(rewrite_prelu(&tiny_prelu_onnx(&[1, 2, 1, 1])).is_none());
        // Not a protobuf: a truncated model.
        let model = tiny_prelu_onnx(&[2, 1, 1]);
        assert!(rewrite_prelu(&model[..model.len() - 3]).is_none());
        assert!(rewrite_prelu(b"\xff\xff\xff").is_none());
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
        assert!(rewrite_prelu(&model).is_none(), "external weights");
        // The same tensor in the file: moved.
        let inline = tensor[..tensor.len() - 2].to_vec();
        let mut graph = Vec::new();
        bytes_field(&mut graph, 1, &node);
        bytes_field(&mut graph, 5, &inline);
        let mut model = Vec::new();
        bytes_field(&mut model, 7, &graph);
        assert_eq!(rewrite_prelu(&model).map(|r| r.1), Some(1));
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
}
