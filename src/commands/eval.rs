//! `roadtruth eval`: scores a segmentation model on one recording against the lidar road,
//! offline, and writes frames.csv, frames.geojson, summary.json and overlays/. With
//! `--fail-under` it is a CI gate: exit 1 when the mean score drops below the threshold.

use std::fmt::Write as _;
use std::io::IsTerminal as _;

use anyhow::Context as _;
use roadtruth_evaluate::{
    EvalError, EvalOptions, EvalSummary, Event, Model, RuntimeOptions, Topics, evaluate,
};
use roadtruth_pipeline::Params;

use crate::cli::{EvalArgs, FailUnderCi};
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &EvalArgs) -> Result<(), Failure> {
    if args.print_default_params {
        #[allow(clippy::print_stdout, reason = "the command's output")]
        {
            print!("{}", Params::default_toml());
        }
        return Ok(());
    }
    let (Some(recording), Some(model), Some(out)) = (&args.recording, &args.model, &args.out)
    else {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "eval needs a recording, --model and --out"
        )));
    };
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
    let params = with_sampling(params, args)?;
    let model: Model = model
        .parse()
        .map_err(|e| Failure::BadInput(anyhow::Error::new(e)))?;
    check_out(out, args.force)?;
    if args.jobs > 0 {
        // Chunk decompression and the pipeline's parallel parts run on the global pool.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs)
            .build_global();
    }
    let interrupt = on_interrupt();
    let options = EvalOptions {
        params,
        model,
        topics: Topics {
            lidar: args.lidar_topic.clone(),
            camera: args.camera_topic.clone(),
            camera_info: None,
            odometry: args.odometry_topic.clone(),
            gnss: args.gnss_topic.clone(),
        },
        out_dir: Some(out.clone()),
        overlay_every: args.overlay_every,
        cancel: Some(interrupt.clone()),
        summary: None,
        velodyne_calibration: args.velodyne_calibration.clone(),
        use_odometry: !args.no_odometry,
        runtime: RuntimeOptions {
            intra_threads: args.threads,
            ort_library: args.ort_library.clone(),
            device: args.device,
            batch: usize::try_from(args.batch).unwrap_or(1),
            sessions: args.sessions,
            intra_spinning: RuntimeOptions::spinning_from_env(),
            ort_kernels_only: RuntimeOptions::ort_kernels_only_from_env(),
        },
    };
    let bar = progress_bar();
    let summary = evaluate(recording, &options, &mut |event| match event {
        Event::Started { .. } => {}
        Event::Frame { record, .. } => {
            bar.inc(1);
            if let Some(p) = record.validation_pct() {
                bar.set_message(format!("frame {} {p:.1} %", record.index));
            }
        }
    })
    .map_err(|e| match &e {
        // The writer removed its partial files; results of an earlier run stay.
        EvalError::Cancelled => Failure::Interrupted("interrupted; nothing written"),
        EvalError::NoRole { role, .. } => {
            Failure::BadInput(anyhow::anyhow!("{e} (name one with --{role}-topic)"))
        }
        EvalError::Output { .. } => Failure::Environment(e.into()),
        EvalError::Model(m) if m.is_environment() => Failure::Environment(e.into()),
        _ => Failure::BadInput(e.into()),
    })?;
    bar.finish_and_clear();
    if let Some(rss) = peak_rss_mib() {
        tracing::info!("peak resident memory {rss:.0} MiB");
    }
    report(&summary, args)?;
    if let Some(threshold) = args.fail_under {
        let mean = gated(&summary, args.fail_under_ci).unwrap_or(f64::NAN);
        if mean.is_nan() || mean < threshold {
            return Err(Failure::CheckFailed(anyhow::anyhow!(
                "{}",
                below(&summary, threshold, args.fail_under_ci, out)
            )));
        }
    }
    Ok(())
}

/// The params with `--every`, `--every-m` or `--every-s` (over the params file's `[sample]`).
fn with_sampling(mut params: Params, args: &EvalArgs) -> Result<Params, Failure> {
    if args.every.is_none() && args.every_m.is_none() && args.every_s.is_none() {
        return Ok(params);
    }
    let keep = params.sample.stopped_below_m_s;
    params.sample = roadtruth_pipeline::params::SampleParams {
        every: args.every.unwrap_or(1),
        every_m: args.every_m.unwrap_or(0.0),
        every_s: args.every_s.unwrap_or(0.0),
        stopped_below_m_s: keep,
    };
    for (flag, v) in [("--every-m", args.every_m), ("--every-s", args.every_s)] {
        if let Some(v) = v
            && !(v.is_finite() && v > 0.0)
        {
            return Err(Failure::BadInput(anyhow::anyhow!(
                "{flag} must be a positive number, not {v}"
            )));
        }
    }
    params
        .validate()
        .map_err(|e| Failure::BadInput(anyhow::Error::new(e)))?;
    Ok(params)
}

/// The process's peak resident set (VmHWM), in MiB, where /proc tells it.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// `--out` must be a folder that is new or empty (or `--force`d), never a file: results of
/// two runs are never mixed silently.
fn check_out(out: &std::path::Path, force: bool) -> Result<(), Failure> {
    let bad = |message: String| Err(Failure::BadInput(anyhow::anyhow!(message)));
    match std::fs::metadata(out) {
        Ok(meta) if !meta.is_dir() => bad(format!(
            "--out {}: is a file; eval writes its results into a folder",
            out.display()
        )),
        Ok(_) => {
            let entries = std::fs::read_dir(out)
                .with_context(|| format!("--out {}", out.display()))
                .map_err(Failure::Environment)?;
            if entries.count() > 0 && !force {
                bad(format!(
                    "--out {} already exists and is not empty; name a new or empty folder, \
                     or add --force to replace the results in it",
                    out.display()
                ))
            } else {
                Ok(())
            }
        }
        Err(_) => Ok(()),
    }
}

/// A flag that turns true on the first Ctrl-C (the evaluation then stops at its next message
/// and removes its partial files); a second Ctrl-C ends the process at once.
fn on_interrupt() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let flag = std::sync::Arc::new(AtomicBool::new(false));
    let Ok(runtime) = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .build()
    else {
        return flag;
    };
    // Registered here, before the evaluation starts, so no Ctrl-C falls in between.
    let signal = {
        let _entered = runtime.enter();
        tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt())
    };
    let Ok(mut signal) = signal else {
        return flag;
    };
    let set = flag.clone();
    std::thread::spawn(move || {
        runtime.block_on(async {
            signal.recv().await;
            set.store(true, Ordering::SeqCst);
            signal.recv().await;
        });
        std::process::exit(130);
    });
    flag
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

fn report(summary: &EvalSummary, args: &EvalArgs) -> Result<(), Failure> {
    let text = if args.json {
        serde_json::to_string_pretty(summary).map_err(|e| Failure::Environment(e.into()))?
    } else {
        let pct = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.2} %"));
        let ci = summary
            .mean_validation_pct_ci
            .map_or_else(String::new, |i| {
                format!(
                    " (95 % interval {:.2}–{:.2} %, ~{:.0} effective frames)",
                    i.lower,
                    i.upper,
                    summary.effective_frames.unwrap_or(0.0)
                )
            });
        let mut t = format!(
            "{} frames, {} scored: mean {}{ci}, median {}, p10 {}\nbands (1 ≥95, 2 90–95, 3 85–90, 4 <85): {}\n",
            summary.frames_total,
            summary.frames_scored,
            pct(summary.mean_validation_pct),
            pct(summary.median_validation_pct),
            pct(summary.p10_validation_pct),
            summary
                .band_counts
                .iter()
                .map(|(b, n)| format!("{b}: {n}"))
                .collect::<Vec<_>>()
                .join(", "),
        );
        let sampling = &summary.sampling;
        if sampling.rule != "all" {
            let _ = writeln!(
                t,
                "sampling {} = {}: {} of {} frames kept{}",
                sampling.rule,
                sampling.value,
                sampling.frames_kept,
                sampling.frames_seen,
                sampling
                    .distance_m
                    .map_or_else(String::new, |d| format!(" over {d:.0} m"))
            );
        }
        if summary.provenance.device.is_some() {
            let _ = writeln!(
                t,
                "model run on {} for {} frames (the others could not be scored)",
                summary.provenance.device.unwrap_or("cpu"),
                summary.frames_sent_to_model
            );
        }
        if !summary.unscored_by_reason.is_empty() {
            let _ = writeln!(
                t,
                "unscored: {}",
                summary
                    .unscored_by_reason
                    .iter()
                    .map(|(r, n)| format!("{r} {n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        if let Some(out) = &args.out {
            let _ = writeln!(t, "results in {}", out.display());
        }
        t
    };
    #[allow(clippy::print_stdout, reason = "the command's output")]
    {
        println!("{}", text.trim_end());
    }
    Ok(())
}

/// The number `--fail-under` compares: the mean, or its interval's lower bound (none with
/// fewer than 2 scored frames: then the gate fails).
fn gated(summary: &EvalSummary, ci: FailUnderCi) -> Option<f64> {
    match ci {
        FailUnderCi::Mean => summary.mean_validation_pct,
        FailUnderCi::Lower => summary.mean_validation_pct_ci.map(|i| i.lower),
    }
}

/// Why the gate failed, naming the frames that dragged the mean down and where they were.
fn below(summary: &EvalSummary, threshold: f64, ci: FailUnderCi, out: &std::path::Path) -> String {
    let interval = summary
        .mean_validation_pct_ci
        .map_or_else(String::new, |i| {
            format!(
                " (95 % interval {:.2}–{:.2} %, ~{:.0} effective frames)",
                i.lower,
                i.upper,
                summary.effective_frames.unwrap_or(0.0)
            )
        });
    let what = match ci {
        FailUnderCi::Mean => "mean validation",
        FailUnderCi::Lower => "the lower bound of the mean validation's interval",
    };
    let value = match (ci, gated(summary, ci)) {
        (_, Some(v)) => format!("{v:.2} %"),
        (FailUnderCi::Lower, None) if summary.mean_validation_pct.is_some() => {
            "(no interval: fewer than 2 scored frames)".to_owned()
        }
        _ => "(no scored frame)".to_owned(),
    };
    let mut msg = format!(
        "{what} {value}{interval} is below --fail-under {threshold:.2} %{}",
        match ci {
            FailUnderCi::Lower => format!(
                " (mean {})",
                summary
                    .mean_validation_pct
                    .map_or_else(|| "–".to_owned(), |m| format!("{m:.2} %"))
            ),
            FailUnderCi::Mean => String::new(),
        }
    );
    if !summary.worst_frames.is_empty() {
        msg += "; lowest frames (index, time s, %): ";
        msg += &summary
            .worst_frames
            .iter()
            .take(5)
            .map(|(i, t, p)| format!("{i} @ {:.3} s: {p:.1}", *t as f64 * 1e-9))
            .collect::<Vec<_>>()
            .join(", ");
    }
    if !summary.worst_regions.is_empty() {
        msg += "; lowest regions (lat, lon, frames, mean %): ";
        msg += &summary
            .worst_regions
            .iter()
            .take(3)
            .map(|r| {
                format!(
                    "({:.5}, {:.5}) {} frames {:.1}",
                    r.latitude_deg, r.longitude_deg, r.frames, r.mean_validation_pct
                )
            })
            .collect::<Vec<_>>()
            .join(", ");
    }
    msg + &format!(" (see {})", out.join("frames.csv").display())
}
