//! Label images (class ids per pixel, as label topics and label PNGs carry them) → road masks.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use roadtruth_types::{Image, PixelEncoding, RoadMask, Stamp};

use crate::SegError;

/// Which class ids of a label image mean road and which mean "no answer".
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelRule {
    pub road_ids: Vec<u16>,
    pub ignore_ids: Vec<u16>,
}

impl Default for LabelRule {
    /// Cityscapes train ids: road is 0, 255 is ignore.
    fn default() -> Self {
        Self {
            road_ids: vec![0],
            ignore_ids: vec![255],
        }
    }
}

impl LabelRule {
    fn value(&self, id: u16) -> u8 {
        if self.road_ids.contains(&id) {
            RoadMask::ROAD
        } else if self.ignore_ids.contains(&id) {
            RoadMask::IGNORED
        } else {
            RoadMask::NOT_ROAD
        }
    }
}

/// A mono8 or mono16 label image → road mask at the same size.
pub fn label_image_to_mask(image: &Image, rule: &LabelRule) -> Result<RoadMask, SegError> {
    let what = || format!("at {} ({}×{})", image.stamp, image.width, image.height);
    let bytes_pp: usize = match image.encoding {
        PixelEncoding::Mono8 => 1,
        PixelEncoding::Mono16 => 2,
        other => {
            return Err(SegError::Label {
                what: what(),
                message: format!(
                    "encoding {other:?} is not class ids; label images are mono8 or mono16"
                ),
            });
        }
    };
    let (w, h) = (image.width as usize, image.height as usize);
    let step = image.step as usize;
    if step < w * bytes_pp
        || image.data.len() < step.saturating_mul(h.saturating_sub(1)) + w * bytes_pp
    {
        return Err(SegError::Label {
            what: what(),
            message: format!(
                "{} data bytes with step {step} cannot hold {w}×{h} pixels of {bytes_pp} byte(s)",
                image.data.len()
            ),
        });
    }
    let mut mask = RoadMask::new(image.width, image.height);
    // An array, so that indexing by a u8 needs no bounds check.
    let lut8: [u8; 256] = std::array::from_fn(|id| rule.value(id as u16));
    for (y, out) in mask.data.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        let row = &image.data[y * step..y * step + w * bytes_pp];
        if bytes_pp == 1 {
            for (o, &id) in out.iter_mut().zip(row) {
                *o = lut8[id as usize];
            }
        } else {
            for (o, px) in out.iter_mut().zip(row.chunks_exact(2)) {
                let id = if image.is_bigendian {
                    u16::from_be_bytes([px[0], px[1]])
                } else {
                    u16::from_le_bytes([px[0], px[1]])
                };
                *o = rule.value(id);
            }
        }
    }
    Ok(mask)
}

/// Decodes a label PNG (8- or 16-bit grey class ids) into a road mask.
pub fn label_png_to_mask(path: &Path, rule: &LabelRule) -> Result<RoadMask, SegError> {
    let label = |message: String| SegError::Label {
        what: path.display().to_string(),
        message,
    };
    let img = image::ImageReader::open(path)
        .map_err(|source| SegError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| SegError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .decode()
        .map_err(|e| label(format!("cannot be decoded: {e}")))?;
    let (w, h) = (img.width(), img.height());
    let mut mask = RoadMask::new(w, h);
    match img {
        image::DynamicImage::ImageLuma8(g) => {
            let lut: Vec<u8> = (0..=255u16).map(|id| rule.value(id)).collect();
            for (o, &id) in mask.data.iter_mut().zip(g.as_raw()) {
                *o = lut[id as usize];
            }
        }
        image::DynamicImage::ImageLuma16(g) => {
            for (o, &id) in mask.data.iter_mut().zip(g.as_raw()) {
                *o = rule.value(id);
            }
        }
        other => {
            return Err(label(format!(
                "is {:?}, not a grey image of class ids; colour (palette-rendered) label PNGs cannot be read as classes, write 8- or 16-bit grey class ids",
                other.color()
            )));
        }
    }
    Ok(mask)
}

/// A folder of label PNGs, one per frame, indexed once.
#[derive(Debug, Clone)]
pub struct LabelDir {
    root: PathBuf,
    /// File stem → file name, for every `.png` in the folder.
    by_stem: HashMap<String, PathBuf>,
}

impl LabelDir {
    /// Indexes the `.png` files in `path` (not recursive).
    pub fn open(path: &Path) -> Result<Self, SegError> {
        let io = |source| SegError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut by_stem = HashMap::new();
        for entry in std::fs::read_dir(path).map_err(io)? {
            let p = entry.map_err(io)?.path();
            let is_png = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
            if let (true, Some(stem)) = (is_png, p.file_stem()) {
                by_stem.insert(stem.to_string_lossy().into_owned(), p.clone());
            }
        }
        Ok(Self {
            root: path.to_path_buf(),
            by_stem,
        })
    }

    /// The folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Number of label PNGs found.
    #[must_use]
    pub fn len(&self) -> usize {
        self.by_stem.len()
    }

    /// True when the folder holds no PNG.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.by_stem.is_empty()
    }

    /// The PNG for a frame, if any: `<stamp_ns>.png`, else `<frame_index>` zero-padded to 10 or
    /// 6 digits (KITTI raw and odometry names).
    #[must_use]
    pub fn path_for(&self, frame_index: u64, stamp: Stamp) -> Option<&Path> {
        [
            stamp.ns().to_string(),
            format!("{frame_index:010}"),
            format!("{frame_index:06}"),
        ]
        .iter()
        .find_map(|k| self.by_stem.get(k))
        .map(PathBuf::as_path)
    }

    /// The road mask for a frame, or `None` when the folder has no PNG for it.
    pub fn mask_for(
        &self,
        frame_index: u64,
        stamp: Stamp,
        rule: &LabelRule,
    ) -> Result<Option<RoadMask>, SegError> {
        self.path_for(frame_index, stamp)
            .map(|p| label_png_to_mask(p, rule))
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mono(encoding: PixelEncoding, step: u32, data: Vec<u8>, bigendian: bool) -> Image {
        Image {
            stamp: Stamp::from_ns(5),
            frame_id: "cam".into(),
            width: 3,
            height: 2,
            encoding,
            is_bigendian: bigendian,
            step,
            data,
        }
    }

    #[test]
    fn mono8_labels_map_road_ignore_and_other_classes_with_row_padding() {
        // step 4: one padding byte per row that must not be read as a pixel.
        let img = mono(
            PixelEncoding::Mono8,
            4,
            vec![0, 1, 255, 9, 7, 0, 0, 9],
            false,
        );
        let m = label_image_to_mask(&img, &LabelRule::default()).expect("mask");
        assert_eq!(m.data, vec![1, 0, 255, 0, 1, 1]);
    }

    #[test]
    fn mono16_labels_respect_endianness() {
        let rule = LabelRule {
            road_ids: vec![7],
            ignore_ids: vec![300],
        };
        let be: Vec<u8> = [7u16, 300, 8, 7, 7, 0]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        let m =
            label_image_to_mask(&mono(PixelEncoding::Mono16, 6, be, true), &rule).expect("mask");
        assert_eq!(m.data, vec![1, 255, 0, 1, 1, 0]);
    }

    #[test]
    fn a_colour_image_or_short_buffer_is_an_error_that_says_so() {
        let rgb = mono(PixelEncoding::Rgb8, 9, vec![0; 18], false);
        let msg = label_image_to_mask(&rgb, &LabelRule::default())
            .expect_err("rgb")
            .to_string();
        assert!(msg.contains("mono8 or mono16"), "{msg}");
        let short = mono(PixelEncoding::Mono8, 3, vec![0; 5], false);
        let msg = label_image_to_mask(&short, &LabelRule::default())
            .expect_err("short")
            .to_string();
        assert!(
            msg.contains("5 data bytes with step 3 cannot hold 3×2 pixels"),
            "{msg}"
        );
    }
}
