//! Image → input tensor: resize, channel order and value steps in one pass, written straight
//! into the tensor buffer (no intermediate float image).

use image::RgbImage;

use crate::SegError;
use crate::manifest::{InputSpec, Layout, ResizeMethod, Step};

/// Largest image side accepted for preprocessing (a decoded image bigger than this is corrupt).
pub const MAX_IMAGE_SIDE: u32 = 32_768;

/// The value steps folded into `x * scale + offset` per tensor channel: every step is affine, so
/// the fold is exact up to float rounding (≈1e-7 relative).
fn fold_steps(steps: &[Step]) -> ([f32; 3], [f32; 3]) {
    let mut scale = [1.0f64; 3];
    let mut offset = [0.0f64; 3];
    for step in steps {
        for c in 0..3 {
            match *step {
                Step::Subtract(k) => offset[c] -= f64::from(k[c]),
                Step::Add(k) => offset[c] += f64::from(k[c]),
                Step::Multiply(k) => {
                    scale[c] *= f64::from(k[c]);
                    offset[c] *= f64::from(k[c]);
                }
                Step::Divide(k) => {
                    scale[c] /= f64::from(k[c]);
                    offset[c] /= f64::from(k[c]);
                }
            }
        }
    }
    (scale.map(|v| v as f32), offset.map(|v| v as f32))
}

/// Source sample positions for one output axis: (lower index, upper index, upper weight).
fn axis_taps(src_len: u32, dst_len: u32, method: ResizeMethod) -> Vec<(usize, usize, f32)> {
    let scale = f64::from(src_len) / f64::from(dst_len);
    let last = src_len as usize - 1;
    (0..dst_len)
        .map(|d| match method {
            ResizeMethod::Nearest => {
                let s = ((f64::from(d) + 0.5) * scale).floor() as usize;
                (s.min(last), s.min(last), 0.0)
            }
            ResizeMethod::Bilinear => {
                // OpenCV INTER_LINEAR: half-pixel centres, edge pixels replicated.
                let s = ((f64::from(d) + 0.5) * scale - 0.5).max(0.0);
                let i = s.floor() as usize;
                if i >= last {
                    (last, last, 0.0)
                } else {
                    (i, i + 1, (s - i as f64) as f32)
                }
            }
        })
        .collect()
}

/// Checks an image can be preprocessed at all.
pub fn check_image(rgb: &RgbImage) -> Result<(), SegError> {
    let (w, h) = rgb.dimensions();
    if w == 0 || h == 0 || w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(SegError::Image(format!(
            "{w}×{h} is outside 1..={MAX_IMAGE_SIDE} pixels per side"
        )));
    }
    Ok(())
}

/// Writes `rgb`, resized and scaled per `input`, into `out` (exactly 3 × width × height values,
/// in the manifest's layout and channel order).
pub fn fill_input(rgb: &RgbImage, input: &InputSpec, out: &mut [f32]) -> Result<(), SegError> {
    check_image(rgb)?;
    let (dw, dh) = (input.width as usize, input.height as usize);
    if out.len() != 3 * dw * dh {
        return Err(SegError::Image(format!(
            "tensor buffer holds {} values, the input needs {}",
            out.len(),
            3 * dw * dh
        )));
    }
    let (sw, sh) = rgb.dimensions();
    let xs = axis_taps(sw, input.width, input.resize);
    let ys = axis_taps(sh, input.height, input.resize);
    let (scale, offset) = fold_steps(&input.normalize);
    // Tensor channel c reads source channel src[c] and is scaled by the c-th coefficients.
    let src: [usize; 3] = std::array::from_fn(|c| input.channel_order.source_channel(c));
    let raw = rgb.as_raw();
    let row_bytes = sw as usize * 3;
    let plane = dw * dh;
    for (y, &(y0, y1, wy)) in ys.iter().enumerate() {
        let r0 = &raw[y0 * row_bytes..(y0 + 1) * row_bytes];
        let r1 = &raw[y1 * row_bytes..(y1 + 1) * row_bytes];
        for (x, &(x0, x1, wx)) in xs.iter().enumerate() {
            let mut px = [0.0f32; 3];
            for (c, v) in px.iter_mut().enumerate() {
                let s = src[c];
                let p00 = f32::from(r0[3 * x0 + s]);
                let p01 = f32::from(r0[3 * x1 + s]);
                let p10 = f32::from(r1[3 * x0 + s]);
                let p11 = f32::from(r1[3 * x1 + s]);
                let top = p00 + (p01 - p00) * wx;
                let bottom = p10 + (p11 - p10) * wx;
                *v = (top + (bottom - top) * wy) * scale[c] + offset[c];
            }
            match input.layout {
                Layout::Nchw => {
                    let i = y * dw + x;
                    out[i] = px[0];
                    out[plane + i] = px[1];
                    out[2 * plane + i] = px[2];
                }
                Layout::Nhwc => {
                    let i = 3 * (y * dw + x);
                    out[i..i + 3].copy_from_slice(&px);
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::ChannelOrder;

    fn spec(w: u32, h: u32, layout: Layout, order: ChannelOrder) -> InputSpec {
        InputSpec {
            name: "input".into(),
            width: w,
            height: h,
            layout,
            channel_order: order,
            resize: ResizeMethod::Bilinear,
            normalize: vec![
                Step::Subtract([10.0, 20.0, 30.0]),
                Step::Divide([2.0, 4.0, 5.0]),
                Step::Divide([255.0; 3]),
            ],
        }
    }

    #[test]
    fn bgr_nchw_applies_the_steps_per_tensor_channel_in_order() {
        let img = RgbImage::from_pixel(3, 2, image::Rgb([200, 100, 50]));
        let s = spec(3, 2, Layout::Nchw, ChannelOrder::Bgr);
        let mut out = vec![0.0; 18];
        fill_input(&img, &s, &mut out).expect("fills");
        // Channel 0 is blue (50): (50 - 10) / 2 / 255.
        let want = [
            (50.0 - 10.0) / 2.0 / 255.0,
            (100.0 - 20.0) / 4.0 / 255.0,
            (200.0 - 30.0) / 5.0 / 255.0,
        ];
        for c in 0..3 {
            for v in &out[c * 6..(c + 1) * 6] {
                assert!(
                    (v - want[c]).abs() < 1e-7,
                    "channel {c}: {v} vs {}",
                    want[c]
                );
            }
        }
    }

    #[test]
    fn nhwc_interleaves_channels_and_bilinear_matches_opencv_half_pixel_centres() {
        // A 2-pixel ramp upscaled to 4: OpenCV gives 0, 0.25, 0.75, 1 of the span.
        let mut img = RgbImage::new(2, 1);
        img.put_pixel(0, 0, image::Rgb([0, 0, 0]));
        img.put_pixel(1, 0, image::Rgb([100, 100, 100]));
        let mut s = spec(4, 1, Layout::Nhwc, ChannelOrder::Rgb);
        s.normalize.clear();
        let mut out = vec![0.0; 12];
        fill_input(&img, &s, &mut out).expect("fills");
        let red: Vec<f32> = out.iter().step_by(3).copied().collect();
        assert_eq!(red, vec![0.0, 25.0, 75.0, 100.0]);
    }
}
