//! Region statistics from frames kept in memory (`roadtruth_store::kept_frames`, issue 25)
//! against the statement's (`roadtruth_area_stats`), byte for byte, over a generated database
//! and hundreds of random bboxes, polygons (with holes, multipart) and saved regions, many of
//! them with frames exactly on an edge or a vertex; and, through the API, that an evaluation
//! not yet succeeded is answered afresh and a re-run never from the frames of the run before.

#![allow(
    clippy::print_stdout,
    reason = "the comparison says how many edge cases it met"
)]

mod common;

use axum::http::StatusCode;
use common::{Api, set_run, stored};
use roadtruth_objects::Objects;
use roadtruth_server::geo::answer_cache::AnswerCache;
use roadtruth_server::{AppState, app};
use roadtruth_store::area::{Area, Bbox};
use roadtruth_store::kept_frames::{AreaRings, KeptFrames};
use roadtruth_store::{FrameRow, Store};
use serde_json::{Value, json};
use sqlx::PgPool;
use uuid::Uuid;

/// splitmix64: the test's own reproducible numbers.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn pick<'a>(&mut self, of: &[&'a str]) -> &'a str {
        of[self.below(of.len() as u64) as usize]
    }
}

/// The lattice the frames mostly stand on: binary fractions of a degree, so that an edge
/// through lattice points holds lattice frames exactly (its side test is exactly 0).
const LON0: f64 = 151.1875;
const LAT0: f64 = -33.875;
const STEP: f64 = 1.0 / 65536.0;

fn band(pct: f64) -> u8 {
    match pct {
        p if p >= 95.0 => 1,
        p if p >= 90.0 => 2,
        p if p >= 85.0 => 3,
        _ => 4,
    }
}

/// `n` frames of a random walk on the lattice (every 7th off it, every 11th without a
/// position, every 9th unscored, some scored without a band, some without a condition).
fn walk(rng: &mut Rng, n: u64) -> Vec<FrameRow> {
    let (mut i, mut j) = (0i64, 0i64);
    (0..n)
        .map(|k| {
            match rng.below(4) {
                0 => i += 1,
                1 => i -= 1,
                2 => j += 1,
                _ => j -= 1,
            }
            let mut r = FrameRow::new();
            r.insert("frame_index".into(), json!(k));
            r.insert(
                "stamp_ns".into(),
                json!(1_000_000_000 + k as i64 * 100_000_000),
            );
            if k % 11 == 5 {
                r.insert("position_source".into(), json!("none"));
            } else {
                let (mut lon, mut lat) = (LON0 + i as f64 * STEP, LAT0 + j as f64 * STEP);
                if k % 7 == 3 {
                    lon += rng.unit() * STEP;
                    lat += rng.unit() * STEP;
                }
                r.insert("lon".into(), json!(lon));
                r.insert("lat".into(), json!(lat));
                r.insert("position_source".into(), json!("gnss"));
            }
            if k % 9 == 4 {
                let reason = rng.pick(&["no_pose", "too_few_lidar_road_pixels", "no_camera"]);
                r.insert("unscored_reason".into(), json!(reason));
            } else {
                let pct = 60.0 + 40.0 * rng.unit();
                r.insert("validation_pct".into(), json!(pct));
                if k % 13 != 6 {
                    r.insert("band".into(), json!(band(pct)));
                }
            }
            if k % 5 != 1 {
                let s = rng.pick(&["good_quality", "poor_exposure", "direct_sunlight"]);
                r.insert("suggested_condition".into(), json!(s));
            }
            let shadow = rng.pick(&["none", "moderate", "strong"]);
            r.insert("shadow_class".into(), json!(shadow));
            r
        })
        .collect()
}

/// Positions of the frames written (the ones with a position).
fn positions(rows: &[FrameRow]) -> Vec<[f64; 2]> {
    rows.iter()
        .filter_map(|r| Some([r.get("lon")?.as_f64()?, r.get("lat")?.as_f64()?]))
        .collect()
}

/// A star-shaped ring of `k` vertices around `c` (radii between `r0` and `r1`), closed;
/// on the lattice (vertices rounded to it) or not.
fn star(rng: &mut Rng, c: [f64; 2], k: usize, r0: f64, r1: f64, lattice: bool) -> Vec<[f64; 2]> {
    let mut angles: Vec<f64> = (0..k).map(|_| rng.unit() * std::f64::consts::TAU).collect();
    angles.sort_by(f64::total_cmp);
    let mut ring: Vec<[f64; 2]> = angles
        .iter()
        .map(|a| {
            let r = r0 + (r1 - r0) * rng.unit();
            let (x, y) = (c[0] + r * a.cos(), c[1] + r * a.sin());
            if lattice {
                [
                    LON0 + ((x - LON0) / STEP).round() * STEP,
                    LAT0 + ((y - LAT0) / STEP).round() * STEP,
                ]
            } else {
                [x, y]
            }
        })
        .collect();
    ring.dedup();
    ring.push(ring[0]);
    ring
}

/// A random area over the frames: a bbox (corners at frames, on the lattice, anywhere; flat
/// or point-sized at times) or a polygon (star-shaped, on the lattice or not, with a hole or
/// a second part at times) — GeoJSON for polygons.
enum Ask {
    Bbox([f64; 4]),
    Polygon(Value),
}

fn random_area(rng: &mut Rng, at: &[[f64; 2]]) -> Ask {
    let frame = |rng: &mut Rng| at[rng.below(at.len() as u64) as usize];
    let span = 40.0 * STEP;
    match rng.below(6) {
        0 => {
            let (p, q) = (frame(rng), frame(rng));
            Ask::Bbox([
                p[0].min(q[0]),
                p[1].min(q[1]),
                p[0].max(q[0]),
                p[1].max(q[1]),
            ])
        }
        1 => {
            let p = frame(rng);
            let (w, h) = ((rng.below(30) as f64) * STEP, (rng.below(30) as f64) * STEP);
            match rng.below(4) {
                0 => Ask::Bbox([p[0], p[1], p[0], p[1]]),
                1 => Ask::Bbox([p[0] - w, p[1], p[0] + w, p[1]]),
                _ => Ask::Bbox([p[0] - w, p[1] - h, p[0] + w, p[1] + h]),
            }
        }
        2 => {
            let p = frame(rng);
            let (w, h) = (rng.unit() * span, rng.unit() * span);
            Ask::Bbox([p[0] - w, p[1] - h, p[0] + w, p[1] + h])
        }
        _ => {
            let lattice = rng.below(2) == 0;
            let c = frame(rng);
            let k = 3 + rng.below(10) as usize;
            let outer = star(rng, c, k, 8.0 * STEP, span, lattice);
            let mut polygon = vec![outer];
            if rng.below(3) == 0 {
                let k = 3 + rng.below(5) as usize;
                let hole = star(rng, c, k, 1.0 * STEP, 3.0 * STEP, lattice);
                polygon.push(hole);
            }
            if rng.below(4) == 0 {
                let far = [c[0] + 3.0 * span, c[1] + 0.5 * span];
                let k = 3 + rng.below(8) as usize;
                let second = star(rng, far, k, 4.0 * STEP, span, lattice);
                Ask::Polygon(json!({"type": "MultiPolygon", "coordinates": [polygon, [second]]}))
            } else {
                Ask::Polygon(json!({"type": "Polygon", "coordinates": polygon}))
            }
        }
    }
}

/// The statistics of `area` over `kept` from memory, as the statement's list.
fn from_memory(kept: &[KeptFrames], rings: &AreaRings) -> String {
    let stats: Vec<_> = kept
        .iter()
        .map(|k| k.area_stats(rings).expect("statistics from memory"))
        .collect();
    serde_json::to_string(&stats).expect("JSON")
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn kept_frames_give_the_statements_bytes_for_random_areas_edges_included(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let mut rng = Rng(25);
    let mut ids = Vec::new();
    let mut at = Vec::new();
    for (name, n) in [("walk a", 2500), ("walk b", 2500), ("walk c", 400)] {
        let rows = walk(&mut rng, n);
        at.extend(positions(&rows));
        let e = stored(&store, name, &rows).await;
        set_run(&pool, e, "succeeded", "2026-12-24T05:00:00Z").await;
        ids.push(e);
    }
    let mut kept = Vec::new();
    for id in &ids {
        kept.push(
            store
                .kept_frames(*id)
                .await
                .expect("read")
                .expect("evaluation exists"),
        );
    }
    assert_eq!(
        kept.iter().map(KeptFrames::len).sum::<usize>(),
        at.len(),
        "every frame with a position is kept"
    );

    let (mut compared, mut on_edge, mut nonempty, mut invalid, mut regions) = (0, 0, 0, 0, 0);
    let (mut polygons, mut on_polygon_edge) = (0, 0);
    for round in 0..400 {
        let (area, rings) = match random_area(&mut rng, &at) {
            Ask::Bbox([a, b, c, d]) => {
                let b = Bbox::new(a, b, c, d).expect("bbox");
                (Area::Bbox(b), AreaRings::of_bbox(&b))
            }
            Ask::Polygon(geometry) => {
                let Ok(shape) = store.shape(&geometry).await else {
                    invalid += 1;
                    continue;
                };
                let rings = AreaRings::of_shape(&shape);
                polygons += 1;
                // Every fifth valid polygon is saved and asked for as a region.
                if polygons % 5 == 0 {
                    let saved = store
                        .add_region(&format!("region {round}"), &shape)
                        .await
                        .expect("region saved");
                    regions += 1;
                    let stored_rings = store.region_rings(saved.id).await.expect("rings");
                    assert_eq!(stored_rings, rings, "a region holds the polygon's values");
                    (Area::Region(saved.id), stored_rings)
                } else {
                    (Area::Shape(shape), rings)
                }
            }
        };
        let sql = store.area_stats(&ids, &area).await.expect("statement");
        let sql_text = serde_json::to_string(&sql).expect("JSON");
        assert_eq!(
            sql_text,
            from_memory(&kept, &rings),
            "round {round}: {area:?}"
        );
        compared += 1;
        let edge = at.iter().filter(|p| rings.on_boundary(p[0], p[1])).count();
        on_edge += edge;
        if !matches!(area, Area::Bbox(_)) {
            on_polygon_edge += edge;
        }
        nonempty += usize::from(sql.iter().any(|s| s.frames_total > 0));
    }
    println!(
        "{compared} areas compared ({polygons} polygons, {regions} of them saved regions; \
         {nonempty} with frames; {on_edge} frames exactly on an edge, {on_polygon_edge} of them \
         on a polygon's); {invalid} random polygons were not valid"
    );
    assert!(compared >= 350, "{compared} areas compared");
    assert!(
        nonempty >= compared * 3 / 4,
        "{nonempty} of {compared} areas hold frames"
    );
    assert!(on_edge >= 200, "only {on_edge} frames on an edge");
    assert!(regions >= 20, "{regions} regions");
    assert!(
        on_polygon_edge >= 50,
        "only {on_polygon_edge} frames on a polygon's edge"
    );

    // An unknown region is NotFound, as the statement's check has it.
    let unknown = store.region_rings(Uuid::now_v7()).await;
    assert!(
        matches!(
            unknown,
            Err(roadtruth_store::StoreError::NotFound { what: "region", .. })
        ),
        "{unknown:?}"
    );
}

/// The answers of `POST /api/v1/regions/stats` to each body, all 200.
async fn answers(router: axum::Router, token: String, areas: Vec<Value>) -> Vec<bytes::Bytes> {
    let mut answers = Vec::new();
    for body in areas {
        let r = common::request("POST", "/api/v1/regions/stats", &token, Some(&body));
        let response = tower::ServiceExt::oneshot(router.clone(), r)
            .await
            .expect("infallible");
        assert_eq!(response.status(), StatusCode::OK);
        answers.push(
            http_body_util::BodyExt::collect(response.into_body())
                .await
                .expect("body")
                .to_bytes(),
        );
    }
    answers
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn the_api_keeps_only_succeeded_runs_frames_and_never_answers_a_rerun_from_the_old(
    pool: PgPool,
) {
    let store = Store::from_pool(pool.clone());
    let mut rng = Rng(7);
    let rows = walk(&mut rng, 600);
    let at = positions(&rows);
    let e = stored(&store, "kept api", &rows).await;
    let other = stored(&store, "kept api other", &walk(&mut rng, 300)).await;
    set_run(&pool, other, "succeeded", "2026-12-24T05:00:00Z").await;
    let api = Api::new(store.clone()).await;
    // No kept answers: every request below is computed, from memory or by the statement.
    let mut state = AppState::new(
        store.clone(),
        Objects::from_url("memory://").expect("objects"),
        "test",
    );
    state.stats = AnswerCache::new(0);
    let router = app(state.clone());
    let ask = |areas: Vec<Value>| answers(router.clone(), api.viewer.clone(), areas);
    let mut areas = Vec::new();
    for _ in 0..20 {
        let body = match random_area(&mut rng, &at) {
            Ask::Bbox(b) => json!({"bbox": b, "evaluations": [e, other]}),
            Ask::Polygon(p) => json!({"polygon": p, "evaluations": [e, other]}),
        };
        if store.shape(&body["polygon"]).await.is_ok() || body.get("bbox").is_some() {
            areas.push(body);
        }
    }
    // What the statement answers, through the API with nothing kept.
    let mut fresh = AppState::new(
        store.clone(),
        Objects::from_url("memory://").expect("objects"),
        "test",
    );
    fresh.stats = AnswerCache::new(0);
    fresh.frames = roadtruth_server::geo::frame_cache::FrameCache::new(0);
    let statement = |areas: Vec<Value>| answers(app(fresh.clone()), api.viewer.clone(), areas);

    // `e` is queued: nothing of it is kept, every answer is the statement's.
    assert_eq!(ask(areas.clone()).await, statement(areas.clone()).await);
    assert!(state.frames.get(e, "").is_none());
    assert_eq!(
        state.frames.len(),
        0,
        "nothing kept while an evaluation has not succeeded"
    );

    // Succeeded: both evaluations' frames are kept and the answers are still the statement's.
    set_run(&pool, e, "succeeded", "2026-12-24T06:00:00Z").await;
    let first = ask(areas.clone()).await;
    assert_eq!(state.frames.len(), 2);
    assert_eq!(first, statement(areas.clone()).await);

    // Re-run with changed scores and 50 more frames: never the old run's frames.
    set_run(&pool, e, "running", "2026-12-24T06:30:00Z").await;
    let mut rerun = walk(&mut Rng(8), 650);
    for r in &mut rerun {
        if let Some(p) = r.get("validation_pct").and_then(Value::as_f64) {
            r.insert("validation_pct".into(), json!(p - 1.5));
        }
    }
    store.write_frames(e, &rerun).await.expect("re-run frames");
    let during = ask(areas.clone()).await;
    assert_eq!(
        during,
        statement(areas.clone()).await,
        "a running evaluation is read afresh"
    );
    set_run(&pool, e, "succeeded", "2026-12-24T07:00:00Z").await;
    let after = ask(areas.clone()).await;
    assert_eq!(after, statement(areas.clone()).await);
    assert_ne!(after, first, "the re-run changed the answers");
    assert_eq!(
        state.frames.len(),
        2,
        "the re-run's frames replaced the old run's"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_deleted_regions_kept_statistics_are_not_served(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let mut rng = Rng(9);
    let rows = walk(&mut rng, 300);
    let at = positions(&rows);
    let e = stored(&store, "region gone", &rows).await;
    set_run(&pool, e, "succeeded", "2026-12-24T05:00:00Z").await;
    let api = Api::new(store).await;
    let c = at[0];
    let ring = star(&mut rng, c, 8, 8.0 * STEP, 30.0 * STEP, true);
    let saved = api
        .json(
            "POST",
            "/api/v1/regions",
            &api.uploader,
            &json!({"name": "gone", "geometry": {"type": "Polygon", "coordinates": [ring]}}),
        )
        .await;
    assert_eq!(saved.status, StatusCode::CREATED);
    let id = saved.json()["id"].as_str().expect("id").to_owned();
    let body = json!({"region": id, "evaluations": [e]});
    let kept = api
        .json("POST", "/api/v1/regions/stats", &api.viewer, &body)
        .await
        .ok();
    assert!(kept["evaluations"][0]["frames_total"].as_i64() > Some(0));
    assert_eq!(api.state.stats.len(), 1, "the answer is kept");
    let deleted = api
        .send(common::request(
            "DELETE",
            &format!("/api/v1/regions/{id}"),
            &api.admin,
            None,
        ))
        .await;
    assert_eq!(deleted.status, StatusCode::NO_CONTENT);
    api.json("POST", "/api/v1/regions/stats", &api.viewer, &body)
        .await
        .problem(StatusCode::NOT_FOUND);
}
