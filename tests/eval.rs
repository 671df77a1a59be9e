//! End-to-end tests of `roadtruth eval`: a simulated drive scored by the binary, its files
//! read back as a script or QGIS would, and the `--fail-under` gate (on the mean or on its
//! interval's lower bound).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn roadtruth() -> Command {
    Command::new(env!("CARGO_BIN_EXE_roadtruth"))
}

/// Runs a command that must succeed; its stderr is the failure message.
fn succeed(command: &mut Command) -> std::process::Output {
    let out = command.output().expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn simulate(dir: &Path) -> std::path::PathBuf {
    let drive = dir.join("drive.mcap");
    succeed(
        roadtruth()
            .args([
                "simulate",
                "--seconds",
                "6",
                "--width",
                "480",
                "--height",
                "302",
                "--out",
            ])
            .arg(&drive),
    );
    drive
}

#[test]
fn eval_writes_frames_summary_geojson_and_overlays_and_gates_on_the_mean() {
    let dir = tempfile::tempdir().expect("tempdir");
    let drive = simulate(dir.path());
    let results = dir.path().join("results");
    let out = succeed(
        roadtruth()
            .arg("eval")
            .arg(&drive)
            .args([
                "--model",
                "label-topic:/segmentation/truth",
                "--overlay-every",
                "5",
                "--json",
                "--out",
            ])
            .arg(&results),
    );
    let printed: Value = serde_json::from_slice(&out.stdout).expect("json summary on stdout");

    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(results.join("summary.json")).expect("summary"),
    )
    .expect("json");
    assert_eq!(summary, printed);
    for key in [
        "frames_total",
        "frames_scored",
        "mean_validation_pct",
        "median_validation_pct",
        "p10_validation_pct",
        "band_counts",
        "unscored_by_reason",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    let total = summary["frames_total"].as_u64().expect("count");
    assert_eq!(total, 30, "6 s at 5 Hz");
    assert!(summary["frames_scored"].as_u64().expect("count") >= 28);
    assert!(summary["mean_validation_pct"].as_f64().expect("mean") > 99.0);
    let bands: u64 = (1..=4)
        .map(|b| {
            summary["band_counts"][b.to_string()]
                .as_u64()
                .expect("band")
        })
        .sum();
    assert_eq!(bands, summary["frames_scored"].as_u64().expect("count"));
    assert_eq!(summary["histogram"].as_array().expect("bins").len(), 100);
    // The mean's interval holds the mean, and the frames are worth at most their number.
    let mean = summary["mean_validation_pct"].as_f64().expect("mean");
    let ci = &summary["mean_validation_pct_ci"];
    let (lower, upper) = (
        ci["lower"].as_f64().expect("lower"),
        ci["upper"].as_f64().expect("upper"),
    );
    assert!(lower <= mean && mean <= upper, "{ci}");
    let effective = summary["effective_frames"].as_f64().expect("effective n");
    let scored = summary["frames_scored"].as_f64().expect("count");
    assert!((1.0..=scored).contains(&effective), "{effective}");

    let csv = std::fs::read_to_string(results.join("frames.csv")).expect("csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    for col in [
        "frame_index",
        "stamp_ns",
        "lat",
        "lon",
        "position_source",
        "validation_pct",
        "road_precision",
        "road_iou",
        "band",
        "unscored_reason",
    ] {
        assert!(header.contains(&col), "frames.csv lacks {col}");
    }
    assert_eq!(
        lines.clone().count() as u64,
        total,
        "every frame, scored or not"
    );
    let source = header
        .iter()
        .position(|c| *c == "position_source")
        .expect("column");
    let sources: Vec<&str> = lines.filter_map(|l| l.split(',').nth(source)).collect();
    // GNSS at 1 Hz: frames after the last fix are dead-reckoned by odometry.
    let gnss = sources.iter().filter(|s| **s == "gnss").count();
    assert!(
        gnss >= 24
            && sources
                .iter()
                .all(|s| *s == "gnss" || *s == "dead_reckoning"),
        "{sources:?}"
    );

    let geo: Value = serde_json::from_str(
        &std::fs::read_to_string(results.join("frames.geojson")).expect("geojson"),
    )
    .expect("json");
    assert_eq!(geo["type"], "FeatureCollection");
    let features = geo["features"].as_array().expect("features");
    assert_eq!(features.len() as u64, total);
    let first = &features[0];
    assert_eq!(first["geometry"]["type"], "Point");
    let lon = first["geometry"]["coordinates"][0].as_f64().expect("lon");
    let lat = first["geometry"]["coordinates"][1].as_f64().expect("lat");
    assert!(
        (lat + 33.888).abs() < 0.01 && (lon - 151.187).abs() < 0.01,
        "{lat} {lon}"
    );
    assert!(first["properties"]["validation_pct"].is_number());

    let overlays = std::fs::read_dir(results.join("overlays"))
        .expect("overlays")
        .count();
    assert_eq!(overlays, 6, "frames 0, 5, …, 25");
    assert!(!results.join("frames.csv.partial").exists());

    // The shadow-blind model misses road in shadow: the gate fails and says where.
    let gate = roadtruth()
        .arg("eval")
        .arg(&drive)
        .args([
            "--model",
            "label-topic:/segmentation/shadow_blind",
            "--overlay-every",
            "0",
            "--fail-under",
            "99",
            "--out",
        ])
        // A trailing slash, as a shell's completion writes it.
        .arg(format!("{}/", dir.path().join("gate").display()))
        .output()
        .expect("runs");
    assert_eq!(
        gate.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&gate.stderr)
    );
    let err = String::from_utf8_lossy(&gate.stderr);
    assert!(
        err.contains("below --fail-under 99.00") && err.contains("lowest frames"),
        "{err}"
    );
    assert!(
        err.contains("gate/frames.csv") && !err.contains("//"),
        "one slash between the folder and frames.csv: {err}"
    );

    // A threshold between the interval's lower bound and the mean of the shadow-blind model
    // (whose scores vary; the exact model's are all 100 %): the mean passes it, the lower
    // bound does not.
    let blind: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("gate/summary.json")).expect("summary"),
    )
    .expect("json");
    let mean = blind["mean_validation_pct"].as_f64().expect("mean");
    let lower = blind["mean_validation_pct_ci"]["lower"]
        .as_f64()
        .expect("lower");
    assert!(lower < mean, "{}", blind["mean_validation_pct_ci"]);
    let threshold = format!("{:.4}", f64::midpoint(lower, mean));
    let gate = |ci: &str| {
        roadtruth()
            .arg("eval")
            .arg(&drive)
            .args([
                "--model",
                "label-topic:/segmentation/shadow_blind",
                "--overlay-every",
                "0",
                "--fail-under",
                &threshold,
                "--fail-under-ci",
                ci,
                "--out",
            ])
            .arg(dir.path().join(format!("gate-{ci}")))
            .output()
            .expect("runs")
    };
    let on_mean = gate("mean");
    assert_eq!(
        on_mean.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&on_mean.stderr)
    );
    let on_lower = gate("lower");
    assert_eq!(on_lower.status.code(), Some(1));
    let err = String::from_utf8_lossy(&on_lower.stderr);
    assert!(
        err.contains("lower bound") && err.contains("effective frames"),
        "{err}"
    );
}

#[test]
fn default_params_print_as_toml_that_reads_back_and_bad_params_are_named() {
    let out = roadtruth()
        .args(["eval", "--print-default-params"])
        .output()
        .expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("utf-8");
    assert!(
        text.contains("[accumulate]")
            && text.contains("past_scans = 20")
            && text.contains("future_scans = 5")
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[walk]\ncurb_height = 0.05\n").expect("write");
    let out = roadtruth()
        .args(["eval", "nowhere.mcap", "--model", "label-topic:/x", "--out"])
        .arg(dir.path().join("o"))
        .arg("--params")
        .arg(&bad)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("curb_height"));
    let out = roadtruth()
        .args(["eval", "nowhere.mcap", "--model", "mystery:thing", "--out"])
        .arg(dir.path().join("o"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("label-topic"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs `eval` on `drive` with `args` and the `--out` folder; returns (exit code, stderr).
fn eval_exit(drive: &Path, model: &str, out: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let run = roadtruth()
        .arg("eval")
        .arg(drive)
        .args(["--model", model, "--overlay-every", "0"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .expect("runs");
    (
        run.status.code(),
        String::from_utf8_lossy(&run.stderr).into_owned(),
    )
}

#[test]
fn a_label_topic_that_is_missing_or_not_class_ids_is_bad_input_naming_the_topics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let drive = simulate(dir.path());
    let out = dir.path().join("out");

    // A typo: exit 2, the missing name, the recording's label-image topics, the nearest one.
    for typo in ["/segmentation/shadowblind", "segmentation/shadow_blind"] {
        let (code, err) = eval_exit(&drive, &format!("label-topic:{typo}"), &out, &[]);
        assert_eq!(code, Some(2), "{typo}: {err}");
        assert!(
            err.contains(&format!("label topic {typo} is not in the recording"))
                && err.contains("/segmentation/truth")
                && err.contains("/segmentation/boundary_noise")
                && err.contains("did you mean /segmentation/shadow_blind?"),
            "{err}"
        );
        assert!(!out.exists(), "nothing written for a run that cannot start");
    }
    // The camera's own rgb8 images are not class ids.
    let (code, err) = eval_exit(&drive, "label-topic:/camera/image_raw", &out, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("not a class-id image topic: rgb8"), "{err}");
    assert!(!out.exists());
}

#[test]
fn eval_out_must_be_a_new_or_empty_folder_unless_forced_and_overlay_every_0_makes_none() {
    let dir = tempfile::tempdir().expect("tempdir");
    let drive = simulate(dir.path());
    let model = "label-topic:/segmentation/truth";

    let file = dir.path().join("a-file");
    std::fs::write(&file, "keep").expect("write");
    let (code, err) = eval_exit(&drive, model, &file, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is a file"), "{err}");
    assert_eq!(err.matches("a-file").count(), 1, "said once: {err}");
    assert_eq!(std::fs::read_to_string(&file).expect("read"), "keep");

    let full = dir.path().join("full");
    std::fs::create_dir(&full).expect("mkdir");
    std::fs::write(full.join("notes.txt"), "mine").expect("write");
    let (code, err) = eval_exit(&drive, model, &full, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("is not empty") && err.contains("--force"),
        "{err}"
    );
    assert!(!full.join("frames.csv").exists());

    let (code, err) = eval_exit(&drive, model, &full, &["--force"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(full.join("frames.csv").exists() && full.join("notes.txt").exists());
    assert!(
        !full.join("overlays").exists(),
        "--overlay-every 0 makes no overlays/"
    );
}

#[cfg(unix)]
#[test]
fn ctrl_c_during_eval_exits_130_removes_partials_and_keeps_earlier_results() {
    let dir = tempfile::tempdir().expect("tempdir");
    let drive = dir.path().join("long.mcap");
    succeed(
        roadtruth()
            .args([
                "simulate",
                "--seconds",
                "20",
                "--width",
                "480",
                "--height",
                "302",
                "--out",
            ])
            .arg(&drive),
    );
    let out = dir.path().join("out");
    let model = "label-topic:/segmentation/truth";
    let (code, err) = eval_exit(&drive, model, &out, &[]);
    assert_eq!(code, Some(0), "{err}");
    let earlier = std::fs::read(out.join("summary.json")).expect("summary");

    let child = roadtruth()
        .arg("eval")
        .arg(&drive)
        .args([
            "--model",
            model,
            "--overlay-every",
            "1",
            "--jobs",
            "1",
            "--force",
        ])
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawns");
    // Interrupt as soon as the run has begun writing its partial files.
    let started = std::time::Instant::now();
    while !out.join("frames.csv.partial").exists() {
        assert!(
            started.elapsed() < std::time::Duration::from_mins(1),
            "no partial file appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success());
    let output = child.wait_with_output().expect("waits");
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted; nothing written"), "{err}");
    let partials: Vec<_> = std::fs::read_dir(&out)
        .expect("dir")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains(".partial"))
        .map(|e| e.file_name())
        .collect();
    assert!(partials.is_empty(), "{partials:?}");
    assert_eq!(
        std::fs::read(out.join("summary.json")).expect("kept"),
        earlier,
        "the earlier complete results stay"
    );
}
