//! The lidar road labels as a dataset (`roadtruth labels`): per reference frame with enough
//! lidar truth, the camera image and a label PNG of the same size, optionally the labelled
//! points (KITTI `.bin` + SemanticKITTI `.label`), and a card (`dataset.json`).
//!
//! Not a second labeller: the recording is driven through the pipeline's [`Engine`] by the
//! evaluation's own driver ([`roadtruth_evaluate::drive`]), so the labels are exactly the truth
//! `roadtruth eval` scores against, under the same frame indices. Start with [`export`],
//! [`LabelOptions`] and [`DatasetCard`]; the encodings are in [`format`].
//!
//! [`Engine`]: roadtruth_pipeline::Engine

pub mod format;
mod hash;

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use roadtruth_evaluate::drive::{Consumer, Source};
use roadtruth_evaluate::{EvalError, Topics};
use roadtruth_pipeline::scan::{ForwardSource, PathSource};
use roadtruth_pipeline::{FrameTruth, Params};
use roadtruth_recording::Payload;
use serde::Serialize;

pub use format::{LabelFormat, PixelCounts};

/// Version of the dataset layout written into the card; changes when a file or field does.
pub const FORMAT_VERSION: u32 = 1;

/// How to export.
#[derive(Debug, Clone)]
pub struct LabelOptions {
    pub params: Params,
    pub topics: Topics,
    /// The dataset folder: it must not exist or be empty.
    pub out_dir: PathBuf,
    /// Export every n-th frame (by index, as `roadtruth eval` counts them; 0 and 1: all).
    pub every: u64,
    pub format: LabelFormat,
    /// Also write the labelled points.
    pub points: bool,
    /// Grow each labelled pixel into a disc of this radius over unknown pixels (0: off).
    pub splat_px: u32,
    /// Laser calibration for raw Velodyne packets.
    pub velodyne_calibration: Option<PathBuf>,
    /// Use the recording's odometry (deskew, accumulation), as `roadtruth eval` does.
    pub use_odometry: bool,
    /// Set from another thread to stop at the next message.
    pub cancel: Option<Arc<AtomicBool>>,
}

impl LabelOptions {
    /// Default params, discovered topics, every frame, Cityscapes labels, no points, no splat.
    #[must_use]
    pub fn new(out_dir: PathBuf) -> Self {
        Self {
            params: Params::default(),
            topics: Topics::default(),
            out_dir,
            every: 1,
            format: LabelFormat::Cityscapes,
            points: false,
            splat_px: 0,
            velodyne_calibration: None,
            use_odometry: true,
            cancel: None,
        }
    }
}

/// Why an export could not run.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    /// The recording could not be read (names the file or topic).
    #[error(transparent)]
    Drive(#[from] EvalError),
    /// The output folder already holds something.
    #[error("{path} already exists and is not empty; labels are written into a new folder")]
    NotEmpty { path: PathBuf },
    /// A file of the dataset could not be written.
    #[error("writing the dataset at {path}: {source}")]
    Output {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The recording could not be hashed for the card.
    #[error("hashing the recording {path}: {source}")]
    Hash {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// What happened to one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameOutcome {
    pub index: u64,
    pub stamp_ns: i64,
    /// Why the frame was not written (`None`: written).
    pub skipped: Option<&'static str>,
    /// Pixel counts of the label image written.
    pub pixels: Option<PixelCounts>,
    /// Points in `points/camera/` and `points/lidar/` (0 without `--points`).
    pub points_camera: usize,
    pub points_lidar: usize,
    /// Stamp of the reference scan, with `--points`.
    pub reference_scan_stamp_ns: Option<i64>,
    /// Where the truth's walk was seeded from and where "forward" came from (as in the
    /// evaluation's frames.csv), and its ego-lane self-check.
    pub path_source: Option<&'static str>,
    pub forward_source: Option<&'static str>,
    pub ego_lane_coverage: Option<f64>,
}

/// The card, `dataset.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetCard {
    pub format_version: u32,
    pub roadtruth_version: &'static str,
    pub label_format: LabelFormat,
    /// The label values of `label_format` (`cityscapes`: grey levels; `kitti-road`: RGB).
    pub label_values: serde_json::Value,
    pub source: SourceInfo,
    /// sha256 of the params as TOML, as `roadtruth eval` names them in its summary.
    pub params_hash: String,
    pub calibration: Calibration,
    pub every: u64,
    pub points: bool,
    pub splat_px: u32,
    pub frames_total: u64,
    pub frames_written: u64,
    /// Frames not written, by reason (the reasons of `roadtruth eval`'s `unscored_reason`, plus
    /// `not_selected` for frames left out by `--every`, `image_size_mismatch`).
    pub frames_skipped: BTreeMap<&'static str, u64>,
    /// Pixel counts over every label image written.
    pub label_pixels: PixelCounts,
    /// Points written, over every frame.
    pub points_camera: u64,
    pub points_lidar: u64,
    pub messages_skipped: usize,
}

/// Where the labels came from.
#[derive(Debug, Clone, Serialize)]
pub struct SourceInfo {
    pub recording: String,
    /// sha256 of the recording file; for a folder (KITTI raw), of its files' relative paths
    /// and contents in sorted order ([`hash`]).
    pub sha256: String,
    pub topics: BTreeMap<&'static str, Option<String>>,
}

/// The calibration the frames were projected with.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    /// Camera size, model, K, D, R, P and every fixed transform, one per line.
    pub lines: Vec<String>,
    /// sha256 of those lines (as `roadtruth eval`'s `calibration_hash`).
    pub sha256: String,
}

/// Exports the labels of the recording at `path`; `on_frame` sees every frame in order.
///
/// The dataset is built in a hidden sibling folder (`.NAME.partial-PID`) and renamed to
/// `out_dir` only when complete, so a failed run never leaves a dataset that looks whole.
pub fn export(
    path: &Path,
    options: &LabelOptions,
    on_frame: &mut dyn FnMut(&FrameOutcome),
) -> Result<DatasetCard, LabelError> {
    let out = &options.out_dir;
    let out_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| LabelError::Output { path, source }
    };
    if out.exists()
        && std::fs::read_dir(out)
            .map_err(out_err(out))?
            .next()
            .is_some()
    {
        return Err(LabelError::NotEmpty { path: out.clone() });
    }
    let source = Source::open(
        path,
        &options.topics,
        options.velodyne_calibration.clone(),
        &options.params,
        None,
    )?;
    let staging = staging_dir(out);
    let result = export_into(path, options, &source, &staging, on_frame);
    match result {
        Ok(card) => {
            if out.exists() {
                std::fs::remove_dir(out).map_err(out_err(out))?;
            }
            std::fs::rename(&staging, out).map_err(out_err(out))?;
            Ok(card)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            Err(e)
        }
    }
}

fn staging_dir(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map_or_else(|| "labels".into(), |n| n.to_string_lossy().into_owned());
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    parent.join(format!(".{name}.partial-{}", std::process::id()))
}

fn export_into(
    path: &Path,
    options: &LabelOptions,
    source: &Source,
    staging: &Path,
    on_frame: &mut dyn FnMut(&FrameOutcome),
) -> Result<DatasetCard, LabelError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| LabelError::Output { path: p, source }
    };
    let mut dirs = vec![staging.join("images"), staging.join("labels")];
    if options.points {
        dirs.push(staging.join("points/camera"));
        dirs.push(staging.join("points/lidar"));
    }
    for d in &dirs {
        std::fs::create_dir_all(d).map_err(io(d))?;
    }
    // The recording is hashed beside the export, not before it.
    let hashing = {
        let path = path.to_path_buf();
        std::thread::spawn(move || hash::recording_sha256(&path))
    };
    let mut engine = source.engine(&options.params, options.use_odometry, options.points);
    let csv_path = staging.join("frames.csv");
    let csv = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
    let mut exporter = Exporter {
        options,
        staging,
        batch: Vec::new(),
        batch_size: 2 * rayon::current_num_threads(),
        csv: std::io::BufWriter::new(csv),
        csv_path: csv_path.clone(),
        totals: Totals::default(),
        on_frame,
        failed: None,
    };
    exporter.csv_line(&FrameOutcome::header())?;
    let streamed = roadtruth_evaluate::drive::stream(
        source,
        &mut engine,
        &[],
        options.cancel.as_deref(),
        &mut exporter,
    );
    if let Some(e) = exporter.failed.take() {
        return Err(e);
    }
    let messages_skipped = streamed?;
    let totals = std::mem::take(&mut exporter.totals);
    exporter
        .csv
        .into_inner()
        .map_err(|e| LabelError::Output {
            path: csv_path.clone(),
            source: e.into_error(),
        })?
        .sync_all()
        .map_err(io(&csv_path))?;
    let sha256 = hashing
        .join()
        .unwrap_or_else(|_| Err(std::io::Error::other("the hashing thread panicked")))
        .map_err(|source| LabelError::Hash {
            path: path.to_path_buf(),
            source,
        })?;
    let calibration_text = engine.calibration_text();
    let roles = &source.roles;
    let card = DatasetCard {
        format_version: FORMAT_VERSION,
        roadtruth_version: env!("CARGO_PKG_VERSION"),
        label_format: options.format,
        label_values: label_values(options.format),
        source: SourceInfo {
            recording: path.display().to_string(),
            sha256,
            topics: [
                ("lidar", Some(roles.lidar.clone())),
                ("camera", Some(roles.camera.clone())),
                ("camera_info", roles.camera_info.clone()),
                ("odometry", roles.odometry.clone()),
                ("gnss", roles.gnss.clone()),
            ]
            .into_iter()
            .collect(),
        },
        params_hash: roadtruth_evaluate::summary::params_hash(&options.params),
        calibration: Calibration {
            lines: calibration_text.lines().map(str::to_owned).collect(),
            sha256: roadtruth_evaluate::summary::sha256(calibration_text.as_bytes()),
        },
        every: options.every.max(1),
        points: options.points,
        splat_px: options.splat_px,
        frames_total: totals.frames,
        frames_written: totals.written,
        frames_skipped: totals.skipped,
        label_pixels: totals.pixels,
        points_camera: totals.points_camera,
        points_lidar: totals.points_lidar,
        messages_skipped,
    };
    // The card goes last: a dataset with a card is complete.
    let card_path = staging.join("dataset.json");
    let text = serde_json::to_string_pretty(&card).map_err(|e| LabelError::Output {
        path: card_path.clone(),
        source: e.into(),
    })?;
    std::fs::write(&card_path, text + "\n").map_err(io(&card_path))?;
    Ok(card)
}

fn label_values(format: LabelFormat) -> serde_json::Value {
    use format::{
        CITYSCAPES_NOT_ROAD, CITYSCAPES_ROAD, CITYSCAPES_UNKNOWN, KITTI_NOT_ROAD, KITTI_ROAD,
        KITTI_UNKNOWN,
    };
    match format {
        LabelFormat::Cityscapes => serde_json::json!({
            "road": CITYSCAPES_ROAD, "non_road": CITYSCAPES_NOT_ROAD, "unknown": CITYSCAPES_UNKNOWN,
        }),
        LabelFormat::KittiRoad => serde_json::json!({
            "road": KITTI_ROAD, "non_road": KITTI_NOT_ROAD, "unknown": KITTI_UNKNOWN,
        }),
    }
}

#[derive(Debug, Default)]
struct Totals {
    frames: u64,
    written: u64,
    skipped: BTreeMap<&'static str, u64>,
    pixels: PixelCounts,
    points_camera: u64,
    points_lidar: u64,
}

impl FrameOutcome {
    fn skipped(truth: &FrameTruth, reason: &'static str) -> Self {
        Self {
            index: truth.index,
            stamp_ns: truth.stamp.ns(),
            skipped: Some(reason),
            pixels: None,
            points_camera: 0,
            points_lidar: 0,
            reference_scan_stamp_ns: None,
            path_source: truth.quality.path_source.map(PathSource::as_str),
            forward_source: truth.quality.forward_source.map(ForwardSource::as_str),
            ego_lane_coverage: truth.quality.ego_lane_coverage,
        }
    }

    fn header() -> String {
        "frame_index,stamp_ns,skipped_reason,road_pixels,non_road_pixels,unknown_pixels,points_camera,points_lidar,reference_scan_stamp_ns,path_source,forward_source,ego_lane_coverage".to_owned()
    }

    fn csv(&self) -> String {
        let opt = |v: Option<u64>| v.map_or_else(String::new, |v| v.to_string());
        let p = self.pixels;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            self.index,
            self.stamp_ns,
            self.skipped.unwrap_or(""),
            opt(p.map(|p| p.road)),
            opt(p.map(|p| p.non_road)),
            opt(p.map(|p| p.unknown)),
            self.points_camera,
            self.points_lidar,
            self.reference_scan_stamp_ns
                .map_or_else(String::new, |s| s.to_string()),
            self.path_source.unwrap_or(""),
            self.forward_source.unwrap_or(""),
            self.ego_lane_coverage
                .map_or_else(String::new, |c| c.to_string()),
        )
    }
}

/// The export's side of the drive: frames with enough truth are written a batch at a time in
/// parallel, then accounted for in order.
struct Exporter<'a, 'f> {
    options: &'a LabelOptions,
    staging: &'a Path,
    batch: Vec<(FrameTruth, Option<Payload>)>,
    batch_size: usize,
    csv: std::io::BufWriter<std::fs::File>,
    csv_path: PathBuf,
    totals: Totals,
    on_frame: &'a mut (dyn FnMut(&FrameOutcome) + 'f),
    failed: Option<LabelError>,
}

impl Consumer for Exporter<'_, '_> {
    fn frames(
        &mut self,
        ready: &mut Vec<FrameTruth>,
        images: &mut BTreeMap<u64, Payload>,
        finished: bool,
    ) -> Result<(), EvalError> {
        // The export's own error stops the drive and is kept to be returned as it is.
        self.take(ready, images, finished).map_err(|e| {
            self.failed = Some(e);
            EvalError::Cancelled
        })
    }
}

impl Exporter<'_, '_> {
    fn take(
        &mut self,
        ready: &mut Vec<FrameTruth>,
        images: &mut BTreeMap<u64, Payload>,
        finished: bool,
    ) -> Result<(), LabelError> {
        let every = self.options.every.max(1);
        for truth in ready.drain(..) {
            let image = images.remove(&truth.index);
            let reason = if !truth.index.is_multiple_of(every) {
                Some("not_selected")
            } else if let Some(u) = truth.unscored {
                Some(u.as_str())
            } else if truth.truth.is_none() {
                Some(roadtruth_pipeline::Unscored::NoScan.as_str())
            } else if image.is_none() {
                Some(roadtruth_pipeline::Unscored::NoImage.as_str())
            } else {
                None
            };
            if let Some(reason) = reason {
                // Frames are accounted for in order: what is already batched goes first.
                self.flush()?;
                self.account(&FrameOutcome::skipped(&truth, reason))?;
            } else {
                self.batch.push((truth, image));
            }
        }
        if finished || self.batch.len() >= self.batch_size {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), LabelError> {
        use rayon::prelude::*;
        if self.batch.is_empty() {
            return Ok(());
        }
        let batch = std::mem::take(&mut self.batch);
        let options = self.options;
        let staging = self.staging;
        let done: Vec<Result<FrameOutcome, LabelError>> = batch
            .into_par_iter()
            .map(|(truth, image)| write_frame(&truth, image, options, staging))
            .collect();
        for outcome in done {
            self.account(&outcome?)?;
        }
        Ok(())
    }

    fn account(&mut self, outcome: &FrameOutcome) -> Result<(), LabelError> {
        let t = &mut self.totals;
        t.frames += 1;
        match outcome.skipped {
            Some(reason) => *t.skipped.entry(reason).or_default() += 1,
            None => t.written += 1,
        }
        if let Some(p) = outcome.pixels {
            t.pixels.add(p);
        }
        t.points_camera += outcome.points_camera as u64;
        t.points_lidar += outcome.points_lidar as u64;
        self.csv_line(&outcome.csv())?;
        (self.on_frame)(outcome);
        Ok(())
    }

    fn csv_line(&mut self, line: &str) -> Result<(), LabelError> {
        writeln!(self.csv, "{line}").map_err(|source| LabelError::Output {
            path: self.csv_path.clone(),
            source,
        })
    }
}

/// Writes one frame's image, label and points.
fn write_frame(
    truth: &FrameTruth,
    image: Option<Payload>,
    options: &LabelOptions,
    staging: &Path,
) -> Result<FrameOutcome, LabelError> {
    let rgb = image.and_then(|p| match p {
        Payload::Image(i) => roadtruth_recording::image_decode::into_rgb8(i).ok(),
        Payload::CompressedImage(i) => {
            roadtruth_recording::image_decode::decode_compressed(&i).ok()
        }
        _ => None,
    });
    let (Some(rgb), Some(lidar)) = (rgb, truth.truth.as_ref()) else {
        return Ok(FrameOutcome::skipped(
            truth,
            roadtruth_pipeline::Unscored::NoImage.as_str(),
        ));
    };
    if (rgb.width(), rgb.height()) != (lidar.width, lidar.height) {
        return Ok(FrameOutcome::skipped(truth, "image_size_mismatch"));
    }
    let name = format!("{:010}", truth.index);
    let write = |rel: String, bytes: &[u8]| {
        let p = staging.join(rel);
        std::fs::write(&p, bytes).map_err(|source| LabelError::Output { path: p, source })
    };
    let encode_err = |what: &str, e: image::ImageError| LabelError::Output {
        path: staging.join(format!("{what}/{name}.png")),
        source: std::io::Error::other(e),
    };
    write(
        format!("images/{name}.png"),
        &encode_png(&rgb).map_err(|e| encode_err("images", e))?,
    )?;
    let labels = format::splat(lidar, options.splat_px);
    write(
        format!("labels/{name}.png"),
        &format::label_png(&labels, options.format).map_err(|e| encode_err("labels", e))?,
    )?;
    let mut outcome = FrameOutcome {
        index: truth.index,
        stamp_ns: truth.stamp.ns(),
        skipped: None,
        pixels: Some(PixelCounts::of(&labels)),
        points_camera: 0,
        points_lidar: 0,
        reference_scan_stamp_ns: None,
        path_source: truth.quality.path_source.map(PathSource::as_str),
        forward_source: truth.quality.forward_source.map(ForwardSource::as_str),
        ego_lane_coverage: truth.quality.ego_lane_coverage,
    };
    if options.points
        && let Some(points) = &truth.points
    {
        for (dir, cloud) in [("camera", &points.camera), ("lidar", &points.reference)] {
            let (bin, label) = format::point_files(cloud);
            write(format!("points/{dir}/{name}.bin"), &bin)?;
            write(format!("points/{dir}/{name}.label"), &label)?;
        }
        outcome.points_camera = points.camera.len();
        outcome.points_lidar = points.reference.len();
        outcome.reference_scan_stamp_ns = Some(points.reference_stamp.ns());
    }
    Ok(outcome)
}

/// The camera image as PNG, with fast compression (the export's main cost).
fn encode_png(rgb: &image::RgbImage) -> Result<Vec<u8>, image::ImageError> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut bytes = Vec::new();
    let encoder =
        PngEncoder::new_with_quality(&mut bytes, CompressionType::Fast, FilterType::Adaptive);
    image::ImageEncoder::write_image(
        encoder,
        rgb.as_raw(),
        rgb.width(),
        rgb.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(bytes)
}

/// Frame indices written to a dataset, read back from its `frames.csv`.
pub fn written_frames(dataset: &Path) -> Result<BTreeSet<u64>, LabelError> {
    let p = dataset.join("frames.csv");
    let text = std::fs::read_to_string(&p).map_err(|source| LabelError::Output {
        path: p.clone(),
        source,
    })?;
    Ok(text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            let index = f.next()?.parse().ok()?;
            let _stamp = f.next()?;
            f.next()?.is_empty().then_some(index)
        })
        .collect())
}
