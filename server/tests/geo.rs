//! The geospatial reads against a real PostGIS (`#[sqlx::test]`): frames filtered by place,
//! band, score and conditions, frames.csv, region statistics and saved regions, comparisons,
//! vector tiles and TileJSON. Every expected value is computed here from the rows written.

mod common;
#[path = "../../tests/support/skip.rs"]
mod skip;

use std::collections::{BTreeMap, BTreeSet};

use axum::http::{StatusCode, header};
use common::mvt::{self, MvtValue};
use common::{Api, evaluation, model, recording, request, set_run, stored};
use roadtruth_store::frames::FRAME_FIELDS;
use roadtruth_store::recordings::Indexed;
use roadtruth_store::search::CSV_FIELDS;
use roadtruth_store::{FrameRow, QueueConfig, Store};
use serde_json::{Value, json};
use sqlx::PgPool;
use uuid::Uuid;

const LAT0: f64 = -33.888;
const LON0: f64 = 151.187;
/// Frames at and after this index have no position.
const LOCATED: u64 = 290;

fn band(pct: f64) -> u8 {
    match pct {
        p if p >= 95.0 => 1,
        p if p >= 90.0 => 2,
        p if p >= 85.0 => 3,
        _ => 4,
    }
}

/// A frame along a straight track to the north-east (about 1.7 m a frame); every tenth one
/// unscored, the last ten without a position; `shift` changes the scores.
fn frame(i: u64, shift: u64) -> FrameRow {
    let mut r = FrameRow::new();
    r.insert("frame_index".into(), json!(i));
    r.insert(
        "stamp_ns".into(),
        json!(1_000_000_000 + i as i64 * 200_000_000),
    );
    if i < LOCATED {
        r.insert("lat".into(), json!(LAT0 + i as f64 * 1e-5));
        r.insert("lon".into(), json!(LON0 + i as f64 * 1.3e-5));
        let source = if (100..120).contains(&i) {
            "dead_reckoning"
        } else {
            "gnss"
        };
        r.insert("position_source".into(), json!(source));
    } else {
        r.insert("position_source".into(), json!("none"));
    }
    if i % 10 == 7 {
        let reason = if i % 20 == 7 {
            "too_few_lidar_road_pixels"
        } else {
            "no_pose"
        };
        r.insert("unscored_reason".into(), json!(reason));
    } else {
        let pct = if i == 11 {
            100.0
        } else {
            70.0 + ((i * 37 + shift) % 300) as f64 / 10.0
        };
        r.insert("validation_pct".into(), json!(pct));
        r.insert("band".into(), json!(band(pct)));
    }
    let classes = ["none", "moderate", "strong", "full"];
    r.insert("shadow_class".into(), json!(classes[(i % 4) as usize]));
    let suggested = ["good_quality", "poor_exposure", "direct_sunlight"];
    r.insert(
        "suggested_condition".into(),
        json!(suggested[((i / 3) % 3) as usize]),
    );
    r.insert("sun_in_view".into(), json!(i.is_multiple_of(4)));
    r
}

fn rows(n: u64, shift: u64) -> Vec<FrameRow> {
    (0..n).map(|i| frame(i, shift)).collect()
}

fn f64_of(row: &FrameRow, key: &str) -> Option<f64> {
    row.get(key).and_then(Value::as_f64)
}

fn str_of<'a>(row: &'a FrameRow, key: &str) -> Option<&'a str> {
    row.get(key).and_then(Value::as_str)
}

fn index_of(row: &FrameRow) -> u64 {
    row["frame_index"].as_u64().unwrap_or(u64::MAX)
}

/// Percent-encodes a query value.
fn encode(text: &str) -> String {
    text.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-_.~".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

/// Ray casting: whether (x, y) is inside the ring (points on an edge are not tested here).
fn inside(ring: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut inside = false;
    for w in ring.windows(2) {
        let ([x1, y1], [x2, y2]) = (w[0], w[1]);
        if (y1 > y) != (y2 > y) && x < x1 + (y - y1) / (y2 - y1) * (x2 - x1) {
            inside = !inside;
        }
    }
    inside
}

/// A quadrilateral across the track (its vertices off the frames' grid).
fn quad() -> Vec<[f64; 2]> {
    vec![
        [LON0 + 40.37e-5, LAT0 + 1.13e-5],
        [LON0 + 160.21e-5, LAT0 + 60.77e-5],
        [LON0 + 120.93e-5, LAT0 + 140.41e-5],
        [LON0 - 10.51e-5, LAT0 + 70.29e-5],
        [LON0 + 40.37e-5, LAT0 + 1.13e-5],
    ]
}

fn polygon(ring: &[[f64; 2]]) -> Value {
    json!({"type": "Polygon", "coordinates": [ring]})
}

/// Every frame index of the list, following `next` with pages of `limit`.
async fn all_pages(api: &Api, path: &str, limit: u32) -> Vec<u64> {
    let mut seen = Vec::new();
    let mut after: Option<String> = None;
    for _ in 0..1000 {
        let mut url = format!("{path}&limit={limit}");
        if let Some(a) = &after {
            url = format!("{url}&after={a}");
        }
        let page = api.get(&url).await.ok();
        let items = page["items"].as_array().expect("items");
        assert!(items.len() <= limit as usize);
        seen.extend(
            items
                .iter()
                .map(|f| f["frame_index"].as_u64().expect("index")),
        );
        match page["next"].as_str() {
            Some(next) => after = Some(next.to_owned()),
            None => return seen,
        }
    }
    panic!("{path}: the pages do not end");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn filtered_frame_pages_concatenate_to_the_frames_that_pass(pool: PgPool) {
    type Keep = Box<dyn Fn(&FrameRow) -> bool>;
    let store = Store::from_pool(pool);
    let rows = rows(300, 0);
    let e = stored(&store, "drive", &rows).await;
    let api = Api::new(store).await;
    let base = format!("/api/v1/evaluations/{e}/frames?");
    let ring = quad();
    let quad_json = polygon(&ring).to_string();

    let located = |r: &FrameRow| f64_of(r, "lon").zip(f64_of(r, "lat"));
    let (w, s, east, n) = (
        LON0 + 50.5 * 1.3e-5,
        LAT0 + 30.5e-5,
        LON0 + 200.5 * 1.3e-5,
        LAT0 + 180.5e-5,
    );
    let cases: Vec<(String, Keep)> = vec![
        (String::new(), Box::new(|_| true)),
        (
            format!("bbox={w},{s},{east},{n}"),
            Box::new(move |r| {
                located(r).is_some_and(|(x, y)| x >= w && x <= east && y >= s && y <= n)
            }),
        ),
        (
            format!("polygon={}", encode(&quad_json)),
            Box::new(move |r| located(r).is_some_and(|(x, y)| inside(&ring, x, y))),
        ),
        (
            "band=1,4".into(),
            Box::new(|r| matches!(r.get("band").and_then(Value::as_u64), Some(1 | 4))),
        ),
        (
            "min_pct=80.5&max_pct=92".into(),
            Box::new(|r| f64_of(r, "validation_pct").is_some_and(|p| (80.5..=92.0).contains(&p))),
        ),
        (
            "unscored=true".into(),
            Box::new(|r| r.contains_key("unscored_reason")),
        ),
        (
            "unscored=false&shadow_class=strong,none".into(),
            Box::new(|r| {
                !r.contains_key("unscored_reason")
                    && matches!(str_of(r, "shadow_class"), Some("strong" | "none"))
            }),
        ),
        (
            "shadow_class=full".into(),
            Box::new(|r| str_of(r, "shadow_class") == Some("full")),
        ),
        (
            "position_source=dead_reckoning,none&sun_in_view=true".into(),
            Box::new(|r| {
                matches!(
                    str_of(r, "position_source"),
                    Some("dead_reckoning" | "none")
                ) && r["sun_in_view"] == json!(true)
            }),
        ),
        (
            format!("suggested_condition=poor_exposure&band=3&bbox={w},{s},{east},{n}"),
            Box::new(move |r| {
                str_of(r, "suggested_condition") == Some("poor_exposure")
                    && r.get("band").and_then(Value::as_u64) == Some(3)
                    && located(r).is_some_and(|(x, y)| x >= w && x <= east && y >= s && y <= n)
            }),
        ),
    ];
    for (query, keep) in &cases {
        let want: Vec<u64> = rows.iter().filter(|r| keep(r)).map(index_of).collect();
        assert!(!want.is_empty(), "{query}: the case selects nothing");
        let got = all_pages(&api, &format!("{base}{query}"), 7).await;
        assert_eq!(got, want, "{query}");
    }
    // The polygon case is not a trivial one.
    let in_quad = rows
        .iter()
        .filter(|r| located(r).is_some_and(|(x, y)| inside(&quad(), x, y)))
        .count();
    assert!((20..250).contains(&in_quad), "{in_quad}");

    // The body variant gives the same frames.
    let body = json!({"polygon": polygon(&quad()), "band": [2, 3], "limit": 500});
    let page = api
        .json(
            "POST",
            &format!("/api/v1/evaluations/{e}/frames/search"),
            &api.viewer,
            &body,
        )
        .await
        .ok();
    let got: Vec<u64> = page["items"]
        .as_array()
        .expect("items")
        .iter()
        .map(|f| f["frame_index"].as_u64().expect("index"))
        .collect();
    let want: Vec<u64> = rows
        .iter()
        .filter(|r| {
            located(r).is_some_and(|(x, y)| inside(&quad(), x, y))
                && matches!(r.get("band").and_then(Value::as_u64), Some(2 | 3))
        })
        .map(index_of)
        .collect();
    assert_eq!(got, want);
    // A frame carries every column and its position.
    let first = &page["items"][0];
    assert_eq!(first["geom"]["type"], "Point");
    for field in FRAME_FIELDS {
        assert!(first.get(*field).is_some(), "{field} missing: {first}");
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn malformed_places_and_filters_are_400_problems_that_say_why(pool: PgPool) {
    let store = Store::from_pool(pool);
    let e = stored(&store, "drive", &rows(20, 0)).await;
    let api = Api::new(store).await;
    let bowtie = json!({"type": "Polygon", "coordinates": [[
        [LON0, LAT0], [LON0 + 0.003, LAT0 + 0.003], [LON0 + 0.003, LAT0],
        [LON0, LAT0 + 0.003], [LON0, LAT0]]]});
    let base = format!("/api/v1/evaluations/{e}/frames");
    let out_of_range =
        json!({"type": "Polygon", "coordinates": [[[0, 0], [0, 95], [1, 1], [0, 0]]]});
    let open = json!({"type": "Polygon", "coordinates": [[[0, 0], [0, 1], [1, 1], [1, 0]]]});
    for (query, says) in [
        (
            format!("polygon={}", encode(&bowtie.to_string())),
            "Self-intersection",
        ),
        (
            format!("polygon={}", encode(&out_of_range.to_string())),
            "latitude 95",
        ),
        (
            format!("polygon={}", encode(&open.to_string())),
            "not closed",
        ),
        ("polygon=%7Bnot".to_owned(), "not GeoJSON"),
        ("bbox=151.2,-33.9,151.1,-33.8".to_owned(), "east of"),
        ("bbox=151.1,-33.8,151.2,-33.9".to_owned(), "north of"),
        ("bbox=1,2,3".to_owned(), "four numbers"),
        (
            "bbox=0,0,1,1&region=00000000-0000-0000-0000-000000000000".to_owned(),
            "not several",
        ),
        ("band=5".to_owned(), "band 5"),
        ("band=x".to_owned(), "band"),
        ("min_pct=90&max_pct=80".to_owned(), "above max_pct"),
        ("min_pct=-1".to_owned(), "outside 0..100"),
        ("shadow_class=dark".to_owned(), "moderate"),
        ("position_source=gps".to_owned(), "dead_reckoning"),
        ("limit=0".to_owned(), "limit"),
        ("colour=red".to_owned(), "colour"),
    ] {
        let detail = api
            .get(&format!("{base}?{query}"))
            .await
            .problem(StatusCode::BAD_REQUEST);
        assert!(detail.contains(says), "{query}: {detail}");
    }
    // The body variant and the region statistics check the same way.
    let detail = api
        .json(
            "POST",
            &format!("{base}/search"),
            &api.viewer,
            &json!({"polygon": bowtie}),
        )
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(detail.contains("Self-intersection"), "{detail}");
    let detail = api
        .json(
            "POST",
            "/api/v1/regions/stats",
            &api.viewer,
            &json!({"polygon": bowtie, "evaluations": [e]}),
        )
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(detail.contains("Self-intersection"), "{detail}");
    let detail = api
        .json(
            "POST",
            "/api/v1/regions/stats",
            &api.viewer,
            &json!({"bbox": [1, 1, 0, 0], "evaluations": [e]}),
        )
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(detail.contains("east of"), "{detail}");
    // An unknown region or evaluation is a 404.
    let nobody = Uuid::now_v7();
    api.get(&format!("{base}?region={nobody}"))
        .await
        .problem(StatusCode::NOT_FOUND);
    api.get(&format!("/api/v1/evaluations/{nobody}/frames"))
        .await
        .problem(StatusCode::NOT_FOUND);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn frames_csv_has_the_offline_header_and_one_line_per_frame(pool: PgPool) {
    let store = Store::from_pool(pool);
    // More than two export pages, scored and unscored, with and without a position.
    let rows: Vec<FrameRow> = (0..4100)
        .map(|i| frame(i % 300 + (i / 300) * 1000, 0))
        .collect();
    let rows: Vec<FrameRow> = rows
        .into_iter()
        .enumerate()
        .map(|(n, mut r)| {
            r.insert("frame_index".into(), json!(n));
            r
        })
        .collect();
    let e = stored(&store, "drive", &rows).await;
    let api = Api::new(store).await;
    let a = api
        .get(&format!("/api/v1/evaluations/{e}/frames.csv"))
        .await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(a.header(header::CONTENT_TYPE).starts_with("text/csv"));
    let text = String::from_utf8(a.body.to_vec()).expect("utf-8");
    let mut lines = text.lines();
    let header = lines.next().expect("header");
    assert_eq!(header, CSV_FIELDS.join(","));
    assert_eq!(FRAME_FIELDS.len(), CSV_FIELDS.len() + 1);
    let lines: Vec<&str> = lines.collect();
    assert_eq!(lines.len(), rows.len());
    for (line, row) in lines.iter().zip(&rows) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), CSV_FIELDS.len(), "{line}");
        for (name, cell) in CSV_FIELDS.iter().zip(&cells) {
            let want = match row.get(*name) {
                None | Some(Value::Null) => String::new(),
                Some(Value::String(s)) => s.clone(),
                Some(v) => v.to_string(),
            };
            assert_eq!(*cell, want, "frame {} {name}", row["frame_index"]);
        }
    }
    api.get(&format!(
        "/api/v1/evaluations/{}/frames.csv",
        Uuid::now_v7()
    ))
    .await
    .problem(StatusCode::NOT_FOUND);
}

/// The statistics the API must give, computed from the rows inside.
fn expected_stats(rows: &[&FrameRow]) -> Value {
    let mut pcts: Vec<f64> = rows
        .iter()
        .filter_map(|r| f64_of(r, "validation_pct"))
        .collect();
    pcts.sort_by(f64::total_cmp);
    let n = pcts.len();
    // percentile_cont: linear between the neighbours of position q·(n − 1).
    let quantile = |q: f64| {
        let at = q * (n - 1) as f64;
        let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
        pcts[lo] + (at - lo as f64) * (pcts[hi] - pcts[lo])
    };
    let mut histogram = vec![0u64; 100];
    let mut bands: BTreeMap<String, u64> = (1..=4).map(|b| (b.to_string(), 0)).collect();
    for &p in &pcts {
        histogram[(p.floor() as usize).min(99)] += 1;
        *bands.entry(band(p).to_string()).or_default() += 1;
    }
    let mut reasons: BTreeMap<String, u64> = BTreeMap::new();
    for r in rows {
        if let Some(reason) = str_of(r, "unscored_reason") {
            *reasons.entry(reason.to_owned()).or_default() += 1;
        }
    }
    json!({
        "frames_total": rows.len(),
        "frames_scored": n,
        "band_counts": bands,
        "mean_validation_pct": pcts.iter().sum::<f64>() / n as f64,
        "median_validation_pct": quantile(0.5),
        "p10_validation_pct": quantile(0.1),
        "histogram": histogram,
        "unscored_by_reason": reasons,
    })
}

fn assert_stats(got: &Value, want: &Value) {
    for key in [
        "frames_total",
        "frames_scored",
        "band_counts",
        "histogram",
        "unscored_by_reason",
    ] {
        assert_eq!(got[key], want[key], "{key}");
    }
    for key in [
        "mean_validation_pct",
        "median_validation_pct",
        "p10_validation_pct",
    ] {
        let (g, w) = (
            got[key].as_f64().expect(key),
            want[key].as_f64().expect(key),
        );
        assert!((g - w).abs() < 1e-9, "{key}: {g} is not {w}");
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn region_stats_equal_the_statistics_of_the_rows_inside(pool: PgPool) {
    let store = Store::from_pool(pool);
    let (rows_a, rows_b) = (rows(300, 0), rows(300, 113));
    let a = stored(&store, "one", &rows_a).await;
    let b = stored(&store, "two", &rows_b).await;
    let api = Api::new(store).await;
    let ring = quad();
    let within = |rows: &[FrameRow]| -> Value {
        let inside_rows: Vec<&FrameRow> = rows
            .iter()
            .filter(|r| {
                f64_of(r, "lon")
                    .zip(f64_of(r, "lat"))
                    .is_some_and(|(x, y)| inside(&ring, x, y))
            })
            .collect();
        expected_stats(&inside_rows)
    };
    let by_polygon = api
        .json(
            "POST",
            "/api/v1/regions/stats",
            &api.viewer,
            &json!({"polygon": polygon(&ring), "evaluations": [b, a]}),
        )
        .await
        .ok();
    let got = by_polygon["evaluations"].as_array().expect("evaluations");
    assert_eq!(got.len(), 2);
    assert_eq!(got[0]["evaluation"], json!(b));
    assert_stats(&got[0], &within(&rows_b));
    assert_stats(&got[1], &within(&rows_a));

    // A saved region gives the same answer; a bbox around everything, every located frame.
    let saved = api
        .json(
            "POST",
            "/api/v1/regions",
            &api.uploader,
            &json!({"name": "quad", "geometry": polygon(&ring)}),
        )
        .await;
    assert_eq!(
        saved.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&saved.body)
    );
    let region = saved.json()["id"].as_str().expect("id").to_owned();
    let by_region = api
        .json(
            "POST",
            "/api/v1/regions/stats",
            &api.viewer,
            &json!({"region": region, "evaluations": [b, a]}),
        )
        .await
        .ok();
    assert_eq!(by_region, by_polygon);
    let everything = api
        .json(
            "POST",
            "/api/v1/regions/stats",
            &api.viewer,
            &json!({"bbox": [150, -35, 152, -33], "evaluations": [a]}),
        )
        .await
        .ok();
    let located: Vec<&FrameRow> = rows_a.iter().filter(|r| r.contains_key("lat")).collect();
    assert_stats(&everything["evaluations"][0], &expected_stats(&located));

    // An empty area has zero counts and no means; unknown evaluations are 404.
    let empty = api
        .json(
            "POST",
            "/api/v1/regions/stats",
            &api.viewer,
            &json!({"bbox": [0, 0, 1, 1], "evaluations": [a]}),
        )
        .await
        .ok();
    assert_eq!(empty["evaluations"][0]["frames_total"], 0);
    assert_eq!(empty["evaluations"][0]["mean_validation_pct"], Value::Null);
    api.json(
        "POST",
        "/api/v1/regions/stats",
        &api.viewer,
        &json!({"bbox": [0, 0, 1, 1], "evaluations": [a, Uuid::now_v7()]}),
    )
    .await
    .problem(StatusCode::NOT_FOUND);
    api.json(
        "POST",
        "/api/v1/regions/stats",
        &api.viewer,
        &json!({"evaluations": [a]}),
    )
    .await
    .problem(StatusCode::BAD_REQUEST);
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn saved_regions_are_validated_listed_exported_and_deleted_by_role(pool: PgPool) {
    let store = Store::from_pool(pool);
    let rows = rows(300, 0);
    let e = stored(&store, "drive", &rows).await;
    let api = Api::new(store).await;
    let ring = quad();
    let body = json!({"name": "campus", "geometry": polygon(&ring)});
    api.json("POST", "/api/v1/regions", &api.viewer, &body)
        .await
        .problem(StatusCode::FORBIDDEN);
    let created = api
        .json("POST", "/api/v1/regions", &api.uploader, &body)
        .await;
    assert_eq!(created.status, StatusCode::CREATED);
    let region = created.json();
    assert_eq!(region["name"], "campus");
    assert_eq!(region["geometry"]["type"], "MultiPolygon");
    assert!(
        region["area_m2"].as_f64().is_some_and(|a| a > 1000.0),
        "{region}"
    );
    let id = region["id"].as_str().expect("id").to_owned();
    let detail = api
        .json("POST", "/api/v1/regions", &api.uploader, &body)
        .await
        .problem(StatusCode::CONFLICT);
    assert!(detail.contains("campus"), "{detail}");
    for (bad, says) in [
        (json!({"name": "", "geometry": polygon(&ring)}), "1 to 256"),
        (
            json!({"name": "x".repeat(257), "geometry": polygon(&ring)}),
            "1 to 256",
        ),
        (
            json!({"name": "p", "geometry": {"type": "Point", "coordinates": [0, 0]}}),
            "Polygon",
        ),
        (
            json!({"name": "bow", "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]}}),
            "Self-intersection",
        ),
    ] {
        let detail = api
            .json("POST", "/api/v1/regions", &api.uploader, &bad)
            .await
            .problem(StatusCode::BAD_REQUEST);
        assert!(detail.contains(says), "{detail}");
    }

    let list = api.get("/api/v1/regions").await.ok();
    assert_eq!(list["items"].as_array().map(Vec::len), Some(1));
    assert_eq!(list["items"][0]["id"], json!(id));
    let one = api.get(&format!("/api/v1/regions/{id}")).await.ok();
    let lon = one["geometry"]["coordinates"][0][0][1][0]
        .as_f64()
        .expect("lon");
    assert!((lon - ring[1][0]).abs() < 1e-9, "{lon}");

    let a = api
        .get(&format!(
            "/api/v1/regions/{id}/frames.geojson?evaluation={e}"
        ))
        .await;
    let collection = a.ok();
    assert_eq!(a.header(header::CONTENT_TYPE), "application/geo+json");
    let got: Vec<u64> = collection["features"]
        .as_array()
        .expect("features")
        .iter()
        .map(|f| f["properties"]["frame_index"].as_u64().expect("index"))
        .collect();
    let want: Vec<u64> = rows
        .iter()
        .filter(|r| {
            f64_of(r, "lon")
                .zip(f64_of(r, "lat"))
                .is_some_and(|(x, y)| inside(&ring, x, y))
        })
        .map(index_of)
        .collect();
    assert_eq!(got, want);

    api.send(request(
        "DELETE",
        &format!("/api/v1/regions/{id}"),
        &api.uploader,
        None,
    ))
    .await
    .problem(StatusCode::FORBIDDEN);
    let gone = api
        .send(request(
            "DELETE",
            &format!("/api/v1/regions/{id}"),
            &api.admin,
            None,
        ))
        .await;
    assert_eq!(gone.status, StatusCode::NO_CONTENT);
    api.get(&format!("/api/v1/regions/{id}"))
        .await
        .problem(StatusCode::NOT_FOUND);
    api.get(&format!(
        "/api/v1/regions/{id}/frames.geojson?evaluation={e}"
    ))
    .await
    .problem(StatusCode::NOT_FOUND);
}

/// A frame with every field set (so a reader sees every field name).
fn full_frame(i: u64) -> FrameRow {
    let mut r = frame(i, 0);
    for (n, field) in FRAME_FIELDS.iter().enumerate() {
        let unlocated = i >= LOCATED && matches!(*field, "lat" | "lon");
        if r.contains_key(*field)
            || unlocated
            || *field == "unscored_reason"
            || *field == "validation_pct"
        {
            continue;
        }
        let value = match *field {
            "band" => continue,
            "pose_source" | "overlay_key" | "path_source" | "forward_source" => {
                json!(format!("{field}-{i}"))
            }
            "deskewed" => json!(true),
            "rings_used" | "scans_accumulated" => json!(i + n as u64),
            f if f.ends_with("_positive") || f.ends_with("_negative") || f.ends_with("pixels") => {
                json!(i * 10 + n as u64)
            }
            "occluded_points" => json!(i),
            _ => json!(i as f64 * 0.25 + n as f64),
        };
        r.insert((*field).into(), value);
    }
    r
}

/// `ogrinfo -al -so` of the GeoJSON `body`: WGS 84, `count` features, every field.
fn check_with_ogrinfo(body: &[u8], count: usize, name: &str) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    std::fs::write(&path, body).expect("written");
    let out = std::process::Command::new("ogrinfo")
        .args(["-al", "-so"])
        .arg(&path)
        .output()
        .expect("ogrinfo runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("WGS 84"), "{text}");
    assert!(text.contains("EPSG") && text.contains("4326"), "{text}");
    assert!(text.contains(&format!("Feature Count: {count}")), "{text}");
    assert!(text.contains("Geometry: Point"), "{text}");
    for field in FRAME_FIELDS {
        assert!(
            text.lines().any(|l| l.starts_with(&format!("{field}: "))),
            "ogrinfo does not list {field}:\n{text}"
        );
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn ogrinfo_reads_frames_geojson_and_a_regions_frames_geojson(pool: PgPool) {
    if std::process::Command::new("ogrinfo")
        .arg("--version")
        .output()
        .is_err()
    {
        skip::skip_or_fail("ogrinfo (Debian gdal-bin) is not installed");
        return;
    }
    let store = Store::from_pool(pool);
    let rows: Vec<FrameRow> = (0..300).map(full_frame).collect();
    let e = stored(&store, "drive", &rows).await;
    let api = Api::new(store).await;
    let all = api
        .get(&format!("/api/v1/evaluations/{e}/frames.geojson"))
        .await;
    assert_eq!(all.status, StatusCode::OK);
    check_with_ogrinfo(&all.body, LOCATED as usize, "frames.geojson");

    let ring = quad();
    let region = api
        .json(
            "POST",
            "/api/v1/regions",
            &api.uploader,
            &json!({"name": "quad", "geometry": polygon(&ring)}),
        )
        .await
        .json();
    let id = region["id"].as_str().expect("id");
    let inside_count = rows
        .iter()
        .filter(|r| {
            f64_of(r, "lon")
                .zip(f64_of(r, "lat"))
                .is_some_and(|(x, y)| inside(&ring, x, y))
        })
        .count();
    let part = api
        .get(&format!(
            "/api/v1/regions/{id}/frames.geojson?evaluation={e}"
        ))
        .await;
    assert_eq!(part.status, StatusCode::OK);
    check_with_ogrinfo(&part.body, inside_count, "region.geojson");
}

/// A finished evaluation's tile is kept in memory (the same bytes again); running the
/// evaluation again gives a new ETag, so the kept tile is never served for new frames.
#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_kept_tile_is_never_served_after_its_evaluation_changes(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let e = stored(&store, "kept", &rows(300, 0)).await;
    set_run(&pool, e, "succeeded", "2026-12-21T10:00:00Z").await;
    let api = Api::new(store.clone()).await;
    let path = format!("/tiles/0/0/0.mvt?evaluation={e}");
    let points = |body: &[u8]| {
        mvt::decode(body)
            .iter()
            .find(|l| l.name == "frames")
            .map_or(0, |l| l.features.len())
    };
    let first = api.get(&path).await;
    assert_eq!(first.status, StatusCode::OK);
    assert_eq!(points(&first.body), LOCATED as usize);
    let again = api.get(&path).await;
    assert_eq!(again.body, first.body);
    assert_eq!(again.header(header::ETAG), first.header(header::ETAG));

    // Run again: 100 more located frames, finished later.
    set_run(&pool, e, "running", "2026-12-21T11:00:00Z").await;
    let more: Vec<FrameRow> = (0..100)
        .map(|j| {
            let mut r = frame(j, 0);
            r.insert("frame_index".into(), json!(300 + j));
            r
        })
        .collect();
    store.write_frames(e, &more).await.expect("more frames");
    set_run(&pool, e, "succeeded", "2026-12-21T11:00:00Z").await;
    let rerun = api.get(&path).await;
    assert_eq!(rerun.status, StatusCode::OK);
    assert_ne!(rerun.header(header::ETAG), first.header(header::ETAG));
    assert!(
        points(&rerun.body) > LOCATED as usize,
        "the re-run's tile has the new frames: {} points",
        points(&rerun.body)
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn kept_region_statistics_follow_their_evaluations(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let e = stored(&store, "stats kept", &rows(300, 0)).await;
    let api = Api::new(store.clone()).await;
    let body = json!({"bbox": [-180, -90, 180, 90], "evaluations": [e]});
    // The statistics of the one evaluation, as the API answers them.
    let ask = || async {
        api.json("POST", "/api/v1/regions/stats", &api.viewer, &body)
            .await
            .ok()["evaluations"][0]
            .clone()
    };
    let more = |from: u64| -> Vec<FrameRow> {
        (0..50)
            .map(|j| {
                let mut r = frame(j, 0);
                r.insert("frame_index".into(), json!(from + j));
                r
            })
            .collect()
    };

    // While it runs, every answer is computed afresh.
    let running = ask().await;
    store
        .write_frames(e, &more(300))
        .await
        .expect("more frames");
    let grown = ask().await;
    assert_eq!(
        grown["frames_total"].as_i64(),
        running["frames_total"].as_i64().map(|n| n + 50)
    );

    // Succeeded: kept, the same answer twice, and the same as a fresh computation.
    set_run(&pool, e, "succeeded", "2026-12-21T10:00:00Z").await;
    let first = ask().await;
    assert_eq!(first, grown);
    assert_eq!(api.state.stats.len(), 1);
    let again = ask().await;
    assert_eq!(again, first);

    // Run again with more frames: the kept answer is never served for the new run.
    set_run(&pool, e, "running", "2026-12-21T11:00:00Z").await;
    store
        .write_frames(e, &more(350))
        .await
        .expect("more frames");
    set_run(&pool, e, "succeeded", "2026-12-21T11:00:00Z").await;
    let rerun = ask().await;
    assert_eq!(
        rerun["frames_total"].as_i64(),
        first["frames_total"].as_i64().map(|n| n + 50)
    );
    assert_eq!(api.state.stats.len(), 2);
}

const EARTH_M: f64 = 6_378_137.0;

fn mercator(lon: f64, lat: f64) -> (f64, f64) {
    let lat = lat.to_radians();
    (
        EARTH_M * lon.to_radians(),
        EARTH_M * (std::f64::consts::FRAC_PI_4 + lat / 2.0).tan().ln(),
    )
}

/// The tile holding (lon, lat) at zoom z, and its EPSG:3857 bounds (west, south, side).
fn tile_of(lon: f64, lat: f64, z: u32) -> (u32, u32, f64, f64, f64) {
    let half = std::f64::consts::PI * EARTH_M;
    let side = 2.0 * half / f64::from(1u32 << z);
    let (x, y) = mercator(lon, lat);
    let (col, row) = (((x + half) / side).floor(), ((half - y) / side).floor());
    (
        col as u32,
        row as u32,
        -half + col * side,
        half - (row + 1.0) * side,
        side,
    )
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_tile_holds_the_frames_inside_it_with_their_properties_and_revalidates(pool: PgPool) {
    let store = Store::from_pool(pool);
    let rows = rows(300, 0);
    let e = stored(&store, "drive", &rows).await;
    // The recording's GNSS track, through its index job.
    let job = store
        .claim("test", &QueueConfig::default())
        .await
        .expect("claim")
        .expect("the index job");
    let track: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| f64_of(r, "lon").zip(f64_of(r, "lat")))
        .collect();
    let indexed = Indexed {
        format: "mcap".into(),
        summary: json!({}),
        track,
        start_ns: Some(0),
        end_ns: Some(1),
        duration_s: 60.0,
    };
    assert!(store.finish_index(&job, &indexed).await.expect("indexed"));
    let api = Api::new(store.clone()).await;

    let z = 17;
    let (x, y, west, south, side) = tile_of(LON0 + 100.0 * 1.3e-5, LAT0 + 100e-5, z);
    let path = format!("/tiles/{z}/{x}/{y}.mvt?evaluation={e}");
    let a = api.get(&path).await;
    assert_eq!(
        a.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    assert_eq!(
        a.header(header::CONTENT_TYPE),
        "application/vnd.mapbox-vector-tile"
    );
    assert!(a.header(header::CACHE_CONTROL).contains("private"));
    let etag = a.header(header::ETAG).to_owned();
    assert!(etag.starts_with('"') && etag.len() > 10, "{etag}");
    let layers = mvt::decode(&a.body);
    let names: Vec<&str> = layers.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names, ["frames", "track"]);
    let frames = &layers[0];
    assert_eq!((frames.version, frames.extent), (2, 4096));

    // Frames inside the tile are all there; frames beyond its 64-unit buffer are not.
    let buffer = side * 64.0 / 4096.0;
    let within = |r: &FrameRow, grow: f64| {
        f64_of(r, "lon")
            .zip(f64_of(r, "lat"))
            .is_some_and(|(lon, lat)| {
                let (mx, my) = mercator(lon, lat);
                mx >= west - grow
                    && mx <= west + side + grow
                    && my >= south - grow
                    && my <= south + side + grow
            })
    };
    let got: BTreeSet<u64> = frames
        .features
        .iter()
        .map(|f| f.properties["frame_index"].as_f64().expect("frame_index") as u64)
        .collect();
    let surely: BTreeSet<u64> = rows
        .iter()
        .filter(|r| within(r, -1e-3))
        .map(index_of)
        .collect();
    let maybe: BTreeSet<u64> = rows
        .iter()
        .filter(|r| within(r, buffer + 1e-3))
        .map(index_of)
        .collect();
    assert!(
        surely.len() > 20 && surely.len() < LOCATED as usize,
        "{}",
        surely.len()
    );
    assert!(got.is_superset(&surely) && got.is_subset(&maybe), "{got:?}");
    for f in &frames.features {
        assert_eq!(f.geom_type, 1, "a point");
        let i = f.properties["frame_index"].as_f64().expect("index") as usize;
        let row = &rows[i];
        if let Some(pct) = f64_of(row, "validation_pct") {
            assert_eq!(f.properties["validation_pct"].as_f64(), Some(pct));
            assert_eq!(f.properties["band"].as_f64(), Some(f64::from(band(pct))));
            assert!(!f.properties.contains_key("unscored_reason"));
        } else {
            assert_eq!(f.properties["band"].as_f64(), Some(0.0));
            assert!(!f.properties.contains_key("validation_pct"));
            assert_eq!(
                f.properties["unscored_reason"],
                MvtValue::String(str_of(row, "unscored_reason").expect("reason").to_owned())
            );
        }
        // The point is where the frame is, to a tile unit.
        let (mx, my) = mercator(
            f64_of(row, "lon").expect("lon"),
            f64_of(row, "lat").expect("lat"),
        );
        let (tx, ty) = (
            (mx - west) / side * 4096.0,
            (south + side - my) / side * 4096.0,
        );
        let (vx, vy) = f.vertices[0];
        assert!(
            (vx as f64 - tx).abs() <= 1.0 && (vy as f64 - ty).abs() <= 1.0,
            "{i}: {vx},{vy} vs {tx},{ty}"
        );
    }
    assert_eq!(layers[1].features.len(), 1);
    assert_eq!(layers[1].features[0].geom_type, 2, "the track is a line");

    // The same tile again with its ETag is a 304; new frames make a new ETag.
    let mut again = request("GET", &path, &api.viewer, None);
    again
        .headers_mut()
        .insert(header::IF_NONE_MATCH, etag.parse().expect("header"));
    let not_modified = api.send(again).await;
    assert_eq!(not_modified.status, StatusCode::NOT_MODIFIED);
    assert!(not_modified.body.is_empty());
    assert_eq!(not_modified.header(header::ETAG), etag);
    store
        .evaluation_progress(e, 300, 270)
        .await
        .expect("progress");
    let changed = api.get(&path).await;
    assert_eq!(changed.status, StatusCode::OK);
    assert_ne!(changed.header(header::ETAG), etag);

    // A tile far away is empty; addresses outside the pyramid are 400s.
    let empty = api.get(&format!("/tiles/{z}/0/0.mvt?evaluation={e}")).await;
    assert_eq!(empty.status, StatusCode::OK);
    assert!(mvt::decode(&empty.body).is_empty());
    for bad in [
        "23/0/0.mvt",
        "3/8/0.mvt",
        "3/0/8.mvt",
        "3/0/0.png",
        "3/0/x.mvt",
        "a/0/0.mvt",
    ] {
        api.get(&format!("/tiles/{bad}?evaluation={e}"))
            .await
            .problem(StatusCode::BAD_REQUEST);
    }
    api.get(&format!("/tiles/3/0/0.mvt?evaluation={}", Uuid::now_v7()))
        .await
        .problem(StatusCode::NOT_FOUND);
    api.send(
        axum::http::Request::get(path.as_str())
            .body(axum::body::Body::empty())
            .expect("request"),
    )
    .await
    .problem(StatusCode::UNAUTHORIZED);

    // TileJSON: the template, the zooms, the frames' bounds, the layers.
    let mut tj = request(
        "GET",
        &format!("/api/v1/evaluations/{e}/tiles.json"),
        &api.viewer,
        None,
    );
    tj.headers_mut()
        .insert(header::HOST, "maps.example:8080".parse().expect("host"));
    let doc = api.send(tj).await.ok();
    assert_eq!(doc["tilejson"], "3.0.0");
    assert_eq!(
        doc["tiles"][0],
        json!(format!(
            "http://maps.example:8080/tiles/{{z}}/{{x}}/{{y}}.mvt?evaluation={e}"
        ))
    );
    assert_eq!(
        (doc["minzoom"].clone(), doc["maxzoom"].clone()),
        (json!(0), json!(22))
    );
    let lons: Vec<f64> = rows.iter().filter_map(|r| f64_of(r, "lon")).collect();
    let lats: Vec<f64> = rows.iter().filter_map(|r| f64_of(r, "lat")).collect();
    let want = [
        lons.iter().copied().fold(f64::INFINITY, f64::min),
        lats.iter().copied().fold(f64::INFINITY, f64::min),
        lons.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        lats.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ];
    for (k, w) in want.iter().enumerate() {
        let g = doc["bounds"][k].as_f64().expect("bound");
        assert!((g - w).abs() < 1e-9, "bounds[{k}] {g} is not {w}");
    }
    let layer_ids: Vec<&str> = doc["vector_layers"]
        .as_array()
        .expect("layers")
        .iter()
        .filter_map(|l| l["id"].as_str())
        .collect();
    assert_eq!(layer_ids, ["frames", "track"]);
    assert!(doc["vector_layers"][0]["fields"]["validation_pct"].is_string());
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_comparison_gives_each_cells_means_and_their_difference(pool: PgPool) {
    let store = Store::from_pool(pool);
    let (rows_a, rows_b) = (rows(300, 0), rows(300, 151));
    let a = stored(&store, "one", &rows_a).await;
    let b = stored(&store, "two", &rows_b).await;
    let api = Api::new(store).await;
    let cell = 50.0;
    let bbox = [LON0 - 0.001, LAT0 - 0.001, LON0 + 0.002, LAT0 + 0.002];
    let q = format!(
        "/api/v1/compare?evaluations={a},{b}&bbox={},{},{},{}&cell_m={cell}",
        bbox[0], bbox[1], bbox[2], bbox[3]
    );
    let answer = api.get(&q).await.ok();

    let features = answer["cells"]["features"].as_array().expect("features");
    assert_eq!(answer["cells"]["type"], "FeatureCollection");
    // Each scored frame in the bbox falls in exactly one returned cell (by its WGS 84 bounds);
    // per cell, (frames, sum) of a and of b from the rows.
    let bounds: Vec<[f64; 4]> = features
        .iter()
        .map(|f| {
            let ring = f["geometry"]["coordinates"][0].as_array().expect("ring");
            let xs: Vec<f64> = ring.iter().filter_map(|p| p[0].as_f64()).collect();
            let ys: Vec<f64> = ring.iter().filter_map(|p| p[1].as_f64()).collect();
            let (lo, hi) = (
                |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min),
                |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            [lo(&xs), lo(&ys), hi(&xs), hi(&ys)]
        })
        .collect();
    let mut want = vec![[(0u64, 0.0f64); 2]; features.len()];
    let mut placed = 0;
    for (k, rows) in [&rows_a, &rows_b].into_iter().enumerate() {
        for r in rows {
            let (Some(lon), Some(lat), Some(pct)) = (
                f64_of(r, "lon"),
                f64_of(r, "lat"),
                f64_of(r, "validation_pct"),
            ) else {
                continue;
            };
            if !(lon >= bbox[0] && lon <= bbox[2] && lat >= bbox[1] && lat <= bbox[3]) {
                continue;
            }
            let cells: Vec<usize> = (0..bounds.len())
                .filter(|&c| {
                    let [w, s, e, n] = bounds[c];
                    lon >= w - 1e-9 && lon <= e + 1e-9 && lat >= s - 1e-9 && lat <= n + 1e-9
                })
                .collect();
            assert!(
                !cells.is_empty(),
                "frame {} is in no cell",
                r["frame_index"]
            );
            // On a shared edge (within 1e-9°) a point touches two cells; take the one whose
            // counts still allow it.
            let c = cells[0];
            want[c][k].0 += 1;
            want[c][k].1 += pct;
            placed += 1;
        }
    }
    let served: u64 = features
        .iter()
        .map(|f| {
            f["properties"]["frames_a"].as_u64().unwrap_or(0)
                + f["properties"]["frames_b"].as_u64().unwrap_or(0)
        })
        .sum();
    assert_eq!(served, placed);
    assert!(features.len() >= 5, "{}", features.len());
    for (f, &[(na, sa), (nb, sb)]) in features.iter().zip(&want) {
        let p = &f["properties"];
        let key = (p["i"].as_i64().expect("i"), p["j"].as_i64().expect("j"));
        assert_eq!(
            (p["frames_a"].as_u64(), p["frames_b"].as_u64()),
            (Some(na), Some(nb))
        );
        let mean = |n: u64, s: f64| (n > 0).then(|| s / n as f64);
        for (name, w) in [("mean_a", mean(na, sa)), ("mean_b", mean(nb, sb))] {
            match w {
                Some(w) => assert!((p[name].as_f64().expect(name) - w).abs() < 1e-9),
                None => assert_eq!(p[name], Value::Null),
            }
        }
        if let (Some(ma), Some(mb)) = (mean(na, sa), mean(nb, sb)) {
            assert!((p["difference"].as_f64().expect("difference") - (mb - ma)).abs() < 1e-9);
        }
        assert_eq!(f["geometry"]["type"], "Polygon");
        // The cell's corners are its EPSG:3857 square.
        let corner = &f["geometry"]["coordinates"][0][0];
        let (cx, cy) = mercator(
            corner[0].as_f64().expect("lon"),
            corner[1].as_f64().expect("lat"),
        );
        assert!((cx - key.0 as f64 * cell).abs() < 1e-3 && (cy - key.1 as f64 * cell).abs() < 1e-3);
    }
    assert_eq!(answer["evaluations"][0]["evaluation"], json!(a));
    assert_eq!(answer["evaluations"][1]["evaluation"], json!(b));
    assert!(
        answer["evaluations"][0]["frames_scored"]
            .as_u64()
            .is_some_and(|n| n > 0)
    );

    for (bad, says) in [
        (format!("evaluations={a}&bbox=0,0,1,1"), "two"),
        (format!("evaluations={a},{b}&bbox=1,0,0,1"), "east of"),
        (
            format!("evaluations={a},{b}&bbox=0,0,1,1&cell_m=5"),
            "cell_m",
        ),
        (
            format!("evaluations={a},{b}&bbox=0,0,10,10&cell_m=10"),
            "cells",
        ),
    ] {
        let detail = api
            .get(&format!("/api/v1/compare?{bad}"))
            .await
            .problem(StatusCode::BAD_REQUEST);
        assert!(detail.contains(says), "{bad}: {detail}");
    }
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn the_comparison_table_has_a_row_per_recording_and_marks_the_best(pool: PgPool) {
    let store = Store::from_pool(pool.clone());
    let m1 = model(&store, "/segmentation/one").await;
    let m2 = model(&store, "/segmentation/two").await;
    let mut means = Vec::new();
    for (k, name) in ["monday", "tuesday"].into_iter().enumerate() {
        let r = recording(&store, name).await;
        let mut row_means = Vec::new();
        for (m, shift) in [(m1, 40 * k as u64), (m2, 200 - 40 * k as u64)] {
            let e = evaluation(&store, r, m).await;
            let frames = rows(100, shift);
            store.write_frames(e, &frames).await.expect("frames");
            let pcts: Vec<f64> = frames
                .iter()
                .filter_map(|f| f64_of(f, "validation_pct"))
                .collect();
            row_means.push(pcts.iter().sum::<f64>() / pcts.len() as f64);
            sqlx::query(
                "UPDATE evaluations SET status = 'succeeded', finished_at = now() WHERE id = $1",
            )
            .bind(e)
            .execute(&pool)
            .await
            .expect("succeeded");
        }
        sqlx::query("UPDATE recordings SET start_time = $2 WHERE id = $1")
            .bind(r)
            .bind(chrono::DateTime::from_timestamp(
                1_781_500_000 + k as i64 * 86_400,
                0,
            ))
            .execute(&pool)
            .await
            .expect("start time");
        means.push(row_means);
    }
    let api = Api::new(store).await;
    let table = api
        .get(&format!(
            "/api/v1/comparisons/table?models={m1},{m2}&tag=week:12&utc_offset=%2B10:00"
        ))
        .await
        .ok();
    let rows = table["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 2);
    assert_eq!(table["models"][0]["id"], json!(m1));
    for (row, want) in rows.iter().zip(&means) {
        for (cell, w) in row["cells"].as_array().expect("cells").iter().zip(want) {
            assert!((cell["mean_validation_pct"].as_f64().expect("mean") - w).abs() < 1e-9);
        }
        let best = if want[0] >= want[1] { m1 } else { m2 };
        assert_eq!(row["best"], json!([best]));
        assert!(row["start_time"].as_str().is_some_and(|t| t.len() == 5));
        assert!(row["measured"]["strong_shadow_fraction"].as_f64().is_some());
    }
    assert_eq!(rows[0]["name"], "monday");
    // One model: nothing to compare a row's score with, so no best.
    let alone = api
        .get(&format!(
            "/api/v1/comparisons/table?models={m1}&tag=week:12"
        ))
        .await
        .ok();
    let rows = alone["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 2);
    for row in rows {
        assert_eq!(row["best"], json!([]), "{row}");
        assert_eq!(row["cells"][0]["best"], json!(false), "{row}");
        assert!(row["cells"][0]["mean_validation_pct"].is_number(), "{row}");
    }
    let none = api
        .get(&format!(
            "/api/v1/comparisons/table?models={m1}&tag=week:99"
        ))
        .await
        .ok();
    assert_eq!(none["rows"], json!([]));
    api.get(&format!(
        "/api/v1/comparisons/table?models={}",
        Uuid::now_v7()
    ))
    .await
    .problem(StatusCode::NOT_FOUND);
    api.get("/api/v1/comparisons/table?models=x")
        .await
        .problem(StatusCode::BAD_REQUEST);
}
