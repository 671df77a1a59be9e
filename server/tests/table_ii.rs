//! The paper's Table II on simulated drives: four drives of the campus loop in the weeks of the
//! paper (winter in Sydney): three at its start times (09:19, 11:01, 14:14), when long shadows
//! lie on the road, and one at dusk (16:58, the sun 2° up: no strong shadow, but glare and the
//! washed-out exit of the car park). Each is evaluated offline (`roadtruth-evaluate`) with two
//! label models that fail in documented ways — `shadow_blind` misses road in strong shadow,
//! `overexposure_blind` misses saturated road — and stored as the worker stores them. The
//! table's best model per row follows the light: the model that misses the larger share of the
//! road, by the simulator's own count, loses the row.
//!
//! The same drives check frames.csv: the server's export of an evaluation is byte for byte
//! the offline `frames.csv` of that evaluation.

#![allow(
    clippy::print_stdout,
    reason = "reports the per-drive means it asserts on"
)]

mod common;

use std::path::Path;

use common::{Api, model};
use roadtruth_evaluate::{EvalOptions, Event, evaluate};
use roadtruth_simulator::drive::{DriveSummary, Params as SimParams, write_drive};
use roadtruth_simulator::geo::parse_iso8601;
use roadtruth_simulator::output::Format;
use roadtruth_store::{FrameRow, NewEvaluation, NewRecording, Store};
use serde_json::json;
use sqlx::PgPool;
use uuid::Uuid;

const SHADOW_BLIND: &str = "/segmentation/shadow_blind";
const OVEREXPOSURE_BLIND: &str = "/segmentation/overexposure_blind";

/// The drives: the paper's weeks 12, 14 and 17 (June–July) at its start times, and week 18 at
/// dusk. (Measured with these parameters, road in strong shadow: 0.69, 0.27, 0.38 and 0 of the
/// road per frame; saturated road: 0.006, 0.006, 0.004 and 0.006.)
const DRIVES: [(&str, &str); 4] = [
    ("week:12", "2026-06-16T09:19:00+10:00"),
    ("week:14", "2026-06-30T11:01:00+10:00"),
    ("week:17", "2026-07-21T14:14:00+10:00"),
    ("week:18", "2026-07-28T16:58:00+10:00"),
];

/// A drive short enough for CI yet long enough to pass the car park (a dark roof, then a
/// washed-out second) and to turn towards and away from the sun.
fn sim_params(start: &str) -> SimParams {
    SimParams {
        seconds: 40.0,
        start_unix_ns: parse_iso8601(start).expect("start time"),
        width: 480,
        height: 302,
        camera_hz: 2.5,
        ..SimParams::default()
    }
}

/// The road pixels the simulator knows to be in strong shadow and saturated, per frame, as
/// mean fractions of the drive's road pixels: what each model misses.
fn failure_measures(summary: &DriveSummary) -> (f64, f64) {
    (summary.mean_shadowed_road, summary.mean_overexposed_road)
}

/// Evaluates `model` offline into `out`, returning the frame rows as the worker writes them.
fn evaluate_offline(drive: &Path, model: &str, out: &Path) -> Vec<FrameRow> {
    let mut options = EvalOptions::new(format!("label-topic:{model}").parse().expect("model"));
    options.out_dir = Some(out.to_owned());
    let mut rows = Vec::new();
    evaluate(drive, &options, &mut |event| {
        if let Event::Frame { record, .. } = event {
            rows.push(
                record
                    .fields()
                    .into_iter()
                    .map(|(k, v)| (k.to_owned(), v))
                    .collect::<FrameRow>(),
            );
        }
    })
    .expect("evaluated");
    rows
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn table_ii_of_four_simulated_drives_follows_the_light(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let dir = tempfile::tempdir().expect("temp dir");
    let shadow = model(&store, SHADOW_BLIND).await;
    let exposure = model(&store, OVEREXPOSURE_BLIND).await;
    let mut measures = Vec::new();
    let mut csv_checked = None;
    // Per drive: (shadow_blind's evaluation, overexposure_blind's).
    let mut pairs: Vec<[Uuid; 2]> = Vec::new();
    for (n, (tag, start)) in DRIVES.iter().enumerate() {
        let drive = dir.path().join(format!("drive-{n}.mcap"));
        let params = sim_params(start);
        let summary = write_drive(&params, &drive, Format::Mcap, &mut |_| {}).expect("simulated");
        measures.push(failure_measures(&summary));
        let (recording, _) = store
            .add_recording(&NewRecording {
                name: format!("drive {n} {start}"),
                size_bytes: 1,
                sha256: roadtruth_store::sha256_hex(start.as_bytes()),
                object_key: format!("recordings/{n}"),
                is_folder: false,
                tags: vec![(*tag).to_owned(), "simulated".into()],
                owner: None,
            })
            .await
            .expect("recording");
        sqlx::query("UPDATE recordings SET start_time = $2 WHERE id = $1")
            .bind(recording.id)
            .bind(chrono::DateTime::from_timestamp_nanos(params.start_unix_ns))
            .execute(&pool)
            .await
            .expect("start time");
        let mut pair = Vec::new();
        for (m, topic) in [(shadow, SHADOW_BLIND), (exposure, OVEREXPOSURE_BLIND)] {
            let out = dir.path().join(format!(
                "eval-{n}-{}",
                topic.rsplit('/').next().unwrap_or("m")
            ));
            let rows = evaluate_offline(&drive, topic, &out);
            let (evaluation, _) = store
                .add_evaluation(&NewEvaluation {
                    recording_id: recording.id,
                    model_id: m,
                    params: json!({}),
                    params_hash: "default".into(),
                })
                .await
                .expect("evaluation");
            for batch in rows.chunks(200) {
                store
                    .write_frames(evaluation.id, batch)
                    .await
                    .expect("frames");
            }
            sqlx::query(
                "UPDATE evaluations SET status = 'succeeded', finished_at = now() WHERE id = $1",
            )
            .bind(evaluation.id)
            .execute(&pool)
            .await
            .expect("succeeded");
            if csv_checked.is_none() {
                csv_checked = Some((evaluation.id, out.join("frames.csv")));
            }
            pair.push(evaluation.id);
        }
        pairs.push([pair[0], pair[1]]);
    }
    let api = Api::new(store).await;

    // frames.csv from the service is the offline file, byte for byte.
    let (evaluation, offline) = csv_checked.expect("an evaluation");
    let served = api
        .get(&format!("/api/v1/evaluations/{evaluation}/frames.csv"))
        .await;
    let offline = std::fs::read(&offline).expect("offline frames.csv");
    assert_eq!(
        String::from_utf8_lossy(&served.body),
        String::from_utf8_lossy(&offline),
        "the served frames.csv differs from the offline one"
    );

    let table = api
        .get(&format!(
            "/api/v1/comparisons/table?models={shadow},{exposure}&tag=simulated&utc_offset=%2B10:00"
        ))
        .await
        .ok();
    let rows = table["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), DRIVES.len());
    let mut winners = Vec::new();
    for (row, (shadowed, overexposed)) in rows.iter().zip(&measures) {
        let mean = |k: usize| {
            row["cells"][k]["mean_validation_pct"]
                .as_f64()
                .unwrap_or(f64::NAN)
        };
        let (shadow_mean, exposure_mean) = (mean(0), mean(1));
        println!(
            "{} {} {}: shadow_blind {shadow_mean:.2} %, overexposure_blind {exposure_mean:.2} %; \
             simulator: road in strong shadow {:.4}, saturated road {:.4}; measured: {}",
            row["date"], row["start_time"], row["tags"], shadowed, overexposed, row["measured"]
        );
        let best: Vec<Uuid> = row["best"]
            .as_array()
            .expect("best")
            .iter()
            .filter_map(|b| b.as_str()?.parse().ok())
            .collect();
        let expected = if shadow_mean > exposure_mean {
            shadow
        } else {
            exposure
        };
        assert_eq!(best, [expected], "the best of the row is its highest mean");
        // Every cell carries its interval and effective n; a cell is below the best only when
        // its interval lies wholly below the best's.
        let interval = |k: usize| {
            let ci = &row["cells"][k]["mean_validation_pct_ci"];
            (
                ci["lower"].as_f64().expect("lower"),
                ci["upper"].as_f64().expect("upper"),
            )
        };
        for k in 0..2 {
            let (lower, upper) = interval(k);
            let cell = &row["cells"][k];
            let effective = cell["effective_frames"].as_f64().expect("effective n");
            let scored = cell["frames_scored"].as_f64().expect("scored");
            assert!(lower <= mean(k) && mean(k) <= upper, "{cell}");
            assert!((1.0..=scored).contains(&effective), "{cell}");
        }
        let (b, other) = if expected == shadow { (0, 1) } else { (1, 0) };
        assert_eq!(
            row["cells"][other]["below_best"],
            json!(interval(other).1 < interval(b).0),
            "{row}"
        );
        assert_eq!(row["cells"][0]["best"], json!(expected == shadow));
        // The model that misses more of the road loses the row.
        let implied = if shadowed > overexposed {
            exposure
        } else {
            shadow
        };
        assert_eq!(
            expected, implied,
            "{}: road in strong shadow {shadowed:.4}, saturated road {overexposed:.4}, \
             shadow_blind {shadow_mean:.2} %, overexposure_blind {exposure_mean:.2} %",
            row["name"]
        );
        winners.push(expected);
    }
    // The light decides: the model that fails in shadow loses the drive with the most road in
    // shadow, the one that fails on saturated road the drive with the most saturation.
    let most = |key: fn(&(f64, f64)) -> f64| {
        (0..measures.len())
            .max_by(|&a, &b| key(&measures[a]).total_cmp(&key(&measures[b])))
            .expect("drives")
    };
    assert_eq!(winners[most(|m| m.0)], exposure, "{measures:?}");
    assert_eq!(winners[most(|m| m.1)], shadow, "{measures:?}");
    assert!(
        winners.contains(&shadow) && winners.contains(&exposure),
        "{winners:?}"
    );

    // Frame by frame on the drive with the most road in strong shadow: overexposure_blind
    // (b) against shadow_blind (a) is better overall and in the strong shadow class.
    let shadiest = most(|m| m.0);
    let [a, b] = pairs[shadiest];
    let compared = api
        .get(&format!(
            "/api/v1/compare?evaluations={a},{b}&bbox=151.0,-34.0,151.4,-33.7&cell_m=1000"
        ))
        .await
        .ok();
    let paired = &compared["paired"];
    println!("paired, {}: {}", DRIVES[shadiest].0, paired["overall"]);
    for (class, d) in paired["by_condition"].as_object().expect("classes") {
        println!("  {class}: {d}");
    }
    assert_eq!(paired["overall"]["verdict"], json!("better"), "{paired}");
    assert_eq!(
        paired["by_condition"]["shadow_class=strong"]["verdict"],
        json!("better"),
        "{paired}"
    );
    let ci = &paired["overall"]["ci"];
    assert!(ci["lower"].as_f64().expect("lower") > 0.0, "{paired}");
    assert!(
        compared["cells"]["features"]
            .as_array()
            .expect("cells")
            .iter()
            .any(|c| c["properties"]["verdict"].is_string()),
        "cells carry their verdicts"
    );
}
