//! What can go wrong when generating a drive.

use std::path::PathBuf;

/// An error of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The `--start` time could not be read.
    #[error("start time `{text}`: {why}")]
    BadStart { text: String, why: String },
    /// A parameter is out of its range.
    #[error("parameter {name}: {why}")]
    BadParams { name: &'static str, why: String },
    /// The solar position library refused the inputs.
    #[error("sun position: {0}")]
    Sun(String),
    /// Writing the output failed.
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("writing MCAP {path}: {message}")]
    Mcap { path: PathBuf, message: String },
}

/// Result of the simulator.
pub type Result<T, E = SimError> = std::result::Result<T, E>;
