//! Frames written per second into PostGIS through [`Store::write_frames`], by batch size.
//!
//! Connects to `DATABASE_URL` (a superuser on a throwaway cluster, e.g. the one
//! `scripts/with-test-db.sh` starts), and for every batch size creates the database
//! `bench_frames` afresh (dropping an earlier one), migrates it, stores a recording, a model and
//! an evaluation, and writes `--frames` rows (default 100,000) in batches of that size, one batch
//! after the other as the worker does; then writes the same rows again (the idempotent upsert:
//! every row conflicts and is updated). Rows are built before the clock starts and carry every
//! column of [`FRAME_FIELDS`] with values like those of a simulated drive (a scored frame's
//! counts, conditions, a GNSS position moving along a road, an overlay key; every 40th frame
//! unscored), so the time is the store's: JSON encoding of the batch, the round trip,
//! `jsonb_to_recordset`, the point geometry, the primary key, GiST and two b-tree indexes.
//!
//! Prints a table and, with `--json`, one JSON line per batch size.
//!
//! `scripts/with-test-db.sh cargo run --release -p roadtruth-worker --example bench_frames --
//! [--frames N] [--batches 1,50,200,1000] [--json]`
#![allow(
    clippy::print_stdout,
    clippy::print_stderr,
    reason = "reports its measurements"
)]

use std::time::Instant;

use roadtruth_store::frames::FRAME_FIELDS;
use roadtruth_store::{FrameRow, ModelKind, NewEvaluation, NewModel, NewRecording, Store};
use roadtruth_worker::evaluate::overlay_key;
use serde_json::{Value, json};
use sqlx::postgres::{PgConnectOptions, PgPoolOptions};
use uuid::Uuid;

/// The benchmark's own database, created afresh for every batch size.
const DATABASE: &str = "bench_frames";

type Error = Box<dyn std::error::Error>;

struct Args {
    frames: u64,
    batches: Vec<usize>,
    json: bool,
}

fn parse_args() -> Result<Args, Error> {
    let mut args = std::env::args().skip(1);
    let mut parsed = Args {
        frames: 100_000,
        batches: vec![1, 50, 200, 1000],
        json: false,
    };
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--frames" => parsed.frames = args.next().ok_or("--frames needs N")?.parse()?,
            "--batches" => {
                parsed.batches = args
                    .next()
                    .ok_or("--batches needs a list such as 1,50,200")?
                    .split(',')
                    .map(|b| b.trim().parse::<usize>().map(|b| b.max(1)))
                    .collect::<Result<_, _>>()?;
            }
            "--json" => parsed.json = true,
            _ => {
                return Err(format!(
                    "unexpected argument {arg}; usage: bench_frames [--frames N] \
                     [--batches 1,50,200,1000] [--json]"
                )
                .into());
            }
        }
    }
    Ok(parsed)
}

/// One batch size's result.
struct Run {
    batch: usize,
    insert: Timed,
    rewrite: Timed,
    rows: u64,
    load: String,
}

/// Wall time of one pass, and the CPU it took in this process and in the server's backends.
#[derive(Debug, Clone, Copy)]
struct Timed {
    seconds: f64,
    client_cpu_s: f64,
    server_cpu_s: f64,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Result<(), Error> {
    let args = parse_args()?;
    let url = std::env::var("DATABASE_URL")
        .map_err(|_| "DATABASE_URL is not set (run under scripts/with-test-db.sh)")?;
    let admin_options: PgConnectOptions = url.parse()?;
    let admin = PgPoolOptions::new()
        .max_connections(1)
        .connect_with(admin_options.clone())
        .await?;

    let mut runs = Vec::new();
    for &batch in &args.batches {
        sqlx::query("DROP DATABASE IF EXISTS bench_frames WITH (FORCE)")
            .execute(&admin)
            .await?;
        sqlx::query("CREATE DATABASE bench_frames")
            .execute(&admin)
            .await?;
        let pool = PgPoolOptions::new()
            .max_connections(2)
            .connect_with(admin_options.clone().database(DATABASE))
            .await?;
        let store = Store::from_pool(pool);
        store.migrate().await?;
        let evaluation = evaluation(&store).await?;
        let rows: Vec<FrameRow> = (0..args.frames).map(|i| row(evaluation, i)).collect();
        if let Some(missing) = FRAME_FIELDS
            .iter()
            .find(|f| rows.first().is_some_and(|r| !r.contains_key(**f)))
        {
            return Err(format!("the benchmark's rows lack the column {missing}").into());
        }

        let load = load_average();
        let insert = write_all(&store, evaluation, &rows, batch).await?;
        let rewrite = write_all(&store, evaluation, &rows, batch).await?;
        let stored = store.frame_count(evaluation).await?;
        if u64::try_from(stored).ok() != Some(args.frames) {
            return Err(format!("{stored} frames stored, {} written", args.frames).into());
        }
        let run = Run {
            batch,
            insert,
            rewrite,
            rows: args.frames,
            load,
        };
        eprintln!(
            "bench_frames: batch {batch}: insert {:.0} frames/s, rewrite {:.0} frames/s",
            run.rows as f64 / insert.seconds,
            run.rows as f64 / rewrite.seconds
        );
        if args.json {
            println!(
                "{}",
                json!({
                    "batch": run.batch,
                    "frames": run.rows,
                    "insert_s": insert.seconds,
                    "insert_frames_per_s": run.rows as f64 / insert.seconds,
                    "insert_client_cpu_s": insert.client_cpu_s,
                    "insert_server_cpu_s": insert.server_cpu_s,
                    "rewrite_s": rewrite.seconds,
                    "rewrite_frames_per_s": run.rows as f64 / rewrite.seconds,
                    "rewrite_client_cpu_s": rewrite.client_cpu_s,
                    "rewrite_server_cpu_s": rewrite.server_cpu_s,
                    "load_average": run.load,
                })
            );
        }
        runs.push(run);
        store.pool().close().await;
    }
    sqlx::query("DROP DATABASE IF EXISTS bench_frames WITH (FORCE)")
        .execute(&admin)
        .await?;

    println!(
        "| batch | frames | insert s | insert frames/s | CPU s client / server | rewrite s | \
         rewrite frames/s | CPU s client / server | load average at start |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    for r in &runs {
        println!(
            "| {} | {} | {:.2} | {:.0} | {:.1} / {:.1} | {:.2} | {:.0} | {:.1} / {:.1} | {} |",
            r.batch,
            r.rows,
            r.insert.seconds,
            r.rows as f64 / r.insert.seconds,
            r.insert.client_cpu_s,
            r.insert.server_cpu_s,
            r.rewrite.seconds,
            r.rows as f64 / r.rewrite.seconds,
            r.rewrite.client_cpu_s,
            r.rewrite.server_cpu_s,
            r.load
        );
    }
    Ok(())
}

/// Writes `rows` in consecutive batches of `batch`; returns the time and CPU taken.
async fn write_all(
    store: &Store,
    evaluation: Uuid,
    rows: &[FrameRow],
    batch: usize,
) -> Result<Timed, Error> {
    // The backends connected now; one the pool opens later counts from zero.
    let backends_before = server_cpu(store).await?;
    let client_before = cpu_s("self");
    let start = Instant::now();
    let mut written = 0u64;
    for chunk in rows.chunks(batch) {
        written += store.write_frames(evaluation, chunk).await?;
    }
    let seconds = start.elapsed().as_secs_f64();
    let client_cpu_s = cpu_s("self") - client_before;
    let server_cpu_s = server_cpu(store)
        .await?
        .iter()
        .map(|(pid, after)| {
            after
                - backends_before
                    .iter()
                    .find(|(p, _)| p == pid)
                    .map_or(0.0, |(_, before)| *before)
        })
        .sum();
    if written != rows.len() as u64 {
        return Err(format!("{written} rows affected, {} written", rows.len()).into());
    }
    Ok(Timed {
        seconds,
        client_cpu_s,
        server_cpu_s,
    })
}

/// CPU seconds so far of every server backend connected to the benchmark's database, by pid
/// (read from `/proc`, so the server must run on this machine).
async fn server_cpu(store: &Store) -> Result<Vec<(i32, f64)>, Error> {
    let pids: Vec<i32> = sqlx::query_scalar(
        "SELECT pid FROM pg_stat_activity WHERE datname = current_database() ORDER BY pid",
    )
    .fetch_all(store.pool())
    .await?;
    Ok(pids
        .into_iter()
        .map(|pid| (pid, cpu_s(&pid.to_string())))
        .collect())
}

/// User + system CPU seconds of process `pid` (`self` for this one); 0 when it is gone.
fn cpu_s(pid: &str) -> f64 {
    // Fields 14 and 15 of /proc/PID/stat, counted after the parenthesised command name.
    let ticks = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|stat| {
            let rest = stat.rsplit_once(')')?.1.to_owned();
            let fields: Vec<&str> = rest.split_whitespace().collect();
            Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
        })
        .unwrap_or(0);
    // USER_HZ is 100 on Linux (sysconf(_SC_CLK_TCK)); the shell script reads it with getconf.
    ticks as f64 / 100.0
}

/// A recording, the label-topic model and an evaluation of the one with the other.
async fn evaluation(store: &Store) -> Result<Uuid, Error> {
    let (recording, _) = store
        .add_recording(&NewRecording {
            name: "drive.mcap".to_owned(),
            size_bytes: 1_048_576_000,
            sha256: roadtruth_store::sha256_hex(b"bench_frames drive"),
            object_key: "recordings/bench/drive.mcap".to_owned(),
            is_folder: false,
            tags: vec!["bench".into()],
            owner: None,
        })
        .await?;
    let (model, _) = store
        .add_model(&NewModel {
            name: "/segmentation/truth".to_owned(),
            kind: ModelKind::LabelTopic,
            identity: "/segmentation/truth".to_owned(),
            manifest: None,
            object_key: None,
            sha256: None,
        })
        .await?;
    let (evaluation, _) = store
        .add_evaluation(&NewEvaluation {
            recording_id: recording.id,
            model_id: model.id,
            params: json!({"score": {"band_thresholds": [95, 90, 85]}}),
            params_hash: "bench".into(),
        })
        .await?;
    Ok(evaluation.id)
}

/// A deterministic number in [0, 1) for frame `i` and field `salt` (splitmix64).
fn noise(i: u64, salt: u64) -> f64 {
    let mut z = i
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(salt.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Frame `i` of a 5 Hz drive at 10 m/s heading north-east, with the fields `frame_row` gives.
fn row(evaluation: Uuid, i: u64) -> FrameRow {
    let t = i as f64 / 5.0;
    let heading = 45.0 + 10.0 * (t / 60.0).sin();
    let lat = 48.137_154 + t * 10.0 * heading.to_radians().cos() / 111_320.0;
    let lon = 11.576_124 + t * 10.0 * heading.to_radians().sin() / 74_000.0;
    let scored = i % 40 != 39;
    let lidar_road = 2_000 + (noise(i, 1) * 600.0) as u64;
    let lidar_non_road = 9_000 + (noise(i, 2) * 2_000.0) as u64;
    let false_negative = (noise(i, 3) * 40.0) as u64;
    let false_positive = (noise(i, 4) * 60.0) as u64;
    let true_positive = lidar_road - false_negative;
    let true_negative = lidar_non_road - false_positive;
    let validation = 100.0 * true_positive as f64 / lidar_road as f64;
    let precision = true_positive as f64 / (true_positive + false_positive) as f64;
    let iou = true_positive as f64 / (true_positive + false_positive + false_negative) as f64;
    let band = match validation {
        v if v >= 95.0 => 1,
        v if v >= 90.0 => 2,
        v if v >= 85.0 => 3,
        _ => 4,
    };
    let score = |v: Value| if scored { v } else { Value::Null };
    let sun_elevation = 35.0 + 5.0 * noise(i, 5);
    let sun_azimuth = 160.0 + 10.0 * noise(i, 6);
    let relative = (sun_azimuth - heading + 540.0) % 360.0 - 180.0;
    let shadow_spread = 0.1 + 0.3 * noise(i, 7);
    let mut row = FrameRow::new();
    for (key, value) in [
        ("frame_index", json!(i)),
        (
            "stamp_ns",
            json!(1_700_000_000_000_000_000i64 + (i as i64) * 200_000_000),
        ),
        ("lat", json!(lat)),
        ("lon", json!(lon)),
        ("altitude_m", json!(519.0 + 2.0 * noise(i, 8))),
        ("heading_deg", json!(heading)),
        ("position_source", json!("gnss")),
        ("validation_pct", score(json!(validation))),
        ("road_precision", score(json!(precision))),
        ("road_iou", score(json!(iou))),
        (
            "fp_rate",
            score(json!(false_positive as f64 / lidar_non_road as f64)),
        ),
        ("band", score(json!(band))),
        (
            "unscored_reason",
            if scored {
                Value::Null
            } else {
                json!("no_pose")
            },
        ),
        ("true_positive", score(json!(true_positive))),
        ("false_negative", score(json!(false_negative))),
        ("false_positive", score(json!(false_positive))),
        ("true_negative", score(json!(true_negative))),
        ("lidar_road_pixels", json!(lidar_road)),
        ("lidar_non_road_pixels", json!(lidar_non_road)),
        ("rings_used", json!(16)),
        ("scans_accumulated", json!(26)),
        ("lower_half_coverage", json!(0.35 + 0.1 * noise(i, 9))),
        ("pose_source", json!("odometry")),
        ("deskewed", json!(true)),
        ("largest_pose_gap_s", json!(0.01 + 0.01 * noise(i, 10))),
        ("scan_offset_s", json!(0.05 * noise(i, 11))),
        ("occluded_points", json!((noise(i, 12) * 3_000.0) as u64)),
        ("mean_luma", json!(0.4 + 0.2 * noise(i, 13))),
        ("over_exposed_fraction", json!(0.02 * noise(i, 14))),
        ("under_exposed_fraction", json!(0.05 * noise(i, 15))),
        ("shadow_spread", json!(shadow_spread)),
        ("shadow_bimodality", json!(0.3 + 0.5 * noise(i, 16))),
        (
            "shadow_class",
            json!(if shadow_spread > 0.3 {
                "moderate"
            } else {
                "none"
            }),
        ),
        ("sun_elevation_deg", json!(sun_elevation)),
        ("sun_azimuth_deg", json!(sun_azimuth)),
        ("sun_azimuth_relative_deg", json!(relative)),
        ("sun_in_view", json!(relative.abs() < 45.0)),
        ("suggested_condition", json!("good_quality")),
        ("overlay_key", json!(overlay_key(evaluation, i))),
    ] {
        row.insert(key.to_owned(), value);
    }
    row
}

/// `/proc/loadavg`'s three load averages.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg").map_or_else(
        |_| "?".to_owned(),
        |s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "),
    )
}
