//! The segmentation source of an evaluation, opened for one recording: label images inside
//! the recording, a folder of label PNGs, or an ONNX model (`roadtruth-segmentation` does the
//! work; this keeps the label images until their frame comes out of the pipeline).

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use image::RgbImage;
use roadtruth_recording::{Payload, Summary};
use roadtruth_segmentation::{
    Device, LabelDir, LabelRule, Manifest, ModelSpec, OnnxSegmenter, RuntimeOptions, SegError,
    SharedSegmenter, class_map_to_mask, label_image_to_mask, shared_segmenter,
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
    /// The process's sessions of the model ([`shared_segmenter`]): frames are preprocessed
    /// on any thread, then each run takes a free session, `batch` frames at a time.
    Onnx {
        session: SharedSegmenter,
        manifest: Box<Manifest>,
        hash: String,
        device: Device,
        /// Frames per run (1 unless asked for and the graph's batch axis is dynamic).
        batch: usize,
        /// Input tensors given back after their run, reused by the next batch.
        tensors: Mutex<Vec<Vec<f32>>>,
        /// Frames sent to the network.
        sent: AtomicU64,
        /// Nanoseconds the sessions spent running them, summed over the sessions (waits for a
        /// free session excluded).
        busy_ns: AtomicU64,
        /// Wall time some session was running (the sessions' runs merged where they overlap):
        /// the calls in flight, and since when.
        running: Mutex<(usize, Option<std::time::Instant>)>,
        /// Nanoseconds at least one session was running.
        running_ns: AtomicU64,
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
    /// Opens a source; an ONNX model takes the process's sessions of it (loaded here the
    /// first time, on `runtime.device`).
    pub fn open(spec: &ModelSpec, runtime: &RuntimeOptions) -> Result<Self, SegError> {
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
                let session = shared_segmenter(&manifest, runtime)?;
                let (device, dynamic) = (session.device(), session.graph().dynamic_batch);
                let asked = runtime.batch.max(1);
                if asked > 1 && !dynamic {
                    tracing::warn!(
                        "--batch {asked}: {} has a fixed batch axis, so frames run one per call",
                        manifest.onnx.display()
                    );
                }
                Self::Onnx {
                    session,
                    manifest: Box::new(manifest),
                    hash,
                    device,
                    batch: if dynamic { asked } else { 1 },
                    tensors: Mutex::new(Vec::new()),
                    sent: AtomicU64::new(0),
                    busy_ns: AtomicU64::new(0),
                    running: Mutex::new((0, None)),
                    running_ns: AtomicU64::new(0),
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

    /// Frames per model call.
    #[must_use]
    pub fn batch(&self) -> usize {
        match self {
            Self::Onnx { batch, .. } => *batch,
            _ => 1,
        }
    }

    /// Where an ONNX model runs (`None` for label sources).
    #[must_use]
    pub fn device(&self) -> Option<Device> {
        match self {
            Self::Onnx { device, .. } => Some(*device),
            _ => None,
        }
    }

    /// Frames sent to the network so far (0 for label sources).
    #[must_use]
    pub fn frames_sent(&self) -> u64 {
        match self {
            Self::Onnx { sent, .. } => sent.load(Ordering::Relaxed),
            _ => 0,
        }
    }

    /// Time the network spent on the frames sent (zero for label sources): the model alone.
    #[must_use]
    pub fn inference_time(&self) -> std::time::Duration {
        match self {
            Self::Onnx { busy_ns, .. } => {
                std::time::Duration::from_nanos(busy_ns.load(Ordering::Relaxed))
            }
            _ => std::time::Duration::ZERO,
        }
    }

    /// Wall time at least one session was running (equal to [`Self::inference_time`] with one
    /// session; less when several run at once): the frames sent over it are the model's own
    /// throughput inside the evaluation.
    #[must_use]
    pub fn inference_wall_time(&self) -> std::time::Duration {
        match self {
            Self::Onnx { running_ns, .. } => {
                std::time::Duration::from_nanos(running_ns.load(Ordering::Relaxed))
            }
            _ => std::time::Duration::ZERO,
        }
    }

    /// ONNX sessions the model runs on at once (0 for label sources).
    #[must_use]
    pub fn sessions(&self) -> usize {
        match self {
            Self::Onnx { session, .. } => session.len(),
            _ => 0,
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
            (Self::Onnx { .. }, _) => self.run_onnx(&[rgb]).pop(),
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

impl OpenModel {
    /// The model's answers for several frames (one call of the network for an ONNX model);
    /// `None` (with a warning) where it has none.
    pub fn run_batch(&self, frames: Vec<(Job, u64, Stamp, &RgbImage)>) -> Vec<Option<RoadMask>> {
        if !matches!(self, Self::Onnx { .. }) {
            return frames
                .into_iter()
                .map(|(job, index, stamp, rgb)| self.run(job, index, stamp, rgb))
                .collect();
        }
        let rgbs: Vec<&RgbImage> = frames.iter().map(|f| f.3).collect();
        self.run_onnx(&rgbs)
            .into_iter()
            .zip(&frames)
            .map(|(mask, (_, index, ..))| match mask {
                Ok(mask) => Some(mask),
                Err(e) => {
                    tracing::warn!("frame {index}: {e}");
                    None
                }
            })
            .collect()
    }

    /// Preprocesses `rgbs` into a pooled tensor (no lock held), runs them through the session
    /// in one call, and maps the class maps back to each image (again without the lock).
    fn run_onnx(&self, rgbs: &[&RgbImage]) -> Vec<Result<RoadMask, SegError>> {
        let Self::Onnx {
            session,
            manifest,
            tensors,
            sent,
            busy_ns,
            running,
            running_ns,
            ..
        } = self
        else {
            return Vec::new();
        };
        let mut tensor = lock(tensors).pop().unwrap_or_default();
        let maps = OnnxSegmenter::fill_batch(manifest, rgbs, &mut tensor).and_then(|()| {
            sent.fetch_add(rgbs.len() as u64, Ordering::Relaxed);
            session.with(|session| {
                let started = std::time::Instant::now();
                {
                    let mut r = lock(running);
                    if r.0 == 0 {
                        r.1 = Some(started);
                    }
                    r.0 += 1;
                }
                let maps = session.classify_prepared(&tensor, rgbs.len());
                let ns = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
                busy_ns.fetch_add(ns, Ordering::Relaxed);
                let mut r = lock(running);
                r.0 -= 1;
                if r.0 == 0
                    && let Some(since) = r.1.take()
                {
                    let ns = u64::try_from(since.elapsed().as_nanos()).unwrap_or(u64::MAX);
                    running_ns.fetch_add(ns, Ordering::Relaxed);
                }
                maps
            })
        });
        lock(tensors).push(tensor);
        let output = &manifest.output;
        match maps {
            Ok(maps) => maps
                .iter()
                .zip(rgbs)
                .map(|(map, rgb)| {
                    Ok(class_map_to_mask(
                        map,
                        rgb.width(),
                        rgb.height(),
                        &output.road_ids,
                        &output.ignore_ids,
                    ))
                })
                .collect(),
            Err(e) => {
                let message = e.to_string();
                rgbs.iter()
                    .map(|_| Err(SegError::Image(message.clone())))
                    .collect()
            }
        }
    }
}

/// Image encodings that carry class ids (what [`label_image_to_mask`] reads).
const CLASS_ID_ENCODINGS: [&str; 2] = ["mono8", "mono16"];

/// Checks a label topic against the recording before anything is read: it must be one of the
/// recording's topics and carry class-id images (mono8/mono16 `sensor_msgs/Image`), else every
/// frame would come out `no_prediction` and the run would look like a model that found nothing.
/// The message names the topic, the recording's label-image topics and the nearest name.
pub fn check_label_topic(topic: &str, summary: &Summary) -> Result<(), String> {
    let is_label = |t: &roadtruth_recording::summary::TopicSummary| {
        t.image
            .as_ref()
            .is_some_and(|i| CLASS_ID_ENCODINGS.contains(&i.encoding.as_str()))
    };
    let labels: Vec<&str> = summary
        .topics
        .iter()
        .filter(|t| is_label(t))
        .map(|t| t.name.as_str())
        .collect();
    let listed = if labels.is_empty() {
        "the recording has no label-image (mono8/mono16) topic".to_owned()
    } else {
        format!("its label-image topics: {}", labels.join(", "))
    };
    let Some(found) = summary.topics.iter().find(|t| t.name == topic) else {
        let nearest = nearest_name(topic, &labels)
            .map(|n| format!("; did you mean {n}?"))
            .unwrap_or_default();
        return Err(format!(
            "label topic {topic} is not in the recording ({listed}){nearest}"
        ));
    };
    match &found.image {
        Some(image) if !is_label(found) => Err(format!(
            "not a class-id image topic: {} ({topic}: label images are mono8 or mono16; {listed})",
            image.encoding
        )),
        // An image topic whose first image was not seen (none decoded yet) is given the benefit
        // of the doubt: each frame then says what was wrong with its label.
        Some(_) => Ok(()),
        None if found.message_type.ends_with("/Image") => Ok(()),
        None => Err(format!(
            "not a class-id image topic: {} ({topic}; {listed})",
            found.message_type
        )),
    }
}

/// The name of `names` nearest to `given` (edit distance, a leading `/` not counted), if it is
/// near enough to be a likely typo.
fn nearest_name<'a>(given: &str, names: &[&'a str]) -> Option<&'a str> {
    let bare = |s: &str| s.trim_start_matches('/').to_lowercase();
    let given = bare(given);
    names
        .iter()
        .map(|n| (edit_distance(&given, &bare(n)), *n))
        .filter(|(d, n)| *d <= (bare(n).chars().count() / 3).max(2))
        .min_by_key(|(d, _)| *d)
        .map(|(_, n)| n)
}

/// Levenshtein distance in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

/// The labels, also after a panic elsewhere poisoned the lock (a map is never half-updated).
fn lock<T>(value: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    value
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
