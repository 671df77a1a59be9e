//! Which user runs the server: the current one, or `postgres` when we are root
//! (initdb and postgres refuse to run as root).

use std::ffi::OsStr;
use std::fs;
use std::os::unix::fs::{MetadataExt, chown};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::binaries::{is_executable, join, path_dirs};
use crate::error::ClusterError;

/// The system user the server runs as when we are root.
pub const SERVER_USER: &str = "postgres";

/// The user initdb, pg_ctl and postgres run as.
#[derive(Debug, Clone)]
pub(crate) enum RunAs {
    /// Not root: they run as we do.
    CurrentUser,
    /// Root: they run as [`SERVER_USER`] through `runuser`.
    ServerUser {
        uid: u32,
        gid: u32,
        runuser: PathBuf,
    },
}

impl RunAs {
    /// Decides by the effective uid of this process.
    pub fn detect() -> Result<Self, ClusterError> {
        if effective_uid()? != 0 {
            return Ok(Self::CurrentUser);
        }
        let (uid, gid) = lookup_user(SERVER_USER)?.ok_or(ClusterError::PostgresUserMissing)?;
        let mut searched: Vec<PathBuf> = ["/usr/sbin", "/sbin", "/usr/bin", "/bin"]
            .iter()
            .map(PathBuf::from)
            .collect();
        searched.extend(path_dirs());
        let runuser = searched
            .iter()
            .map(|d| d.join("runuser"))
            .find(|p| is_executable(p))
            .ok_or_else(|| ClusterError::RunuserMissing {
                searched: join(&searched),
            })?;
        Ok(Self::ServerUser { uid, gid, runuser })
    }

    /// A command that runs `program` as the server user, with no PG* variables of ours leaking
    /// in, stdin closed and a working directory every user can enter.
    pub fn command(&self, program: &Path) -> Command {
        let mut cmd = match self {
            Self::CurrentUser => Command::new(program),
            Self::ServerUser { runuser, .. } => {
                let mut cmd = Command::new(runuser);
                cmd.args([OsStr::new("-u"), OsStr::new(SERVER_USER), OsStr::new("--")])
                    .arg(program);
                cmd
            }
        };
        scrub(&mut cmd);
        cmd
    }

    /// Gives `path` to the server user (nothing to do when that is us).
    pub fn chown(&self, path: &Path) -> Result<(), ClusterError> {
        match self {
            Self::CurrentUser => Ok(()),
            Self::ServerUser { uid, gid, .. } => chown(path, Some(*uid), Some(*gid))
                .map_err(|e| ClusterError::io("change the owner (to postgres) of", path, e)),
        }
    }

    /// Checks that the server user can traverse every ancestor of `dir` (an existing,
    /// canonical path). Looks at owner, group and other execute bits.
    pub fn check_traversable(&self, dir: &Path, cluster_dir: &Path) -> Result<(), ClusterError> {
        let Self::ServerUser { uid, gid, .. } = self else {
            return Ok(());
        };
        for ancestor in dir.ancestors().skip(1) {
            let meta =
                fs::metadata(ancestor).map_err(|e| ClusterError::io("inspect", ancestor, e))?;
            let mode = meta.mode() & 0o7777;
            let allowed = if meta.uid() == *uid {
                mode & 0o100 != 0
            } else if meta.gid() == *gid {
                mode & 0o010 != 0
            } else {
                mode & 0o001 != 0
            };
            if !allowed {
                return Err(ClusterError::NotTraversable {
                    dir: ancestor.to_path_buf(),
                    mode,
                    owner: meta.uid(),
                    cluster_dir: cluster_dir.to_path_buf(),
                });
            }
        }
        Ok(())
    }
}

/// Removes the libpq variables (PGPORT, PGSSLMODE, PGDATA, …) that would change what a
/// program connects to or works on, closes stdin and leaves the caller's directory.
pub(crate) fn scrub(cmd: &mut Command) {
    for (key, _) in std::env::vars_os() {
        if key.to_string_lossy().starts_with("PG") {
            cmd.env_remove(key);
        }
    }
    cmd.current_dir("/").stdin(Stdio::null());
}

/// The effective uid, from /proc/self/status (`Uid: real effective saved fs`).
fn effective_uid() -> Result<u32, ClusterError> {
    let path = Path::new("/proc/self/status");
    let text = fs::read_to_string(path).map_err(|e| ClusterError::io("read", path, e))?;
    parse_effective_uid(&text).ok_or_else(|| {
        ClusterError::io(
            "find the effective uid in",
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidData, "no `Uid:` line"),
        )
    })
}

fn parse_effective_uid(status: &str) -> Option<u32> {
    let line = status.lines().find(|l| l.starts_with("Uid:"))?;
    line.split_whitespace().nth(2)?.parse().ok()
}

/// The uid and gid of `user` from /etc/passwd.
fn lookup_user(user: &str) -> Result<Option<(u32, u32)>, ClusterError> {
    let path = Path::new("/etc/passwd");
    let text = match fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ClusterError::io("read", path, e)),
    };
    Ok(parse_passwd(&text, user))
}

fn parse_passwd(text: &str, user: &str) -> Option<(u32, u32)> {
    text.lines().find_map(|line| {
        let mut fields = line.split(':');
        if fields.next()? != user {
            return None;
        }
        let _password = fields.next()?;
        let uid = fields.next()?.parse().ok()?;
        let gid = fields.next()?.parse().ok()?;
        Some((uid, gid))
    })
}

#[cfg(test)]
mod tests {
    use super::{parse_effective_uid, parse_passwd};

    #[test]
    fn the_effective_uid_is_the_second_number() {
        let status = "Name:\tcat\nUid:\t1000\t0\t0\t0\nGid:\t5\t5\t5\t5\n";
        assert_eq!(parse_effective_uid(status), Some(0));
        assert_eq!(parse_effective_uid("Name: x\n"), None);
    }

    #[test]
    fn passwd_lookup_finds_uid_and_gid() {
        let passwd = "root:x:0:0:root:/root:/bin/bash\n\
                      postgres:x:101:104:PostgreSQL administrator:/var/lib/postgresql:/bin/bash\n";
        assert_eq!(parse_passwd(passwd, "postgres"), Some((101, 104)));
        assert_eq!(parse_passwd(passwd, "nobody"), None);
        assert_eq!(parse_passwd("postgres:x:abc:1:::\n", "postgres"), None);
    }
}
