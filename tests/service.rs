//! The service under faults, with real processes (SPEC §6, §9): `roadtruth work` processes
//! against PostgreSQL, killed, outnumbered, and left without their database for a while; and
//! `roadtruth demo` from start to a served result, and its map dashboard in a real browser:
//! `web/tests/e2e.mjs` drives headless Chromium through the page with Playwright (sign in, the
//! map by band, a frame's panel, drawn regions, charts, compare, exports, an upload and an
//! evaluation) and writes its steps to `results.json`; outside CI, steps that need a route the
//! server does not have are skipped by the script, which says so; under CI each is required.
//!
//! The database comes from `DATABASE_URL` (`make test` starts a throwaway cluster); each test
//! makes a database of its own in it. The demo tests run the embedded cluster instead.
#![allow(clippy::print_stderr, reason = "the browser test prints its steps")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sqlx::{Connection as _, PgConnection};
use support::browser::{chromium, missing_browser};
use support::skip::skip_or_fail;
use support::{fresh_database, get, roadtruth, rt, start_demo, stop};

mod support;

const TRUTH: &str = "label-topic:/segmentation/truth";
const SHADOW_BLIND: &str = "label-topic:/segmentation/shadow_blind";

/// One SQL query's rows as JSON objects.
fn query(url: &str, sql: &'static str) -> Vec<serde_json::Value> {
    rt().block_on(async {
        let mut c = PgConnection::connect(url).await.expect("connect");
        let rows: Vec<sqlx::types::Json<serde_json::Value>> = sqlx::query_scalar(sql)
            .fetch_all(&mut c)
            .await
            .expect("query");
        rows.into_iter().map(|r| r.0).collect()
    })
}

fn evaluations(url: &str) -> Vec<serde_json::Value> {
    query(
        url,
        "SELECT to_jsonb(e) - 'params' - 'summary' - 'provenance' FROM evaluations e ORDER BY created_at",
    )
}

fn simulate(dir: &Path, seconds: f64, seed: u64) -> PathBuf {
    let out = dir.join(format!("drive-{seed}.mcap"));
    let status = roadtruth()
        .args([
            "simulate",
            "--seconds",
            &seconds.to_string(),
            "--seed",
            &seed.to_string(),
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .expect("simulate runs");
    assert!(status.success());
    out
}

/// A 32 s simulated drive with a 10 s stop (the crate test's drive: 320 × 200 at 10 Hz, no
/// moving car) and, beside it, its exact trajectory as JSON for e2e.mjs: the drive's start
/// (unix ns), the stop's first and last still instant (s), and the distance along the lane
/// (m) every 10 ms.
fn stop_drive(dir: &Path) -> (PathBuf, PathBuf) {
    use roadtruth_simulator::drive::{Params, Simulator, write_drive};
    let mut params = Params {
        seconds: 32.0,
        width: 320,
        height: 200,
        camera_hz: 10.0,
        moving_car: false,
        seed: 11,
        ..Params::default()
    };
    params.driving.stop_s = 10.0;
    let drive = dir.join("drive-stop.mcap");
    write_drive(
        &params,
        &drive,
        roadtruth_simulator::output::Format::Mcap,
        &mut |_| {},
    )
    .expect("the stop drive is written");
    let sim = Simulator::new(params.clone()).expect("plan");
    let ts: Vec<f64> = (0..=3200).map(|i| f64::from(i) * 0.01).collect();
    // Still after it set off (it starts from rest).
    let still: Vec<f64> = ts
        .iter()
        .copied()
        .filter(|&t| t >= 1.0 && sim.trajectory.state(t).speed_m_s == 0.0)
        .collect();
    let (from, to) = (still[0], still[still.len() - 1]);
    assert!((to - from - 10.0).abs() < 0.1, "a 10 s stop: {from}–{to}");
    let arc: Vec<f64> = ts.iter().map(|&t| sim.trajectory.state(t).s_m).collect();
    let truth = dir.join("drive-stop.truth.json");
    std::fs::write(
        &truth,
        serde_json::json!({
            "start_unix_ns": params.start_unix_ns,
            "stop_from_s": from,
            "stop_to_s": to,
            "arc_step_s": 0.01,
            "arc_m": arc,
        })
        .to_string(),
    )
    .expect("truth written");
    (drive, truth)
}

fn add(url: &str, data: &Path, drive: &Path, models: &[&str], params: Option<&Path>) {
    let mut c = roadtruth();
    c.args(["add", "--json", "--database-url", url, "--data-dir"])
        .arg(data)
        .arg(drive);
    for m in models {
        c.args(["--evaluate", m]);
    }
    if let Some(p) = params {
        c.arg("--params").arg(p);
    }
    let out = c.output().expect("add runs");
    assert!(
        out.status.success(),
        "add: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A `roadtruth work` process, its log in `log`.
fn worker(url: &str, data: &Path, log: &Path, lease_s: f64) -> Child {
    roadtruth()
        .args([
            "work",
            "--concurrency",
            "1",
            "--poll-s",
            "0.5",
            "--retry-backoff-s",
            "0.2",
        ])
        .args([
            "--lease-s",
            &lease_s.to_string(),
            "--database-url",
            url,
            "--data-dir",
        ])
        .arg(data)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("log"))
        .spawn()
        .expect("worker starts")
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// `roadtruth work` processes, stopped when dropped (a failed assertion leaves none running).
struct Workers(Vec<Child>);

impl Workers {
    /// Waits until no job is queued or running. Fails at once, naming the job, when a job is
    /// claimed a second time or fails, or when a worker exits; and after `timeout`, naming the
    /// jobs not done: a broken queue fails the test instead of keeping it waiting.
    fn wait_for_jobs(&mut self, url: &str, logs: &[PathBuf], timeout: Duration) {
        let start = Instant::now();
        loop {
            let jobs = query(
                url,
                "SELECT jsonb_build_object('id', id, 'kind', kind, 'status', status,
                     'attempts', attempts, 'lease_owner', lease_owner, 'last_error', last_error)
                 FROM jobs ORDER BY id",
            );
            for j in &jobs {
                assert!(
                    j["attempts"].as_i64().unwrap_or(0) <= 1,
                    "a job was claimed a second time: {j}"
                );
                assert!(
                    !matches!(j["status"].as_str(), Some("failed" | "cancelled")),
                    "a job ended without succeeding: {j}"
                );
            }
            for (w, log) in self.0.iter_mut().zip(logs) {
                if let Ok(Some(status)) = w.try_wait() {
                    panic!(
                        "worker {} exited ({status}) before the jobs were done; its log:\n{}",
                        log.display(),
                        std::fs::read_to_string(log).unwrap_or_default()
                    );
                }
            }
            let pending: Vec<&serde_json::Value> = jobs
                .iter()
                .filter(|j| matches!(j["status"].as_str(), Some("queued" | "running")))
                .collect();
            if pending.is_empty() {
                return;
            }
            assert!(
                start.elapsed() < timeout,
                "{} of {} jobs still not done after {timeout:?}: {pending:?}",
                pending.len(),
                jobs.len()
            );
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    fn stop(mut self) {
        for w in self.0.drain(..) {
            stop(w);
        }
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        for w in &mut self.0 {
            let _ = w.kill();
            let _ = w.wait();
        }
    }
}

/// `frames.csv` of an offline evaluation, as (header, rows).
fn offline_frames(drive: &Path, out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let status = roadtruth()
        .args(["eval", "--model", TRUTH, "--overlay-every", "0", "--out"])
        .arg(out)
        .arg(drive)
        .stdout(Stdio::null())
        .status()
        .expect("eval runs");
    assert!(status.success());
    let text = std::fs::read_to_string(out.join("frames.csv")).expect("frames.csv");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect();
    // No field of this drive holds a comma or a quote.
    let rows = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    (header, rows)
}

/// Every frame row in the database equals the offline evaluation's, field by field.
fn assert_frames_match_offline(url: &str, drive: &Path, tmp: &Path) {
    let (header, rows) = offline_frames(drive, &tmp.join("offline"));
    let stored = query(url, "SELECT to_jsonb(f) FROM frames f ORDER BY frame_index");
    assert_eq!(stored.len(), rows.len(), "one row per frame, each once");
    for (db, csv) in stored.iter().zip(&rows) {
        for (name, text) in header.iter().zip(csv) {
            let v = &db[name.as_str()];
            let same = match v {
                serde_json::Value::Null => text.is_empty(),
                serde_json::Value::String(s) => s == text,
                serde_json::Value::Bool(b) => b.to_string() == *text,
                serde_json::Value::Number(n) => text.parse::<f64>().is_ok_and(|t| {
                    (n.as_f64().unwrap_or(f64::NAN) - t).abs() <= 1e-12 * t.abs().max(1.0)
                }),
                _ => false,
            };
            assert!(
                same,
                "frame {} {name}: stored {v}, offline {text:?}",
                csv[0]
            );
        }
    }
}

#[test]
fn four_workers_do_forty_jobs_each_exactly_once() {
    let Some(url) = fresh_database("forty") else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let data = tmp.path().join("data");
    let params = tmp.path().join("params.toml");
    let defaults = roadtruth()
        .args(["eval", "--print-default-params"])
        .output()
        .expect("params");
    let text = String::from_utf8(defaults.stdout).expect("utf8");
    assert!(text.contains("max_walk_m = 25.0"));
    std::fs::write(
        &params,
        text.replace("max_walk_m = 25.0", "max_walk_m = 24.0"),
    )
    .expect("params");
    // 10 drives × (index + truth + shadow_blind + truth with other params) = 40 jobs.
    for seed in 1..=10 {
        let drive = simulate(tmp.path(), 2.0, seed);
        add(&url, &data, &drive, &[TRUTH, SHADOW_BLIND], None);
        add(&url, &data, &drive, &[TRUTH], Some(&params));
    }
    let jobs = query(&url, "SELECT to_jsonb(j) FROM jobs j");
    assert_eq!(jobs.len(), 40);
    let logs: Vec<PathBuf> = (0..4)
        .map(|i| tmp.path().join(format!("worker-{i}.log")))
        .collect();
    let mut workers = Workers(
        logs.iter()
            .map(|log| worker(&url, &data, log, 10.0))
            .collect(),
    );
    workers.wait_for_jobs(&url, &logs, Duration::from_mins(10));
    workers.stop();
    let jobs = query(&url, "SELECT to_jsonb(j) FROM jobs j ORDER BY id");
    for j in &jobs {
        assert_eq!(j["status"], "succeeded", "{j}");
        assert_eq!(j["attempts"], 1, "{j}");
    }
    // Every job was claimed by exactly one worker, once.
    let mut claims: Vec<i64> = Vec::new();
    let mut busy = 0;
    for log in &logs {
        let text = std::fs::read_to_string(log).expect("log");
        let mine: Vec<i64> = text
            .lines()
            .filter(|l| l.contains(" claimed"))
            .filter_map(|l| {
                l.split("job=")
                    .nth(1)?
                    .split_whitespace()
                    .next()?
                    .trim_matches(|c: char| !c.is_ascii_digit())
                    .parse()
                    .ok()
            })
            .collect();
        busy += usize::from(!mine.is_empty());
        claims.extend(mine);
    }
    claims.sort_unstable();
    let ids: Vec<i64> = jobs.iter().filter_map(|j| j["id"].as_i64()).collect();
    assert_eq!(claims, ids, "each job claimed exactly once");
    assert_eq!(busy, 4, "each of the four workers did jobs ({busy} did)");
    for e in evaluations(&url) {
        assert_eq!(e["status"], "succeeded");
        assert_eq!(e["frames_done"], e["frames_total"], "{e}");
    }
    let counts = query(
        &url,
        "SELECT to_jsonb(bool_and(n = e.frames_total)) FROM evaluations e
         JOIN (SELECT evaluation_id, count(*) AS n FROM frames GROUP BY evaluation_id) f
           ON f.evaluation_id = e.id",
    );
    assert_eq!(counts[0], true, "every evaluation has one row per frame");
}

#[test]
fn a_worker_killed_mid_evaluation_is_replaced_and_every_frame_is_written_once_as_offline() {
    let Some(url) = fresh_database("killed") else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let data = tmp.path().join("data");
    let drive = simulate(tmp.path(), 20.0, 7);
    add(&url, &data, &drive, &[TRUTH], None);
    let mut first = worker(&url, &data, &tmp.path().join("a.log"), 2.0);
    wait_for(
        "the evaluation to be half-way",
        Duration::from_mins(5),
        || {
            let e = &evaluations(&url)[0];
            e["frames_done"].as_i64().unwrap_or(0) >= 20
        },
    );
    first.kill().expect("SIGKILL");
    let _ = first.wait();
    let done_at_kill = evaluations(&url)[0]["frames_done"].as_i64().unwrap_or(0);
    let total = evaluations(&url)[0]["frames_total"].as_i64().unwrap_or(0);
    assert!(
        done_at_kill < total,
        "killed mid-way ({done_at_kill} of {total})"
    );
    let second = worker(&url, &data, &tmp.path().join("b.log"), 2.0);
    wait_for("the evaluation to succeed", Duration::from_mins(5), || {
        evaluations(&url)[0]["status"] == "succeeded"
    });
    stop(second);
    let job = &query(
        &url,
        "SELECT to_jsonb(j) FROM jobs j WHERE kind = 'evaluate'",
    )[0];
    assert_eq!(job["attempts"], 2, "{job}");
    assert!(
        job["last_error"]
            .as_str()
            .is_some_and(|e| e.contains("stopped renewing its lease")),
        "{job}"
    );
    assert_frames_match_offline(&url, &drive, tmp.path());
}

#[test]
fn workers_carry_on_when_the_database_restarts_mid_run() {
    if std::env::var_os("DATABASE_URL").is_none() {
        skip_or_fail("DATABASE_URL is not set (no PostgreSQL here)");
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .expect("chmod");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let mut options = roadtruth_pgcluster::ClusterOptions::new(tmp.path().join("pg"));
    options.port = Some(port);
    let cluster = roadtruth_pgcluster::Cluster::start(&options).expect("own cluster");
    let url = cluster.url().to_owned();
    let data = tmp.path().join("data");
    let drive = simulate(tmp.path(), 20.0, 8);
    add(&url, &data, &drive, &[TRUTH], None);
    // Heartbeats every 2 s: the 3 s outage is noticed, and the 6 s lease outlives it.
    let w = worker(&url, &data, &tmp.path().join("w.log"), 6.0);
    wait_for("frames to be written", Duration::from_mins(5), || {
        evaluations(&url)[0]["frames_done"].as_i64().unwrap_or(0) >= 20
    });
    cluster.stop().expect("database stopped");
    std::thread::sleep(Duration::from_secs(3));
    let cluster = roadtruth_pgcluster::Cluster::start(&options).expect("database restarted");
    wait_for("the evaluation to succeed", Duration::from_mins(5), || {
        evaluations(&url)[0]["status"] == "succeeded"
    });
    stop(w);
    let job = &query(
        &url,
        "SELECT to_jsonb(j) FROM jobs j WHERE kind = 'evaluate'",
    )[0];
    assert_eq!(job["attempts"], 1, "the same attempt carried on: {job}");
    assert_frames_match_offline(&url, &drive, tmp.path());
    // The outage reached the worker mid-job (its connections were cut); the pool waited for
    // the server to come back instead of failing the job.
    let log = std::fs::read_to_string(tmp.path().join("w.log")).expect("log");
    assert!(
        log.contains("terminating connection"),
        "the outage was seen:\n{log}"
    );
    drop(cluster);
}

#[test]
fn the_demo_serves_two_evaluated_models_within_minutes() {
    if let Some(why) = missing_postgis() {
        skip_or_fail(why);
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .expect("chmod");
    let data = tmp.path().join("data");
    let (mut demo, address, token) = start_demo(&data, &tmp.path().join("demo.log"), 10);
    assert_eq!(get(&address, "/healthz", None).0, 200);
    assert_eq!(get(&address, "/api/v1/evaluations", None).0, 401);
    let mut body = serde_json::Value::Null;
    wait_for("both evaluations", Duration::from_mins(10), || {
        let (status, text) = get(&address, "/api/v1/evaluations", Some(&token));
        assert_eq!(status, 200, "{text}");
        body = serde_json::from_str(&text).expect("json");
        let items = body["items"].as_array().map_or(&[][..], Vec::as_slice);
        items.len() == 2 && items.iter().all(|e| e["status"] == "succeeded")
    });
    let mut means = Vec::new();
    for e in body["items"].as_array().expect("items") {
        let id = e["id"].as_str().expect("id");
        let (_, detail) = get(&address, &format!("/api/v1/evaluations/{id}"), Some(&token));
        let detail: serde_json::Value = serde_json::from_str(&detail).expect("json");
        means.push((
            detail["model_name"].as_str().unwrap_or("").to_owned(),
            detail["summary"]["mean_validation_pct"]
                .as_f64()
                .unwrap_or(f64::NAN),
        ));
        let (status, geojson) = get(
            &address,
            &format!("/api/v1/evaluations/{id}/frames.geojson"),
            Some(&token),
        );
        assert_eq!(status, 200);
        let geojson: serde_json::Value = serde_json::from_str(&geojson).expect("GeoJSON");
        assert_eq!(geojson["type"], "FeatureCollection");
        assert_eq!(
            geojson["features"].as_array().map(Vec::len),
            Some(50),
            "10 s at 5 Hz"
        );
    }
    means.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(means[1].0, "/segmentation/truth");
    assert!(means[1].1 > 99.0, "{means:?}");
    assert!(
        means[0].1 < means[1].1 - 10.0,
        "shadow_blind scores lower: {means:?}"
    );
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(demo.id().to_string())
        .status();
    let status = demo.wait().expect("demo exits");
    assert!(status.success(), "{status:?}");
    assert!(
        !data.join("postgres/data/postmaster.pid").exists(),
        "the embedded database was stopped"
    );
}

/// Steps that need only what every server has; they must pass, not be skipped.
const CORE_STEPS: &[&str] = &[
    "sign in with the token",
    "the map draws each frame in its band's colour and the legend shows all four",
    "the page loads nothing from outside the server (works offline)",
    "clicking a red point opens its panel with the overlay image",
    "the band filter hides the other bands",
    "a drawn polygon gets the frames inside it",
    "a drawn rectangle gets statistics equal to the frames inside it",
    "exported GeoJSON and CSV are what is selected",
    "the histogram shows one series per charted evaluation",
    "two evaluations side by side on synced maps",
    "the models × drives table marks the best model per drive",
    "the colour-blind palette recolours the map and the legend",
    "the map fits the evaluation: every frame in view and clear of the legend and status",
    "the overlay enlarges on click to its own size and closes again",
    "a viewer sees no upload box or Start button; a refused upload names the role",
];

/// Steps that need a route (e2e.mjs reads the server's OpenAPI document): outside CI one may
/// be skipped, saying which route is missing; under CI each must pass like the core steps.
const ROUTE_STEPS: &[&str] = &[
    "the region statistics equal the API's",
    "the difference map has cells",
    "a recording's conditions and tags are edited on the page",
    "a drive uploads through the file input with a progress bar to 100 %",
    "an evaluation starts from the page and its progress reaches the end",
    "the start form samples frames every 2 m: rows are the kept frames, one per 2 m travelled",
    "the UTC/local toggle shifts the frame panel's time by the recording's offset and is kept",
    "every 2 m from the start form on a drive with a 10 s stop: frames 2 m apart, one in the stop",
    "bad compare input clears the old cells and says why",
    "after a reload, Compare defaults to two evaluations of one drive",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The lines of `stderr` that are log lines at INFO or WARN (the admin commands print none).
fn log_lines(stderr: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(stderr)
        .lines()
        .filter(|l| l.contains("INFO") || l.contains("WARN"))
        .map(str::to_owned)
        .collect()
}

#[test]
fn token_commands_print_their_output_and_no_log_lines() {
    if let Some(why) = missing_postgis() {
        skip_or_fail(why);
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let data = tmp.path().join("data");
    // As a user runs them: no RUST_LOG, the embedded database started (and migrated) by each.
    let token = |args: &[&str]| {
        roadtruth()
            .env_remove("RUST_LOG")
            .env_remove("DATABASE_URL")
            .arg("token")
            .args(args)
            .arg("--data-dir")
            .arg(&data)
            .output()
            .expect("token runs")
    };
    let created = token(&["create", "--role", "viewer", "--name", "ci"]);
    let stderr = String::from_utf8_lossy(&created.stderr);
    assert!(created.status.success(), "{stderr}");
    assert_eq!(log_lines(&created.stderr), Vec::<String>::new(), "{stderr}");
    let stdout = String::from_utf8(created.stdout).expect("utf-8");
    assert_eq!(stdout.lines().count(), 1, "only the token: {stdout:?}");
    assert!(
        !stdout.trim().is_empty() && !stdout.trim().contains(' '),
        "{stdout:?}"
    );

    let listed = token(&["list"]);
    let stderr = String::from_utf8_lossy(&listed.stderr);
    assert!(listed.status.success(), "{stderr}");
    assert_eq!(log_lines(&listed.stderr), Vec::<String>::new(), "{stderr}");
    let stdout = String::from_utf8(listed.stdout).expect("utf-8");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 2, "a header and the token: {stdout}");
    assert!(
        lines[0].starts_with("id ") && lines[1].contains("viewer"),
        "{stdout}"
    );
    let id = lines[1].split_whitespace().next().expect("an id");

    let revoked = token(&["revoke", id]);
    let stderr = String::from_utf8_lossy(&revoked.stderr);
    assert!(revoked.status.success(), "{stderr}");
    assert_eq!(log_lines(&revoked.stderr), Vec::<String>::new(), "{stderr}");
    assert_eq!(
        String::from_utf8_lossy(&revoked.stdout),
        format!("revoked {id}\n")
    );

    // Asked for, the service's log says what it did in words, without Rust's debug values or
    // the migrations' notices.
    let verbose = roadtruth()
        .env("RUST_LOG", "info")
        .env_remove("DATABASE_URL")
        .args(["token", "list", "--data-dir"])
        .arg(&data)
        .output()
        .expect("token runs");
    let stderr = String::from_utf8_lossy(&verbose.stderr);
    assert!(verbose.status.success(), "{stderr}");
    assert!(stderr.contains("PostgreSQL started"), "{stderr}");
    assert!(!stderr.contains("Some("), "{stderr}");
    assert!(!stderr.contains("_sqlx_migrations"), "{stderr}");
    assert!(!stderr.contains("WARN"), "{stderr}");
}

/// Why the embedded database cannot run here, if it cannot.
fn missing_postgis() -> Option<&'static str> {
    (!Path::new("/usr/share/postgresql/15/extension/postgis.control").exists())
        .then_some("PostGIS is not installed (apt-get install -y postgresql-15-postgis-3)")
}

/// Why the browser test cannot run here, if it cannot.
fn missing_prerequisite() -> Option<String> {
    missing_postgis()
        .map(str::to_owned)
        .or_else(|| missing_browser(&root()))
}

#[test]
fn the_dashboard_shows_the_demo_drives_by_band_in_a_real_browser() {
    if let Some(why) = missing_prerequisite() {
        skip_or_fail(why);
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .expect("chmod");
    // A drive of its own to upload (another seed than the demo's, so not stored already).
    let drive = simulate(tmp.path(), 4.0, 7);
    // A drive with a 10 s stop, for `every_m` from the start form, and its exact trajectory.
    let (stop_drive, stop_truth) = stop_drive(tmp.path());
    let (demo, address, token) =
        start_demo(&tmp.path().join("data"), &tmp.path().join("demo.log"), 10);
    let url = format!("http://{address}");
    // A viewer token of the same server, for the steps that check what a viewer sees.
    let viewer = roadtruth()
        .env_remove("RUST_LOG")
        .env_remove("DATABASE_URL")
        .args(["token", "create", "--role", "viewer", "--data-dir"])
        .arg(tmp.path().join("data"))
        .output()
        .expect("token create runs");
    let stderr = String::from_utf8_lossy(&viewer.stderr);
    assert!(viewer.status.success(), "{stderr}");
    assert_eq!(log_lines(&viewer.stderr), Vec::<String>::new(), "{stderr}");
    let viewer = String::from_utf8(viewer.stdout).expect("utf-8");
    assert_eq!(viewer.lines().count(), 1, "only the token: {viewer:?}");
    let viewer = viewer.trim().to_owned();

    let out = tmp.path().join("e2e");
    let run = Command::new("node")
        .arg(root().join("web/tests/e2e.mjs"))
        .args([&url, &token])
        .arg(&out)
        .arg(&drive)
        .env("CHROMIUM", chromium())
        .env("ROADTRUTH_VIEWER_TOKEN", &viewer)
        .env("ROADTRUTH_STOP_DRIVE", &stop_drive)
        .env("ROADTRUTH_STOP_TRUTH", &stop_truth)
        .current_dir(root().join("web"))
        .status()
        .expect("node runs");
    stop(demo);

    // The screenshots, for a person to look at (not committed).
    let review = root().join("screenshots-review");
    if std::fs::create_dir_all(&review).is_ok()
        && let Ok(entries) = std::fs::read_dir(&out)
    {
        for entry in entries.flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "png" || e == "json") {
                let _ = std::fs::copy(&path, review.join(entry.file_name()));
            }
        }
    }

    let results: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("results.json")).expect("the script wrote its results"),
    )
    .expect("results.json is JSON");
    let steps = results["steps"].as_array().expect("steps");
    for s in steps {
        eprintln!(
            "{:>7}  {}  {}",
            s["status"].as_str().unwrap_or("?"),
            s["name"].as_str().unwrap_or("?"),
            s["detail"]
        );
    }
    eprintln!("performance: {}", results["perf"]);
    let status_of = |name: &str| {
        steps
            .iter()
            .find(|s| s["name"] == name)
            .and_then(|s| s["status"].as_str())
            .unwrap_or("absent")
            .to_owned()
    };
    for name in CORE_STEPS {
        assert_eq!(status_of(name), "passed", "step {name:?}");
    }
    for name in ROUTE_STEPS {
        let status = status_of(name);
        if support::skip::under_ci() {
            assert_eq!(status, "passed", "step {name:?} (CI requires every step)");
        } else {
            assert!(
                status == "passed" || status == "skipped",
                "step {name:?}: {status}"
            );
        }
    }
    let failed: Vec<_> = steps.iter().filter(|s| s["status"] == "failed").collect();
    assert!(failed.is_empty(), "failed steps: {failed:#?}");
    assert!(run.success(), "e2e.mjs exited with {run}");
}
