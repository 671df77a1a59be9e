//! How a frame's lidar truth is written as a label image, and as per-point labels.

use roadtruth_pipeline::TruthImage;
use roadtruth_pipeline::frame::PointClass;
use serde::Serialize;

/// The label image convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LabelFormat {
    /// One 8-bit grey channel: [`CITYSCAPES_ROAD`], [`CITYSCAPES_NOT_ROAD`],
    /// [`CITYSCAPES_UNKNOWN`] (Cityscapes train ids: road 0, ignore 255).
    Cityscapes,
    /// RGB as the KITTI road benchmark's `gt_image_2`: road [`KITTI_ROAD`] (magenta), non-road
    /// [`KITTI_NOT_ROAD`] (red), unknown [`KITTI_UNKNOWN`] (black: not valid, not scored).
    KittiRoad,
}

impl LabelFormat {
    /// The name on the command line and in the card.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Cityscapes => "cityscapes",
            Self::KittiRoad => "kitti-road",
        }
    }
}

impl std::str::FromStr for LabelFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cityscapes" => Ok(Self::Cityscapes),
            "kitti-road" => Ok(Self::KittiRoad),
            other => Err(format!(
                "label format `{other}` is not known; use cityscapes or kitti-road"
            )),
        }
    }
}

/// Cityscapes: road.
pub const CITYSCAPES_ROAD: u8 = 0;
/// Cityscapes: lidar saw something that is not road.
pub const CITYSCAPES_NOT_ROAD: u8 = 1;
/// Cityscapes: no lidar evidence (the ignore id).
pub const CITYSCAPES_UNKNOWN: u8 = 255;
/// KITTI road: road (the blue channel set marks road).
pub const KITTI_ROAD: [u8; 3] = [255, 0, 255];
/// KITTI road: valid, not road (the red channel set marks a valid pixel).
pub const KITTI_NOT_ROAD: [u8; 3] = [255, 0, 0];
/// KITTI road: not valid (no lidar evidence).
pub const KITTI_UNKNOWN: [u8; 3] = [0, 0, 0];

/// SemanticKITTI `road`.
pub const SEMANTIC_KITTI_ROAD: u32 = 40;
/// SemanticKITTI `sidewalk`: the curb and what lies behind it where the walk stopped at a
/// height step.
pub const SEMANTIC_KITTI_SIDEWALK: u32 = 48;
/// SemanticKITTI `unlabeled`: everything else.
pub const SEMANTIC_KITTI_UNLABELED: u32 = 0;

/// The SemanticKITTI label of a point (instance id 0 in the upper 16 bits).
#[must_use]
pub fn semantic_kitti(class: PointClass) -> u32 {
    match class {
        PointClass::Road => SEMANTIC_KITTI_ROAD,
        PointClass::Curb => SEMANTIC_KITTI_SIDEWALK,
        PointClass::NotRoad | PointClass::Unknown => SEMANTIC_KITTI_UNLABELED,
    }
}

/// Pixel counts of one label image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PixelCounts {
    pub road: u64,
    pub non_road: u64,
    pub unknown: u64,
}

impl PixelCounts {
    /// Counts a truth image's pixels.
    #[must_use]
    pub fn of(truth: &TruthImage) -> Self {
        let mut c = Self::default();
        for &b in &truth.data {
            match b {
                TruthImage::ROAD => c.road += 1,
                TruthImage::NOT_ROAD => c.non_road += 1,
                _ => c.unknown += 1,
            }
        }
        c
    }

    /// Adds another image's counts.
    pub fn add(&mut self, other: Self) {
        self.road += other.road;
        self.non_road += other.non_road;
        self.unknown += other.unknown;
    }
}

/// Grows each labelled pixel into a disc of `radius_px` over the unknown pixels around it (a
/// pixel reached by both road and non-road discs is non-road). 0 leaves the truth as it is.
#[must_use]
pub fn splat(truth: &TruthImage, radius_px: u32) -> TruthImage {
    if radius_px == 0 {
        return truth.clone();
    }
    let (w, h) = (truth.width as i64, truth.height as i64);
    let r = i64::from(radius_px);
    let offsets: Vec<(i64, i64)> = (-r..=r)
        .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
        .filter(|(dx, dy)| dx * dx + dy * dy <= r * r)
        .collect();
    let mut out = truth.clone();
    for y in 0..h {
        for x in 0..w {
            let value = truth.data[(y * w + x) as usize];
            if value == TruthImage::UNKNOWN {
                continue;
            }
            for &(dx, dy) in &offsets {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= w || v >= h {
                    continue;
                }
                let k = (v * w + u) as usize;
                // Lidar evidence stays as it is; only unknown pixels are filled.
                if truth.data[k] != TruthImage::UNKNOWN {
                    continue;
                }
                if out.data[k] == TruthImage::UNKNOWN || value == TruthImage::NOT_ROAD {
                    out.data[k] = value;
                }
            }
        }
    }
    out
}

/// Encodes a truth image as a label PNG in `format`.
pub fn label_png(truth: &TruthImage, format: LabelFormat) -> Result<Vec<u8>, image::ImageError> {
    let mut bytes = Vec::new();
    let encoder = image::codecs::png::PngEncoder::new(&mut bytes);
    match format {
        LabelFormat::Cityscapes => {
            let data: Vec<u8> = truth
                .data
                .iter()
                .map(|&b| match b {
                    TruthImage::ROAD => CITYSCAPES_ROAD,
                    TruthImage::NOT_ROAD => CITYSCAPES_NOT_ROAD,
                    _ => CITYSCAPES_UNKNOWN,
                })
                .collect();
            image::ImageEncoder::write_image(
                encoder,
                &data,
                truth.width,
                truth.height,
                image::ExtendedColorType::L8,
            )?;
        }
        LabelFormat::KittiRoad => {
            let data: Vec<u8> = truth
                .data
                .iter()
                .flat_map(|&b| match b {
                    TruthImage::ROAD => KITTI_ROAD,
                    TruthImage::NOT_ROAD => KITTI_NOT_ROAD,
                    _ => KITTI_UNKNOWN,
                })
                .collect();
            image::ImageEncoder::write_image(
                encoder,
                &data,
                truth.width,
                truth.height,
                image::ExtendedColorType::Rgb8,
            )?;
        }
    }
    Ok(bytes)
}

/// The points as a KITTI velodyne `.bin` (x, y, z, intensity as little-endian float32) and a
/// SemanticKITTI `.label` (one little-endian uint32 per point: class in the lower 16 bits,
/// instance 0 in the upper).
#[must_use]
pub fn point_files(points: &roadtruth_pipeline::frame::LabelledPoints) -> (Vec<u8>, Vec<u8>) {
    let mut bin = Vec::with_capacity(points.len() * 16);
    let mut label = Vec::with_capacity(points.len() * 4);
    for ((p, i), c) in points.xyz.iter().zip(&points.intensity).zip(&points.class) {
        for v in [p[0], p[1], p[2], *i] {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        label.extend_from_slice(&semantic_kitti(*c).to_le_bytes());
    }
    (bin, label)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> TruthImage {
        let mut t = TruthImage::new(9, 7);
        t.data[3 * 9 + 2] = TruthImage::ROAD;
        t.data[3 * 9 + 6] = TruthImage::NOT_ROAD;
        t
    }

    #[test]
    fn a_zero_splat_leaves_the_truth_as_it_is_and_a_splat_fills_only_unknown_pixels() {
        let t = truth();
        assert_eq!(splat(&t, 0), t);
        let s = splat(&t, 2);
        let c = PixelCounts::of(&s);
        assert_eq!(s.data[3 * 9 + 2], TruthImage::ROAD);
        assert_eq!(s.data[3 * 9 + 6], TruthImage::NOT_ROAD);
        // Two 13-pixel discs, meeting at column 4 where non-road wins.
        assert_eq!(s.data[3 * 9 + 4], TruthImage::NOT_ROAD);
        assert_eq!(c.road + c.non_road, 13 + 13 - 1);
    }

    #[test]
    fn the_cityscapes_png_holds_the_three_documented_values() {
        let png = label_png(&truth(), LabelFormat::Cityscapes).expect("encoded");
        let img = image::load_from_memory(&png).expect("decoded").into_luma8();
        assert_eq!(img.get_pixel(2, 3).0, [CITYSCAPES_ROAD]);
        assert_eq!(img.get_pixel(6, 3).0, [CITYSCAPES_NOT_ROAD]);
        assert_eq!(img.get_pixel(0, 0).0, [CITYSCAPES_UNKNOWN]);
        let png = label_png(&truth(), LabelFormat::KittiRoad).expect("encoded");
        let img = image::load_from_memory(&png).expect("decoded").into_rgb8();
        assert_eq!(img.get_pixel(2, 3).0, KITTI_ROAD);
        assert_eq!(img.get_pixel(6, 3).0, KITTI_NOT_ROAD);
        assert_eq!(img.get_pixel(0, 0).0, KITTI_UNKNOWN);
    }
}
