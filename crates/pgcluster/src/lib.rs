//! The embedded default database of roadtruth: a private PostgreSQL + PostGIS cluster.
//!
//! Without `DATABASE_URL`, `serve`, `work` and `demo` call [`Cluster::start`] on a directory
//! in the data directory (SPEC §9). The first start runs `initdb` with a superuser `roadtruth`
//! and a random password (kept in the cluster directory, mode 0600); every start picks a free
//! port on 127.0.0.1, runs `pg_ctl start`, creates the database and `CREATE EXTENSION postgis`
//! in it through `psql`. A server already running in the directory is attached to and left
//! running; a stale `postmaster.pid` (its process gone or not postgres) is removed. Dropping a
//! [`Cluster`] this process started stops the server. The system's binaries are used
//! (`/usr/lib/postgresql/15/bin` on Debian, or `ROADTRUTH_PG_BIN`); as root they run as the
//! system user `postgres` through `runuser`, because initdb and postgres refuse root.
//!
//! Not for: talking to the database (that is `sqlx` in the store; this crate only hands out
//! [`Cluster::url`]), or running against a server the user configured with `DATABASE_URL`.
//! Start reading at [`ClusterOptions`], [`Cluster`] and [`ClusterError`].
//!
//! The cluster directory holds `data/` (PGDATA), `password`, `postgres.log` and `lock` (held
//! while a start is in progress, so two processes do not initdb at once).

mod binaries;
mod database;
mod error;
mod initdb;
mod pidfile;
mod runas;
mod server;

use std::fmt::{self, Write as _};
use std::fs::{self, DirBuilder, OpenOptions};
use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::thread::sleep;
use std::time::{Duration, Instant};

pub use binaries::{BIN_ENV, DEBIAN_BIN_DIR};
pub use error::{ClusterError, INSTALL_POSTGIS, INSTALL_POSTGRESQL};
pub use runas::SERVER_USER;

use binaries::Binaries;
use pidfile::PidFile;
use runas::RunAs;

/// The superuser the cluster is created with, and the user in [`Cluster::url`].
pub const SUPERUSER: &str = "roadtruth";
/// The database created when [`ClusterOptions::database`] is left at its default.
pub const DEFAULT_DATABASE: &str = "roadtruth";
/// Lines of program output and server log quoted in errors.
pub(crate) const TAIL_LINES: usize = 20;
/// How long to wait for a server found running (starting up) to become ready.
const READY_WAIT: Duration = Duration::from_mins(1);

/// Where and how to run the cluster.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClusterOptions {
    /// The cluster directory (e.g. `<data_dir>/postgres`); created if missing.
    pub dir: PathBuf,
    /// The directory of `initdb`, `pg_ctl` and `postgres`; `None`: `$ROADTRUTH_PG_BIN`, else
    /// [`DEBIAN_BIN_DIR`], else PATH.
    pub bin_dir: Option<PathBuf>,
    /// The TCP port on 127.0.0.1; `None`: a free one at each start.
    pub port: Option<u16>,
    /// The database to create and hand out (default [`DEFAULT_DATABASE`]).
    pub database: String,
}

impl ClusterOptions {
    /// Options with defaults for the cluster in `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            bin_dir: None,
            port: None,
            database: DEFAULT_DATABASE.to_string(),
        }
    }
}

/// A running cluster. Dropping it stops the server if this process started it.
pub struct Cluster {
    dir: PathBuf,
    data_dir: PathBuf,
    bins: Binaries,
    runas: RunAs,
    port: u16,
    url: String,
    password: String,
    owned: bool,
    /// The pid of the postmaster we started, when postmaster.pid named one.
    postmaster_pid: Option<u32>,
    stopped: bool,
}

impl Cluster {
    /// Creates the cluster if needed, starts it (or attaches to the server already running in
    /// it) and makes sure the database and PostGIS exist.
    pub fn start(options: &ClusterOptions) -> Result<Self, ClusterError> {
        database::check_name(&options.database)?;
        let bins = Binaries::find(options.bin_dir.as_deref())?;
        let runas = RunAs::detect()?;
        let dir = prepare_dir(&options.dir, &runas)?;
        let lock_path = dir.join("lock");
        let lock = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| ClusterError::io("open", &lock_path, e))?;
        lock.lock()
            .map_err(|e| ClusterError::io("lock", &lock_path, e))?;

        let data_dir = dir.join("data");
        let password_file = dir.join("password");
        if !data_dir.join("PG_VERSION").exists() {
            initdb::init(&bins, &runas, &data_dir, &password_file)?;
        }
        let password = initdb::read_password(&password_file)?.ok_or_else(|| {
            ClusterError::PasswordMissing {
                path: password_file.clone(),
                data_dir: data_dir.clone(),
            }
        })?;

        let (port, owned, postmaster_pid) = if let Some(port) = running_port(&data_dir)? {
            tracing::info!(
                dir = %data_dir.display(),
                port,
                "attaching to the PostgreSQL server already running"
            );
            (port, false, None)
        } else {
            let log_file = dir.join("postgres.log");
            let (port, pid) = server::start(&bins, &runas, &data_dir, &log_file, options.port)?;
            (port, true, pid)
        };
        let cluster = Self {
            url: format!(
                "postgres://{SUPERUSER}:{password}@127.0.0.1:{port}/{}",
                options.database
            ),
            dir,
            data_dir,
            bins,
            runas,
            port,
            password,
            owned,
            postmaster_pid,
            stopped: false,
        };
        // On failure here, dropping `cluster` stops a server we started.
        database::ensure_database(&cluster.bins, port, &cluster.password, &options.database)?;
        drop(lock);
        Ok(cluster)
    }

    /// The connection URL, password included: `postgres://roadtruth:…@127.0.0.1:PORT/DB`.
    #[must_use]
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The connection URL with the password replaced by `***`, for logs and messages.
    #[must_use]
    pub fn redacted_url(&self) -> String {
        self.url.replacen(&self.password, "***", 1)
    }

    /// The TCP port on 127.0.0.1.
    #[must_use]
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Whether this process started the server (and so stops it); `false` when it attached to
    /// one already running.
    #[must_use]
    pub fn owned(&self) -> bool {
        self.owned
    }

    /// The cluster directory.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The server log.
    #[must_use]
    pub fn log_path(&self) -> PathBuf {
        self.dir.join("postgres.log")
    }

    /// Stops the server if this process started it; a server that is already gone is not an
    /// error (it is logged).
    pub fn stop(mut self) -> Result<(), ClusterError> {
        self.stop_owned()
    }

    fn stop_owned(&mut self) -> Result<(), ClusterError> {
        if !self.owned || self.stopped {
            return Ok(());
        }
        self.stopped = true;
        let dir = self.data_dir.display();
        match pidfile::read(&self.data_dir)? {
            PidFile::Absent | PidFile::Malformed => {
                tracing::warn!(dir = %dir, "the PostgreSQL server we started is no longer running");
                return Ok(());
            }
            PidFile::Present(found) => {
                if self.postmaster_pid.is_some_and(|ours| ours != found.pid) {
                    tracing::warn!(dir = %dir, pid = found.pid, "another process runs the server now; leaving it running");
                    return Ok(());
                }
                if let Err(why) = pidfile::check_postmaster(found.pid, &self.data_dir) {
                    tracing::warn!(dir = %dir, "the PostgreSQL server we started is gone: {why}");
                    return Ok(());
                }
            }
        }
        server::stop(&self.bins, &self.runas, &self.data_dir, &self.log_path())
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if let Err(err) = self.stop_owned() {
            tracing::warn!("stopping the embedded PostgreSQL failed: {err}");
        }
    }
}

impl fmt::Debug for Cluster {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Cluster")
            .field("dir", &self.dir)
            .field("url", &self.redacted_url())
            .field("owned", &self.owned)
            .field("stopped", &self.stopped)
            .finish_non_exhaustive()
    }
}

/// Creates the cluster directory (mode 0700, owned by the server user) and its parents, and
/// returns it with a canonical parent.
fn prepare_dir(dir: &Path, runas: &RunAs) -> Result<PathBuf, ClusterError> {
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    fs::create_dir_all(parent).map_err(|e| ClusterError::io("create directory", parent, e))?;
    let parent = parent
        .canonicalize()
        .map_err(|e| ClusterError::io("resolve", parent, e))?;
    let name = dir.file_name().ok_or_else(|| {
        ClusterError::io(
            "use as the cluster directory",
            dir,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the path has no final name",
            ),
        )
    })?;
    let dir = parent.join(name);
    // Checked before anything is created, so a refused directory leaves nothing behind.
    runas.check_traversable(&dir, &dir)?;
    match DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && dir.is_dir() => {}
        Err(e) => return Err(ClusterError::io("create directory", dir, e)),
    }
    runas.chown(&dir)?;
    fs::set_permissions(&dir, fs::Permissions::from_mode(0o700))
        .map_err(|e| ClusterError::io("set mode 0700 on", &dir, e))?;
    Ok(dir)
}

/// The port of a live server in `data_dir`, waiting while it starts up; `None` when none runs
/// (a stale postmaster.pid is removed).
fn running_port(data_dir: &Path) -> Result<Option<u16>, ClusterError> {
    let began = Instant::now();
    let pid_path = data_dir.join(pidfile::PID_FILE);
    loop {
        let found = match pidfile::read(data_dir)? {
            PidFile::Absent => return Ok(None),
            PidFile::Malformed => {
                tracing::warn!(file = %pid_path.display(), "removing a malformed postmaster.pid");
                remove_pid_file(&pid_path)?;
                return Ok(None);
            }
            PidFile::Present(found) => found,
        };
        if let Err(why) = pidfile::check_postmaster(found.pid, data_dir) {
            tracing::warn!(file = %pid_path.display(), "removing a stale postmaster.pid: {why}");
            remove_pid_file(&pid_path)?;
            return Ok(None);
        }
        if let (true, Some(port)) = (found.is_ready(), found.port) {
            return Ok(Some(port));
        }
        if began.elapsed() > READY_WAIT {
            return Err(ClusterError::NotReady {
                pid: found.pid,
                data_dir: data_dir.to_path_buf(),
                waited_s: READY_WAIT.as_secs(),
                status: found.status,
            });
        }
        sleep(Duration::from_millis(200));
    }
}

fn remove_pid_file(path: &Path) -> Result<(), ClusterError> {
    match fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(ClusterError::io("remove", path, e)),
    }
}

/// Runs `cmd`; on failure the error quotes the end of its output and, when given, of `log`.
pub(crate) fn run(
    mut cmd: Command,
    what: &str,
    log: Option<&Path>,
) -> Result<Output, ClusterError> {
    let program = PathBuf::from(cmd.get_program());
    let out = cmd
        .output()
        .map_err(|source| ClusterError::Spawn { program, source })?;
    if out.status.success() {
        return Ok(out);
    }
    let mut output = String::from_utf8_lossy(&out.stdout).into_owned();
    output.push_str(&String::from_utf8_lossy(&out.stderr));
    let mut output = error::tail(&output, TAIL_LINES);
    if let Some(log) = log {
        let _ = write!(output, "\n--- end of {} ---\n", log.display());
        output.push_str(&server::log_tail(log));
    }
    Err(ClusterError::CommandFailed {
        what: what.to_string(),
        status: out.status.to_string(),
        output,
    })
}
