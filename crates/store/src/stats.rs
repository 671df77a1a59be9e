//! Scores over places and drives: the statistics of an area per evaluation, the grid of a
//! comparison of two evaluations, and the paper's Table II (recordings × models).

use std::collections::BTreeMap;

use chrono::{DateTime, Utc};
use serde::Serialize;
use sqlx::Row as _;
use uuid::Uuid;

use crate::area::{Area, Bbox, area_sql};
use crate::{Result, Store, StoreError};

/// Bins of the score histogram (1 % each).
pub const HISTOGRAM_BINS: usize = 100;

/// The frames of one evaluation inside an area.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct AreaStats {
    pub evaluation: Uuid,
    /// Frames inside the area, scored or not (frames without a position are never inside).
    pub frames_total: i64,
    pub frames_scored: i64,
    /// Scored frames per band, keys "1"–"4".
    pub band_counts: BTreeMap<String, i64>,
    pub mean_validation_pct: Option<f64>,
    /// Median and 10th percentile, interpolated between neighbouring scores.
    pub median_validation_pct: Option<f64>,
    pub p10_validation_pct: Option<f64>,
    /// Scored frames per 1 % bin: `histogram[i]` counts i ≤ pct < i + 1 (100 % in the last).
    pub histogram: Vec<i64>,
    pub unscored_by_reason: BTreeMap<String, i64>,
}

const AREA_STATS: &str = concat!(
    "WITH area AS (SELECT ",
    area_sql!(2, 3, 4),
    " AS g),\n",
    include_str!("sql/area_stats.sql")
);
const COMPARE_GRID: &str = include_str!("sql/compare_grid.sql");
const COMPARISON_TABLE: &str = include_str!("sql/comparison_table.sql");

/// One cell of a comparison grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GridCell {
    /// Column and row of the cell in the EPSG:3857 grid.
    pub i: i64,
    pub j: i64,
    pub frames_a: i64,
    pub mean_a: Option<f64>,
    pub frames_b: i64,
    pub mean_b: Option<f64>,
    /// The square as a GeoJSON Polygon (WGS 84).
    pub cell: serde_json::Value,
}

/// One (recording, model) of Table II.
#[derive(Debug, Clone, PartialEq)]
pub struct TableEntry {
    pub recording_id: Uuid,
    pub name: String,
    pub start_time: Option<DateTime<Utc>>,
    pub tags: Vec<String>,
    pub conditions: serde_json::Value,
    pub model_id: Uuid,
    pub evaluation_id: Uuid,
    pub mean_validation_pct: Option<f64>,
    pub frames_scored: i64,
    pub frames_total: i64,
    pub mean_shadow_spread: Option<f64>,
    pub strong_shadow_fraction: Option<f64>,
    pub mean_sun_elevation_deg: Option<f64>,
    pub mean_over_exposed_fraction: Option<f64>,
}

impl Store {
    /// The statistics of the frames inside `area`, per evaluation in the order asked; an
    /// unknown evaluation or region is `NotFound`.
    pub async fn area_stats(&self, evaluations: &[Uuid], area: &Area) -> Result<Vec<AreaStats>> {
        self.check_area(area).await?;
        let (bbox, shape, region) = area.params();
        // Not prepared: the generic plan PostgreSQL switches a prepared statement to after five
        // runs is 3× slower here (124 vs 424 statistics/s under wrk on 1 M frames); a custom
        // plan per call costs ~0.6 ms of planning.
        let rows = sqlx::query(AREA_STATS)
            .persistent(false)
            .bind(evaluations)
            .bind(bbox)
            .bind(shape)
            .bind(region)
            .fetch_all(&self.pool)
            .await?;
        let mut out = Vec::with_capacity(rows.len());
        for row in rows {
            let evaluation: Uuid = row.try_get("id")?;
            if !row.try_get::<bool, _>("found")? {
                return Err(StoreError::NotFound {
                    what: "evaluation",
                    id: evaluation.to_string(),
                });
            }
            let band_counts = (1..=4)
                .map(|b| {
                    Ok((
                        b.to_string(),
                        row.try_get::<i64, _>(format!("b{b}").as_str())?,
                    ))
                })
                .collect::<Result<_>>()?;
            let bins: sqlx::types::Json<BTreeMap<usize, i64>> = row.try_get("bins")?;
            let mut histogram = vec![0; HISTOGRAM_BINS];
            for (bin, n) in bins.0 {
                if let Some(slot) = histogram.get_mut(bin) {
                    *slot = n;
                }
            }
            let reasons: sqlx::types::Json<BTreeMap<String, i64>> = row.try_get("reasons")?;
            out.push(AreaStats {
                evaluation,
                frames_total: row.try_get("total")?,
                frames_scored: row.try_get("scored")?,
                band_counts,
                mean_validation_pct: row.try_get("mean")?,
                median_validation_pct: row.try_get("median")?,
                p10_validation_pct: row.try_get("p10")?,
                histogram,
                unscored_by_reason: reasons.0,
            });
        }
        Ok(out)
    }

    /// The cells of `cell` EPSG:3857 units inside `bbox` holding scored frames of `a` or `b`.
    pub async fn compare_grid(
        &self,
        a: Uuid,
        b: Uuid,
        bbox: &Bbox,
        cell: f64,
    ) -> Result<Vec<GridCell>> {
        let rows = sqlx::query(COMPARE_GRID)
            .persistent(false)
            .bind(a)
            .bind(b)
            .bind(bbox.corners().to_vec())
            .bind(cell)
            .fetch_all(&self.pool)
            .await?;
        rows.iter()
            .map(|row| {
                let cell: String = row.try_get("cell")?;
                Ok(GridCell {
                    i: row.try_get("i")?,
                    j: row.try_get("j")?,
                    frames_a: row.try_get("frames_a")?,
                    mean_a: row.try_get("mean_a")?,
                    frames_b: row.try_get("frames_b")?,
                    mean_b: row.try_get("mean_b")?,
                    cell: serde_json::from_str(&cell).map_err(|e| {
                        StoreError::Invalid(format!("PostGIS wrote a cell that is not JSON: {e}"))
                    })?,
                })
            })
            .collect()
    }

    /// Table II's entries: per recording (tagged `tag`, or all) and model, the latest
    /// succeeded evaluation's mean score and condition measures.
    pub async fn comparison_table(
        &self,
        models: &[Uuid],
        tag: Option<&str>,
    ) -> Result<Vec<TableEntry>> {
        let rows = sqlx::query(COMPARISON_TABLE)
            .bind(models)
            .bind(tag)
            .fetch_all(&self.pool)
            .await?;
        rows.iter()
            .map(|row| {
                Ok(TableEntry {
                    recording_id: row.try_get("recording_id")?,
                    name: row.try_get("name")?,
                    start_time: row.try_get("start_time")?,
                    tags: row.try_get("tags")?,
                    conditions: row.try_get("conditions")?,
                    model_id: row.try_get("model_id")?,
                    evaluation_id: row.try_get("evaluation_id")?,
                    mean_validation_pct: row.try_get("mean")?,
                    frames_scored: row.try_get("scored")?,
                    frames_total: row.try_get("total")?,
                    mean_shadow_spread: row.try_get("mean_shadow_spread")?,
                    strong_shadow_fraction: row.try_get("strong_shadow_fraction")?,
                    mean_sun_elevation_deg: row.try_get("mean_sun_elevation_deg")?,
                    mean_over_exposed_fraction: row.try_get("mean_over_exposed_fraction")?,
                })
            })
            .collect()
    }
}
