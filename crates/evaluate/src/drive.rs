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
///
/// With motion, the pose topics (odometry, GNSS, TF) are read by a second cursor, up to the
/// engine's [`Engine::pose_lookahead_s`] ahead of the scans and images: a scan's future poses
/// are then in when it comes, so it is processed at once instead of being held, raw, for the
/// path look-ahead (~40 scans of a 10 Hz lidar), and frames wait only for their future scans.
pub fn stream(
    source: &Source,
    engine: &mut Engine,
    extra_topics: &[&str],
    cancel: Option<&AtomicBool>,
    consumer: &mut dyn Consumer,
) -> Result<usize, EvalError> {
    let roles = &source.roles;
    let mut data: Vec<&str> = vec![roles.lidar.as_str(), roles.camera.as_str()];
    data.extend(roles.camera_info.as_deref());
    data.extend(extra_topics.iter().copied());
    let mut poses: Vec<&str> = Vec::new();
    poses.extend(roles.odometry.as_deref());
    poses.extend(roles.gnss.as_deref());
    poses.extend(roles.tf.iter().map(String::as_str));
    // A topic that is data too (an extra topic) stays with the data.
    poses.retain(|t| !data.contains(t));
    let lookahead_s = engine.pose_lookahead_s();
    let ahead_ns = (lookahead_s * 1e9) as i64;
    let (main_topics, mut ahead) = if ahead_ns > 0 && !poses.is_empty() {
        let ahead = source
            .recording
            .messages(&source.recording.select(&poses))
            .peekable();
        (data, Some(ahead))
    } else {
        data.extend(poses);
        (data, None)
    };
    let selected = source.recording.select(&main_topics);
    let mut poses_done = false;

    let mut feed = Feed {
        engine,
        roles,
        extra_topics,
        consumer,
        images: BTreeMap::new(),
        next_index: 0,
        ready: Vec::new(),
        messages_skipped: 0,
    };
    for message in source.recording.messages(&selected) {
        if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(EvalError::Cancelled);
        }
        let Some(message) = feed.take(message)? else {
            continue;
        };
        if let Some(ahead) = ahead.as_mut() {
            let horizon = message.log_time.ns().saturating_add(ahead_ns);
            while let Some(pose) =
                ahead.next_if(|m| m.as_ref().map_or(true, |m| m.log_time.ns() <= horizon))
            {
                feed.result(pose)?;
            }
            if !poses_done && ahead.peek().is_none() {
                poses_done = true;
                feed.engine.poses_finished(&mut feed.ready);
            }
        }
        feed.message(message)?;
    }
    for pose in ahead.into_iter().flatten() {
        if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(EvalError::Cancelled);
        }
        feed.result(pose)?;
    }
    feed.engine.finish(&mut feed.ready);
    feed.consumer
        .frames(&mut feed.ready, &mut feed.images, true)?;
    Ok(feed.messages_skipped)
}

/// What [`stream`] feeds each message into, and what it carries from message to message.
struct Feed<'a> {
    engine: &'a mut Engine,
    roles: &'a Roles,
    extra_topics: &'a [&'a str],
    consumer: &'a mut dyn Consumer,
    /// Images wait here (raw, still compressed if they came so) until their truth is out.
    images: BTreeMap<u64, Payload>,
    next_index: u64,
    ready: Vec<FrameTruth>,
    messages_skipped: usize,
}

impl Feed<'_> {
    /// The message, or `None` for one that could not be decoded (it costs its frame, not the
    /// drive); an error where reading cannot go on.
    fn take(
        &mut self,
        message: Result<Message, RecordingError>,
    ) -> Result<Option<Message>, EvalError> {
        match message {
            Ok(m) => Ok(Some(m)),
            Err(e @ RecordingError::Message { .. }) => {
                tracing::warn!("{e}");
                self.messages_skipped += 1;
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }

    /// [`Self::take`], then [`Self::message`].
    fn result(&mut self, message: Result<Message, RecordingError>) -> Result<(), EvalError> {
        match self.take(message)? {
            Some(m) => self.message(m),
            None => Ok(()),
        }
    }

    /// One message into the engine, and the frames it let out to the consumer.
    fn message(&mut self, message: Message) -> Result<(), EvalError> {
        self.push(message);
        self.consumer
            .frames(&mut self.ready, &mut self.images, false)
    }

    fn push(&mut self, message: Message) {
        let (engine, roles, out) = (&mut *self.engine, self.roles, &mut self.ready);
        let topic = &*message.topic;
        let payload = if self.extra_topics.contains(&topic) {
            let Some(p) = self.consumer.intercept(topic, message.payload) else {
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
                let index = self.next_index;
                self.next_index += 1;
                self.images.insert(index, payload);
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
            Payload::Gnss(fix) if roles.gnss.as_deref() == Some(topic) => {
                engine.push_gnss(&fix, out);
            }
            Payload::Odometry(odometry) if roles.odometry.as_deref() == Some(topic) => {
                engine.push_odometry(&odometry, out);
            }
            Payload::Transforms(transforms) => engine.push_transforms(&transforms, out),
            _ => engine.push_clock(message.log_time, out),
        }
    }
}
