//! Creating the cluster once: a random superuser password and `initdb`.

use std::fmt::Write as _;
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

use crate::binaries::Binaries;
use crate::error::ClusterError;
use crate::runas::RunAs;
use crate::{SUPERUSER, run};

/// Settings appended to the new cluster's `postgresql.conf`.
const CONF: &str = "
# Added by roadtruth-pgcluster: TCP on loopback only, no Unix sockets (the port is given at
# start; pg_ctl -w waits on postmaster.pid, not on a socket).
listen_addresses = '127.0.0.1'
unix_socket_directories = ''
";

/// Creates the cluster in `data_dir` with a new password in `password_file`. initdb works in
/// a sibling directory that is renamed into place at the end, so a crash never leaves a
/// half-made `data_dir` behind.
pub(crate) fn init(
    bins: &Binaries,
    runas: &RunAs,
    data_dir: &Path,
    password_file: &Path,
) -> Result<(), ClusterError> {
    let work_dir = data_dir.with_extension("initdb");
    if work_dir.exists() {
        tracing::warn!(dir = %work_dir.display(), "removing an unfinished initdb directory");
        fs::remove_dir_all(&work_dir).map_err(|e| ClusterError::io("remove", &work_dir, e))?;
    }
    write_password(password_file, &random_password()?)?;
    runas.chown(password_file)?;
    tracing::info!(dir = %data_dir.display(), "creating a PostgreSQL cluster (initdb)");
    let mut cmd = runas.command(&bins.initdb);
    cmd.arg("-D")
        .arg(&work_dir)
        .args(["-U", SUPERUSER])
        .arg(format!("--pwfile={}", password_file.display()))
        .args([
            "--auth-host=scram-sha-256",
            "--auth-local=peer",
            "--encoding=UTF8",
            "--locale=C",
            "--no-instructions",
        ]);
    run(cmd, &format!("initdb of {}", work_dir.display()), None)?;
    let conf = work_dir.join("postgresql.conf");
    OpenOptions::new()
        .append(true)
        .open(&conf)
        .and_then(|mut f| f.write_all(CONF.as_bytes()).and_then(|()| f.sync_all()))
        .map_err(|e| ClusterError::io("append settings to", &conf, e))?;
    fs::rename(&work_dir, data_dir).map_err(|e| ClusterError::io("rename into place", data_dir, e))
}

/// The superuser password: 24 bytes from /dev/urandom as 48 hex digits (safe in a URL).
fn random_password() -> Result<String, ClusterError> {
    let path = Path::new("/dev/urandom");
    let mut bytes = [0u8; 24];
    File::open(path)
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(|e| ClusterError::io("read", path, e))?;
    Ok(bytes.iter().fold(String::with_capacity(48), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    }))
}

/// Writes `password` and a newline to `path`, mode 0600.
fn write_password(path: &Path, password: &str) -> Result<(), ClusterError> {
    let _ = fs::remove_file(path);
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .and_then(|mut f| {
            f.write_all(format!("{password}\n").as_bytes())
                .and_then(|()| f.sync_all())
        })
        .map_err(|e| ClusterError::io("write the password file", path, e))
}

/// The password from `path`; `None` when the file is absent or empty.
pub(crate) fn read_password(path: &Path) -> Result<Option<String>, ClusterError> {
    match fs::read_to_string(path) {
        Ok(text) => Ok(text
            .lines()
            .next()
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .map(str::to_string)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ClusterError::io("read the password file", path, e)),
    }
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;

    use super::{random_password, read_password, write_password};

    #[test]
    fn passwords_are_48_hex_digits_and_differ() {
        let a = random_password().expect("/dev/urandom readable");
        let b = random_password().expect("/dev/urandom readable");
        assert_eq!(a.len(), 48);
        assert!(a.chars().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(a, b);
    }

    #[test]
    fn the_password_file_is_private_and_reads_back() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("password");
        write_password(&path, "secret").expect("written");
        write_password(&path, "other").expect("overwritten");
        let mode = std::fs::metadata(&path)
            .expect("exists")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(
            read_password(&path).expect("readable"),
            Some("other".into())
        );
        assert_eq!(
            read_password(&dir.path().join("none")).expect("absent ok"),
            None
        );
    }
}
