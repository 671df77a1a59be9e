//! The one place that turns a failure into an exit code and a message.
//!
//! 0 success; 1 the check the user asked for failed; 2 bad usage or bad input; 3 an
//! environment or internal failure; 130 interrupted by Ctrl-C (the shell's 128 + SIGINT).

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
    /// Ctrl-C stopped the command (exit 130); the message says what was kept.
    Interrupted(&'static str),
}

impl Failure {
    /// The process exit code.
    pub fn code(&self) -> u8 {
        match self {
            Self::CheckFailed(_) => 1,
            Self::BadInput(_) => 2,
            Self::Environment(_) => 3,
            Self::Interrupted(_) => 130,
        }
    }

    /// Prints the error and its causes on stderr, once.
    pub fn report(&self) {
        #[allow(clippy::print_stderr, reason = "the binary's one error report")]
        match self {
            Self::CheckFailed(e) | Self::BadInput(e) | Self::Environment(e) => {
                eprintln!("error: {}", chain_once(e));
            }
            Self::Interrupted(what) => eprintln!("{what}"),
        }
    }
}

/// The error and its causes joined by `: `, each cause left out when the text before already
/// says it (an error whose message embeds its source would otherwise print it twice).
fn chain_once(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let cause = cause.to_string();
        if text.contains(&cause) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&cause);
    }
    text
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_in_its_message_is_printed_once() {
        let io = std::io::Error::other("Is a directory (os error 21)");
        let e = anyhow::Error::new(roadtruth_evaluate::EvalError::Output {
            path: "out".into(),
            source: io,
        });
        assert_eq!(
            chain_once(&e),
            "writing results into out: Is a directory (os error 21)"
        );
        let nested = anyhow::anyhow!("inner").context("outer");
        assert_eq!(chain_once(&nested), "outer: inner");
    }
}
