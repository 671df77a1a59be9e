//! The segmentation source of an evaluation, opened for one recording: label images inside
//! the recording, a folder of label PNGs, or an ONNX model (`roadtruth-segmentation` does the
//! work; this keeps the label images until their frame comes out of the pipeline).

use std::collections::BTreeMap;

use image::RgbImage;
use roadtruth_recording::Payload;
use roadtruth_segmentation::{
    LabelDir, LabelRule, Manifest, ModelSpec, OnnxSegmenter, RuntimeOptions, SegError,
    label_image_to_mask,
};
use roadtruth_types::{Image, RoadMask, Stamp};

pub use roadtruth_segmentation::ModelSpec as Model;

/// A segmentation source that cannot be used.
pub type ModelError = SegError;

/// An opened segmentation source.
#[derive(Debug)]
pub enum OpenModel {
    LabelTopic {
        topic: String,
        rule: LabelRule,
        labels: BTreeMap<Stamp, Image>,
    },
    LabelDir {
        dir: LabelDir,
        rule: LabelRule,
    },
    Onnx {
        segmenter: Box<OnnxSegmenter>,
        hash: String,
    },
}

impl OpenModel {
    /// Opens a source; an ONNX model loads its session here, once.
    pub fn open(spec: &ModelSpec, runtime: &RuntimeOptions) -> Result<Self, SegError> {
        Ok(match spec {
            ModelSpec::LabelTopic(topic) => Self::LabelTopic {
                topic: topic.clone(),
                rule: LabelRule::default(),
                labels: BTreeMap::new(),
            },
            ModelSpec::LabelDir(dir) => Self::LabelDir {
                dir: LabelDir::open(dir)?,
                rule: LabelRule::default(),
            },
            ModelSpec::Onnx(path) => {
                let manifest = Manifest::load(path)?;
                let hash = manifest.sha256();
                Self::Onnx {
                    segmenter: Box::new(OnnxSegmenter::new(&manifest, runtime)?),
                    hash,
                }
            }
        })
    }

    /// The recording topic the source reads, if any.
    #[must_use]
    pub fn topic(&self) -> Option<&str> {
        match self {
            Self::LabelTopic { topic, .. } => Some(topic),
            _ => None,
        }
    }

    /// What identifies the model's answers (provenance): the manifest and weights for ONNX.
    #[must_use]
    pub fn identity(&self) -> Option<&str> {
        match self {
            Self::Onnx { hash, .. } => Some(hash),
            _ => None,
        }
    }

    /// Keeps a label image of the source's topic until its frame comes out.
    pub fn keep_label(&mut self, payload: Payload) {
        if let (Self::LabelTopic { labels, .. }, Payload::Image(image)) = (self, payload) {
            labels.insert(image.stamp, image);
        }
    }

    /// The model's answer for a frame; `None` (with a warning) when it has none.
    pub fn predict(&mut self, index: u64, stamp: Stamp, rgb: &RgbImage) -> Option<RoadMask> {
        let result = match self {
            Self::LabelTopic { labels, rule, .. } => {
                // This frame's label; older ones no frame will ask for any more.
                let image = labels.remove(&stamp);
                *labels = labels.split_off(&stamp);
                image.map(|image| label_image_to_mask(&image, rule))
            }
            Self::LabelDir { dir, rule } => dir.mask_for(index, stamp, rule).transpose(),
            Self::Onnx { segmenter, .. } => Some(segmenter.segment(rgb)),
        };
        match result? {
            Ok(mask) => Some(mask),
            Err(e) => {
                tracing::warn!("frame {index}: {e}");
                None
            }
        }
    }
}
