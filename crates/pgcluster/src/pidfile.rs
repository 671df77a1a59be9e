//! Reading `postmaster.pid` and telling a running postmaster from a stale file.
//!
//! The file's lines (PostgreSQL 10+): 1 pid, 2 data directory, 3 start time, 4 port,
//! 5 socket directory, 6 listen address, 7 shared memory key, 8 status (`ready`, `starting`,
//! `stopping`, `standby`, padded with spaces).

use std::fs;
use std::io;
use std::path::Path;

use crate::error::ClusterError;

/// The name of the postmaster's lock file in the data directory.
pub const PID_FILE: &str = "postmaster.pid";

/// What `postmaster.pid` says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct PostmasterPid {
    pub pid: u32,
    /// Absent while the postmaster is still writing the file.
    pub port: Option<u16>,
    /// Trimmed; empty while the postmaster is still writing the file.
    pub status: String,
}

impl PostmasterPid {
    /// Parses the file's text; `None` when line 1 is not a pid.
    pub fn parse(text: &str) -> Option<Self> {
        let mut lines = text.lines();
        let pid: u32 = lines.next()?.trim().parse().ok().filter(|&pid| pid > 0)?;
        let rest: Vec<&str> = lines.collect();
        let port = rest.get(2).and_then(|l| l.trim().parse().ok());
        let status = rest.get(6).map_or("", |l| l.trim()).to_string();
        Some(Self { pid, port, status })
    }

    /// Whether the server accepts connections.
    pub fn is_ready(&self) -> bool {
        self.status == "ready" && self.port.is_some()
    }
}

/// The contents of the pid file in `data_dir`.
#[derive(Debug)]
pub(crate) enum PidFile {
    /// No file: no server runs here.
    Absent,
    /// A file whose first line is not a pid.
    Malformed,
    /// A parsed file.
    Present(PostmasterPid),
}

/// Reads the pid file in `data_dir`.
pub(crate) fn read(data_dir: &Path) -> Result<PidFile, ClusterError> {
    let path = data_dir.join(PID_FILE);
    match fs::read_to_string(&path) {
        Ok(text) => Ok(PostmasterPid::parse(&text).map_or(PidFile::Malformed, PidFile::Present)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(PidFile::Absent),
        Err(e) => Err(ClusterError::io("read", path, e)),
    }
}

/// Whether `pid` is a live postgres serving `data_dir`; `Err` holds why not.
pub(crate) fn check_postmaster(pid: u32, data_dir: &Path) -> Result<(), String> {
    let proc_dir = Path::new("/proc").join(pid.to_string());
    let stat = match fs::read_to_string(proc_dir.join("stat")) {
        Ok(stat) => stat,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Err(format!("process {pid} no longer exists"));
        }
        Err(e) => return Err(format!("process {pid} cannot be inspected ({e})")),
    };
    let (comm, state) =
        parse_stat(&stat).ok_or_else(|| format!("process {pid} has an unreadable /proc stat"))?;
    if matches!(state, 'Z' | 'X' | 'x') {
        return Err(format!("process {pid} has exited (state {state})"));
    }
    if comm != "postgres" && comm != "postmaster" {
        return Err(format!("process {pid} is `{comm}`, not postgres"));
    }
    // The postmaster changes into its data directory; if we may look, its cwd must be ours.
    if let (Ok(cwd), Ok(ours)) = (fs::read_link(proc_dir.join("cwd")), data_dir.canonicalize())
        && cwd != ours
    {
        return Err(format!(
            "process {pid} is a postgres serving {}, not this cluster",
            cwd.display()
        ));
    }
    Ok(())
}

/// The command name and state from `/proc/PID/stat` (`pid (comm) S ...`; comm may hold spaces
/// and parentheses, so it runs to the last `)`).
fn parse_stat(stat: &str) -> Option<(&str, char)> {
    let open = stat.find('(')?;
    let close = stat.rfind(')')?;
    let comm = stat.get(open + 1..close)?;
    let state = stat.get(close + 1..)?.trim_start().chars().next()?;
    Some((comm, state))
}

#[cfg(test)]
mod tests {
    use super::{PostmasterPid, check_postmaster, parse_stat};

    const READY: &str =
        "4242\n/srv/pg/data\n1700000000\n54321\n\n127.0.0.1\n  1234567     98304\nready   \n";

    #[test]
    fn a_ready_pid_file_gives_pid_port_and_status() {
        let pid = PostmasterPid::parse(READY).expect("well-formed file");
        assert_eq!(pid.pid, 4242);
        assert_eq!(pid.port, Some(54321));
        assert_eq!(pid.status, "ready");
        assert!(pid.is_ready());
    }

    #[test]
    fn a_half_written_pid_file_is_not_ready() {
        let pid = PostmasterPid::parse("4242\n/srv/pg/data\n").expect("pid present");
        assert_eq!(pid.port, None);
        assert!(!pid.is_ready());
        assert_eq!(PostmasterPid::parse(""), None);
        assert_eq!(PostmasterPid::parse("x\n"), None);
        assert_eq!(PostmasterPid::parse("0\n"), None);
    }

    #[test]
    fn stat_parsing_takes_comm_to_the_last_parenthesis() {
        assert_eq!(parse_stat("12 (postgres) S 1 12"), Some(("postgres", 'S')));
        assert_eq!(parse_stat("12 (a) b) Z 1"), Some(("a) b", 'Z')));
        assert_eq!(parse_stat("garbage"), None);
    }

    #[test]
    fn this_test_process_is_not_a_postmaster() {
        let err = check_postmaster(std::process::id(), std::path::Path::new("/"))
            .expect_err("the test binary is not postgres");
        assert!(err.contains("not postgres"), "{err}");
        let gone =
            check_postmaster(u32::MAX, std::path::Path::new("/")).expect_err("no such process");
        assert!(gone.contains("no longer exists"), "{gone}");
    }
}
