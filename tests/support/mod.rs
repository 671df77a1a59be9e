//! Helpers shared by the end-to-end tests of this folder (each binary uses some of them).
#![allow(dead_code, reason = "each test binary uses a part of these")]

use std::io::{BufRead as _, Read as _, Write as _};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sqlx::{Connection as _, PgConnection};

pub mod browser;
pub mod skip;

use skip::skip_or_fail;

/// The `roadtruth` binary, logging at info, not reading a data directory from the environment.
pub fn roadtruth() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_roadtruth"));
    c.env("RUST_LOG", "info").env_remove("ROADTRUTH_DATA_DIR");
    c
}

/// A single-threaded runtime for a test's few async calls.
pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime")
}

/// A fresh database on the test cluster, or `None` (`skip_or_fail`) without one.
pub fn fresh_database(name: &str) -> Option<String> {
    let Ok(base) = std::env::var("DATABASE_URL") else {
        skip_or_fail("DATABASE_URL is not set (run through `make test`)");
        return None;
    };
    let db = format!("e2e_{name}_{}", std::process::id());
    rt().block_on(async {
        let mut c = PgConnection::connect(&base).await.expect("test cluster");
        let drop = format!("DROP DATABASE IF EXISTS \"{db}\" WITH (FORCE)");
        sqlx::raw_sql(sqlx::AssertSqlSafe(drop))
            .execute(&mut c)
            .await
            .expect("drop");
        let create = format!("CREATE DATABASE \"{db}\"");
        sqlx::raw_sql(sqlx::AssertSqlSafe(create))
            .execute(&mut c)
            .await
            .expect("create");
    });
    let (prefix, _) = base.rsplit_once('/').expect("a URL with a database");
    Some(format!("{prefix}/{db}"))
}

/// GET over HTTP/1.0 (no chunking), returning (status, body).
pub fn get(address: &str, path: &str, token: Option<&str>) -> (u16, String) {
    let mut s = std::net::TcpStream::connect(address).expect("connect");
    let auth = token
        .map(|t| format!("Authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {address}\r\n{auth}\r\n").expect("request");
    let mut response = String::new();
    s.read_to_string(&mut response).expect("response");
    let (head, body) = response.split_once("\r\n\r\n").expect("headers");
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status");
    (status, body.to_owned())
}

/// Ends `child` with SIGTERM, then SIGKILL after 20 s.
pub fn stop(mut child: Child) {
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(20) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// `roadtruth demo` on a free loopback port with a drive of `seconds`, its data in `data` and its log
/// in `log`: the process, the address it serves and the token it printed.
pub fn start_demo(data: &Path, log: &Path, seconds: u32) -> (Child, String, String) {
    let mut demo = roadtruth()
        .env_remove("DATABASE_URL")
        .env_remove("ROADTRUTH_BASEMAP_STYLE")
        .args([
            "demo",
            "--listen",
            "127.0.0.1:0",
            "--seconds",
            &seconds.to_string(),
            "--data-dir",
        ])
        .arg(data)
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).expect("log"))
        .spawn()
        .expect("demo starts");
    let mut lines = std::io::BufReader::new(demo.stdout.take().expect("stdout")).lines();
    let first = lines.next().expect("a line").expect("utf8");
    let address = first
        .split("http://")
        .nth(1)
        .expect("the URL is printed")
        .trim()
        .to_owned();
    let token_line = lines.next().expect("a line").expect("utf8");
    let token = token_line
        .strip_prefix("token: ")
        .expect("the token is printed")
        .to_owned();
    (demo, address, token)
}
