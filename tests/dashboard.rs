//! The map dashboard (SPEC §8) in a real browser: `roadtruth demo` serves the page and two
//! evaluated models, and `web/tests/e2e.mjs` drives headless Chromium through it with
//! Playwright (sign in, the map by band, a frame's panel, a drawn region, charts, compare,
//! exports, an upload and an evaluation). The script writes its steps to `results.json`;
//! this test holds them to "none failed" and the core ones passed. Steps that need a route
//! the server does not have yet are skipped by the script, which says so.
//!
//! Skips with a reason without Chromium (`apt-get install chromium`), Node.js, the built
//! dashboard (`web/dist`) or its packages (`web/node_modules`), or PostGIS.
#![allow(clippy::print_stderr, reason = "tests print why they skip and what the browser saw")]

use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Steps that need only what every server has; they must pass, not be skipped.
const CORE_STEPS: &[&str] = &[
    "sign in with the token",
    "the map shows the frames in the four band colours",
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
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn chromium() -> PathBuf {
    std::env::var_os("CHROMIUM").map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from)
}

/// Why the test cannot run here, if it cannot.
fn missing_prerequisite() -> Option<String> {
    let web = root().join("web");
    if !Path::new("/usr/share/postgresql/15/extension/postgis.control").exists() {
        return Some("PostGIS is not installed (apt-get install -y postgresql-15-postgis-3)".into());
    }
    if !chromium().exists() {
        return Some(format!(
            "{} is absent (apt-get install -y chromium)",
            chromium().display()
        ));
    }
    if Command::new("node").arg("--version").output().is_err() {
        return Some("node is not on PATH (Node.js 20)".into());
    }
    if !web.join("dist/index.html").exists() {
        return Some("web/dist is not built (cd web && npm ci && npm run build)".into());
    }
    if !web.join("node_modules/playwright-core").exists() {
        return Some("web/node_modules has no playwright-core (cd web && npm ci)".into());
    }
    None
}

fn roadtruth() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_roadtruth"));
    c.env("RUST_LOG", "info")
        .env_remove("ROADTRUTH_DATA_DIR")
        .env_remove("ROADTRUTH_BASEMAP_STYLE");
    c
}

/// Ends `child` with SIGTERM (the demo then stops its database cluster), SIGKILL after 20 s.
fn terminate(mut child: Child) {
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

#[test]
fn the_dashboard_shows_the_demo_drives_by_band_in_a_real_browser() {
    if let Some(why) = missing_prerequisite() {
        eprintln!("SKIP: {why}");
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .expect("chmod");
    let drive = tmp.path().join("upload.mcap");
    let simulated = roadtruth()
        .args(["simulate", "--seconds", "4", "--seed", "7", "--out"])
        .arg(&drive)
        .stdout(Stdio::null())
        .status()
        .expect("simulate runs");
    assert!(simulated.success());

    let mut demo = roadtruth()
        .env_remove("DATABASE_URL")
        .args(["demo", "--listen", "127.0.0.1:0", "--seconds", "10", "--data-dir"])
        .arg(tmp.path().join("data"))
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(tmp.path().join("demo.log")).expect("log"))
        .spawn()
        .expect("demo starts");
    let mut lines = std::io::BufReader::new(demo.stdout.take().expect("stdout")).lines();
    let url = lines
        .next()
        .and_then(Result::ok)
        .and_then(|l| l.split_once("http://").map(|(_, a)| format!("http://{}", a.trim())))
        .expect("the demo prints its URL first");
    let token = lines
        .next()
        .and_then(Result::ok)
        .and_then(|l| l.strip_prefix("token: ").map(str::to_owned))
        .expect("the demo prints a token second");

    let out = tmp.path().join("e2e");
    let run = Command::new("node")
        .arg(root().join("web/tests/e2e.mjs"))
        .args([&url, &token])
        .arg(&out)
        .arg(&drive)
        .env("CHROMIUM", chromium())
        .current_dir(root().join("web"))
        .status()
        .expect("node runs");
    terminate(demo);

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
        eprintln!("{:>7}  {}  {}", s["status"].as_str().unwrap_or("?"), s["name"].as_str().unwrap_or("?"), s["detail"]);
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
    let failed: Vec<_> = steps.iter().filter(|s| s["status"] == "failed").collect();
    assert!(failed.is_empty(), "failed steps: {failed:#?}");
    assert!(run.success(), "e2e.mjs exited with {run}");
}
