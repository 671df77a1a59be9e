//! The live server against its own OpenAPI document: Schemathesis (PyPI, pinned in
//! `scripts/requirements.txt`) generates requests for every operation — valid ones and broken
//! ones — and checks that none gets a 5xx and that every response (status, content type, body)
//! is what the document says. The server is `roadtruth demo` (embedded database, a simulated
//! drive evaluated with two models), so the ids it finds lead to real rows.
#![allow(clippy::print_stderr, reason = "tests print what they measured")]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::skip::skip_or_fail;
use support::{get, start_demo, stop};

mod support;

/// The least number of generated requests the run must make.
const MIN_REQUESTS: u64 = 1000;

fn venv_bin(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(".venv/bin")
        .join(name)
}

/// Counts the requests of a Schemathesis NDJSON event log: one per `ScenarioFinished`
/// recorder interaction (what the run actually sent).
fn count_requests(ndjson: &Path) -> (u64, u64) {
    let text = std::fs::read_to_string(ndjson).expect("ndjson report");
    let (mut requests, mut server_errors) = (0u64, 0u64);
    for line in text.lines() {
        let Ok(event) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let Some(finished) = event.get("ScenarioFinished") else {
            continue;
        };
        let Some(interactions) = finished["recorder"]["interactions"].as_object() else {
            continue;
        };
        for interaction in interactions.values() {
            if let Some(status) = interaction["response"]["status_code"].as_u64() {
                requests += 1;
                if status >= 500 {
                    server_errors += 1;
                }
            }
        }
    }
    (requests, server_errors)
}

#[test]
fn schemathesis_finds_no_server_error_and_no_response_outside_the_document() {
    if !Path::new("/usr/share/postgresql/15/extension/postgis.control").exists() {
        skip_or_fail("PostGIS is not installed (apt-get install -y postgresql-15-postgis-3)");
        return;
    }
    let schemathesis = venv_bin("schemathesis");
    if !schemathesis.is_file() {
        skip_or_fail(format_args!(
            "{} is absent (make setup installs scripts/requirements.txt)",
            schemathesis.display()
        ));
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::set_permissions(
        tmp.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .expect("chmod");
    let data = tmp.path().join("data");
    let (demo, address, token) = start_demo(&data, &tmp.path().join("demo.log"), 6);
    let start = Instant::now();
    loop {
        let (status, text) = get(&address, "/api/v1/evaluations", Some(&token));
        assert_eq!(status, 200, "{text}");
        let body: serde_json::Value = serde_json::from_str(&text).expect("json");
        let items = body["items"].as_array().map_or(&[][..], Vec::as_slice);
        if items.len() == 2 && items.iter().all(|e| e["status"] == "succeeded") {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_mins(10),
            "the demo's evaluations did not finish: {text}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let (status, document) = get(&address, "/api/v1/openapi.json", Some(&token));
    assert_eq!(status, 200);
    let schema = tmp.path().join("openapi.json");
    std::fs::write(&schema, document).expect("schema");
    let report = tmp.path().join("events.ndjson");

    let run = Command::new(&schemathesis)
        .arg("run")
        .arg(&schema)
        .args(["--url", &format!("http://{address}")])
        .args(["--header", &format!("Authorization: Bearer {token}")])
        .args([
            "--checks",
            "not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance,response_headers_conformance",
            "--max-examples",
            "60",
            "--seed",
            "20261221",
            "--workers",
            "2",
            "--generation-database",
            "none",
            "--request-timeout",
            "30",
            "--no-color",
            "--report",
            "ndjson",
            "--report-ndjson-path",
        ])
        .arg(&report)
        // tests/schemathesis_hooks.py: bytes for tus PATCH bodies (application/offset+octet-stream).
        .env("SCHEMATHESIS_HOOKS", "schemathesis_hooks")
        .env("PYTHONPATH", concat!(env!("CARGO_MANIFEST_DIR"), "/tests"))
        // Its cache and reports go to the temp dir, not the checkout.
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("schemathesis runs");
    let out = String::from_utf8_lossy(&run.stdout);
    let (requests, server_errors) = count_requests(&report);
    eprintln!("schemathesis: {requests} requests, {server_errors} with a 5xx");
    eprintln!(
        "{}",
        out.lines()
            .rev()
            .take(25)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join("\n")
    );
    stop(demo);
    assert!(
        run.status.success(),
        "schemathesis failed:\n{out}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(server_errors, 0);
    assert!(
        requests >= MIN_REQUESTS,
        "only {requests} requests were generated (want ≥ {MIN_REQUESTS})"
    );
}
