//! Scores over places and drives: the statistics of an area per evaluation, the grid of a
//! comparison of two evaluations, and the paper's Table II (recordings × models).

use std::collections::BTreeMap;

use chrono::{DateTime, Utc};
use serde::Serialize;
use sqlx::Row as _;
use uuid::Uuid;

use crate::area::{Area, Bbox, bbox_sql, region_sql, shape_sql};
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

/// Region statistics over `$1` (uuid[]) and an area (`$2`, bound as its kind needs): the
/// function of migration 0006, planned once per connection.
macro_rules! area_stats {
    ($area:expr) => {
        concat!(
            "SELECT id, found, total, b1, b2, b3, b4, pcts, reasons ",
            "FROM roadtruth_area_stats($1::uuid[], ",
            $area,
            ")"
        )
    };
}
const AREA_STATS_BBOX: &str = area_stats!(bbox_sql!(2));
const AREA_STATS_SHAPE: &str = area_stats!(shape_sql!(2));
const AREA_STATS_REGION: &str = area_stats!(region_sql!(2));
const COMPARE_GRID: &str = include_str!("sql/compare_grid.sql");
const COMPARISON_TABLE: &str = include_str!("sql/comparison_table.sql");

/// The scores of the frames inside an area, sorted, for what the statement leaves to Rust.
struct Scores {
    sorted: Vec<f64>,
}

impl Scores {
    fn of(mut pcts: Vec<f64>) -> Self {
        pcts.sort_unstable_by(f64::total_cmp);
        Self { sorted: pcts }
    }

    fn count(&self) -> i64 {
        i64::try_from(self.sorted.len()).unwrap_or(i64::MAX)
    }

    fn mean(&self) -> Option<f64> {
        let n = self.sorted.len();
        (n > 0).then(|| self.sorted.iter().sum::<f64>() / n as f64)
    }

    /// roadtruth's one percentile ([`roadtruth_types::quantile`], PostgreSQL's
    /// `percentile_cont(q)`), as `summary.json` has it.
    fn quantile(&self, q: f64) -> Option<f64> {
        roadtruth_types::quantile(&self.sorted, q)
    }

    /// Frames per 1 % bin, as summary.json: i ≤ pct < i + 1, 100 % in the last bin.
    fn histogram(&self) -> Vec<i64> {
        let mut bins = vec![0; HISTOGRAM_BINS];
        for &p in &self.sorted {
            let bin = (p.floor().max(0.0) as usize).min(HISTOGRAM_BINS - 1);
            bins[bin] += 1;
        }
        bins
    }
}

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
        let query = match area {
            Area::Bbox(b) => sqlx::query(AREA_STATS_BBOX)
                .bind(evaluations)
                .bind(b.corners().to_vec()),
            Area::Shape(shape) => sqlx::query(AREA_STATS_SHAPE)
                .bind(evaluations)
                .bind(shape.geojson()),
            Area::Region(id) => sqlx::query(AREA_STATS_REGION).bind(evaluations).bind(*id),
        };
        let rows = query.fetch_all(&self.pool).await?;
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
            let mut unscored_by_reason = BTreeMap::new();
            for reason in row.try_get::<Vec<String>, _>("reasons")? {
                *unscored_by_reason.entry(reason).or_insert(0) += 1;
            }
            let scores = Scores::of(row.try_get("pcts")?);
            out.push(AreaStats {
                evaluation,
                frames_total: row.try_get("total")?,
                frames_scored: scores.count(),
                band_counts,
                mean_validation_pct: scores.mean(),
                median_validation_pct: scores.quantile(0.5),
                p10_validation_pct: scores.quantile(0.1),
                histogram: scores.histogram(),
                unscored_by_reason,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(
        clippy::float_cmp,
        reason = "percentile_cont of these values is exact in binary"
    )]
    fn quantiles_interpolate_as_percentile_cont_and_nothing_scored_has_none() {
        let none = Scores::of(Vec::new());
        assert_eq!(
            (none.count(), none.mean(), none.quantile(0.5)),
            (0, None, None)
        );
        assert_eq!(none.histogram(), vec![0; HISTOGRAM_BINS]);
        let one = Scores::of(vec![42.0]);
        assert_eq!(
            (one.quantile(0.1), one.quantile(0.5)),
            (Some(42.0), Some(42.0))
        );
        // PostgreSQL: percentile_cont(0.5) of {10, 20, 30, 40} is 25, percentile_cont(0.1) 13.
        let four = Scores::of(vec![40.0, 10.0, 30.0, 20.0]);
        assert_eq!(four.quantile(0.5), Some(25.0));
        assert_eq!(four.quantile(0.1), Some(13.0));
        assert_eq!(four.mean(), Some(25.0));
        assert_eq!(four.count(), 4);
    }

    #[test]
    fn the_histogram_bins_by_whole_percent_with_100_in_the_last_bin() {
        let s = Scores::of(vec![0.0, 0.999, 1.0, 94.999_999, 95.0, 99.5, 100.0]);
        let h = s.histogram();
        assert_eq!(h.len(), HISTOGRAM_BINS);
        assert_eq!((h[0], h[1], h[94], h[95], h[99]), (2, 1, 1, 1, 2));
        assert_eq!(h.iter().sum::<i64>(), 7);
    }
}
