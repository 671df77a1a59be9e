//! The segmentation source of an evaluation, opened for one recording: label images inside
//! the recording, a folder of label PNGs, or an ONNX model (`roadtruth-segmentation` does the
//! work; this keeps the label images until their frame comes out of the pipeline).

use std::collections::BTreeMap;
use std::sync::Mutex;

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
        /// Kept from the stream until their frame comes out; behind a lock so that frames
        /// being finished on other threads can share the model meanwhile.
        labels: Mutex<BTreeMap<Stamp, Image>>,
    },
    LabelDir {
        dir: LabelDir,
        rule: LabelRule,
    },
    /// One session per worker thread: a session runs one image at a time.
    Onnx {
        sessions: Vec<Mutex<OnnxSegmenter>>,
        hash: String,
    },
}

/// What a frame's prediction needs, taken from the model in stream order; turned into a mask
/// later, on any thread ([`OpenModel::run`]).
#[derive(Debug)]
pub enum Job {
    /// The frame's label image, if the topic had one at its stamp.
    Label(Option<Image>),
    /// Look the frame up in the label folder.
    Dir,
    /// Run the network.
    Onnx,
}

impl OpenModel {
    /// Opens a source; an ONNX model loads `sessions` sessions here, once.
    pub fn open(
        spec: &ModelSpec,
        runtime: &RuntimeOptions,
        sessions: usize,
    ) -> Result<Self, SegError> {
        Ok(match spec {
            ModelSpec::LabelTopic(topic) => Self::LabelTopic {
                topic: topic.clone(),
                rule: LabelRule::default(),
                labels: Mutex::new(BTreeMap::new()),
            },
            ModelSpec::LabelDir(dir) => Self::LabelDir {
                dir: LabelDir::open(dir)?,
                rule: LabelRule::default(),
            },
            ModelSpec::Onnx(path) => {
                let manifest = Manifest::load(path)?;
                let hash = manifest.sha256();
                let sessions = (0..sessions.max(1))
                    .map(|_| OnnxSegmenter::new(&manifest, runtime).map(Mutex::new))
                    .collect::<Result<Vec<_>, _>>()?;
                Self::Onnx { sessions, hash }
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
    pub fn keep_label(&self, payload: Payload) {
        if let (Self::LabelTopic { labels, .. }, Payload::Image(image)) = (self, payload) {
            lock(labels).insert(image.stamp, image);
        }
    }

    /// Takes what the frame at `stamp` needs (in stream order: older labels are dropped).
    pub fn take(&self, stamp: Stamp) -> Job {
        match self {
            Self::LabelTopic { labels, .. } => {
                let mut labels = lock(labels);
                let image = labels.remove(&stamp);
                *labels = labels.split_off(&stamp);
                Job::Label(image)
            }
            Self::LabelDir { .. } => Job::Dir,
            Self::Onnx { .. } => Job::Onnx,
        }
    }

    /// The model's answer for a frame; `None` (with a warning) when it has none. Runs on any
    /// thread; an ONNX frame takes whichever session is free.
    pub fn run(&self, job: Job, index: u64, stamp: Stamp, rgb: &RgbImage) -> Option<RoadMask> {
        let result = match (self, job) {
            (Self::LabelTopic { rule, .. }, Job::Label(image)) => {
                image.map(|image| label_image_to_mask(&image, rule))
            }
            (Self::LabelDir { dir, rule }, _) => dir.mask_for(index, stamp, rule).transpose(),
            (Self::Onnx { sessions, .. }, _) => Some(run_free_session(sessions, rgb)),
            (Self::LabelTopic { .. }, _) => None,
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

/// The labels, also after a panic elsewhere poisoned the lock (a map is never half-updated).
fn lock(
    labels: &Mutex<BTreeMap<Stamp, Image>>,
) -> std::sync::MutexGuard<'_, BTreeMap<Stamp, Image>> {
    labels
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn run_free_session(
    sessions: &[Mutex<OnnxSegmenter>],
    rgb: &RgbImage,
) -> Result<RoadMask, SegError> {
    // Try each session without waiting; if all are busy, wait for the first.
    for s in sessions {
        if let Ok(mut session) = s.try_lock() {
            return session.segment(rgb);
        }
    }
    match sessions.first().map(Mutex::lock) {
        Some(Ok(mut session)) => session.segment(rgb),
        Some(Err(poisoned)) => poisoned.into_inner().segment(rgb),
        None => Err(SegError::ModelSpec {
            given: "onnx model without a session".into(),
        }),
    }
}
