//! Starting and stopping the postmaster with `pg_ctl`.

use std::fs;
use std::io::{Read, Seek, SeekFrom};
use std::net::{Ipv4Addr, TcpListener};
use std::path::Path;
use std::thread::sleep;
use std::time::{Duration, Instant};

use crate::binaries::Binaries;
use crate::error::{ClusterError, tail};
use crate::pidfile::{self, PidFile};
use crate::runas::RunAs;
use crate::{TAIL_LINES, run};

/// Seconds pg_ctl waits for the server to start or stop.
const PG_CTL_WAIT_S: u64 = 60;
/// How often a start is retried when an automatically chosen port was taken meanwhile.
const PORT_ATTEMPTS: u32 = 5;
/// How long a start is retried while the backends of a killed postmaster still hold its
/// shared memory.
const SHMEM_WAIT: Duration = Duration::from_secs(30);

/// Starts the server on `port` (a free loopback port when `None`); returns the port and the
/// postmaster's pid (as postmaster.pid names it).
pub(crate) fn start(
    bins: &Binaries,
    runas: &RunAs,
    data_dir: &Path,
    log_file: &Path,
    requested_port: Option<u16>,
) -> Result<(u16, Option<u32>), ClusterError> {
    let began = Instant::now();
    let mut port_attempts = 0;
    loop {
        let port = match requested_port {
            Some(port) => port,
            None => free_port()?,
        };
        let log_offset = fs::metadata(log_file).map_or(0, |m| m.len());
        let mut cmd = runas.command(&bins.pg_ctl);
        cmd.arg("-D")
            .arg(data_dir)
            .arg("-l")
            .arg(log_file)
            .args(["-w", "-t", &PG_CTL_WAIT_S.to_string()])
            .args(["-o", &format!("-p {port}")])
            .arg("start");
        let what = format!("pg_ctl start of {} on port {port}", data_dir.display());
        match run(cmd, &what, Some(log_file)) {
            Ok(_) => {
                let pid = match pidfile::read(data_dir)? {
                    PidFile::Present(pid) => Some(pid.pid),
                    PidFile::Absent | PidFile::Malformed => None,
                };
                // `pid` is left out when postmaster.pid could not be read (never `Some(..)`).
                tracing::info!(dir = %data_dir.display(), port, pid, "PostgreSQL started");
                return Ok((port, pid));
            }
            Err(err) => {
                let log = read_from(log_file, log_offset);
                let port_taken =
                    log.contains("could not bind") || log.contains("Address already in use");
                if port_taken && requested_port.is_none() && port_attempts + 1 < PORT_ATTEMPTS {
                    port_attempts += 1;
                    tracing::info!(port, "port taken meanwhile; trying another");
                    continue;
                }
                if log.contains("pre-existing shared memory block") && began.elapsed() < SHMEM_WAIT
                {
                    tracing::info!(
                        "the previous server's processes still hold its memory; waiting"
                    );
                    sleep(Duration::from_millis(500));
                    continue;
                }
                return Err(err);
            }
        }
    }
}

/// Stops the server in `data_dir` (fast shutdown: rolls back open transactions).
pub(crate) fn stop(
    bins: &Binaries,
    runas: &RunAs,
    data_dir: &Path,
    log_file: &Path,
) -> Result<(), ClusterError> {
    let mut cmd = runas.command(&bins.pg_ctl);
    cmd.arg("-D")
        .arg(data_dir)
        .args(["-m", "fast", "-w", "-t", &PG_CTL_WAIT_S.to_string()])
        .arg("stop");
    run(
        cmd,
        &format!("pg_ctl stop of {}", data_dir.display()),
        Some(log_file),
    )?;
    tracing::info!(dir = %data_dir.display(), "PostgreSQL stopped");
    Ok(())
}

/// A port on 127.0.0.1 that was free a moment ago.
fn free_port() -> Result<u16, ClusterError> {
    TcpListener::bind((Ipv4Addr::LOCALHOST, 0))
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| ClusterError::io("bind a free port on", "127.0.0.1:0", e))
}

/// The text of `path` from byte `offset` on; empty when unreadable.
fn read_from(path: &Path, offset: u64) -> String {
    let mut text = String::new();
    if let Ok(mut f) = fs::File::open(path)
        && f.seek(SeekFrom::Start(offset)).is_ok()
    {
        let mut bytes = Vec::new();
        if f.read_to_end(&mut bytes).is_ok() {
            text = String::from_utf8_lossy(&bytes).into_owned();
        }
    }
    text
}

/// The last lines of the server log, for error messages.
pub(crate) fn log_tail(log_file: &Path) -> String {
    let len = fs::metadata(log_file).map_or(0, |m| m.len());
    // The last 16 KiB hold far more than the lines we show.
    tail(
        &read_from(log_file, len.saturating_sub(16 * 1024)),
        TAIL_LINES,
    )
}
