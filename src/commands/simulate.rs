//! `roadtruth simulate`: writes a synthetic drive, with a progress line on a terminal and a
//! JSON summary for scripts.

use std::io::{IsTerminal as _, Write as _};
use std::time::Instant;

use anyhow::Context as _;
use roadtruth_simulator::SimError;
use roadtruth_simulator::drive::{LidarMount, Params, Publish, StopParams, write_drive};
use roadtruth_simulator::geo::parse_iso8601;
use roadtruth_simulator::lidar::{LidarModel, LidarParams};
use roadtruth_simulator::output::Format;

use crate::cli::{SimFormat, SimLidar, SimulateArgs};
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &SimulateArgs) -> Result<(), Failure> {
    let start_unix_ns = parse_iso8601(&args.start).map_err(|e| Failure::BadInput(e.into()))?;
    let format = match args.format {
        Some(SimFormat::Bag) => Format::Bag,
        None if args.out.extension().is_some_and(|e| e == "bag") => Format::Bag,
        Some(SimFormat::Mcap) | None => Format::Mcap,
    };
    let params = Params {
        seconds: args.seconds,
        seed: args.seed,
        start_unix_ns,
        latitude_deg: args.lat,
        longitude_deg: args.lon,
        width: args.width,
        height: args.height,
        camera_hz: args.camera_hz,
        moving_car: !args.no_moving_car,
        stops: StopParams {
            at_s: args.stop_at,
            for_s: args.stop_for,
            at_end_s: args.stop_at_end,
        },
        lidar: LidarParams {
            model: match args.lidar {
                SimLidar::Vlp16 => LidarModel::Vlp16,
                SimLidar::Hdl32 => LidarModel::Hdl32,
                SimLidar::Hdl64 => LidarModel::Hdl64,
                SimLidar::Os64 => LidarModel::Os64,
            },
            ..LidarParams::default()
        },
        lidar_mount: LidarMount {
            yaw_deg: args.lidar_yaw_deg,
            pitch_deg: args.lidar_pitch_deg,
            height_m: args.lidar_height_m,
        },
        publish: Publish {
            odometry: !args.no_odometry,
            base_link_tf: !args.no_base_link_tf,
            gnss: !args.no_gnss,
        },
        zebra: args.zebra,
        ..Params::default()
    };
    let tty = std::io::stderr().is_terminal();
    let began = Instant::now();
    let total = args.seconds;
    let mut progress = |done: f64| {
        if tty {
            #[allow(clippy::print_stderr, reason = "the progress line, on a terminal only")]
            {
                eprint!(
                    "\rsimulating {done:6.1} / {total:.1} s  ({:.1} s elapsed)",
                    began.elapsed().as_secs_f64()
                );
            }
        }
    };
    let summary = write_drive(&params, &args.out, format, &mut progress).map_err(|e| match e {
        SimError::Io { .. } | SimError::Mcap { .. } => Failure::Environment(e.into()),
        _ => Failure::BadInput(e.into()),
    })?;
    let elapsed_s = began.elapsed().as_secs_f64();
    if tty {
        #[allow(clippy::print_stderr, reason = "ends the progress line")]
        {
            eprintln!();
        }
    }
    let text = if args.json {
        let mut v = serde_json::to_value(&summary)
            .context("serialising the summary")
            .map_err(Failure::Environment)?;
        if let Some(o) = v.as_object_mut() {
            o.remove("frame_stats");
            o.insert("elapsed_s".into(), serde_json::json!(elapsed_s));
        }
        let mut s = serde_json::to_string_pretty(&v)
            .context("serialising the summary")
            .map_err(Failure::Environment)?;
        s.push('\n');
        s
    } else {
        format!(
            "{}: {:.1} s, {} messages ({} scans, {} frames), {:.1} MiB in {:.1} s; sun {:.1}° up at {:.1}°\n",
            summary.path,
            summary.seconds,
            summary.messages,
            summary.scans,
            summary.frames,
            summary.bytes as f64 / (1024.0 * 1024.0),
            elapsed_s,
            summary.sun_at_start.elevation_deg,
            summary.sun_at_start.azimuth_deg,
        )
    };
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("writing to stdout")
        .map_err(Failure::Environment)
}
