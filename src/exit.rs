//! The one place that turns a failure into an exit code and a message.
//!
//! 0 success; 1 the check the user asked for failed; 2 bad usage or bad input; 3 an
//! environment or internal failure.

use roadtruth_recording::RecordingError;

/// Why a command did not succeed.
#[derive(Debug)]
pub enum Failure {
    /// The check the user asked for ran and failed (exit 1).
    #[allow(
        dead_code,
        reason = "the first check (`eval --fail-under`) comes with the pipeline"
    )]
    CheckFailed(anyhow::Error),
    /// The input or the invocation is wrong (exit 2).
    BadInput(anyhow::Error),
    /// The machine, a service or roadtruth itself failed (exit 3).
    Environment(anyhow::Error),
}

impl Failure {
    /// The process exit code.
    pub fn code(&self) -> u8 {
        match self {
            Self::CheckFailed(_) => 1,
            Self::BadInput(_) => 2,
            Self::Environment(_) => 3,
        }
    }

    /// Prints the error and its causes on stderr, once.
    pub fn report(&self) {
        let (Self::CheckFailed(e) | Self::BadInput(e) | Self::Environment(e)) = self;
        #[allow(clippy::print_stderr, reason = "the binary's one error report")]
        {
            eprintln!("error: {e:#}");
        }
    }
}

impl From<RecordingError> for Failure {
    fn from(e: RecordingError) -> Self {
        // An unreadable recording is bad input; only an I/O failure other than "not there" or
        // "not allowed" points at the machine.
        let environment = matches!(&e, RecordingError::Io { source, .. }
            if !matches!(source.kind(), std::io::ErrorKind::NotFound
                | std::io::ErrorKind::PermissionDenied
                | std::io::ErrorKind::InvalidData
                | std::io::ErrorKind::UnexpectedEof));
        if environment {
            Self::Environment(e.into())
        } else {
            Self::BadInput(e.into())
        }
    }
}
