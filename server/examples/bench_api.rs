//! The scale benchmark of the geospatial reads (scripts/bench_api.sh): fills the database of
//! `DATABASE_URL` with 1 M frames over 20 evaluations (5 drives through a 4 × 4 km street grid,
//! each scored by 4 models) unless it holds them already, then serves the API on loopback and
//! writes what to request into `BENCH_TARGETS` (a JSON file) for the load tool.
//!
//! Not a test: nothing is asserted; the figures come from wrk.

#![allow(clippy::print_stdout, reason = "a benchmark driver reports on stdout")]

use std::error::Error;
use std::time::Instant;

use roadtruth_objects::Objects;
use roadtruth_server::{AppState, serve};
use roadtruth_store::tokens::Role;
use roadtruth_store::{FrameRow, ModelKind, NewEvaluation, NewModel, NewRecording, Store};
use serde_json::json;
use uuid::Uuid;

const DRIVES: usize = 5;
const MODELS: usize = 4;
const FRAMES_PER_DRIVE: u64 = 50_000;
const BATCH: usize = 5_000;
/// The grid's centre (Sydney) and extent.
const LAT0: f64 = -33.888;
const LON0: f64 = 151.187;
const GRID_M: f64 = 4000.0;
const BLOCK_M: f64 = 100.0;
/// Metres per frame (10 m/s at 5 Hz).
const STEP_M: f64 = 2.0;
const M_PER_DEG_LAT: f64 = 111_320.0;

/// A deterministic random number in [0, 1) (splitmix64).
fn unit(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// A drive through the street grid: straight along a street, a random turn at a crossing,
/// turning back at the edge. Positions in metres east and north of the centre.
fn track(drive: usize) -> Vec<(f64, f64, f64)> {
    let (mut x, mut y) = (0.0f64, 0.0f64);
    let (mut dx, mut dy): (f64, f64) = if drive.is_multiple_of(2) {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let mut out = Vec::with_capacity(FRAMES_PER_DRIVE as usize);
    for i in 0..FRAMES_PER_DRIVE {
        out.push((x, y, dy.atan2(dx)));
        x += dx * STEP_M;
        y += dy * STEP_M;
        let at_crossing = (x / BLOCK_M).fract().abs() < 1e-9 && (y / BLOCK_M).fract().abs() < 1e-9;
        if at_crossing {
            let r = unit(drive as u64 * 1_000_003 + i);
            (dx, dy) = match r {
                r if r < 0.25 => (-dy, dx),
                r if r < 0.5 => (dy, -dx),
                _ => (dx, dy),
            };
            if (x + dx * BLOCK_M).abs() > GRID_M / 2.0 || (y + dy * BLOCK_M).abs() > GRID_M / 2.0 {
                (dx, dy) = (-dx, -dy);
            }
        }
    }
    out
}

fn lon_lat(x: f64, y: f64) -> (f64, f64) {
    let lat = LAT0 + y / M_PER_DEG_LAT;
    (LON0 + x / (M_PER_DEG_LAT * LAT0.to_radians().cos()), lat)
}

fn band(pct: f64) -> u8 {
    match pct {
        p if p >= 95.0 => 1,
        p if p >= 90.0 => 2,
        p if p >= 85.0 => 3,
        _ => 4,
    }
}

/// One frame: a score that varies smoothly over the map (shade from buildings) and by model,
/// every 25th frame unscored.
fn frame(drive: usize, model: usize, i: u64, (x, y, heading): (f64, f64, f64)) -> FrameRow {
    let (lon, lat) = lon_lat(x, y);
    let mut r = FrameRow::new();
    r.insert("frame_index".into(), json!(i));
    r.insert(
        "stamp_ns".into(),
        json!(1_781_000_000_000_000_000i64 + i as i64 * 200_000_000),
    );
    r.insert("lat".into(), json!(lat));
    r.insert("lon".into(), json!(lon));
    r.insert("altitude_m".into(), json!(40.0));
    r.insert("heading_deg".into(), json!(90.0 - heading.to_degrees()));
    r.insert("position_source".into(), json!("gnss"));
    let shade = ((x / 310.0).sin() * (y / 270.0).cos()).abs();
    let noise = unit((drive * MODELS + model) as u64 * 7_919 + i);
    if i % 25 == 24 {
        r.insert("unscored_reason".into(), json!("too_few_lidar_road_pixels"));
    } else {
        let pct = (99.5 - shade * (4.0 + 4.0 * model as f64) - noise * 6.0).clamp(0.0, 100.0);
        r.insert("validation_pct".into(), json!(pct));
        r.insert("band".into(), json!(band(pct)));
        r.insert("road_iou".into(), json!(pct / 100.0 * 0.95));
    }
    let class = if shade > 0.7 {
        "strong"
    } else if shade > 0.3 {
        "moderate"
    } else {
        "none"
    };
    r.insert("shadow_class".into(), json!(class));
    r.insert("shadow_spread".into(), json!(shade * 40.0));
    r.insert("mean_luma".into(), json!(110.0 - shade * 30.0));
    r
}

async fn fill(store: &Store) -> Result<Vec<Uuid>, Box<dyn Error>> {
    let mut models = Vec::new();
    for m in 0..MODELS {
        let name = format!("/segmentation/bench-{m}");
        let (model, _) = store
            .add_model(&NewModel {
                name: name.clone(),
                kind: ModelKind::LabelTopic,
                identity: name,
                manifest: None,
                object_key: None,
                sha256: None,
            })
            .await?;
        models.push(model.id);
    }
    let mut evaluations = Vec::new();
    for d in 0..DRIVES {
        let name = format!("bench drive {d}");
        let (recording, _) = store
            .add_recording(&NewRecording {
                name: name.clone(),
                size_bytes: 1,
                sha256: roadtruth_store::sha256_hex(name.as_bytes()),
                object_key: format!("recordings/bench-{d}"),
                is_folder: false,
                tags: vec!["bench".into()],
                owner: None,
            })
            .await?;
        let path = track(d);
        for (m, model) in models.iter().enumerate() {
            let (evaluation, _) = store
                .add_evaluation(&NewEvaluation {
                    recording_id: recording.id,
                    model_id: *model,
                    params: json!({}),
                    params_hash: "bench".into(),
                })
                .await?;
            let began = Instant::now();
            let rows: Vec<FrameRow> = path
                .iter()
                .enumerate()
                .map(|(i, p)| frame(d, m, i as u64, *p))
                .collect();
            let mut tasks = Vec::new();
            for chunk in rows.chunks(BATCH) {
                let (store, chunk) = (store.clone(), chunk.to_vec());
                tasks.push(tokio::spawn(async move {
                    store.write_frames(evaluation.id, &chunk).await
                }));
            }
            for t in tasks {
                t.await??;
            }
            store
                .evaluation_progress(evaluation.id, FRAMES_PER_DRIVE as i64, 0)
                .await?;
            println!(
                "evaluation {} (drive {d}, model {m}): {} frames in {:.1} s",
                evaluation.id,
                rows.len(),
                began.elapsed().as_secs_f64()
            );
            evaluations.push(evaluation.id);
        }
    }
    sqlx::query("UPDATE evaluations SET status = 'succeeded', finished_at = now()")
        .execute(store.pool())
        .await?;
    sqlx::query("ANALYZE frames").execute(store.pool()).await?;
    Ok(evaluations)
}

/// A square of `side_m` metres around (x, y) metres from the centre, as GeoJSON.
fn square(x: f64, y: f64, side_m: f64) -> serde_json::Value {
    let h = side_m / 2.0;
    let corners: Vec<[f64; 2]> = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
        .iter()
        .map(|(a, b)| {
            let (lon, lat) = lon_lat(x + a, y + b);
            [lon, lat]
        })
        .collect();
    json!({"type": "Polygon", "coordinates": [corners]})
}

/// The tile of (lon, lat) at zoom z.
fn tile(lon: f64, lat: f64, z: u32) -> (u32, u32) {
    let n = f64::from(1u32 << z);
    let lat = lat.to_radians();
    let x = (lon + 180.0) / 360.0 * n;
    let y = (1.0 - (lat.tan() + 1.0 / lat.cos()).ln() / std::f64::consts::PI) / 2.0 * n;
    (x as u32, y as u32)
}

#[tokio::main]
async fn main() -> Result<(), Box<dyn Error>> {
    let url = std::env::var("DATABASE_URL")?;
    let targets = std::env::var("BENCH_TARGETS").unwrap_or_else(|_| "bench-targets.json".into());
    let connections: u32 = std::env::var("BENCH_DB_CONNECTIONS")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(16);
    let store = Store::connect(&url, connections).await?;
    store.migrate().await?;
    let existing: Vec<Uuid> = sqlx::query_scalar(
        "SELECT e.id FROM evaluations e JOIN recordings r ON r.id = e.recording_id
         WHERE r.name LIKE 'bench drive %' ORDER BY r.name, e.model_id",
    )
    .fetch_all(store.pool())
    .await?;
    let evaluations = if existing.len() == DRIVES * MODELS {
        println!("the database holds the bench frames already");
        existing
    } else {
        let began = Instant::now();
        let e = fill(&store).await?;
        println!(
            "filled {} evaluations in {:.1} s",
            e.len(),
            began.elapsed().as_secs_f64()
        );
        e
    };
    let (_, token) = store.create_token(Role::Viewer, "bench").await?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let port = listener.local_addr()?.port();
    // Somewhere the drives pass often: a crossing near the centre.
    let (lon, lat) = lon_lat(100.0, 100.0);
    let (tx, ty) = tile(lon, lat, 16);
    let (w, s) = lon_lat(-400.0, -400.0);
    let (e, n) = lon_lat(600.0, 600.0);
    let one_drive = &evaluations[..MODELS];
    let spec = json!({
        "base": format!("http://127.0.0.1:{port}"),
        "token": token,
        "evaluation": evaluations[0],
        "stats_body": {"polygon": square(100.0, 100.0, 500.0), "evaluations": one_drive},
        "tile_path": format!("/tiles/16/{tx}/{ty}.mvt?evaluation={}", evaluations[0]),
        "frames_path": format!(
            "/api/v1/evaluations/{}/frames?bbox={w},{s},{e},{n}&band=3,4&limit=100",
            evaluations[0]
        ),
    });
    std::fs::write(&targets, serde_json::to_vec_pretty(&spec)?)?;
    println!("serving on 127.0.0.1:{port}; targets in {targets}");
    let state = AppState::new(
        store,
        Objects::from_url("memory://")?,
        env!("CARGO_PKG_VERSION"),
    );
    serve(listener, state, async {
        let _ = tokio::signal::ctrl_c().await;
    })
    .await?;
    Ok(())
}
