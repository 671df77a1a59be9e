//! Comparisons: two evaluations over a bbox, cell by cell (`GET /api/v1/compare`), and models
//! over many drives, the paper's Table II (`GET /api/v1/comparisons/table`).

use axum::Json;
use axum::extract::State;
use chrono::FixedOffset;
use roadtruth_stats::{Difference, Interval};
use roadtruth_store::area::Area;
use roadtruth_store::{AreaStats, PairedComparison};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use uuid::Uuid;

use crate::AppState;
use crate::extract::{ApiQuery, empty_as_none};
use crate::geo::{comma_list, parse_bbox};
use crate::limits::{MAX_CELL_M, MAX_COMPARE_CELLS, MAX_TABLE_MODELS, MIN_CELL_M};
use crate::problem::{ApiError, Problem};

/// The cell side when the query gives none (EPSG:3857 metres).
pub const DEFAULT_CELL_M: f64 = 50.0;

/// The query of a comparison.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CompareQuery {
    /// Two evaluation ids, `a,b`; differences are b − a.
    pub evaluations: String,
    /// `minlon,minlat,maxlon,maxlat` (WGS 84).
    pub bbox: String,
    /// The side of a grid cell in EPSG:3857 metres, 10–5000 (default 50). Web Mercator
    /// metres are ground metres divided by cos(latitude): a 50 m cell is 41.5 m on the
    /// ground at 33.9° S. Cells are aligned on the projection's origin, so two comparisons
    /// with the same cell size share their grid. The bbox may span at most 250 000 cells.
    #[serde(default, deserialize_with = "empty_as_none")]
    pub cell_m: Option<f64>,
}

/// Two evaluations side by side.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Comparison {
    /// The statistics of a and b inside the bbox (the shape of `POST /regions/stats`).
    pub evaluations: Vec<AreaStats>,
    pub cell_m: f64,
    /// An RFC 7946 FeatureCollection: one Polygon per cell holding scored frames of a or b,
    /// with properties `i`, `j` (the cell's column and row in the EPSG:3857 grid),
    /// `frames_a`, `mean_a`, `frames_b`, `mean_b` and `difference` (mean_b − mean_a; null
    /// unless both have frames there); for two evaluations of one recording also
    /// `paired_frames`, `paired_difference`, `paired_difference_ci` (`[lower, upper]`) and
    /// `verdict` of the frames both scored in the cell (null where none is).
    #[schema(value_type = Object)]
    pub cells: Value,
    /// b against a frame by frame, when both evaluate the same recording (null otherwise).
    pub paired: Option<Paired>,
}

/// Two evaluations of one recording compared on the frames both scored inside the bbox:
/// per frame b − a, the mean with its 95 % moving-block interval and a verdict (`better`:
/// the whole interval above 0, `worse`: below, else `no_detectable_difference`).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Paired {
    /// Over every frame both scored; null when there is none.
    pub overall: Option<PairedDifference>,
    /// Per condition class of a's frame, keyed `suggested_condition=…` and `shadow_class=…`.
    pub by_condition: std::collections::BTreeMap<String, PairedDifference>,
}

/// The mean per-frame difference b − a of some frames with its interval and verdict.
#[derive(Debug, Clone, Copy, Serialize, utoipa::ToSchema)]
pub struct PairedDifference {
    /// Frames both scored.
    pub frames: usize,
    /// Mean of b − a (percentage points).
    pub mean_difference: f64,
    /// Its 95 % interval; null for a single frame.
    pub ci: Option<Interval>,
    /// How many independent frames the differences are worth.
    pub effective_frames: f64,
    /// `better`, `worse` or `no_detectable_difference` (b against a).
    #[schema(value_type = String)]
    pub verdict: &'static str,
}

impl From<Difference> for PairedDifference {
    fn from(d: Difference) -> Self {
        Self {
            frames: d.estimate.n,
            mean_difference: d.estimate.mean,
            ci: d.estimate.interval,
            effective_frames: d.estimate.effective_n,
            verdict: d.verdict.as_str(),
        }
    }
}

/// Two evaluations over a bbox: their statistics, and per grid cell each one's mean score and
/// the difference.
#[utoipa::path(get, path = "/api/v1/compare", operation_id = "compare_evaluations", tag = "comparisons",
    params(CompareQuery),
    responses(
        (status = 200, body = Comparison),
        (status = 404, body = Problem, content_type = "application/problem+json", description = "An evaluation does not exist")))]
pub async fn compare(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<CompareQuery>,
) -> Result<Json<Comparison>, ApiError> {
    let ids: Vec<Uuid> = comma_list("evaluation", &query.evaluations)?;
    let [a, b] = ids[..] else {
        return Err(ApiError::BadRequest(format!(
            "evaluations names {} ids; a comparison takes two, a,b",
            ids.len()
        )));
    };
    let bbox = parse_bbox(&query.bbox)?;
    let cell_m = query.cell_m.unwrap_or(DEFAULT_CELL_M);
    if !(MIN_CELL_M..=MAX_CELL_M).contains(&cell_m) {
        return Err(ApiError::BadRequest(format!(
            "cell_m {cell_m} is outside {MIN_CELL_M}..{MAX_CELL_M}"
        )));
    }
    let (west, south) = web_mercator(bbox.min_lon, bbox.min_lat);
    let (east, north) = web_mercator(bbox.max_lon, bbox.max_lat);
    let cells =
        ((east - west) / cell_m).ceil().max(1.0) * ((north - south) / cell_m).ceil().max(1.0);
    if cells > MAX_COMPARE_CELLS {
        return Err(ApiError::BadRequest(format!(
            "the bbox spans about {cells:.0} cells of {cell_m} m; at most {MAX_COMPARE_CELLS} \
             are allowed (a larger cell_m or a smaller bbox)"
        )));
    }
    let evaluations = state.store.area_stats(&[a, b], &Area::Bbox(bbox)).await?;
    let grid = state.store.compare_grid(a, b, &bbox, cell_m).await?;
    let (ea, eb) = (
        state.store.evaluation(a).await?,
        state.store.evaluation(b).await?,
    );
    let paired: Option<PairedComparison> = match (ea, eb) {
        (Some(ea), Some(eb)) if ea.recording_id == eb.recording_id => {
            Some(state.store.paired_comparison(a, b, &bbox, cell_m).await?)
        }
        _ => None,
    };
    let features: Vec<Value> = grid
        .into_iter()
        .map(|c| {
            let difference = match (c.mean_a, c.mean_b) {
                (Some(ma), Some(mb)) => Some(mb - ma),
                _ => None,
            };
            let cell = paired
                .as_ref()
                .and_then(|p| p.by_cell.get(&(c.i, c.j)))
                .copied()
                .map(PairedDifference::from);
            json!({
                "type": "Feature",
                "geometry": c.cell,
                "properties": {
                    "i": c.i, "j": c.j,
                    "frames_a": c.frames_a, "mean_a": c.mean_a,
                    "frames_b": c.frames_b, "mean_b": c.mean_b,
                    "difference": difference,
                    "paired_frames": cell.map(|d| d.frames),
                    "paired_difference": cell.map(|d| d.mean_difference),
                    "paired_difference_ci": cell.and_then(|d| d.ci).map(|i| [i.lower, i.upper]),
                    "verdict": cell.map(|d| d.verdict),
                },
            })
        })
        .collect();
    Ok(Json(Comparison {
        evaluations,
        cell_m,
        cells: json!({"type": "FeatureCollection", "features": features}),
        paired: paired.map(|p| Paired {
            overall: p.overall.map(PairedDifference::from),
            by_condition: p
                .by_condition
                .into_iter()
                .map(|(k, d)| (k, d.into()))
                .collect(),
        }),
    }))
}

/// EPSG:3857 metres of a WGS 84 position (latitude clamped to the projection's ±85.05°).
fn web_mercator(lon: f64, lat: f64) -> (f64, f64) {
    const R: f64 = 6_378_137.0;
    let lat = lat.clamp(-85.051_128_78, 85.051_128_78).to_radians();
    (
        R * lon.to_radians(),
        R * (std::f64::consts::FRAC_PI_4 + lat / 2.0).tan().ln(),
    )
}

/// The query of Table II.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TableQuery {
    /// The models (columns), comma-separated ids, 1 to 20.
    pub models: String,
    /// Only recordings with this tag (e.g. `week:12`).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub tag: Option<String>,
    /// The zone of the rows' dates and start times, e.g. `+10:00` (default UTC).
    #[serde(default, deserialize_with = "empty_as_none")]
    pub utc_offset: Option<String>,
}

/// A column of the table.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TableModel {
    pub id: Uuid,
    pub name: String,
}

/// One model's score on one recording.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TableCell {
    pub model: Uuid,
    /// The latest succeeded evaluation of this model on this recording.
    pub evaluation: Uuid,
    /// Mean validation_pct of its scored frames.
    pub mean_validation_pct: Option<f64>,
    /// Its 95 % interval (moving-block bootstrap over the frames in time order); null for
    /// fewer than 2 scored frames.
    pub mean_validation_pct_ci: Option<Interval>,
    /// How many independent frames the scored frames are worth.
    pub effective_frames: Option<f64>,
    pub frames_scored: i64,
    /// The highest mean of the row (ties are all best); never in a row with fewer than two
    /// scored models.
    pub best: bool,
    /// The interval lies wholly below the best cell's interval: worse than the row's best
    /// beyond the uncertainty of both. A cell whose interval overlaps the best's is not.
    pub below_best: bool,
}

/// The conditions of a recording measured from its frames (step 10 of the pipeline).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct MeasuredConditions {
    /// Mean spread of luma over the lidar road pixels: wide under strong shadows.
    pub mean_shadow_spread: Option<f64>,
    /// Fraction of frames whose shadow class is `strong`.
    pub strong_shadow_fraction: Option<f64>,
    pub mean_sun_elevation_deg: Option<f64>,
    pub mean_over_exposed_fraction: Option<f64>,
}

/// One recording of the table.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TableRow {
    pub recording: Uuid,
    pub name: String,
    /// The recording's start as `YYYY-MM-DD` and `HH:MM` in the asked zone; null until
    /// indexed.
    pub date: Option<String>,
    pub start_time: Option<String>,
    pub tags: Vec<String>,
    /// The conditions noted by hand (weather, light, shadow …).
    #[schema(value_type = Object)]
    pub conditions: Value,
    pub measured: MeasuredConditions,
    /// One per model, in the order of `models`; null when the model has no succeeded
    /// evaluation of this recording.
    pub cells: Vec<Option<TableCell>>,
    /// The models with the best mean of the row; empty when fewer than two models scored it.
    pub best: Vec<Uuid>,
}

/// The paper's Table II.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ComparisonTable {
    pub models: Vec<TableModel>,
    pub rows: Vec<TableRow>,
}

/// Models over drives (the paper's Table II): one row per recording (date, start time,
/// manual and measured conditions, tags), one column per model, each cell the mean score of
/// that model's latest succeeded evaluation of the recording, the best of each row marked.
#[utoipa::path(get, path = "/api/v1/comparisons/table", operation_id = "comparison_table", tag = "comparisons",
    params(TableQuery),
    responses(
        (status = 200, body = ComparisonTable),
        (status = 404, body = Problem, content_type = "application/problem+json", description = "A model does not exist")))]
pub async fn table(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<TableQuery>,
) -> Result<Json<ComparisonTable>, ApiError> {
    let ids: Vec<Uuid> = comma_list("model", &query.models)?;
    if ids.is_empty() || ids.len() > MAX_TABLE_MODELS {
        return Err(ApiError::BadRequest(format!(
            "models names {} ids; 1 to {MAX_TABLE_MODELS} are allowed",
            ids.len()
        )));
    }
    let zone: FixedOffset = match query.utc_offset.as_deref() {
        None => FixedOffset::east_opt(0).ok_or_else(|| ApiError::Internal("UTC".into()))?,
        Some(text) => text.parse().map_err(|e| {
            ApiError::BadRequest(format!("utc_offset {text:?} is not like +10:00: {e}"))
        })?,
    };
    let mut models = Vec::with_capacity(ids.len());
    for id in &ids {
        let model = state
            .store
            .model(*id)
            .await?
            .ok_or_else(|| ApiError::not_found("model", id))?;
        models.push(TableModel {
            id: *id,
            name: model.name,
        });
    }
    let entries = state
        .store
        .comparison_table(&ids, query.tag.as_deref())
        .await?;
    let mut rows: Vec<TableRow> = Vec::new();
    for e in entries {
        if rows.last().is_none_or(|r| r.recording != e.recording_id) {
            let start = e.start_time.map(|t| t.with_timezone(&zone));
            rows.push(TableRow {
                recording: e.recording_id,
                name: e.name.clone(),
                date: start.map(|t| t.format("%Y-%m-%d").to_string()),
                start_time: start.map(|t| t.format("%H:%M").to_string()),
                tags: e.tags.clone(),
                conditions: e.conditions.clone(),
                measured: MeasuredConditions {
                    mean_shadow_spread: e.mean_shadow_spread,
                    strong_shadow_fraction: e.strong_shadow_fraction,
                    mean_sun_elevation_deg: e.mean_sun_elevation_deg,
                    mean_over_exposed_fraction: e.mean_over_exposed_fraction,
                },
                cells: ids.iter().map(|_| None).collect(),
                best: Vec::new(),
            });
        }
        let Some(row) = rows.last_mut() else { continue };
        if let Some(column) = ids.iter().position(|m| *m == e.model_id) {
            row.cells[column] = Some(TableCell {
                model: e.model_id,
                evaluation: e.evaluation_id,
                mean_validation_pct: e.mean_validation_pct,
                mean_validation_pct_ci: e.mean_validation_pct_ci,
                effective_frames: e.effective_frames,
                frames_scored: e.frames_scored,
                best: false,
                below_best: false,
            });
        }
    }
    for row in &mut rows {
        mark_best(row);
    }
    Ok(Json(ComparisonTable { models, rows }))
}

/// Marks the cells with the row's highest mean, and those whose interval lies wholly below
/// every best cell's interval. "Best" compares models: a row with fewer than two scored models
/// has none.
fn mark_best(row: &mut TableRow) {
    let scored = row
        .cells
        .iter()
        .flatten()
        .filter(|c| c.mean_validation_pct.is_some())
        .count();
    if scored < 2 {
        return;
    }
    let best = row
        .cells
        .iter()
        .flatten()
        .filter_map(|c| c.mean_validation_pct)
        .max_by(f64::total_cmp);
    let Some(best) = best else { return };
    for cell in row.cells.iter_mut().flatten() {
        if cell.mean_validation_pct == Some(best) {
            cell.best = true;
            row.best.push(cell.model);
        }
    }
    // The lowest lower bound among the best cells: below it is below all of them.
    let best_lower = row
        .cells
        .iter()
        .flatten()
        .filter(|c| c.best)
        .filter_map(|c| c.mean_validation_pct_ci.map(|i| i.lower))
        .min_by(f64::total_cmp);
    let Some(best_lower) = best_lower else { return };
    for cell in row.cells.iter_mut().flatten() {
        if let (false, Some(i)) = (cell.best, cell.mean_validation_pct_ci) {
            cell.below_best = i.upper < best_lower;
        }
    }
}
