//! What can go wrong when the embedded cluster is set up, started or stopped.

use std::io;
use std::path::PathBuf;

/// The install command for the server binaries, named in errors about missing binaries.
pub const INSTALL_POSTGRESQL: &str = "apt-get install -y postgresql-15";
/// The install command for PostGIS, named in errors when the extension is missing.
pub const INSTALL_POSTGIS: &str = "apt-get install -y postgresql-15-postgis-3";

/// An error of [`crate::Cluster::start`] or [`crate::Cluster::stop`].
#[derive(Debug, thiserror::Error)]
pub enum ClusterError {
    /// A PostgreSQL program is not where we looked.
    #[error(
        "PostgreSQL program `{binary}` not found (looked in {searched}); install it with \
         `{INSTALL_POSTGRESQL}`, or set ROADTRUTH_PG_BIN to the directory that holds it"
    )]
    BinaryMissing {
        /// The program's name (`initdb`, `pg_ctl`, `postgres`, `psql`).
        binary: &'static str,
        /// The places searched, comma-separated.
        searched: String,
    },
    /// The server runs but has no PostGIS extension to create.
    #[error(
        "PostGIS is not installed for the PostgreSQL server in {bin_dir} (no `postgis` in \
         pg_available_extensions); install it with `{INSTALL_POSTGIS}`"
    )]
    PostgisMissing {
        /// The directory of the server binaries.
        bin_dir: PathBuf,
    },
    /// Running as root, but there is no `postgres` system user to run the server as.
    #[error(
        "running as root, and initdb/postgres refuse to run as root, but there is no system user \
         `postgres` to run them as (not in /etc/passwd); `{INSTALL_POSTGRESQL}` creates it"
    )]
    PostgresUserMissing,
    /// Running as root, but `runuser` (util-linux) is missing.
    #[error(
        "running as root, the server is run as user `postgres` through `runuser`, which was not \
         found (looked in {searched}); install it with `apt-get install -y util-linux`"
    )]
    RunuserMissing {
        /// The places searched, comma-separated.
        searched: String,
    },
    /// Running as root, the `postgres` user cannot reach the cluster directory.
    #[error(
        "the cluster directory {cluster_dir} is not reachable by the user `postgres`, which the \
         server runs as: {dir} is not traversable by it (mode {mode:o}, owner uid {owner}); choose \
         a data directory elsewhere (ROADTRUTH_DATA_DIR, e.g. under /var/lib or /srv) or run \
         `chmod o+x {dir}`"
    )]
    NotTraversable {
        /// The ancestor directory `postgres` cannot enter.
        dir: PathBuf,
        /// Its permission bits.
        mode: u32,
        /// Its owner's uid.
        owner: u32,
        /// The cluster directory asked for.
        cluster_dir: PathBuf,
    },
    /// The database name cannot be used as given.
    #[error(
        "database name {name:?} is not accepted: use 1 to 63 ASCII letters, digits, `_` or `-`"
    )]
    InvalidDatabaseName {
        /// The name given.
        name: String,
    },
    /// The cluster exists but the file with its superuser password is gone.
    #[error(
        "the cluster in {data_dir} exists but its password file {path} is missing or empty, so \
         nobody can log in; remove {data_dir} to create a new cluster (its data is lost), or \
         restore the file"
    )]
    PasswordMissing {
        /// Where the password file should be.
        path: PathBuf,
        /// The cluster's data directory.
        data_dir: PathBuf,
    },
    /// A file operation failed.
    #[error("could not {action} {path}: {source}")]
    Io {
        /// What was being done (`create directory`, `read`, …).
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The operating system's error.
        source: io::Error,
    },
    /// A program could not be started at all.
    #[error("could not run {program}: {source}")]
    Spawn {
        /// The program.
        program: PathBuf,
        /// The operating system's error.
        source: io::Error,
    },
    /// A program ran and failed; `output` holds the end of what it (and the server log) said.
    #[error("{what} failed ({status}); last lines of its output:\n{output}")]
    CommandFailed {
        /// What was being done, with the directory it was done in.
        what: String,
        /// The exit status.
        status: String,
        /// The last lines of the program's output and, for the server, of its log.
        output: String,
    },
    /// A server runs in the directory but did not become ready to accept connections.
    #[error(
        "a server (pid {pid}) runs in {data_dir} but did not become ready within {waited_s} s \
         (status {status:?} in postmaster.pid)"
    )]
    NotReady {
        /// The postmaster's pid.
        pid: u32,
        /// The cluster's data directory.
        data_dir: PathBuf,
        /// The seconds waited.
        waited_s: u64,
        /// The last status line seen.
        status: String,
    },
}

impl ClusterError {
    pub(crate) fn io(action: &'static str, path: impl Into<PathBuf>, source: io::Error) -> Self {
        Self::Io {
            action,
            path: path.into(),
            source,
        }
    }
}

/// The last `n` lines of `text`, for error messages.
pub(crate) fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let start = lines.len().saturating_sub(n);
    lines[start..].join("\n")
}

#[cfg(test)]
mod tests {
    use super::{ClusterError, tail};

    #[test]
    fn a_missing_postgis_names_the_install_command() {
        let err = ClusterError::PostgisMissing {
            bin_dir: "/usr/lib/postgresql/15/bin".into(),
        };
        let message = err.to_string();
        assert!(
            message.contains("apt-get install -y postgresql-15-postgis-3"),
            "{message}"
        );
        assert!(message.contains("/usr/lib/postgresql/15/bin"), "{message}");
    }

    #[test]
    fn tail_keeps_the_last_lines() {
        assert_eq!(tail("a\nb\nc\n", 2), "b\nc");
        assert_eq!(tail("a", 5), "a");
        assert_eq!(tail("", 5), "");
    }
}
