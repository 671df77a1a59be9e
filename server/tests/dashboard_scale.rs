//! The dashboard over 1 M frames (issue "The map dashboard", the city-zoom figure): the
//! database is filled with a city's worth of frames (`scale::fill`, 20 evaluations of 50 000),
//! the server serves it on loopback, and `web/tests/perf.mjs` drives headless Chromium through
//! choosing an evaluation, city zoom 13 and a pan, each until MapLibre has loaded and drawn every
//! tile. The times are printed as figures, never asserted; what is asserted is that the map
//! really fetched tiles, got them and drew frames at every step.

#![allow(clippy::print_stderr, reason = "the test reports its figures")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use roadtruth_objects::Objects;
use roadtruth_server::{AppState, serve};
use roadtruth_store::Store;
use roadtruth_store::tokens::Role;
use serde_json::Value;
use sqlx::PgPool;

#[path = "../../tests/support/browser.rs"]
mod browser;
mod scale;
#[path = "../../tests/support/skip.rs"]
mod skip;
use browser::{chromium, missing_browser};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace root")
        .to_owned()
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn the_map_over_a_million_frames_loads_and_draws_its_tiles_at_city_zoom(pool: PgPool) {
    if let Some(why) = missing_browser(&root()) {
        skip::skip_or_fail(why);
        return;
    }
    let store = Store::from_pool(pool);
    let began = Instant::now();
    let evaluations = scale::fill(&store).await.expect("the frames are written");
    let frames: i64 = sqlx::query_scalar("SELECT count(*) FROM frames")
        .fetch_one(store.pool())
        .await
        .expect("count");
    assert_eq!(frames, 1_000_000);
    eprintln!(
        "filled {frames} frames over {} evaluations in {:.1} s",
        evaluations.len(),
        began.elapsed().as_secs_f64()
    );

    let (_, token) = store
        .create_token(Role::Viewer, "scale")
        .await
        .expect("token");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("address"));
    let state = AppState::new(
        store,
        Objects::from_url("memory://").expect("objects"),
        env!("CARGO_PKG_VERSION"),
    );
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, state, async {
        let _ = stopped.await;
    }));

    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("perf");
    let evaluation = evaluations[0].to_string();
    let script = root().join("web/tests/perf.mjs");
    let run = tokio::task::spawn_blocking({
        let (url, out) = (url.clone(), out.clone());
        move || {
            Command::new("node")
                .arg(script)
                .args([&url, &token, &evaluation])
                .arg(&out)
                .env("CHROMIUM", chromium())
                .current_dir(root().join("web"))
                .output()
                .expect("node runs")
        }
    })
    .await
    .expect("the browser run ends");
    let _ = stop.send(());
    server
        .await
        .expect("server task")
        .expect("the server stops cleanly");
    assert!(
        run.status.success(),
        "perf.mjs exited with {}: {}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    if let Ok(png) = std::fs::read(out.join("perf-city.png")) {
        let review = root().join("screenshots-review");
        if std::fs::create_dir_all(&review).is_ok() {
            let _ = std::fs::write(review.join("scale-city.png"), png);
        }
    }

    let result: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("perf.json")).expect("perf.json is written"),
    )
    .expect("perf.json is JSON");
    eprintln!("dashboard over 1 M frames: {result:#}");
    let first = &result["first_show"];
    for (name, step) in [
        ("choosing the evaluation", first),
        ("city zoom", &result["city_zoom"]),
        ("the pan", &result["city_zoom_panned"]),
    ] {
        eprintln!(
            "{name}: settled in {} ms, {} tile requests (slowest {} ms), {} frames drawn",
            step["idle_ms"]
                .as_i64()
                .or(step["wall_ms"].as_i64())
                .unwrap_or(-1),
            step["tile_requests"],
            step["tile_ms_max"],
            step["rendered"]
        );
        assert!(
            step["rendered"].as_u64().unwrap_or(0) > 0,
            "{name}: no frame was drawn: {step}"
        );
        // Each step goes to tiles the map has not loaded yet, so it fetches some, and all of
        // them answer.
        assert!(
            step["tile_requests"].as_u64().unwrap_or(0) > 0,
            "{name}: no tile was fetched: {step}"
        );
        let statuses = step["tile_statuses"].as_array().expect("tile_statuses");
        assert!(!statuses.is_empty(), "{name}: {step}");
        for status in statuses {
            assert!(
                status == 200 || status == 304,
                "{name}: a tile answered {status}"
            );
        }
    }
    // The evaluation is shown from vector tiles, fitted to its 4 km drive without its frames
    // in the page; its frames arrive afterwards for the filters.
    assert_eq!(first["source"], "tiles", "{first}");
    assert!(
        first["zoom"]
            .as_f64()
            .is_some_and(|z| (12.0..16.0).contains(&z)),
        "{first}"
    );
    // ... and every one of its frames reached the page afterwards.
    assert_eq!(
        first["frames_in_page"].as_u64(),
        Some(scale::FRAMES_PER_DRIVE),
        "{first}"
    );
}
