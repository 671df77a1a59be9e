//! Command-line arguments. Every flag a deployment sets also reads a `ROADTRUTH_*` variable.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// roadtruth: lidar-derived ground truth for camera road segmentation, scored and mapped.
#[derive(Debug, Parser)]
#[command(name = "roadtruth", version, about, long_about = None)]
pub struct Cli {
    /// Write logs (stderr) as JSON lines.
    #[arg(long, global = true, env = "ROADTRUTH_LOG_JSON")]
    pub log_json: bool,

    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Summarise a recording: format, topics, roles and health warnings.
    Inspect(InspectArgs),
}

/// `roadtruth inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A ROS1 bag, MCAP file, rosbag2 folder or .db3, or a KITTI raw/odometry folder.
    pub path: PathBuf,

    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,

    /// Velodyne laser calibration (YAML) for raw VelodyneScan packets; VLP-16 factory angles
    /// otherwise.
    #[arg(long, env = "ROADTRUTH_VELODYNE_CALIBRATION")]
    pub velodyne_calibration: Option<PathBuf>,
}
