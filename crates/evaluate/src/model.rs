//! The segmentation source of an evaluation (SPEC §2 `model`): label images inside the
//! recording (`label-topic:NAME`), a folder of label PNGs (`label-dir:PATH`), or an ONNX model
//! (`onnx:MANIFEST`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use image::RgbImage;
use roadtruth_recording::Payload;
use roadtruth_types::{Image, PixelEncoding, RoadMask, Stamp};

/// A segmentation source, as named on the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Model {
    LabelTopic(String),
    LabelDir(PathBuf),
    Onnx(PathBuf),
}

/// A segmentation source that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model {0:?}: expected label-topic:NAME, label-dir:PATH or onnx:MANIFEST")]
    Spec(String),
    #[error("label-dir {path}: {message}")]
    LabelDir { path: String, message: String },
    #[error("onnx models are not available in this build")]
    Onnx,
}

impl std::str::FromStr for Model {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, value) = s
            .split_once(':')
            .ok_or_else(|| ModelError::Spec(s.into()))?;
        if value.is_empty() {
            return Err(ModelError::Spec(s.into()));
        }
        match kind {
            "label-topic" => Ok(Self::LabelTopic(value.into())),
            "label-dir" => Ok(Self::LabelDir(value.into())),
            "onnx" => Ok(Self::Onnx(value.into())),
            _ => Err(ModelError::Spec(s.into())),
        }
    }
}

impl std::fmt::Display for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LabelTopic(t) => write!(f, "label-topic:{t}"),
            Self::LabelDir(p) => write!(f, "label-dir:{}", p.display()),
            Self::Onnx(p) => write!(f, "onnx:{}", p.display()),
        }
    }
}

/// Class ids that mean road in label images (Cityscapes train id 0) and that are ignored (255).
const ROAD_IDS: [u16; 1] = [0];
const IGNORE_IDS: [u16; 1] = [255];

impl Model {
    /// Opens the source for one recording.
    pub fn open(&self, _recording: &Path) -> Result<OpenModel, ModelError> {
        Ok(match self {
            Self::LabelTopic(topic) => OpenModel::LabelTopic {
                topic: topic.clone(),
                labels: BTreeMap::new(),
            },
            Self::LabelDir(dir) => OpenModel::LabelDir(LabelDir::open(dir)?),
            Self::Onnx(_) => return Err(ModelError::Onnx),
        })
    }
}

/// An opened segmentation source.
#[derive(Debug)]
pub enum OpenModel {
    LabelTopic {
        topic: String,
        labels: BTreeMap<Stamp, Image>,
    },
    LabelDir(LabelDir),
}

impl OpenModel {
    /// The recording topic the source reads, if any.
    #[must_use]
    pub fn topic(&self) -> Option<&str> {
        match self {
            Self::LabelTopic { topic, .. } => Some(topic),
            Self::LabelDir(_) => None,
        }
    }

    /// Keeps a label image of the source's topic until its frame comes out.
    pub fn keep_label(&mut self, payload: Payload) {
        if let (Self::LabelTopic { labels, .. }, Payload::Image(image)) = (self, payload) {
            labels.insert(image.stamp, image);
        }
    }

    /// The model's answer for a frame; `None` when it has none.
    pub fn predict(&mut self, index: u64, stamp: Stamp, _rgb: &RgbImage) -> Option<RoadMask> {
        match self {
            Self::LabelTopic { labels, .. } => {
                // The label of this frame, and nothing older than it is needed any more.
                let image = labels.remove(&stamp)?;
                let rest = labels.split_off(&stamp);
                *labels = rest;
                label_image_to_mask(&image)
            }
            Self::LabelDir(dir) => dir.mask_for(index, stamp),
        }
    }
}

/// Class-id image (mono8 or mono16) → road mask.
#[must_use]
pub fn label_image_to_mask(image: &Image) -> Option<RoadMask> {
    let (w, h) = (image.width as usize, image.height as usize);
    let bpp = match image.encoding {
        PixelEncoding::Mono8 => 1,
        PixelEncoding::Mono16 => 2,
        _ => return None,
    };
    let step = image.step as usize;
    if step < w * bpp || image.data.len() < step * h {
        return None;
    }
    let mut mask = RoadMask::new(image.width, image.height);
    for v in 0..h {
        let row = &image.data[v * step..v * step + w * bpp];
        for u in 0..w {
            let id = if bpp == 1 {
                u16::from(row[u])
            } else if image.is_bigendian {
                u16::from_be_bytes([row[2 * u], row[2 * u + 1]])
            } else {
                u16::from_le_bytes([row[2 * u], row[2 * u + 1]])
            };
            mask.data[v * w + u] = if ROAD_IDS.contains(&id) {
                RoadMask::ROAD
            } else if IGNORE_IDS.contains(&id) {
                RoadMask::IGNORED
            } else {
                RoadMask::NOT_ROAD
            };
        }
    }
    Some(mask)
}

/// A folder of label PNGs, one per frame: `<stamp_ns>.png`, or the frame index zero-padded
/// to 10 (KITTI) or 6 digits.
#[derive(Debug)]
pub struct LabelDir {
    dir: PathBuf,
}

impl LabelDir {
    /// Checks the folder exists.
    pub fn open(dir: &Path) -> Result<Self, ModelError> {
        if !dir.is_dir() {
            return Err(ModelError::LabelDir {
                path: dir.display().to_string(),
                message: "not a folder".into(),
            });
        }
        Ok(Self {
            dir: dir.to_owned(),
        })
    }

    /// The mask of a frame, when its PNG is there and is a grey class-id image.
    #[must_use]
    pub fn mask_for(&self, index: u64, stamp: Stamp) -> Option<RoadMask> {
        let names = [
            format!("{}.png", stamp.ns()),
            format!("{index:010}.png"),
            format!("{index:06}.png"),
        ];
        let path = names
            .iter()
            .map(|n| self.dir.join(n))
            .find(|p| p.is_file())?;
        let img = image::open(&path).ok()?;
        let (width, height) = (img.width(), img.height());
        let (encoding, data, step) = match img {
            image::DynamicImage::ImageLuma8(g) => (PixelEncoding::Mono8, g.into_raw(), width),
            image::DynamicImage::ImageLuma16(g) => (
                PixelEncoding::Mono16,
                g.into_raw().iter().flat_map(|v| v.to_le_bytes()).collect(),
                width * 2,
            ),
            _ => {
                tracing::warn!(
                    "{}: a label PNG must be 8- or 16-bit grey class ids",
                    path.display()
                );
                return None;
            }
        };
        label_image_to_mask(&Image {
            stamp,
            frame_id: String::new(),
            width,
            height,
            encoding,
            is_bigendian: false,
            step,
            data,
        })
    }
}
