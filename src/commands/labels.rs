//! `roadtruth labels`: exports the lidar road labels of one recording as a dataset — camera
//! images, label PNGs (Cityscapes or KITTI road), optionally the labelled points, and the card
//! `dataset.json` — through the same pipeline and frame indices as `roadtruth eval`.

use std::io::IsTerminal as _;

use anyhow::Context as _;
use roadtruth_evaluate::{EvalError, Topics};
use roadtruth_labels::{DatasetCard, LabelError, LabelFormat, LabelOptions, export};
use roadtruth_pipeline::Params;

use crate::cli::LabelsArgs;
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &LabelsArgs) -> Result<(), Failure> {
    let params = match &args.params {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading params {}", path.display()))
                .map_err(Failure::BadInput)?;
            Params::from_toml(&text)
                .with_context(|| path.display().to_string())
                .map_err(Failure::BadInput)?
        }
        None => Params::default(),
    };
    let format: LabelFormat = args
        .format
        .parse()
        .map_err(|e: String| Failure::BadInput(anyhow::anyhow!("--format: {e}")))?;
    if args.jobs > 0 {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs)
            .build_global();
    }
    let options = LabelOptions {
        params,
        topics: Topics {
            lidar: args.lidar_topic.clone(),
            camera: args.camera_topic.clone(),
            camera_info: None,
            odometry: args.odometry_topic.clone(),
            gnss: None,
        },
        out_dir: args.out.clone(),
        every: args.every,
        format,
        points: args.points,
        splat_px: args.splat_px,
        velodyne_calibration: args.velodyne_calibration.clone(),
        use_odometry: !args.no_odometry,
        cancel: None,
    };
    let bar = progress_bar();
    let card = export(&args.recording, &options, &mut |frame| {
        bar.inc(1);
        if frame.skipped.is_none() {
            bar.set_message(format!("frame {} written", frame.index));
        }
    })
    .map_err(|e| match &e {
        LabelError::Drive(EvalError::NoRole { role, .. }) => {
            Failure::BadInput(anyhow::anyhow!("{e} (name one with --{role}-topic)"))
        }
        LabelError::Output { .. } | LabelError::Drive(EvalError::Output { .. }) => {
            Failure::Environment(e.into())
        }
        LabelError::Hash { source, .. } if source.kind() != std::io::ErrorKind::NotFound => {
            Failure::Environment(e.into())
        }
        _ => Failure::BadInput(e.into()),
    })?;
    bar.finish_and_clear();
    report(&card, args)
}

fn progress_bar() -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner();
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} {pos} frames {msg} ({elapsed}, {per_sec})",
    ) {
        bar.set_style(style);
    }
    bar
}

fn report(card: &DatasetCard, args: &LabelsArgs) -> Result<(), Failure> {
    let text = if args.json {
        serde_json::to_string_pretty(card).map_err(|e| Failure::Environment(e.into()))?
    } else {
        let skipped = card
            .frames_skipped
            .iter()
            .map(|(r, n)| format!("{r} {n}"))
            .collect::<Vec<_>>()
            .join(", ");
        let p = &card.label_pixels;
        format!(
            "{} frames, {} written ({} labels), skipped: {}\nlabel pixels: road {}, non-road {}, unknown {}\ndataset in {}",
            card.frames_total,
            card.frames_written,
            card.label_format.as_str(),
            if skipped.is_empty() {
                "none".to_owned()
            } else {
                skipped
            },
            p.road,
            p.non_road,
            p.unknown,
            args.out.display()
        )
    };
    #[allow(clippy::print_stdout, reason = "the command's output")]
    {
        println!("{}", text.trim_end());
    }
    Ok(())
}
