//! A moto S3 server on 127.0.0.1 for tests (feature `test-support`).
//!
//! moto comes from the project's Python venv (`scripts/requirements.txt`), found at
//! `ROADTRUTH_VENV` or `<workspace>/.venv`. When it is absent, [`MotoServer::start`] skips
//! through the workspace's one skip helper (`tests/support/skip.rs`: a `SKIP:` line, a failure
//! under CI) and returns `None`, so tests can return early.

use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

#[path = "../../../tests/support/skip.rs"]
mod skip;

use crate::error::ObjectsError;
use crate::store::Objects;

/// The bucket [`MotoServer::start`] creates.
pub const BUCKET: &str = "roadtruth-test";

/// moto accepts any credentials; these are the ones the options carry.
const ACCESS_KEY_ID: &str = "testing";
const SECRET_ACCESS_KEY: &str = "testing";
const REGION: &str = "us-east-1";

/// How long moto may take to answer after it is spawned (it imports a lot of Python).
const START_TIMEOUT: Duration = Duration::from_mins(1);

/// Why the test server could not be started.
#[derive(Debug, thiserror::Error)]
pub enum MotoError {
    /// The moto_server binary could not be run.
    #[error("cannot run {}: {source}", bin.display())]
    Spawn {
        /// The binary.
        bin: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// moto exited before it answered (e.g. its port was taken meanwhile).
    #[error("{} exited before answering on port {port}: {status}", bin.display())]
    Exited {
        /// The binary.
        bin: PathBuf,
        /// The port it was told to use.
        port: u16,
        /// How it exited.
        status: ExitStatus,
    },
    /// moto did not answer in time.
    #[error("moto on {endpoint} did not answer within {} s", START_TIMEOUT.as_secs())]
    NotReady {
        /// Where it should have answered.
        endpoint: String,
    },
    /// A request to moto failed.
    #[error("cannot {what} on moto at {endpoint}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The server.
        endpoint: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// moto refused to create a bucket.
    #[error("moto at {endpoint} refused to create bucket {bucket}: {answer}")]
    Bucket {
        /// The bucket.
        bucket: String,
        /// The server.
        endpoint: String,
        /// The status line it answered with.
        answer: String,
    },
}

/// A running moto S3 server on 127.0.0.1, killed on drop.
#[derive(Debug)]
pub struct MotoServer {
    child: Child,
    port: u16,
}

impl MotoServer {
    /// The Python venv holding moto: `ROADTRUTH_VENV`, else the workspace's `.venv`.
    #[must_use]
    pub fn venv() -> PathBuf {
        std::env::var_os("ROADTRUTH_VENV").map_or_else(
            || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../.venv")),
            PathBuf::from,
        )
    }

    /// Starts moto on a free loopback port, waits until it answers and creates [`BUCKET`].
    /// `Ok(None)`, after `SKIP: <why>` (a panic under CI), when the venv has no moto_server.
    pub fn start() -> Result<Option<Self>, MotoError> {
        let bin = Self::venv().join("bin").join("moto_server");
        if !bin.is_file() {
            skip::skip_or_fail(format_args!(
                "{} is absent (install scripts/requirements.txt into the venv)",
                bin.display()
            ));
            return Ok(None);
        }
        // The free port is found by binding and releasing it, so another process may take it
        // before moto does; moto then exits and another port is tried.
        let mut attempt = 0;
        loop {
            attempt += 1;
            let port = free_port()?;
            let child = Command::new(&bin)
                .args(["-H", "127.0.0.1", "-p", &port.to_string()])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|source| MotoError::Spawn {
                    bin: bin.clone(),
                    source,
                })?;
            let mut server = Self { child, port };
            match server.wait_until_answering(&bin) {
                Ok(()) => {
                    server.create_bucket(BUCKET)?;
                    return Ok(Some(server));
                }
                Err(MotoError::Exited { .. }) if attempt < 3 => {}
                Err(e) => return Err(e),
            }
        }
    }

    fn wait_until_answering(&mut self, bin: &std::path::Path) -> Result<(), MotoError> {
        let deadline = Instant::now() + START_TIMEOUT;
        loop {
            if let Some(status) = self.child.try_wait().map_err(|source| MotoError::Io {
                what: "wait for the process".into(),
                endpoint: self.endpoint(),
                source,
            })? {
                return Err(MotoError::Exited {
                    bin: bin.to_path_buf(),
                    port: self.port,
                    status,
                });
            }
            if self
                .request("GET", "/")
                .is_ok_and(|status| status.starts_with("HTTP/1."))
            {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(MotoError::NotReady {
                    endpoint: self.endpoint(),
                });
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Creates `bucket` (object_store cannot create buckets).
    pub fn create_bucket(&self, bucket: &str) -> Result<(), MotoError> {
        let status = self
            .request("PUT", &format!("/{bucket}"))
            .map_err(|source| MotoError::Io {
                what: format!("create bucket {bucket}"),
                endpoint: self.endpoint(),
                source,
            })?;
        if status.split_whitespace().nth(1) == Some("200") {
            Ok(())
        } else {
            Err(MotoError::Bucket {
                bucket: bucket.to_string(),
                endpoint: self.endpoint(),
                answer: status,
            })
        }
    }

    /// `http://127.0.0.1:PORT`.
    #[must_use]
    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// The store URL of `bucket`: `s3://bucket`.
    #[must_use]
    pub fn url(&self, bucket: &str) -> String {
        format!("s3://{bucket}")
    }

    /// The S3 options pointing object_store at this server, for [`Objects::from_url_with`].
    #[must_use]
    pub fn options(&self) -> Vec<(String, String)> {
        [
            ("endpoint", self.endpoint()),
            ("access_key_id", ACCESS_KEY_ID.to_string()),
            ("secret_access_key", SECRET_ACCESS_KEY.to_string()),
            ("region", REGION.to_string()),
            ("allow_http", "true".to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// The store at `url` (e.g. `s3://roadtruth-test/some/prefix`) on this server.
    pub fn objects(&self, url: &str) -> Result<Objects, ObjectsError> {
        let options = self.options();
        let options: Vec<(&str, &str)> = options
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        Objects::from_url_with(url, &options)
    }

    /// Sends an unsigned request with no body (moto does not check signatures) and returns
    /// the status line.
    fn request(&self, method: &str, path: &str) -> std::io::Result<String> {
        let address = SocketAddr::from((Ipv4Addr::LOCALHOST, self.port));
        let mut stream = TcpStream::connect_timeout(&address, Duration::from_secs(5))?;
        stream.set_read_timeout(Some(Duration::from_secs(30)))?;
        write!(
            stream,
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
            self.port
        )?;
        let mut answer = Vec::new();
        stream.read_to_end(&mut answer)?;
        let answer = String::from_utf8_lossy(&answer);
        Ok(answer.lines().next().unwrap_or_default().to_string())
    }
}

impl Drop for MotoServer {
    fn drop(&mut self) {
        // Errors mean it is already gone.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> Result<u16, MotoError> {
    let io = |source| MotoError::Io {
        what: "find a free port".into(),
        endpoint: "127.0.0.1".into(),
        source,
    };
    let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).map_err(io)?;
    Ok(listener.local_addr().map_err(io)?.port())
}
