//! A city's worth of frames for the scale figures: 1 M frames over 20 evaluations (5 drives
//! through a 4 × 4 km street grid, each scored by 4 models), written through the store as a
//! worker would. Shared by the API benchmark (`server/examples/bench_api.rs`, which includes
//! this file) and the dashboard's scale test (`server/tests/dashboard_scale.rs`).
#![allow(dead_code, reason = "the benchmark and the test each use a part")]
#![allow(clippy::print_stdout, reason = "the fill reports its progress")]

use std::error::Error;
use std::time::Instant;

use roadtruth_store::{FrameRow, ModelKind, NewEvaluation, NewModel, NewRecording, Store};
use serde_json::json;
use uuid::Uuid;

pub const DRIVES: usize = 5;
pub const MODELS: usize = 4;
pub const FRAMES_PER_DRIVE: u64 = 50_000;
pub const BATCH: usize = 5_000;
/// The grid's centre (Sydney) and extent.
pub const LAT0: f64 = -33.888;
pub const LON0: f64 = 151.187;
pub const GRID_M: f64 = 4000.0;
pub const BLOCK_M: f64 = 100.0;
/// Metres per frame (10 m/s at 5 Hz).
pub const STEP_M: f64 = 2.0;
pub const M_PER_DEG_LAT: f64 = 111_320.0;

/// A deterministic random number in [0, 1) (splitmix64).
pub fn unit(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// A drive through the street grid: straight along a street, a random turn at a crossing,
/// turning back at the edge. Positions in metres east and north of the centre.
pub fn track(drive: usize) -> Vec<(f64, f64, f64)> {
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

pub fn lon_lat(x: f64, y: f64) -> (f64, f64) {
    let lat = LAT0 + y / M_PER_DEG_LAT;
    (LON0 + x / (M_PER_DEG_LAT * LAT0.to_radians().cos()), lat)
}

pub fn band(pct: f64) -> u8 {
    match pct {
        p if p >= 95.0 => 1,
        p if p >= 90.0 => 2,
        p if p >= 85.0 => 3,
        _ => 4,
    }
}

/// One frame: a score that varies smoothly over the map (shade from buildings) and by model,
/// every 25th frame unscored.
pub fn frame(drive: usize, model: usize, i: u64, (x, y, heading): (f64, f64, f64)) -> FrameRow {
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

pub async fn fill(store: &Store) -> Result<Vec<Uuid>, Box<dyn Error>> {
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
pub fn square(x: f64, y: f64, side_m: f64) -> serde_json::Value {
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
pub fn tile(lon: f64, lat: f64, z: u32) -> (u32, u32) {
    let n = f64::from(1u32 << z);
    let lat = lat.to_radians();
    let x = (lon + 180.0) / 360.0 * n;
    let y = (1.0 - (lat.tan() + 1.0 / lat.cos()).ln() / std::f64::consts::PI) / 2.0 * n;
    (x as u32, y as u32)
}
