//! An evaluation: one recording × one segmentation source × one params file → a score per
//! frame, a summary and overlays (SPEC §2, §4). This is what `roadtruth eval` runs offline and
//! what the worker runs for a job; the pipeline itself stays pure in `roadtruth-pipeline`.
//!
//! [`evaluate`] streams the recording once: messages feed the [`Engine`]; each frame's truth
//! comes out when the scans around it are done, is scored against the model's answer and
//! written out at once ([`output`]), so memory stays flat on long drives.

pub mod compare;
pub mod drive;
pub mod model;
pub mod output;
pub mod record;
pub mod sample;
pub mod summary;

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use roadtruth_pipeline::engine::FrameTruth;
use roadtruth_pipeline::params::Params;
use roadtruth_pipeline::{Unscored, score};
use roadtruth_recording::{Payload, RecordingError, Summary};
use roadtruth_types::RoadMask;

pub use compare::{ModelComparison, compare_records};
pub use model::{Model, ModelError, OpenModel, check_label_topic};
pub use record::FrameRecord;
/// A recording's summary (`roadtruth inspect`), as the service stores it.
pub use roadtruth_recording::Summary as RecordingSummary;
pub use roadtruth_segmentation::{Device, RuntimeOptions};
pub use sample::{Sampler, SamplingSummary};
pub use summary::EvalSummary;

/// Seconds read from the start of a recording to discover its topics' roles.
pub const ROLE_SAMPLE_S: f64 = 10.0;

/// Which topics play which role; `None` takes the one the recording's summary discovered.
#[derive(Debug, Clone, Default)]
pub struct Topics {
    pub lidar: Option<String>,
    pub camera: Option<String>,
    pub camera_info: Option<String>,
    pub odometry: Option<String>,
    pub gnss: Option<String>,
}

/// How to run an evaluation.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub params: Params,
    pub model: Model,
    pub topics: Topics,
    /// Write results here (`frames.csv`, `frames.geojson`, `summary.json`, `overlays/`).
    pub out_dir: Option<PathBuf>,
    /// An overlay for every n-th frame (0: none).
    pub overlay_every: u64,
    /// Laser calibration for raw Velodyne packets.
    pub velodyne_calibration: Option<PathBuf>,
    /// How ONNX models run.
    pub runtime: RuntimeOptions,
    /// Use the recording's odometry (deskew, accumulation, the recorded path). Without it each
    /// frame is scored from its own scan, and its quality says `pose_source: none`.
    pub use_odometry: bool,
    /// Set from another thread to stop the evaluation at the next message
    /// ([`EvalError::Cancelled`]).
    pub cancel: Option<Arc<AtomicBool>>,
    /// The recording's summary, when it was read before (the service's index job stores
    /// it): the evaluation takes the roles from it. It must be the full summary of this very
    /// recording (`Summary::of` with default params). Without it the roles come from the
    /// recording's first seconds ([`drive::ROLE_SAMPLE_S`]).
    pub summary: Option<Summary>,
}

impl EvalOptions {
    /// Default params, discovered topics, no output folder, no overlays, odometry used.
    #[must_use]
    pub fn new(model: Model) -> Self {
        Self {
            params: Params::default(),
            model,
            topics: Topics::default(),
            out_dir: None,
            overlay_every: 0,
            velodyne_calibration: None,
            runtime: RuntimeOptions::default(),
            use_odometry: true,
            cancel: None,
            summary: None,
        }
    }
}

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{path}: {message}")]
    Missing { path: String, message: String },
    /// No topic plays a role the evaluation needs (`role`: `lidar`, `camera`); the caller
    /// says how its user names one.
    #[error("{path}: no {role} topic found")]
    NoRole { path: String, role: &'static str },
    #[error("writing results into {path}: {source}")]
    Output {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the evaluation was cancelled")]
    Cancelled,
}

/// What the caller sees as the evaluation goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// The roles were discovered: from the known full summary, else from a summary of the
    /// recording's first seconds (its counts cover only those).
    Started { summary: &'a Summary },
    /// One frame is done.
    Frame {
        truth: &'a FrameTruth,
        record: &'a FrameRecord,
        prediction: Option<&'a RoadMask>,
        /// The overlay triptych (JPEG) when this frame got one (`overlay_every`).
        overlay: Option<&'a [u8]>,
    },
}

/// Runs an evaluation over the recording at `path`.
pub fn evaluate(
    path: &Path,
    options: &EvalOptions,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<EvalSummary, EvalError> {
    let source = drive::Source::open(
        path,
        &options.topics,
        options.velodyne_calibration.clone(),
        &options.params,
        options.summary.as_ref(),
    )?;
    if let Model::LabelTopic(topic) = &options.model {
        model::check_label_topic(topic, &source.summary).map_err(|message| EvalError::Missing {
            path: path.display().to_string(),
            message,
        })?;
    }
    on_event(Event::Started {
        summary: &source.summary,
    });

    let model = OpenModel::open(&options.model, &options.runtime)?;
    let mut engine = source.engine(&options.params, options.use_odometry, false);
    let mut writer = match &options.out_dir {
        Some(dir) => Some(output::Writer::create(dir)?),
        None => None,
    };
    let mut records: Vec<FrameRecord> = Vec::new();

    // The engine holds each frame to its own floor of lidar road pixels (lower for frames
    // scored from one scan's truth: without odometry, or standing still) and marks those
    // under it; scoring then only guards against the lowest of the floors.
    let mut score_params = options.params.clone();
    score_params.score.min_lidar_road_pixels = engine.min_road_pixels_floor();
    let context = Context {
        params: &score_params,
        overlay_every: options.overlay_every,
    };
    let model_topic = model.topic().map(str::to_owned);
    let extra: Vec<&str> = model_topic.iter().map(String::as_str).collect();
    let mut sampler = Sampler::new(&options.params.sample);
    let batch = model.batch();
    // Frames are finished on the pool while this thread reads on; the scope ends once every
    // frame it started is done (also when the stream stops on an error).
    let messages_skipped = rayon::in_place_scope(|scope| {
        let mut scorer = Scorer {
            context: &context,
            model: &model,
            scope,
            finishing: VecDeque::new(),
            // Room for the batch being run, the next one being preprocessed, and the
            // unscoreable frames between them.
            max_finishing: 2 * rayon::current_num_threads() + 2 * batch,
            sampler: &mut sampler,
            batch: Vec::with_capacity(batch),
            batch_size: batch,
            sink: Sink {
                writer: writer.as_mut(),
                records: &mut records,
                on_event: &mut *on_event,
            },
        };
        drive::stream(
            &source,
            &mut engine,
            &extra,
            options.cancel.as_deref(),
            &mut scorer,
        )
    })?;
    let mut eval_summary = EvalSummary::of(
        &records,
        &options.params,
        summary::Provenance::new(
            path,
            options,
            &model,
            &source.roles,
            &engine.calibration_text(),
        ),
    );
    eval_summary.messages_skipped = messages_skipped;
    eval_summary.sampling = sampler.summary();
    eval_summary.frames_sent_to_model = model.frames_sent();
    let busy = model.inference_time();
    if !busy.is_zero() {
        let sent = model.frames_sent();
        let wall = model.inference_wall_time();
        tracing::info!(
            frames = sent,
            sessions = model.sessions(),
            inference_s = busy.as_secs_f64(),
            inference_wall_s = wall.as_secs_f64(),
            "model on {} ({} session(s)): {sent} frames in {:.2} s of inference, {:.2} s of it \
             with some session running ({:.3} frames/s for the model alone)",
            model.device().map_or("cpu", Device::name),
            model.sessions(),
            busy.as_secs_f64(),
            wall.as_secs_f64(),
            sent as f64 / wall.as_secs_f64()
        );
    }
    if let Some(w) = writer {
        w.finish(&eval_summary)?;
    }
    Ok(eval_summary)
}

/// The evaluation's side of the drive: each frame the sampling keeps is finished (decoded,
/// predicted, scored, drawn) by a job on the pool as soon as its truth is out, and handed on
/// in stream order. Its truth decides first: a frame that cannot be scored is finished
/// without the model; the others go to the model `batch_size` at a time. There is no
/// barrier: the stream goes on reading while frames are finished, and waits only when
/// `max_finishing` frames are out.
struct Scorer<'a, 'scope, 's, 'e> {
    context: &'scope Context<'scope>,
    model: &'scope OpenModel,
    scope: &'a rayon::Scope<'scope>,
    /// Frames being finished, oldest first.
    finishing: VecDeque<Receiver<(FrameTruth, Done)>>,
    max_finishing: usize,
    sampler: &'a mut Sampler,
    /// Scoreable frames waiting for the model, in stream order (their receivers are queued).
    batch: Vec<Pending>,
    batch_size: usize,
    sink: Sink<'s, 'e>,
}

/// A kept frame on its way to being finished.
struct Pending {
    truth: FrameTruth,
    image: Option<Payload>,
    job: model::Job,
    done: SyncSender<(FrameTruth, Done)>,
}

impl Scorer<'_, '_, '_, '_> {
    /// Finishes `frames` in one job on the pool: with the model (one call for all) or, for a
    /// frame that cannot be scored, without it.
    fn spawn(&self, frames: Vec<Pending>, with_model: bool) {
        let (context, model) = (self.context, self.model);
        self.scope
            .spawn(move |_| context.finish_all(frames, with_model, model));
    }

    /// Sends the frames waiting for the model on their way.
    fn flush(&mut self) {
        if !self.batch.is_empty() {
            let frames = std::mem::replace(&mut self.batch, Vec::with_capacity(self.batch_size));
            self.spawn(frames, true);
        }
    }
}

impl drive::Consumer for Scorer<'_, '_, '_, '_> {
    fn intercept(&mut self, topic: &str, payload: Payload) -> Option<Payload> {
        if self.model.topic() == Some(topic) {
            self.model.keep_label(payload);
            None
        } else {
            Some(payload)
        }
    }

    fn frames(
        &mut self,
        ready: &mut Vec<FrameTruth>,
        images: &mut BTreeMap<u64, Payload>,
        finished: bool,
    ) -> Result<(), EvalError> {
        for truth in ready.drain(..) {
            let image = images.remove(&truth.index);
            // In stream order: the model's labels are taken as the frames come out.
            let job = self.model.take(truth.stamp);
            if !self.sampler.keep(&truth) {
                continue;
            }
            let (done, rx) = sync_channel(1);
            self.finishing.push_back(rx);
            let pending = Pending {
                truth,
                image,
                job,
                done,
            };
            if self.context.unscoreable(&pending.truth).is_some() {
                self.spawn(vec![pending], false);
            } else {
                self.batch.push(pending);
                if self.batch.len() >= self.batch_size {
                    self.flush();
                }
            }
        }
        while !self.finishing.is_empty() {
            let wait = finished || self.finishing.len() > self.max_finishing;
            if wait {
                // The frame waited for may be one of the batch: never wait for an unsent one.
                self.flush();
            }
            let Some(rx) = self.finishing.front() else {
                break;
            };
            let Some(result) = roadtruth_pipeline::jobs::receive(rx, wait) else {
                break;
            };
            self.finishing.pop_front();
            // `None`: the job panicked; the scope raises that panic when it ends.
            if let Some((truth, done)) = result {
                self.sink.emit(&truth, done)?;
            }
        }
        Ok(())
    }
}

/// The topics of one evaluation.
#[derive(Debug, Clone)]
pub struct Roles {
    pub lidar: String,
    pub camera: String,
    pub camera_info: Option<String>,
    pub odometry: Option<String>,
    pub gnss: Option<String>,
    pub tf: Vec<String>,
}

impl Roles {
    pub(crate) fn resolve(
        summary: &Summary,
        topics: &Topics,
        path: &Path,
    ) -> Result<Self, EvalError> {
        let missing = |role: &'static str| EvalError::NoRole {
            path: path.display().to_string(),
            role,
        };
        let roles = &summary.roles;
        let lidar = topics
            .lidar
            .clone()
            .or_else(|| roles.lidar.clone())
            .ok_or_else(|| missing("lidar"))?;
        let camera = topics
            .camera
            .clone()
            .or_else(|| roles.camera.as_ref().map(|c| c.image.clone()))
            .ok_or_else(|| missing("camera"))?;
        let camera_info = topics
            .camera_info
            .clone()
            .or_else(|| roles.camera.as_ref().and_then(|c| c.camera_info.clone()));
        for name in [
            Some(&lidar),
            Some(&camera),
            camera_info.as_ref(),
            topics.odometry.as_ref(),
            topics.gnss.as_ref(),
        ]
        .into_iter()
        .flatten()
        {
            if !summary.topics.iter().any(|t| &t.name == name) {
                return Err(EvalError::Missing {
                    path: path.display().to_string(),
                    message: format!("topic {name} is not in the recording"),
                });
            }
        }
        Ok(Self {
            lidar,
            camera,
            camera_info,
            odometry: topics.odometry.clone().or_else(|| roles.odometry.clone()),
            gnss: topics.gnss.clone().or_else(|| roles.gnss.clone()),
            tf: roles.tf.clone(),
        })
    }
}

struct Context<'a> {
    params: &'a Params,
    overlay_every: u64,
}

/// Where finished frames go, in order.
struct Sink<'a, 'e> {
    writer: Option<&'a mut output::Writer>,
    records: &'a mut Vec<FrameRecord>,
    on_event: &'a mut (dyn FnMut(Event<'_>) + 'e),
}

impl Sink<'_, '_> {
    /// Writes a finished frame out and tells the caller.
    fn emit(&mut self, truth: &FrameTruth, done: Done) -> Result<(), EvalError> {
        if let Some(w) = self.writer.as_deref_mut() {
            w.frame(&done.record, done.overlay.as_deref())?;
        }
        (self.on_event)(Event::Frame {
            truth,
            record: &done.record,
            prediction: done.prediction.as_ref(),
            overlay: done.overlay.as_deref(),
        });
        self.records.push(done.record);
        Ok(())
    }
}

/// A frame, finished.
struct Done {
    record: FrameRecord,
    prediction: Option<RoadMask>,
    overlay: Option<Vec<u8>>,
}

impl Context<'_> {
    /// Why a frame cannot be scored whatever the model says, from its truth alone: then it is
    /// never sent to the model.
    fn unscoreable(&self, truth: &FrameTruth) -> Option<Unscored> {
        truth.unscored.or(match &truth.truth {
            None => Some(Unscored::NoScan),
            // Scoring counts lidar road pixels the prediction does not ignore: never more.
            Some(_)
                if truth.quality.lidar_road_pixels
                    < self.params.score.min_lidar_road_pixels.max(1) =>
            {
                Some(Unscored::TooFewLidarRoadPixels)
            }
            Some(_) => None,
        })
    }

    /// Finishes frames: decodes their images, asks the model for those that can be scored
    /// (all in one call) when `with_model`, scores, and sends each on.
    fn finish_all(&self, frames: Vec<Pending>, with_model: bool, model: &model::OpenModel) {
        let mut frames: Vec<(Pending, Option<image::RgbImage>)> = frames
            .into_iter()
            .map(|mut p| {
                let rgb = decode(p.image.take());
                (p, rgb)
            })
            .collect();
        let mut predictions: Vec<Option<RoadMask>> = Vec::new();
        let mut jobs = Vec::new();
        for (p, rgb) in &mut frames {
            let job = std::mem::replace(&mut p.job, model::Job::Dir);
            if let (true, Some(rgb)) = (with_model, rgb.as_ref()) {
                jobs.push((job, p.truth.index, p.truth.stamp, rgb));
            }
        }
        if !jobs.is_empty() {
            predictions = model.run_batch(jobs);
        }
        let mut predictions = predictions.into_iter();
        for (p, rgb) in frames {
            let prediction = if with_model && rgb.is_some() {
                predictions.next().flatten()
            } else {
                None
            };
            let done = self.complete(&p.truth, rgb.as_ref(), prediction);
            // The receiver is gone only if the stream stopped on an error: nothing to tell.
            let _ = p.done.send((p.truth, done));
        }
    }

    /// Scores one frame: decodes its image, asks the model, scores.
    #[cfg(test)]
    fn finish(
        &self,
        truth: &FrameTruth,
        image: Option<Payload>,
        job: model::Job,
        model: &model::OpenModel,
    ) -> Done {
        let rgb = decode(image);
        let prediction = match (&rgb, self.unscoreable(truth)) {
            (Some(rgb), None) => model.run(job, truth.index, truth.stamp, rgb),
            _ => None,
        };
        self.complete(truth, rgb.as_ref(), prediction)
    }

    /// Scores one frame from its image and the model's answer (`None`: not asked or none).
    fn complete(
        &self,
        truth: &FrameTruth,
        rgb: Option<&image::RgbImage>,
        prediction: Option<RoadMask>,
    ) -> Done {
        let mut record = FrameRecord::new(truth);
        record.locate(&truth.location);
        if record.unscored.is_none() {
            record.unscored = self.unscoreable(truth);
        }
        if rgb.is_none() && record.unscored.is_none() {
            record.unscored = Some(Unscored::NoImage);
        }
        if record.unscored.is_none() {
            match (&truth.truth, &prediction) {
                (Some(t), Some(p)) => match score(t, p, self.params) {
                    Ok(s) => record.scores = Some(s),
                    Err(reason) => record.unscored = Some(reason),
                },
                (_, None) => record.unscored = Some(Unscored::NoPrediction),
                (None, _) => record.unscored = Some(Unscored::NoScan),
            }
        }
        if let Some(rgb) = rgb {
            record.conditions = conditions_fields(rgb, truth, self.params);
        } else {
            record.conditions = conditions_fields(&image::RgbImage::new(0, 0), truth, self.params);
        }
        let overlay = match (rgb, &truth.truth) {
            (Some(rgb), Some(t))
                if self.overlay_every > 0 && truth.index.is_multiple_of(self.overlay_every) =>
            {
                overlay_jpeg(rgb, t, prediction.as_ref(), &record)
            }
            _ => None,
        };
        Done {
            record,
            prediction,
            overlay,
        }
    }
}

/// A frame's image as RGB, `None` when it is missing or cannot be decoded.
fn decode(image: Option<Payload>) -> Option<image::RgbImage> {
    image.and_then(|p| match p {
        Payload::Image(i) => roadtruth_recording::image_decode::into_rgb8(i).ok(),
        Payload::CompressedImage(i) => {
            roadtruth_recording::image_decode::decode_compressed(&i).ok()
        }
        _ => None,
    })
}

/// The paper's figure for one frame: image, lidar truth, prediction with its score.
fn overlay_jpeg(
    rgb: &image::RgbImage,
    truth: &roadtruth_pipeline::TruthImage,
    prediction: Option<&RoadMask>,
    record: &FrameRecord,
) -> Option<Vec<u8>> {
    use roadtruth_pipeline::overlay::{OverlayParams, encode_jpeg, triptych};
    let headline = match (record.validation_pct(), record.unscored) {
        (Some(p), _) => format!("{p:.1} %"),
        (None, Some(reason)) => format!("unscored: {}", reason.as_str().replace('_', " ")),
        (None, None) => "unscored".to_owned(),
    };
    let caption = format!(
        "frame {}  t {:.3} s",
        record.index,
        record.stamp_ns as f64 * 1e-9
    );
    let params = OverlayParams::default();
    let image = triptych(rgb, truth, prediction, &headline, &caption, &params);
    match encode_jpeg(&image, params.jpeg_quality) {
        Ok(jpeg) => Some(jpeg),
        Err(e) => {
            tracing::warn!("overlay of frame {}: {e}", record.index);
            None
        }
    }
}

/// Step 10 for one frame, as record fields (always the same names, null when unknown).
fn conditions_fields(
    rgb: &image::RgbImage,
    truth: &FrameTruth,
    params: &Params,
) -> Vec<(&'static str, serde_json::Value)> {
    use roadtruth_pipeline::conditions::{CameraView, conditions_with_shade};
    use serde_json::json;
    let road_pixels: Vec<(u32, u32)> = truth
        .truth
        .as_ref()
        .map_or_else(Vec::new, roadtruth_pipeline::TruthImage::road_pixels);
    let place = truth.location.position();
    let camera = match (truth.camera, truth.location.heading_deg) {
        (Some(c), Some(heading)) => Some(CameraView {
            heading_deg: (heading + c.yaw_from_heading_deg).rem_euclid(360.0),
            pitch_deg: -c.pitch_down_deg,
            hfov_deg: c.hfov_deg,
            vfov_deg: c.vfov_deg,
        }),
        _ => None,
    };
    let empty = rgb.width() == 0;
    let c = conditions_with_shade(
        rgb,
        &road_pixels,
        truth.road_shade.as_deref(),
        truth.stamp,
        place,
        camera,
        &params.conditions,
    );
    let value = |v: &dyn erased::Ser| v.json();
    vec![
        (
            "mean_luma",
            if empty {
                json!(null)
            } else {
                json!(c.exposure.mean_luma)
            },
        ),
        (
            "over_exposed_fraction",
            if empty {
                json!(null)
            } else {
                json!(c.exposure.over_exposed_fraction)
            },
        ),
        (
            "under_exposed_fraction",
            if empty {
                json!(null)
            } else {
                json!(c.exposure.under_exposed_fraction)
            },
        ),
        ("shadow_spread", json!(c.shadow.as_ref().map(|s| s.spread))),
        (
            "shadow_bimodality",
            json!(c.shadow.as_ref().map(|s| s.bimodality)),
        ),
        ("shadow_class", value(&c.shadow_class)),
        ("sun_elevation_deg", json!(c.sun.map(|s| s.elevation_deg))),
        ("sun_azimuth_deg", json!(c.sun.map(|s| s.azimuth_deg))),
        (
            "sun_azimuth_relative_deg",
            json!(c.sun_azimuth_relative_deg),
        ),
        ("sun_in_view", json!(c.sun_in_view)),
        (
            "suggested_condition",
            if empty {
                json!(null)
            } else {
                value(&c.suggested)
            },
        ),
    ]
}

mod erased {
    /// A serializable value as JSON (enums come out as their snake_case names).
    pub trait Ser {
        fn json(&self) -> serde_json::Value;
    }
    impl<T: serde::Serialize> Ser for T {
        fn json(&self) -> serde_json::Value {
            serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roadtruth_pipeline::geolocate::{GeolocateParams, Geolocator};
    use roadtruth_types::Stamp;

    #[test]
    fn a_frame_without_its_image_is_unscored_with_that_reason() {
        let params = Params::default();
        let context = Context {
            params: &params,
            overlay_every: 1,
        };
        let truth = FrameTruth {
            index: 3,
            stamp: Stamp(1),
            truth: Some(roadtruth_pipeline::TruthImage::new(8, 8)),
            // Enough lidar road for a score: only the missing image stands in the way.
            quality: roadtruth_pipeline::frame::Quality {
                lidar_road_pixels: 1000,
                ..roadtruth_pipeline::frame::Quality::default()
            },
            unscored: None,
            camera: None,
            odom_from_base: None,
            location: Geolocator::new(GeolocateParams::default()).locate(Stamp(1)),
            points: None,
            road_shade: None,
        };
        let model = model::OpenModel::LabelTopic {
            topic: "/labels".into(),
            rule: roadtruth_segmentation::LabelRule::default(),
            labels: std::sync::Mutex::new(BTreeMap::new()),
        };
        let done = context.finish(&truth, None, model::Job::Label(None), &model);
        assert_eq!(done.record.unscored, Some(Unscored::NoImage));
        assert!(done.record.scores.is_none() && done.overlay.is_none());
        assert_eq!(done.record.position_source, "none");
        // The header written for an evaluation without frames is a finished frame's.
        let names: Vec<&str> = done.record.fields().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, FrameRecord::field_names());
    }
}
