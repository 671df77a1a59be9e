//! A multi-GB upload over tus with real processes: `roadtruth serve` against PostgreSQL, the
//! Python `tuspy` client (scripts/tus_resume.py) killed mid-PATCH at about 40 % and 80 % and
//! resumed by a new client each time, the stored recording's sha256 checked against the file's
//! (hashlib), the server's peak RSS sampled throughout (printed, not asserted: a figure), the
//! recording indexed by a `roadtruth work` process, and the same file uploaded again.
//!
//! Needs `DATABASE_URL` (`make test` starts a throwaway cluster) and a Python with `tuspy`
//! (`ROADTRUTH_PYTHON`, else `.venv`); SKIPs without them. About 2.1 GB of disk in a tempdir.
#![allow(clippy::print_stderr, reason = "tests print the figures")]

use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use sqlx::{Connection as _, PgConnection};
use support::skip::skip_or_fail;
use support::{fresh_database, roadtruth, rt, stop};

mod support;

/// The padding attachment: with the 2 s drive, the file is a little over 2 GiB.
const PADDING_BYTES: u64 = 2 * 1024 * 1024 * 1024 + 12_345;

/// The venv's Python with tuspy, or `None` (`skip_or_fail`).
fn python_with_tuspy() -> Option<PathBuf> {
    let py = std::env::var_os("ROADTRUTH_PYTHON").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"),
        PathBuf::from,
    );
    let has = py.is_file()
        && Command::new(&py)
            .args(["-c", "import tusclient"])
            .status()
            .is_ok_and(|s| s.success());
    if !has {
        skip_or_fail(format_args!(
            "no Python with tuspy at {} (pip install -r scripts/requirements.txt, or set ROADTRUTH_PYTHON)",
            py.display()
        ));
    }
    has.then_some(py)
}

fn succeed(c: &mut Command) -> String {
    let out = c.output().expect("runs");
    assert!(
        out.status.success(),
        "{c:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf8")
}

/// [`succeed`], with the tail of the server's log in the message when the command fails (the
/// client only learns a status; the log says why).
fn succeed_or_show(log: &Path, c: &mut Command) -> String {
    let out = c.output().expect("runs");
    if !out.status.success() {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        panic!(
            "{c:?}: {}\nthe server's log, last lines:\n{}",
            String::from_utf8_lossy(&out.stderr),
            lines[lines.len().saturating_sub(40)..].join("\n")
        );
    }
    String::from_utf8(out.stdout).expect("utf8")
}

/// A simulated 2 s drive rewritten with a large attachment of pseudo-random bytes: a valid
/// MCAP the index job reads (it skips attachments), of `padding` bytes more. Written through
/// the mcap crate's streaming attachment, so nothing large is held in memory.
fn big_mcap(dir: &Path, padding: u64) -> PathBuf {
    let small = dir.join("small.mcap");
    succeed(
        roadtruth()
            .args([
                "simulate",
                "--seconds",
                "2",
                "--width",
                "320",
                "--height",
                "200",
                "--out",
            ])
            .arg(&small)
            .stdout(Stdio::null()),
    );
    let bytes = std::fs::read(&small).expect("read the drive");
    let big = dir.join("big-drive.mcap");
    let file = std::fs::File::create(&big).expect("create");
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .create(BufWriter::with_capacity(1 << 20, file))
        .expect("writer");
    for message in mcap::MessageStream::new(&bytes).expect("the drive is an MCAP") {
        writer.write(&message.expect("a message")).expect("write");
    }
    writer
        .start_attachment(
            padding,
            mcap::records::AttachmentHeader {
                log_time: 0,
                create_time: 0,
                name: "padding.bin".into(),
                media_type: "application/octet-stream".into(),
            },
        )
        .expect("attachment");
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut block = vec![0u8; 8 << 20];
    let mut left = padding;
    while left > 0 {
        for word in block.chunks_exact_mut(8) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            word.copy_from_slice(&x.to_le_bytes());
        }
        let n = left.min(block.len() as u64) as usize;
        writer.put_attachment_bytes(&block[..n]).expect("padding");
        left -= n as u64;
    }
    writer.finish_attachment().expect("attachment end");
    writer.finish().expect("finish");
    drop(writer);
    big
}

/// Bytes an unprivileged writer may still use on the file system holding `path` (`df`, as
/// the workspace forbids the unsafe `statvfs` call).
fn free_bytes(path: &Path) -> u64 {
    let out = Command::new("df")
        .args(["-B1", "--output=avail"])
        .arg(path)
        .output()
        .expect("df runs");
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .nth(1)
        .and_then(|l| l.trim().parse().ok())
        .unwrap_or_else(|| panic!("df -B1 --output=avail {}: {text}", path.display()))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn healthy(address: &str) -> bool {
    use std::io::Read as _;
    let Ok(mut s) = std::net::TcpStream::connect(address) else {
        return false;
    };
    let _ = s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    answer.starts_with("HTTP/1.1 200")
}

/// Samples `VmRSS` of `pid` every 100 ms until stopped; the peak in kB.
struct RssSampler {
    stop: Arc<AtomicBool>,
    peak_kb: Arc<AtomicU64>,
    thread: std::thread::JoinHandle<()>,
}

impl RssSampler {
    fn start(pid: u32) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let peak_kb = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, peak) = (stop.clone(), peak_kb.clone());
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    if let Some(kb) = rss_kb(pid) {
                        peak.fetch_max(kb, Ordering::Relaxed);
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            })
        };
        Self {
            stop,
            peak_kb,
            thread,
        }
    }

    fn finish(self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.thread.join();
        self.peak_kb.load(Ordering::Relaxed)
    }
}

fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn recording_row(url: &str, id: &str) -> serde_json::Value {
    rt().block_on(async {
        let mut c = PgConnection::connect(url).await.expect("connect");
        let row: Option<sqlx::types::Json<serde_json::Value>> = sqlx::query_scalar(
            "SELECT to_jsonb(r) - 'summary' - 'track' FROM recordings r WHERE id = $1::uuid",
        )
        .bind(id)
        .fetch_optional(&mut c)
        .await
        .expect("query");
        row.map_or(serde_json::Value::Null, |r| r.0)
    })
}

fn count(url: &str, sql: &'static str) -> i64 {
    rt().block_on(async {
        let mut c = PgConnection::connect(url).await.expect("connect");
        sqlx::query_scalar(sql)
            .fetch_one(&mut c)
            .await
            .expect("count")
    })
}

#[test]
fn a_2_gib_recording_uploaded_with_tuspy_survives_two_cut_connections_and_is_stored_once() {
    let Some(url) = fresh_database("uploads") else {
        return;
    };
    let Some(python) = python_with_tuspy() else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let data = tmp.path().join("data");
    // At the peak the file, its stored parts and the recording composed from them lie side by
    // side: three times the file. Said up front, so a full disk is not a puzzling 507 later.
    let free = free_bytes(tmp.path());
    let needed = 3 * PADDING_BYTES + (256 << 20);
    eprintln!(
        "uploads: {:.1} GiB free in {}",
        free as f64 / f64::from(1u32 << 30),
        tmp.path().display()
    );
    assert!(
        free >= needed,
        "this test needs {needed} bytes free in {} (the file, its parts and the recording); \
         {free} are free",
        tmp.path().display()
    );
    let t = Instant::now();
    let file = big_mcap(tmp.path(), PADDING_BYTES);
    let length = std::fs::metadata(&file).expect("size").len();
    eprintln!(
        "uploads: a {length}-byte MCAP written in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    let token = succeed(
        roadtruth()
            .args([
                "token",
                "create",
                "--role",
                "uploader",
                "--database-url",
                &url,
            ])
            .arg("--data-dir")
            .arg(&data),
    )
    .trim()
    .to_owned();
    let address = format!("127.0.0.1:{}", free_port());
    let server = roadtruth()
        .args([
            "serve",
            "--listen",
            &address,
            "--database-url",
            &url,
            "--data-dir",
        ])
        .arg(&data)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(tmp.path().join("serve.log")).expect("log"))
        .spawn()
        .expect("serve starts");
    let started = Instant::now();
    while !healthy(&address) {
        assert!(
            started.elapsed() < Duration::from_mins(1),
            "the server did not come up"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let idle_kb = rss_kb(server.id()).unwrap_or(0);
    let sampler = RssSampler::start(server.id());
    let t = Instant::now();
    let log = tmp.path().join("serve.log");
    let out = succeed_or_show(
        &log,
        Command::new(&python)
            .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/tus_resume.py"))
            .args([
                &format!("http://{address}/api/v1"),
                &token,
                file.to_str().expect("utf8 path"),
                "--cut",
                "0.4",
                "--cut",
                "0.8",
            ]),
    );
    let wall_s = t.elapsed().as_secs_f64();
    let peak_kb = sampler.finish();
    let report: serde_json::Value = serde_json::from_str(out.trim()).expect("the script's JSON");

    // The file's hash, computed by hashlib, is the stored recording's.
    assert_eq!(report["length"], length);
    let sha256 = report["sha256"].as_str().expect("sha256").to_owned();
    let first = &report["first"];
    let recording = first["done"]["recording"]
        .as_str()
        .expect("the last PATCH names the recording")
        .to_owned();
    assert_eq!(report["status"]["status"], "finished");
    assert_eq!(report["status"]["sha256"], sha256.as_str());
    assert_eq!(report["status"]["recording_id"], recording.as_str());
    let row = recording_row(&url, &recording);
    assert_eq!(row["sha256"], sha256.as_str(), "{row}");
    assert_eq!(row["size_bytes"], length);

    // Two cuts, each resumed where the stored bytes end (never before what was seen stored).
    let cuts = first["cuts"].as_array().expect("cuts");
    assert_eq!(cuts.len(), 2, "{first}");
    for cut in cuts {
        let (seen, resumed) = (
            cut["seen"].as_u64().unwrap_or(u64::MAX),
            cut["resumed_at"].as_u64().unwrap_or(0),
        );
        assert!(
            resumed >= seen,
            "resumed at {resumed} after {seen} was stored: {cut}"
        );
        assert!(resumed < length, "{cut}");
        let fraction = cut["cut"].as_f64().unwrap_or(0.0);
        assert!(seen as f64 >= fraction * length as f64, "{cut}");
    }
    assert!(
        cuts[0]["resumed_at"].as_u64() < cuts[1]["resumed_at"].as_u64(),
        "{first}"
    );

    // The same file again: the existing recording, nothing stored twice.
    assert_eq!(report["again"]["done"]["recording"], recording.as_str());
    assert_eq!(count(&url, "SELECT count(*) FROM recordings"), 1);
    assert_eq!(count(&url, "SELECT count(*) FROM upload_parts"), 0);
    let objects = data.join("objects");
    let parts_left = walk(&objects.join("uploads"));
    assert!(parts_left.is_empty(), "parts left: {parts_left:?}");
    let recordings = walk(&objects.join("recordings"));
    assert_eq!(recordings.len(), 1, "{recordings:?}");

    // A worker indexes it: the file is a recording the readers accept.
    let worker = roadtruth()
        .args([
            "work",
            "--poll-s",
            "0.5",
            "--database-url",
            &url,
            "--data-dir",
        ])
        .arg(&data)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(tmp.path().join("work.log")).expect("log"))
        .spawn()
        .expect("worker starts");
    let started = Instant::now();
    loop {
        let row = recording_row(&url, &recording);
        match row["status"].as_str() {
            Some("ready") => {
                assert_eq!(row["format"], "mcap", "{row}");
                break;
            }
            Some("failed") => panic!("the index job failed: {row}"),
            _ => {}
        }
        assert!(
            started.elapsed() < Duration::from_mins(5),
            "not indexed in 5 min: {row}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    stop(worker);
    stop(server);

    let first_s = first["seconds"].as_f64().unwrap_or(f64::NAN);
    let again_s = report["again"]["seconds"].as_f64().unwrap_or(f64::NAN);
    let mib = length as f64 / (1024.0 * 1024.0);
    eprintln!(
        "uploads: {mib:.0} MiB; with two cuts {first_s:.1} s, again uninterrupted {again_s:.1} s \
         ({:.0} MiB/s, finishing included); script total {wall_s:.1} s (hashlib {:.1} s); \
         server RSS idle {:.1} MB, peak {:.1} MB; cuts {}",
        mib / again_s,
        report["hash_seconds"].as_f64().unwrap_or(f64::NAN),
        idle_kb as f64 / 1024.0,
        peak_kb as f64 / 1024.0,
        serde_json::Value::Array(cuts.clone()),
    );
}

/// Every file below `dir` (none when it does not exist).
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for entry in entries.filter_map(Result::ok) {
        let path = entry.path();
        if path.is_dir() {
            out.extend(walk(&path));
        } else {
            out.push(path);
        }
    }
    out
}
