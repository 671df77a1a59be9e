//! Driving a recording through the [`Engine`]: open it, discover its topics' roles, set the
//! engine up for it, and stream its messages in time order, handing each frame's truth (with
//! its image, still encoded) to a [`Consumer`] as soon as it is out. Shared by the evaluation
//! ([`crate::evaluate`]) and the label export (`roadtruth-labels`), so both see the same
//! frames under the same indices.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use roadtruth_pipeline::engine::{Engine, EngineConfig, FrameInput, FrameTruth, Motion};
use roadtruth_pipeline::params::{Intrinsics, Params};
use roadtruth_recording::{Message, OpenOptions, Payload, Recording, RecordingError, Summary};
use roadtruth_types::Stamp;

use crate::{EvalError, Roles, Topics};

/// Seconds from the start of a recording read to discover its topics' roles when no full
/// summary is at hand: a drive is then read once, not twice (a full summary decompresses every
/// chunk), and a few seconds carry every sensor of a drive at its usual rate.
pub const ROLE_SAMPLE_S: f64 = 10.0;

/// A recording opened for a drive, with its roles resolved.
#[derive(Debug)]
pub struct Source {
    pub recording: Recording,
    pub summary: Summary,
    pub roles: Roles,
    /// Intrinsics the frames are projected with (`Auto` resolved: rectified for KITTI).
    pub intrinsics: Intrinsics,
}

impl Source {
    /// Opens the recording at `path` and discovers which topic plays which role, from
    /// `known_summary` when the recording's full summary was read before (the service's
    /// index job), else from its first [`ROLE_SAMPLE_S`] seconds ([`Summary::sampled`]).
    pub fn open(
        path: &Path,
        topics: &Topics,
        velodyne_calibration: Option<PathBuf>,
        params: &Params,
        known_summary: Option<&Summary>,
    ) -> Result<Self, EvalError> {
        let open = OpenOptions {
            velodyne_calibration,
            ..OpenOptions::default()
        };
        let recording = Recording::open_with(path, &open)?;
        let summary = match known_summary {
            Some(known) => known.clone(),
            None => Summary::sampled(&recording, ROLE_SAMPLE_S)?,
        };
        let roles = Roles::resolve(&summary, topics, path)?;
        let kitti = matches!(
            recording.format(),
            roadtruth_recording::Format::KittiRaw | roadtruth_recording::Format::KittiOdometry
        ) || roles.camera.starts_with("/kitti/");
        let intrinsics = match params.project.intrinsics {
            Intrinsics::Auto if kitti => Intrinsics::Rectified,
            Intrinsics::Auto => Intrinsics::Raw,
            other => other,
        };
        Ok(Self {
            recording,
            summary,
            roles,
            intrinsics,
        })
    }

    /// The engine for this recording: odometry drives deskew and accumulation when the
    /// recording has it and `use_odometry`.
    #[must_use]
    pub fn engine(&self, params: &Params, use_odometry: bool, keep_points: bool) -> Engine {
        let motion = if self.roles.odometry.is_some() && use_odometry {
            Motion::Odometry
        } else {
            Motion::None
        };
        Engine::new(EngineConfig {
            params: params.clone(),
            motion,
            intrinsics: self.intrinsics,
            keep_points,
        })
    }
}

/// What takes the frames of a drive.
pub trait Consumer {
    /// A message on one of the extra topics of [`stream`]; `None` when the consumer kept it,
    /// else it goes to the engine as usual.
    fn intercept(&mut self, topic: &str, payload: Payload) -> Option<Payload> {
        let _ = topic;
        Some(payload)
    }

    /// Frames whose truth came out (take them out of `ready`), with the images of every
    /// frame not yet taken by index (take those of the frames taken). Called after every
    /// message and once more with `finished` at the end of the recording.
    fn frames(
        &mut self,
        ready: &mut Vec<FrameTruth>,
        images: &mut BTreeMap<u64, Payload>,
        finished: bool,
    ) -> Result<(), EvalError>;
}

/// Streams the recording through `engine`; returns how many messages could not be decoded
/// (each one costs its frame, not the drive).
pub fn stream(
    source: &Source,
    engine: &mut Engine,
    extra_topics: &[&str],
    cancel: Option<&AtomicBool>,
    consumer: &mut dyn Consumer,
) -> Result<usize, EvalError> {
    let roles = &source.roles;
    let mut topics: Vec<&str> = vec![roles.lidar.as_str(), roles.camera.as_str()];
    topics.extend(roles.camera_info.as_deref());
    topics.extend(roles.odometry.as_deref());
    topics.extend(roles.gnss.as_deref());
    topics.extend(roles.tf.iter().map(String::as_str));
    topics.extend(extra_topics.iter().copied());
    let selected = source.recording.select(&topics);

    // Images wait here (raw, still compressed if they came so) until their truth is out.
    let mut images: BTreeMap<u64, Payload> = BTreeMap::new();
    let mut next_index = 0u64;
    let mut ready: Vec<FrameTruth> = Vec::new();
    let mut messages_skipped = 0usize;
    for message in source.recording.messages(&selected) {
        if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(EvalError::Cancelled);
        }
        let message = match message {
            Ok(m) => m,
            // One bad message costs its frame, not the drive.
            Err(e @ RecordingError::Message { .. }) => {
                tracing::warn!("{e}");
                messages_skipped += 1;
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        feed(
            engine,
            roles,
            extra_topics,
            consumer,
            message,
            &mut images,
            &mut next_index,
            &mut ready,
        );
        consumer.frames(&mut ready, &mut images, false)?;
    }
    engine.finish(&mut ready);
    consumer.frames(&mut ready, &mut images, true)?;
    Ok(messages_skipped)
}

#[allow(
    clippy::too_many_arguments,
    reason = "the stream's state, passed once per message"
)]
fn feed(
    engine: &mut Engine,
    roles: &Roles,
    extra_topics: &[&str],
    consumer: &mut dyn Consumer,
    message: Message,
    images: &mut BTreeMap<u64, Payload>,
    next_index: &mut u64,
    out: &mut Vec<FrameTruth>,
) {
    let topic = &*message.topic;
    let payload = if extra_topics.contains(&topic) {
        let Some(p) = consumer.intercept(topic, message.payload) else {
            engine.push_clock(message.log_time, out);
            return;
        };
        p
    } else {
        message.payload
    };
    match payload {
        Payload::PointCloud(cloud) if topic == roles.lidar => engine.push_scan(cloud, out),
        Payload::Image(_) | Payload::CompressedImage(_) if topic == roles.camera => {
            let (stamp, frame_id) = match &payload {
                Payload::Image(i) => (i.stamp, i.frame_id.clone()),
                Payload::CompressedImage(i) => (i.stamp, i.frame_id.clone()),
                _ => (Stamp(0), String::new()),
            };
            let index = *next_index;
            *next_index += 1;
            images.insert(index, payload);
            engine.push_frame(
                FrameInput {
                    index,
                    stamp,
                    frame_id,
                },
                out,
            );
        }
        Payload::CameraInfo(info) => engine.push_camera_info(&info),
        Payload::Gnss(fix) if roles.gnss.as_deref() == Some(topic) => engine.push_gnss(&fix, out),
        Payload::Odometry(odometry) if roles.odometry.as_deref() == Some(topic) => {
            engine.push_odometry(&odometry, out);
        }
        Payload::Transforms(transforms) => engine.push_transforms(&transforms, out),
        _ => engine.push_clock(message.log_time, out),
    }
}
