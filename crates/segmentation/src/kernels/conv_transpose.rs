//! `ConvTranspose` whose stride equals its kernel (ESPNet's 2 × 2 upsamplings, and every
//! "pixel shuffle by transposed convolution" of that kind): the output windows do not overlap,
//! so each output value is one dot product over the input channels.
//!
//! **Why.** ONNX Runtime's CPU `ConvTranspose` is a GEMM into a column buffer the size of the
//! output, then `col2im` into a zeroed output, then the bias. ESPNet's last layer upsamples
//! 20 channels to 1024 × 512: the column buffer and the output are 42 MB each, and the
//! two together are the session's largest allocation (BENCHMARKS.md, issue 24). This kernel
//! writes the output directly, without the column buffer.
//!
//! **The same values.** ONNX Runtime's GEMM (MLAS) computes each column value as one chain over
//! the input channels, `acc = fma(w, x, acc)` from `acc = 0` in channel order, when the CPU has
//! FMA and AVX2 (its FMA3 and AVX-512 kernels) or is an aarch64 (NEON `fmla`), and `acc + w·x`
//! rounded twice on an x86-64 without them (its SSE and AVX kernels). It takes one chain only
//! while the channels fit one of its K blocks ([`MAX_INPUT_CHANNELS`]). `col2im` then adds the
//! value to 0 (which changes nothing: a chain from +0 never ends at −0), and the bias is added
//! after. This kernel does the same operations in the same order, so its output is
//! bit-identical; the rewrite moves only nodes for which that holds.

use std::ops::RangeInclusive;
use std::sync::{Mutex, PoisonError};

use ort::operator::{
    BoxedKernel, ComputeContext, KernelContext, Operator, OperatorInput, OperatorOutput,
    ShapeInferenceContext,
};
use ort::value::{Shape, SymbolicDimensions, TensorElementType, ValueType};

/// The most input channels for which MLAS's GEMM keeps one accumulation chain (its SGEMM K
/// block, `MLAS_SGEMM_STRIDEK`, is 128 and only grows): above it, its partial sums are added
/// in another order than this kernel's.
pub const MAX_INPUT_CHANNELS: u64 = 128;

/// Whether this machine's arithmetic for the kernel is known to be MLAS's (see the module's
/// documentation); elsewhere no node is moved.
#[must_use]
pub fn exact_here() -> bool {
    cfg!(any(target_arch = "x86_64", target_arch = "aarch64"))
}

/// Whether MLAS's chain fuses the multiply and the add on this CPU.
fn fused() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        true
    }
}

/// `ConvTranspose` (ONNX opset 11 semantics) for a 2-D kernel with `strides == kernel_shape`,
/// one group, no dilation, padding or output padding; the rewrite moves no other node here.
pub(super) struct ConvTranspose;

impl Operator for ConvTranspose {
    type Kernel<'attr> = BoxedKernel<'attr>;

    fn name(&self) -> &'static str {
        "ConvTranspose"
    }

    fn versions(&self) -> RangeInclusive<u32> {
        1..=1
    }

    fn inputs(&self) -> impl IntoIterator<Item = OperatorInput> {
        [
            OperatorInput::required(TensorElementType::Float32),
            OperatorInput::required(TensorElementType::Float32),
            OperatorInput::optional(TensorElementType::Float32),
        ]
    }

    fn outputs(&self) -> impl IntoIterator<Item = OperatorOutput> {
        [OperatorOutput::required(TensorElementType::Float32)]
    }

    fn infer_shape(&self, ctx: &mut ShapeInferenceContext) -> ort::Result<()> {
        let inputs = ctx.inputs();
        let (Some(x), Some(w)) = (inputs.first(), inputs.get(1)) else {
            return Err(ort::Error::new("ConvTranspose has fewer than two inputs"));
        };
        let (
            ValueType::Tensor {
                shape: xs,
                dimension_symbols: symbols,
                ..
            },
            ValueType::Tensor { shape: ws, .. },
        ) = (x, w)
        else {
            return Err(ort::Error::new("ConvTranspose's inputs are not tensors"));
        };
        if xs.len() != 4 || ws.len() != 4 {
            return Err(ort::Error::new(format!(
                "ConvTranspose: input {xs} and weight {ws} are not both 4-D"
            )));
        }
        let times = |d: i64, k: i64| if d < 0 || k < 0 { -1 } else { d * k };
        let shape = Shape::new([xs[0], ws[1], times(xs[2], ws[2]), times(xs[3], ws[3])]);
        let batch = symbols.first().cloned().unwrap_or_default();
        let out = ValueType::Tensor {
            ty: TensorElementType::Float32,
            shape,
            dimension_symbols: SymbolicDimensions::new([
                batch,
                String::new(),
                String::new(),
                String::new(),
            ]),
        };
        ctx.set_output(0, &out)
    }

    fn create_kernel<'attr>(&self, ctx: &KernelContext<'attr>) -> ort::Result<Self::Kernel<'attr>> {
        let strides = ctx.get::<Vec<i64>>("strides").unwrap_or_default();
        let fused = fused();
        Ok(Box::new(move |c: &ComputeContext| {
            conv_transpose(c, &strides, fused)
        }))
    }
}

/// The shape of one call: `n` images of `cin` × `h` × `w` in, `cout` × `h·kh` × `w·kw` out.
#[derive(Clone, Copy, Debug)]
struct Dims {
    cin: usize,
    cout: usize,
    h: usize,
    w: usize,
    kh: usize,
    kw: usize,
}

impl Dims {
    /// `[cin, cout, h, w, kh, kw]` from a tensor's dims; `None` where one is negative.
    fn of(d: [i64; 6]) -> Option<Self> {
        let [cin, cout, h, w, kh, kw] = d.map(|v| usize::try_from(v).ok());
        Some(Self {
            cin: cin?,
            cout: cout?,
            h: h?,
            w: w?,
            kh: kh?,
            kw: kw?,
        })
    }
}

fn conv_transpose(ctx: &ComputeContext, strides: &[i64], fused: bool) -> ort::Result<()> {
    let missing = || ort::Error::new("ConvTranspose: an input is missing");
    let x_value = ctx.input(0)?.ok_or_else(missing)?;
    let w_value = ctx.input(1)?.ok_or_else(missing)?;
    let b_value = ctx.input(2)?;
    let (xs, x) = x_value.try_extract_tensor::<f32>()?;
    let (ws, weights) = w_value.try_extract_tensor::<f32>()?;
    let bias = match &b_value {
        Some(b) => Some(b.try_extract_tensor::<f32>()?.1),
        None => None,
    };
    let dims = match (&xs[..], &ws[..]) {
        (&[n, cin, h, w], &[wcin, cout, kh, kw])
            if cin == wcin && strides == [kh, kw] && n >= 0 =>
        {
            Dims::of([cin, cout, h, w, kh, kw])
        }
        _ => None,
    }
    .filter(|d| bias.is_none_or(|b| b.len() == d.cout));
    let Some(d) = dims else {
        return Err(ort::Error::new(format!(
            "ConvTranspose: input {xs}, weight {ws}, bias of {:?} values and strides {strides:?} \
             are not a stride-equals-kernel transposed convolution (the graph rewrite should not \
             have chosen this node)",
            bias.map(<[f32]>::len)
        )));
    };
    let out_dims = vec![xs[0], ws[1], (d.h * d.kh) as i64, (d.w * d.kw) as i64];
    let mut out = ctx
        .output(0, out_dims)?
        .ok_or_else(|| ort::Error::new("ConvTranspose: no output"))?;
    let (_, y) = out.try_extract_tensor_mut::<f32>()?;
    let in_image = d.cin * d.h * d.w;
    let out_plane = d.h * d.kh * d.w * d.kw;
    if y.is_empty() || in_image == 0 {
        y.fill(0.0);
        return Ok(());
    }
    // One output plane (image, output channel) per task; each task locks only its own plane.
    let planes: Vec<Mutex<&mut [f32]>> = y.chunks_mut(out_plane).map(Mutex::new).collect();
    let run = |i: usize| {
        let (image, co) = (i / d.cout, i % d.cout);
        let x = &x[image * in_image..(image + 1) * in_image];
        let job = Plane {
            x,
            weights,
            bias: bias.map_or(0.0, |b| b[co]),
            co,
            d,
        };
        let mut guard = planes[i].lock().unwrap_or_else(PoisonError::into_inner);
        plane(job, fused, &mut guard);
    };
    if planes.len() == 1 {
        run(0);
        Ok(())
    } else {
        ctx.par_for(planes.len(), planes.len(), run)
    }
}

/// One output plane's work: the image's input, the weights, the output channel and its bias
/// (0 without one: see [`finish`]).
#[derive(Clone, Copy)]
struct Plane<'a> {
    x: &'a [f32],
    weights: &'a [f32],
    bias: f32,
    co: usize,
    d: Dims,
}

/// One output plane, with MLAS's arithmetic (fused or not) on this CPU.
fn plane(p: Plane<'_>, fused: bool, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if fused {
        // SAFETY: `fused` is true only where the CPU reports FMA and AVX2 (`fused()`), the
        // features `plane_fma` is compiled for.
        #[allow(unsafe_code)]
        unsafe {
            plane_fma(p, out);
        }
        return;
    }
    if fused {
        plane_any::<true>(p, out);
    } else {
        plane_any::<false>(p, out);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn plane_fma(p: Plane<'_>, out: &mut [f32]) {
    plane_any::<true>(p, out);
}

/// Input columns computed together: with a kernel 2 wide, eight 8-wide accumulators, enough
/// to keep two FMA units busy.
const BLOCK: usize = 32;

/// One step of MLAS's chain: `acc + w·x`, fused or rounded twice.
#[allow(
    clippy::inline_always,
    reason = "inlined into `plane_fma`, it is compiled with FMA"
)]
#[inline(always)]
fn step<const FUSED: bool>(acc: f32, w: f32, x: f32) -> f32 {
    if FUSED {
        w.mul_add(x, acc)
    } else {
        acc + w * x
    }
}

#[allow(
    clippy::inline_always,
    reason = "inlined into `plane_fma`, it is compiled with FMA"
)]
#[inline(always)]
fn plane_any<const FUSED: bool>(p: Plane<'_>, out: &mut [f32]) {
    match p.d.kw {
        1 => plane_kw::<FUSED, 1>(p.x, p.weights, p.bias, p.co, p.d, out),
        2 => plane_kw::<FUSED, 2>(p.x, p.weights, p.bias, p.co, p.d, out),
        3 => plane_kw::<FUSED, 3>(p.x, p.weights, p.bias, p.co, p.d, out),
        4 => plane_kw::<FUSED, 4>(p.x, p.weights, p.bias, p.co, p.d, out),

        _ => plane_wide::<FUSED>(p, out),
    }
}

/// `col2im` adds the GEMM's value to a zeroed output, then the bias is added (0 without
/// one): `(0 + acc) + b`. The first sum turns a −0 into +0 and changes nothing else, so the
/// second leaves it as ONNX Runtime's.
#[allow(
    clippy::inline_always,
    reason = "inlined into `plane_fma`, it is compiled with FMA"
)]
#[inline(always)]
fn finish(acc: f32, bias: f32) -> f32 {
    (0.0 + acc) + bias
}

/// A kernel `KW` wide: the `KW` accumulators of a block of input columns side by side, stored
/// interleaved into the output row. The slices are arguments, not fields of a [`Plane`]: as
/// arguments the compiler knows `out` overlaps neither input and keeps the accumulators in
/// vector registers; read from a struct they went through memory, 9× slower (220 against
/// 26 ms for ESPNet's last layer on one thread).
#[allow(
    clippy::inline_always,
    reason = "inlined into `plane_fma`, it is compiled with FMA"
)]
#[inline(always)]
fn plane_kw<const FUSED: bool, const KW: usize>(
    x: &[f32],
    weights: &[f32],
    bias: f32,
    co: usize,
    d: Dims,
    out: &mut [f32],
) {
    let Dims {
        cin,
        cout,
        h,
        w,
        kh,
        ..
    } = d;
    let in_plane = h * w;
    for i in 0..h {
        for ki in 0..kh {
            // The weights of (every input channel, this output channel, row ki, every column).
            let wk: Vec<[f32; KW]> = (0..cin)
                .map(|ci| {
                    let at = ((ci * cout + co) * kh + ki) * KW;
                    std::array::from_fn(|kj| weights[at + kj])
                })
                .collect();
            let row = &mut out[(i * kh + ki) * w * KW..(i * kh + ki + 1) * w * KW];
            let mut j0 = 0;
            while j0 < w {
                let n = BLOCK.min(w - j0);
                let acc = if n == BLOCK {
                    // A whole block: fixed lengths, so the accumulators stay in registers.
                    let mut acc = [[0f32; BLOCK]; KW];
                    for (ci, wv) in wk.iter().enumerate() {
                        let at = ci * in_plane + i * w + j0;
                        // `n == BLOCK`: the conversion cannot fail.
                        let xs: &[f32; BLOCK] =
                            x[at..at + BLOCK].try_into().unwrap_or(&[0.0; BLOCK]);
                        for kj in 0..KW {
                            for t in 0..BLOCK {
                                acc[kj][t] = step::<FUSED>(acc[kj][t], wv[kj], xs[t]);
                            }
                        }
                    }
                    acc
                } else {
                    let mut acc = [[0f32; BLOCK]; KW];
                    for (ci, wv) in wk.iter().enumerate() {
                        let xs = &x[ci * in_plane + i * w + j0..][..n];
                        for (kj, acc) in acc.iter_mut().enumerate() {
                            for (a, &xv) in acc.iter_mut().zip(xs) {
                                *a = step::<FUSED>(*a, wv[kj], xv);
                            }
                        }
                    }
                    acc
                };
                for (t, o) in row[j0 * KW..(j0 + n) * KW].chunks_exact_mut(KW).enumerate() {
                    for (kj, v) in o.iter_mut().enumerate() {
                        *v = finish(acc[kj][t], bias);
                    }
                }
                j0 += n;
            }
        }
    }
}

/// Any kernel width, one output value at a time.
fn plane_wide<const FUSED: bool>(p: Plane<'_>, out: &mut [f32]) {
    let Plane {
        x,
        weights,
        bias,
        co,
        d:
            Dims {
                cin,
                cout,
                h,
                w,
                kh,
                kw,
            },
    } = p;
    for (r, row) in out.chunks_exact_mut(w * kw).enumerate() {
        let (i, ki) = (r / kh, r % kh);
        for (c, v) in row.iter_mut().enumerate() {
            let (j, kj) = (c / kw, c % kw);
            let mut a = 0f32;
            for ci in 0..cin {
                let wv = weights[((ci * cout + co) * kh + ki) * kw + kj];
                a = step::<FUSED>(a, wv, x[(ci * h + i) * w + j]);
            }
            *v = finish(a, bias);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition: every output value a sum over input channels, in `f64`.
    fn reference(x: &[f32], weights: &[f32], bias: Option<&[f32]>, d: Dims) -> Vec<f64> {
        let (oh, ow) = (d.h * d.kh, d.w * d.kw);
        let mut out = vec![0f64; d.cout * oh * ow];
        for co in 0..d.cout {
            for r in 0..oh {
                for c in 0..ow {
                    let (i, ki, j, kj) = (r / d.kh, r % d.kh, c / d.kw, c % d.kw);
                    let mut s = bias.map_or(0.0, |b| f64::from(b[co]));
                    for ci in 0..d.cin {
                        let wv = weights[((ci * d.cout + co) * d.kh + ki) * d.kw + kj];
                        s += f64::from(wv) * f64::from(x[(ci * d.h + i) * d.w + j]);
                    }
                    out[(co * oh + r) * ow + c] = s;
                }
            }
        }
        out
    }

    #[test]
    fn each_output_value_is_the_dot_product_of_its_window() {
        // Widths below, at and above the block, with a remainder; kernels 2×2, 3×1, 1×4 and 2×5
        // (the one-value-at-a-time path).
        for (w, kh, kw) in [
            (5, 2, 2),
            (64, 2, 2),
            (131, 2, 2),
            (70, 3, 1),
            (9, 1, 4),
            (3, 2, 5),
        ] {
            let d = Dims {
                cin: 3,
                cout: 2,
                h: 4,
                w,
                kh,
                kw,
            };
            let x: Vec<f32> = (0..d.cin * d.h * d.w)
                .map(|k| ((k * 37 % 101) as f32 - 50.0) / 25.0)
                .collect();
            let weights: Vec<f32> = (0..d.cin * d.cout * kh * kw)
                .map(|k| ((k * 13 % 17) as f32 - 8.0) / 4.0)
                .collect();
            let bias = [0.5f32, -1.25];
            let want = reference(&x, &weights, Some(&bias), d);
            let plane = d.h * kh * d.w * kw;
            for fused in [false, true] {
                let mut out = vec![f32::NAN; d.cout * plane];
                for (co, o) in out.chunks_mut(plane).enumerate() {
                    let job = Plane {
                        x: &x,
                        weights: &weights,
                        bias: bias[co],
                        co,
                        d,
                    };
                    super::plane(job, fused, o);
                }
                for (k, (&got, &want)) in out.iter().zip(&want).enumerate() {
                    assert!(
                        (f64::from(got) - want).abs() < 1e-5,
                        "w {w} k {kh}x{kw} fused {fused}: value {k} is {got}, want {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_chain_is_fused_or_not_as_asked() {
        let d = Dims {
            cin: 2,
            cout: 1,
            h: 1,
            w: 1,
            kh: 1,
            kw: 1,
        };
        // -1 + a·a with a = 1 + 2^-12: a² = 1 + 2^-11 + 2^-24 needs 25 bits. Rounded first (a
        // tie, to even) the 2^-24 is lost; fused, it survives the subtraction.
        let a = 1.0f32 + 1.0 / 4096.0;
        let x = [-1.0, a];
        let weights = [1.0, a];
        let mut fused = [0f32];
        let mut unfused = [0f32];
        let job = Plane {
            x: &x,
            weights: &weights,
            bias: 0.0,
            co: 0,
            d,
        };
        plane(job, true, &mut fused);
        plane(job, false, &mut unfused);
        // Bit patterns: the values must be exactly these.
        let want_fused = (1.0f32 / 2048.0 + 1.0 / 16_777_216.0).to_bits();
        assert_eq!(unfused[0].to_bits(), (1.0f32 / 2048.0).to_bits());
        assert_eq!(fused[0].to_bits(), want_fused);
        // Both paths: a block of one column, and a kernel wider than the blocked ones.
        let d5 = Dims { kw: 5, ..d };
        let weights5: Vec<f32> = weights.iter().flat_map(|&v| [v; 5]).collect();
        let mut fused5 = [0f32; 5];
        let job5 = Plane {
            weights: &weights5,
            d: d5,
            ..job
        };
        plane(job5, true, &mut fused5);
        assert_eq!(fused5.map(f32::to_bits), [want_fused; 5]);
    }
}
