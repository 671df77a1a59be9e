//! Finding the system's PostgreSQL programs.

use std::env;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use crate::error::ClusterError;

/// Where Debian's postgresql-15 package puts the server programs (not on PATH).
pub const DEBIAN_BIN_DIR: &str = "/usr/lib/postgresql/15/bin";
/// The environment variable that names the directory of the server programs.
pub const BIN_ENV: &str = "ROADTRUTH_PG_BIN";

/// The programs the cluster is run with.
#[derive(Debug, Clone)]
pub(crate) struct Binaries {
    /// The directory of `initdb`, `pg_ctl` and `postgres`.
    pub dir: PathBuf,
    pub initdb: PathBuf,
    pub pg_ctl: PathBuf,
    pub psql: PathBuf,
}

impl Binaries {
    /// Finds the programs: in `explicit` only when given, else in `$ROADTRUTH_PG_BIN` only when
    /// set, else in [`DEBIAN_BIN_DIR`] and then on PATH. `psql` may also come from /usr/bin or PATH.
    pub fn find(explicit: Option<&Path>) -> Result<Self, ClusterError> {
        let env_dir = env::var_os(BIN_ENV)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from);
        let candidates: Vec<PathBuf> = match (explicit, env_dir) {
            (Some(dir), _) => vec![dir.to_path_buf()],
            (None, Some(dir)) => vec![dir],
            (None, None) => {
                let mut dirs = vec![PathBuf::from(DEBIAN_BIN_DIR)];
                dirs.extend(path_dirs());
                dirs
            }
        };
        let dir = candidates
            .iter()
            .find(|dir| is_executable(&dir.join("initdb")))
            .cloned()
            .ok_or_else(|| ClusterError::BinaryMissing {
                binary: "initdb",
                searched: join(&candidates),
            })?;
        // pg_ctl starts the `postgres` beside itself, so all three must share a directory.
        for binary in ["pg_ctl", "postgres"] {
            if !is_executable(&dir.join(binary)) {
                return Err(ClusterError::BinaryMissing {
                    binary,
                    searched: dir.display().to_string(),
                });
            }
        }
        let mut psql_dirs = vec![dir.clone(), PathBuf::from("/usr/bin")];
        psql_dirs.extend(path_dirs());
        let psql = psql_dirs
            .iter()
            .map(|d| d.join("psql"))
            .find(|p| is_executable(p))
            .ok_or_else(|| ClusterError::BinaryMissing {
                binary: "psql",
                searched: join(&psql_dirs),
            })?;
        Ok(Self {
            initdb: dir.join("initdb"),
            pg_ctl: dir.join("pg_ctl"),
            psql,
            dir,
        })
    }
}

/// The directories on PATH.
pub(crate) fn path_dirs() -> Vec<PathBuf> {
    env::var_os("PATH")
        .map(|p| env::split_paths(&p).collect())
        .unwrap_or_default()
}

/// Whether `path` is a file with an execute bit.
pub(crate) fn is_executable(path: &Path) -> bool {
    path.metadata()
        .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// Paths for an error message.
pub(crate) fn join(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
