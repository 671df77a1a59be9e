//! The scale benchmark of the geospatial reads (scripts/bench_api.sh): fills the database of
//! `DATABASE_URL` with 1 M frames over 20 evaluations (5 drives through a 4 × 4 km street grid,
//! each scored by 4 models) unless it holds them already, then serves the API on loopback and
//! writes what to request into `BENCH_TARGETS` (a JSON file) for the load tool.
//! `BENCH_DB_CONNECTIONS` sets the pool (8, as `serve`); `BENCH_NO_CACHE=1` keeps no tiles and
//! no statistics answers in memory, so every answer is made afresh; `BENCH_NO_FRAME_CACHE=1`
//! keeps no evaluation's frames, so every region statistic not kept is the statement's.
//!
//! Not a test: nothing is asserted; the figures come from wrk.

#![allow(clippy::print_stdout, reason = "a benchmark driver reports on stdout")]

use std::error::Error;
use std::time::Instant;

use roadtruth_objects::Objects;
use roadtruth_server::geo::answer_cache::AnswerCache;
use roadtruth_server::geo::frame_cache::FrameCache;
use roadtruth_server::{AppState, serve};
use roadtruth_store::Store;
use roadtruth_store::tokens::Role;
use serde_json::json;
use uuid::Uuid;

#[path = "../tests/scale/mod.rs"]
mod scale;
use scale::{DRIVES, MODELS, fill, lon_lat, square, tile};

#[tokio::main]
async fn main() -> Result<(), Box<dyn Error>> {
    let url = std::env::var("DATABASE_URL")?;
    let targets = std::env::var("BENCH_TARGETS").unwrap_or_else(|_| "bench-targets.json".into());
    let connections: u32 = std::env::var("BENCH_DB_CONNECTIONS")
        .ok()
        .and_then(|c| c.parse().ok())
        // As `serve` (--db-connections): more connections than 4× the cores only lengthen the
        // tail (statistics p99 63 vs 45 ms at 16 and 8 connections, BENCHMARKS.md).
        .unwrap_or(8);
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
    let mut state = AppState::new(
        store,
        Objects::from_url("memory://")?,
        env!("CARGO_PKG_VERSION"),
    );
    // BENCH_NO_CACHE=1: every tile and every statistics answer is made afresh.
    if std::env::var("BENCH_NO_CACHE").is_ok_and(|v| v == "1") {
        state.tiles = AnswerCache::new(0);
        state.stats = AnswerCache::new(0);
    }
    if std::env::var("BENCH_NO_FRAME_CACHE").is_ok_and(|v| v == "1") {
        state.frames = FrameCache::new(0);
    }
    serve(listener, state, async {
        let _ = tokio::signal::ctrl_c().await;
    })
    .await?;
    Ok(())
}
