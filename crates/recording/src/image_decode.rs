//! Camera images to 8-bit RGB: raw [`Image`]s of every supported encoding (including a
//! bilinear Bayer demosaic) and PNG/JPEG [`CompressedImage`]s.
//!
//! Decoding is on demand (the stream keeps compressed bytes) and never panics: a malformed or
//! oversized image is an [`ImageDecodeError`].

use std::io::Cursor;

use image::{ImageFormat, ImageReader, Limits, RgbImage};
use roadtruth_types::{BayerPattern, CompressedFormat, CompressedImage, Image, PixelEncoding};

use crate::limits::MAX_IMAGE_DIMENSION;

/// Why an image could not be turned into RGB.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageDecodeError {
    /// Width, height, step and data length disagree.
    #[error("image geometry: {0}")]
    Geometry(String),
    /// The compressed format is not PNG or JPEG.
    #[error("compressed image format {0:?} is not supported (only PNG and JPEG)")]
    UnsupportedFormat(String),
    /// The PNG/JPEG decoder refused the bytes (corrupt, or over the dimension cap).
    #[error("{format} decoding failed: {why}")]
    Decode { format: &'static str, why: String },
}

/// [`to_rgb8`], taking the image: a packed rgb8 image becomes the RGB buffer without a copy.
pub fn into_rgb8(image: Image) -> Result<RgbImage, ImageDecodeError> {
    let packed = image.encoding == PixelEncoding::Rgb8
        && image.width <= MAX_IMAGE_DIMENSION
        && image.height <= MAX_IMAGE_DIMENSION
        && image.step as usize == image.width as usize * 3
        && image.data.len() == image.step as usize * image.height as usize;
    if packed {
        let (w, h) = (image.width, image.height);
        if let Some(rgb) = RgbImage::from_raw(w, h, image.data) {
            return Ok(rgb);
        }
        return Err(ImageDecodeError::Geometry(format!(
            "{w}×{h} rgb8 buffer does not fit"
        )));
    }
    to_rgb8(&image)
}

/// Converts a raw image to RGB8: BGR swapped, alpha dropped, grey replicated, 16-bit shifted
/// to 8 bits (honouring `is_bigendian`), Bayer mosaics demosaiced bilinearly.
pub fn to_rgb8(image: &Image) -> Result<RgbImage, ImageDecodeError> {
    let (w, h) = (image.width, image.height);
    if w > MAX_IMAGE_DIMENSION || h > MAX_IMAGE_DIMENSION {
        return Err(ImageDecodeError::Geometry(format!(
            "{w}×{h} is over the {MAX_IMAGE_DIMENSION}-pixel dimension cap"
        )));
    }
    let bpp = image.encoding.bytes_per_pixel() as usize;
    let (wu, hu, step) = (w as usize, h as usize, image.step as usize);
    if step < wu * bpp || image.data.len() < step * hu {
        return Err(ImageDecodeError::Geometry(format!(
            "{w}×{h} at {bpp} bytes per pixel needs step ≥ {} and {} data bytes; step is {step}, data {} bytes",
            wu * bpp,
            step * hu,
            image.data.len()
        )));
    }
    let rows = || (0..hu).map(|y| &image.data[y * step..y * step + wu * bpp]);
    let be = image.is_bigendian;
    let to8 = |p: &[u8]| if be { p[0] } else { p[1] };
    let mut out = Vec::with_capacity(wu * hu * 3);
    match image.encoding {
        PixelEncoding::Rgb8 => rows().for_each(|r| out.extend_from_slice(r)),
        PixelEncoding::Bgr8 => rows().for_each(|r| {
            r.chunks_exact(3)
                .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]]));
        }),
        PixelEncoding::Rgba8 => rows().for_each(|r| {
            r.chunks_exact(4)
                .for_each(|p| out.extend_from_slice(&p[..3]));
        }),
        PixelEncoding::Bgra8 => rows().for_each(|r| {
            r.chunks_exact(4)
                .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]]));
        }),
        PixelEncoding::Mono8 => rows().for_each(|r| {
            for &g in r {
                out.extend_from_slice(&[g, g, g]);
            }
        }),
        PixelEncoding::Mono16 => rows().for_each(|r| {
            r.chunks_exact(2).for_each(|p| {
                let g = to8(p);
                out.extend_from_slice(&[g, g, g]);
            });
        }),
        PixelEncoding::Bayer8(pattern) => {
            let mosaic: Vec<u8> = rows().flatten().copied().collect();
            demosaic(&mosaic, wu, hu, pattern, &mut out);
        }
        PixelEncoding::Bayer16(pattern) => {
            let mosaic: Vec<u8> = rows().flat_map(|r| r.chunks_exact(2).map(to8)).collect();
            demosaic(&mosaic, wu, hu, pattern, &mut out);
        }
    }
    RgbImage::from_raw(w, h, out).ok_or_else(|| {
        ImageDecodeError::Geometry(format!("{w}×{h}: pixel buffer has the wrong length"))
    })
}

/// Colour channel (0 R, 1 G, 2 B) of the mosaic at (x, y).
fn bayer_channel(pattern: BayerPattern, x: usize, y: usize) -> usize {
    let top_left: [[usize; 2]; 2] = match pattern {
        BayerPattern::Rggb => [[0, 1], [1, 2]],
        BayerPattern::Bggr => [[2, 1], [1, 0]],
        BayerPattern::Gbrg => [[1, 2], [0, 1]],
        BayerPattern::Grbg => [[1, 0], [2, 1]],
    };
    top_left[y % 2][x % 2]
}

/// Bilinear demosaic: each missing colour is the mean of the neighbours (3×3) that carry it,
/// which is the classic bilinear kernel inside the image and degrades gracefully at borders.
fn demosaic(mosaic: &[u8], w: usize, h: usize, pattern: BayerPattern, out: &mut Vec<u8>) {
    for y in 0..h {
        for x in 0..w {
            let own = bayer_channel(pattern, x, y);
            let mut sum = [0u32; 3];
            let mut n = [0u32; 3];
            for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let c = bayer_channel(pattern, nx, ny);
                    sum[c] += u32::from(mosaic[ny * w + nx]);
                    n[c] += 1;
                }
            }
            for c in 0..3 {
                let v = if c == own {
                    mosaic[y * w + x]
                } else {
                    (sum[c] + n[c] / 2).checked_div(n[c]).unwrap_or(0) as u8
                };
                out.push(v);
            }
        }
    }
}

/// Decodes a PNG or JPEG compressed image to RGB8, refusing images over the dimension cap
/// before their pixels are allocated.
pub fn decode_compressed(image: &CompressedImage) -> Result<RgbImage, ImageDecodeError> {
    let (format, name) = match &image.format {
        CompressedFormat::Png => (ImageFormat::Png, "PNG"),
        CompressedFormat::Jpeg => (ImageFormat::Jpeg, "JPEG"),
        CompressedFormat::Other(other) => {
            return Err(ImageDecodeError::UnsupportedFormat(other.clone()));
        }
    };
    let mut reader = ImageReader::with_format(Cursor::new(&image.data), format);
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_DIMENSION);
    limits.max_image_height = Some(MAX_IMAGE_DIMENSION);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| ImageDecodeError::Decode {
        format: name,
        why: e.to_string(),
    })?;
    Ok(decoded.into_rgb8())
}

#[cfg(test)]
mod tests {
    use roadtruth_types::Stamp;

    use super::*;

    fn raw(encoding: PixelEncoding, width: u32, height: u32, data: Vec<u8>) -> Image {
        let step = width * encoding.bytes_per_pixel();
        Image {
            stamp: Stamp::default(),
            frame_id: String::new(),
            width,
            height,
            encoding,
            is_bigendian: false,
            step,
            data,
        }
    }

    #[test]
    fn bgr8_swaps_to_rgb_and_bgra_drops_alpha() {
        let bgr = raw(PixelEncoding::Bgr8, 1, 1, vec![1, 2, 3]);
        assert_eq!(to_rgb8(&bgr).expect("valid").into_raw(), vec![3, 2, 1]);
        let bgra = raw(PixelEncoding::Bgra8, 1, 1, vec![1, 2, 3, 4]);
        assert_eq!(to_rgb8(&bgra).expect("valid").into_raw(), vec![3, 2, 1]);
    }

    #[test]
    fn mono16_keeps_the_high_byte_in_either_byte_order() {
        let mut img = raw(PixelEncoding::Mono16, 1, 1, vec![0x34, 0x12]);
        assert_eq!(to_rgb8(&img).expect("valid").into_raw(), vec![0x12; 3]);
        img.is_bigendian = true;
        assert_eq!(to_rgb8(&img).expect("valid").into_raw(), vec![0x34; 3]);
    }

    #[test]
    fn a_uniform_bayer_scene_demosaics_to_its_colour() {
        // A scene of colour (200, 100, 50) seen through an RGGB filter.
        let (w, h) = (4, 4);
        let mosaic: Vec<u8> = (0..h)
            .flat_map(|y| {
                (0..w).map(move |x| [200, 100, 50][bayer_channel(BayerPattern::Rggb, x, y)])
            })
            .collect();
        let img = raw(PixelEncoding::Bayer8(BayerPattern::Rggb), 4, 4, mosaic);
        let rgb = to_rgb8(&img).expect("valid").into_raw();
        assert!(rgb.chunks(3).all(|p| p == [200, 100, 50]), "{rgb:?}");
    }

    #[test]
    fn a_short_buffer_is_a_geometry_error() {
        let img = raw(PixelEncoding::Rgb8, 2, 2, vec![0; 11]);
        assert!(matches!(to_rgb8(&img), Err(ImageDecodeError::Geometry(_))));
    }

    #[test]
    fn corrupt_png_bytes_are_an_error_not_a_panic() {
        let img = CompressedImage {
            stamp: Stamp::default(),
            frame_id: String::new(),
            format: CompressedFormat::Png,
            data: b"\x89PNG\r\n\x1a\nnot really".to_vec(),
        };
        assert!(matches!(
            decode_compressed(&img),
            Err(ImageDecodeError::Decode { .. })
        ));
    }
}
