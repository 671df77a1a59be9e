//! `roadtruth inspect`: the recording summary, for people or (with `--json`) for scripts.

use std::fmt::Write as _;
use std::io::Write as _;

use anyhow::Context as _;
use roadtruth_recording::summary::{Summary, SummaryParams};
use roadtruth_recording::{OpenOptions, Recording};

use crate::cli::InspectArgs;
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &InspectArgs) -> Result<(), Failure> {
    let options = OpenOptions {
        velodyne_calibration: args.velodyne_calibration.clone(),
        ..OpenOptions::default()
    };
    let recording = Recording::open_with(&args.path, &options)?;
    let spinner = progress_spinner();
    let summary = Summary::of_with_progress(&recording, SummaryParams::default(), &mut |n| {
        spinner.set_message(format!("{n} messages read"));
        spinner.tick();
    });
    spinner.finish_and_clear();
    let summary = summary?;
    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&summary)
            .context("serialising the summary")
            .map_err(Failure::Environment)?;
        s.push('\n');
        s
    } else {
        human(&summary)
    };
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("writing to stdout")
        .map_err(Failure::Environment)
}

/// A spinner on stderr when it is a terminal; hidden otherwise (scripts, CI, pipes).
fn progress_spinner() -> indicatif::ProgressBar {
    use std::io::IsTerminal as _;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner();
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{spinner} reading: {msg} ({elapsed})")
    {
        bar.set_style(style);
    }
    bar
}

fn human(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{}", s.path);
    let _ = writeln!(
        out,
        "  format    {}\n  size      {}\n  duration  {:.3} s ({} messages)",
        s.format,
        bytes(s.size_bytes),
        s.duration_s,
        s.message_count
    );
    if let (Some(a), Some(b)) = (s.start_ns, s.end_ns) {
        let _ = writeln!(out, "  time      {a} .. {b} ns");
    }
    let _ = writeln!(out, "\n  topics");
    let width = s.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    let twidth = s
        .topics
        .iter()
        .map(|t| t.message_type.len())
        .max()
        .unwrap_or(0);
    for t in &s.topics {
        let rate = t
            .rate_hz
            .map_or_else(|| "-".to_owned(), |r| format!("{r:.2} Hz"));
        let mut extra = String::new();
        if let Some(c) = &t.cloud {
            let _ = write!(
                extra,
                "  {} pts, {}, time {}",
                c.points,
                if c.has_ring {
                    format!("{} rings", c.rings)
                } else {
                    format!("no ring field ({} rings derived)", c.rings)
                },
                if c.has_time { "yes" } else { "no" }
            );
        }
        if let Some(i) = &t.image {
            let _ = write!(extra, "  {}×{} {}", i.width, i.height, i.encoding);
        }
        let _ = writeln!(
            out,
            "    {:width$}  {:twidth$}  {:>6}  {:>10}{extra}",
            t.name, t.message_type, t.count, rate
        );
    }
    let r = &s.roles;
    let _ = writeln!(out, "\n  roles");
    let show = |o: &Option<String>| o.clone().unwrap_or_else(|| "-".into());
    let _ = writeln!(out, "    lidar     {}", show(&r.lidar));
    match &r.camera {
        Some(c) => {
            let _ = writeln!(
                out,
                "    camera    {} (info: {})",
                c.image,
                show(&c.camera_info)
            );
        }
        None => {
            let _ = writeln!(out, "    camera    -");
        }
    }
    let _ = writeln!(
        out,
        "    gnss      {} ({} fixes)",
        show(&r.gnss),
        s.gnss_fixes
    );
    let _ = writeln!(out, "    odometry  {}", show(&r.odometry));
    let _ = writeln!(out, "    imu       {}", show(&r.imu));
    let tf = if r.tf.is_empty() {
        "-".to_owned()
    } else {
        r.tf.join(", ")
    };
    let _ = writeln!(out, "    tf        {tf}");
    if s.warnings.is_empty() {
        let _ = writeln!(out, "\n  no warnings");
    } else {
        let _ = writeln!(out, "\n  warnings");
        for w in &s.warnings {
            let _ = writeln!(out, "    [{}] {}", w.code, w.message);
        }
    }
    out
}

fn bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u < UNITS.len() - 1 {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{n} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}
