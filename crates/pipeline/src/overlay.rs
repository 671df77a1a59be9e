//! The overlay triptych of a frame (SPEC §4 step 11), as the paper's figures: the camera
//! image, the lidar truth, and the prediction with its score written on it, side by side over
//! a caption line.
//!
//! Panels are the camera image scaled down so the three fit `max_width`. The truth panel dims
//! the image (unknown pixels) and draws every lidar-labelled pixel as a dot (road green,
//! non-road magenta by default). The prediction panel tints predicted road over the image and
//! darkens ignored pixels. Text uses the built-in 5×7 font, scaled.

use image::{Rgb, RgbImage, imageops};
use roadtruth_types::RoadMask;
use serde::{Deserialize, Serialize};

use crate::TruthImage;
use crate::font::{GLYPH_HEIGHT, draw_text, text_width};

/// How the triptych looks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OverlayParams {
    /// JPEG quality, 1–100. Default 85.
    pub jpeg_quality: u8,
    /// The whole triptych is scaled down to at most this width (never up). Default 1920 px.
    pub max_width: u32,
    /// Radius of a truth dot in output pixels (a (2r+1)² square). Default 1.
    pub dot_radius_px: u32,
    /// Font scale of the headline (the score). Default 3 (21 px tall letters).
    pub headline_scale: u32,
    /// Font scale of panel titles and the caption. Default 2.
    pub caption_scale: u32,
    /// Colour of lidar road dots. Default green [40, 230, 60].
    pub road_color: [u8; 3],
    /// Colour of lidar non-road dots. Default magenta [235, 40, 210].
    pub non_road_color: [u8; 3],
    /// Tint of predicted road. Default blue [0, 150, 255].
    pub prediction_color: [u8; 3],
    /// Opacity of the prediction tint, 0–1. Default 0.5.
    pub prediction_alpha: f64,
    /// Brightness of the image under the truth dots and of ignored pixels, 0–1. Default 0.45.
    pub dim: f64,
}

impl Default for OverlayParams {
    fn default() -> Self {
        Self {
            jpeg_quality: 85,
            max_width: 1920,
            dot_radius_px: 1,
            headline_scale: 3,
            caption_scale: 2,
            road_color: [40, 230, 60],
            non_road_color: [235, 40, 210],
            prediction_color: [0, 150, 255],
            prediction_alpha: 0.5,
            dim: 0.45,
        }
    }
}

/// Failure to produce the overlay file.
#[derive(Debug, thiserror::Error)]
pub enum OverlayError {
    /// The JPEG encoder rejected the image.
    #[error("encoding the {width}×{height} overlay as JPEG failed: {source}")]
    Jpeg {
        width: u32,
        height: u32,
        source: image::ImageError,
    },
}

/// Width and height of each of the three panels for an image of `width` × `height`.
#[must_use]
pub fn panel_size(width: u32, height: u32, params: &OverlayParams) -> (u32, u32) {
    let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
    let scale = (f64::from(params.max_width) / (3.0 * w)).min(1.0);
    (
        ((w * scale).round() as u32).max(1),
        ((h * scale).round() as u32).max(1),
    )
}

fn scaled(c: Rgb<u8>, factor: f64) -> Rgb<u8> {
    Rgb(c
        .0
        .map(|v| (f64::from(v) * factor).round().clamp(0.0, 255.0) as u8))
}

fn blend(c: Rgb<u8>, tint: [u8; 3], alpha: f64) -> Rgb<u8> {
    let a = alpha.clamp(0.0, 1.0);
    let mut out = [0; 3];
    for i in 0..3 {
        out[i] = (f64::from(c.0[i]) * (1.0 - a) + f64::from(tint[i]) * a).round() as u8;
    }
    Rgb(out)
}

/// Maps a coordinate of a `from`-sized axis onto a `to`-sized one (pixel centres).
fn rescale(i: u32, from: u32, to: u32) -> u32 {
    ((f64::from(i) + 0.5) * f64::from(to) / f64::from(from.max(1))) as u32
}

/// Text on a darkened box, so it reads over any image.
fn label(img: &mut RgbImage, x: u32, y: u32, text: &str, scale: u32) {
    let pad = scale.max(1) * 2;
    let (w, h) = (
        text_width(text, scale) + 2 * pad,
        GLYPH_HEIGHT * scale + 2 * pad,
    );
    for yy in y..(y + h).min(img.height()) {
        for xx in x..(x + w).min(img.width()) {
            let p = *img.get_pixel(xx, yy);
            img.put_pixel(xx, yy, scaled(p, 0.3));
        }
    }
    draw_text(
        img,
        i64::from(x + pad),
        i64::from(y + pad),
        text,
        scale,
        Rgb([255, 255, 255]),
    );
}

/// The largest scale ≤ `wanted` at which `text` fits `width` with a margin (at least 1).
fn fitting_scale(text: &str, wanted: u32, width: u32) -> u32 {
    (1..=wanted.max(1))
        .rev()
        .find(|&s| text_width(text, s) + 8 * s <= width)
        .unwrap_or(1)
}

/// The triptych: camera | lidar truth | prediction with `headline` (e.g. "93.4 %" or
/// "unscored: too few lidar road pixels"), over a `caption` line (e.g. frame index and time).
/// Truth and prediction of another size than the image are mapped onto it by scaling.
#[must_use]
pub fn triptych(
    rgb: &RgbImage,
    truth: &TruthImage,
    prediction: Option<&RoadMask>,
    headline: &str,
    caption: &str,
    params: &OverlayParams,
) -> RgbImage {
    let (pw, ph) = panel_size(rgb.width(), rgb.height(), params);
    let camera = if rgb.width() == 0 || rgb.height() == 0 {
        RgbImage::new(pw, ph)
    } else if (pw, ph) == rgb.dimensions() {
        rgb.clone()
    } else {
        imageops::resize(rgb, pw, ph, imageops::FilterType::Triangle)
    };
    let title_scale = params.caption_scale.max(1);
    let caption_scale = fitting_scale(caption, params.caption_scale, 3 * pw);
    let strip = GLYPH_HEIGHT * caption_scale + 6 * caption_scale;
    let mut out = RgbImage::new(3 * pw, ph + strip);

    // Panel 1: the camera image.
    imageops::replace(&mut out, &camera, 0, 0);

    // Panel 2: dimmed image under the truth dots, road drawn last so it wins where they touch.
    let mut truth_panel =
        RgbImage::from_fn(pw, ph, |x, y| scaled(*camera.get_pixel(x, y), params.dim));
    let r = i64::from(params.dot_radius_px);
    for (value, color) in [
        (TruthImage::NOT_ROAD, params.non_road_color),
        (TruthImage::ROAD, params.road_color),
    ] {
        let tw = truth.width.max(1) as usize;
        for (i, _) in truth.data.iter().enumerate().filter(|&(_, &b)| b == value) {
            let (u, v) = ((i % tw) as u32, (i / tw) as u32);
            let (x, y) = (
                i64::from(rescale(u, truth.width, pw)),
                i64::from(rescale(v, truth.height, ph)),
            );
            for dy in -r..=r {
                for dx in -r..=r {
                    if let (Ok(xx), Ok(yy)) = (u32::try_from(x + dx), u32::try_from(y + dy))
                        && xx < pw
                        && yy < ph
                    {
                        truth_panel.put_pixel(xx, yy, Rgb(color));
                    }
                }
            }
        }
    }
    imageops::replace(&mut out, &truth_panel, i64::from(pw), 0);

    // Panel 3: the prediction tinted over the image (all dimmed when there is none).
    let prediction_panel = RgbImage::from_fn(pw, ph, |x, y| {
        let p = *camera.get_pixel(x, y);
        let Some(mask) = prediction else {
            return scaled(p, params.dim);
        };
        let (mu, mv) = (rescale(x, pw, mask.width), rescale(y, ph, mask.height));
        match mask.get(mu, mv) {
            Some(RoadMask::ROAD) => blend(p, params.prediction_color, params.prediction_alpha),
            Some(RoadMask::IGNORED) => scaled(p, params.dim),
            _ => p,
        }
    });
    imageops::replace(&mut out, &prediction_panel, i64::from(2 * pw), 0);

    // Titles, headline, caption.
    let margin = title_scale * 2;
    for (i, title) in ["camera", "lidar truth", "prediction"]
        .into_iter()
        .enumerate()
    {
        let s = fitting_scale(title, title_scale, pw);
        label(&mut out, i as u32 * pw + margin, margin, title, s);
    }
    let headline_scale = fitting_scale(headline, params.headline_scale, pw);
    let below_title = margin + GLYPH_HEIGHT * title_scale + 4 * title_scale + margin;
    label(
        &mut out,
        2 * pw + margin,
        below_title,
        headline,
        headline_scale,
    );
    draw_text(
        &mut out,
        i64::from(3 * caption_scale),
        i64::from(ph + 3 * caption_scale),
        caption,
        caption_scale,
        Rgb([225, 225, 225]),
    );
    out
}

/// The image as JPEG bytes at `quality` (clamped to 1–100).
pub fn encode_jpeg(img: &RgbImage, quality: u8) -> Result<Vec<u8>, OverlayError> {
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100))
        .encode_image(img)
        .map_err(|source| OverlayError::Jpeg {
            width: img.width(),
            height: img.height(),
            source,
        })?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kitti_sized_image_is_scaled_to_fit_1920_pixels() {
        let p = OverlayParams::default();
        assert_eq!(panel_size(1242, 375, &p), (640, 193));
        assert_eq!(panel_size(320, 240, &p), (320, 240));
        assert_eq!(panel_size(0, 0, &p), (1, 1));
    }
}
