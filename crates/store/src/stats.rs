//! Scores over places and drives: the statistics of an area per evaluation, the grid of a
//! comparison of two evaluations, and the paper's Table II (recordings × models).

use std::collections::BTreeMap;

use chrono::{DateTime, Utc};
use roadtruth_stats::{Difference, Interval};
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
    /// The 95 % interval of the mean: moving-block bootstrap over the frames in time order
    /// (`roadtruth-stats`); none for fewer than 2 scored frames.
    pub mean_validation_pct_ci: Option<Interval>,
    /// How many independent frames the scored frames are worth (1 up to `frames_scored`);
    /// none when nothing is scored.
    pub effective_frames: Option<f64>,
    /// The share (0–1) of scored frames per band with its 95 % interval, keys "1"–"4"; empty
    /// when nothing is scored.
    pub band_shares: BTreeMap<String, BandShare>,
    /// Per condition class of the scored frames (`suggested_condition=…`,
    /// `shadow_class=…`): their mean with its interval and effective n.
    pub by_condition: BTreeMap<String, ClassStats>,
    /// Median and 10th percentile, interpolated between neighbouring scores.
    pub median_validation_pct: Option<f64>,
    pub p10_validation_pct: Option<f64>,
    /// Scored frames per 1 % bin: `histogram[i]` counts i ≤ pct < i + 1 (100 % in the last).
    pub histogram: Vec<i64>,
    pub unscored_by_reason: BTreeMap<String, i64>,
}

/// A band's share of the scored frames with its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct BandShare {
    pub share: f64,
    pub ci: Option<Interval>,
}

/// The mean of a condition class's frames inside an area, with its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ClassStats {
    pub frames: usize,
    pub mean_validation_pct: f64,
    pub mean_validation_pct_ci: Option<Interval>,
    pub effective_frames: f64,
}

/// The scored frames inside an area as the statement gives them (aligned arrays in no
/// particular order), put in time order for the intervals.
struct TimeOrdered {
    pcts: Vec<f64>,
    /// Band − 1 (0–3) per frame; anything else counts in no band.
    bands: Vec<usize>,
    /// The condition classes present (`suggested_condition=…`, `shadow_class=…`), sorted, and
    /// beside each which frames are in it.
    classes: Vec<String>,
    groups: Vec<Vec<bool>>,
}

impl TimeOrdered {
    /// The statement's aligned arrays (frame index, score, band, suggested condition, shadow
    /// class per scored frame) put in time order.
    fn of_columns(
        idx: &[i64],
        pcts: &[f64],
        bands: &[Option<i16>],
        suggested: &[Option<&str>],
        shadows: &[Option<&str>],
    ) -> Result<Self> {
        let n = idx.len();
        if [pcts.len(), bands.len(), suggested.len(), shadows.len()] != [n; 4] {
            return Err(StoreError::Invalid(
                "roadtruth_area_stats returned arrays of different lengths".into(),
            ));
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_unstable_by_key(|&i| idx[i]);
        // Each field's distinct values (a handful) become a class once; its frames are marked
        // in one pass, with no per-frame name.
        let mut named: Vec<(String, Vec<bool>)> = Vec::new();
        for (field, values) in [
            ("suggested_condition", suggested),
            ("shadow_class", shadows),
        ] {
            let mut seen: Vec<(&str, usize)> = Vec::new();
            for (t, &i) in order.iter().enumerate() {
                let Some(value) = values[i] else {
                    continue;
                };
                let class = if let Some(&(_, c)) = seen.iter().find(|(v, _)| *v == value) {
                    c
                } else {
                    named.push((format!("{field}={value}"), vec![false; n]));
                    seen.push((value, named.len() - 1));
                    named.len() - 1
                };
                named[class].1[t] = true;
            }
        }
        named.sort_unstable_by(|a, b| a.0.cmp(&b.0));
        let (classes, groups) = named.into_iter().unzip();
        Ok(Self {
            pcts: order.iter().map(|&i| pcts[i]).collect(),
            bands: order
                .iter()
                .map(|&i| {
                    bands[i]
                        .and_then(|b| usize::try_from(b - 1).ok())
                        .unwrap_or(usize::MAX)
                })
                .collect(),
            classes,
            groups,
        })
    }

    /// The mean's interval and effective n, the band shares and the condition classes.
    fn intervals(
        &self,
    ) -> (
        Option<roadtruth_stats::Estimate>,
        BTreeMap<String, BandShare>,
        BTreeMap<String, ClassStats>,
    ) {
        let params = roadtruth_stats::Params::default();
        let Some(b) =
            roadtruth_stats::estimate_breakdown(&self.pcts, &self.bands, 4, &self.groups, &params)
        else {
            return (None, BTreeMap::new(), BTreeMap::new());
        };
        let shares = b
            .shares
            .into_iter()
            .enumerate()
            .map(|(i, e)| {
                (
                    (i + 1).to_string(),
                    BandShare {
                        share: e.mean,
                        ci: e.interval,
                    },
                )
            })
            .collect();
        let by_condition = self
            .classes
            .iter()
            .zip(b.groups)
            .filter_map(|(name, e)| {
                let e = e?;
                Some((
                    name.clone(),
                    ClassStats {
                        frames: e.n,
                        mean_validation_pct: e.mean,
                        mean_validation_pct_ci: e.interval,
                        effective_frames: e.effective_n,
                    },
                ))
            })
            .collect();
        let mean = Some(b.mean);
        (mean, shares, by_condition)
    }
}

/// The frames of one evaluation inside an area as `roadtruth_area_stats` gives them (the
/// frames counted, then the scored frames' aligned columns in no particular order, then the
/// unscored frames' reasons): what the statement's row holds, or what
/// [`crate::kept_frames::KeptFrames`] picks in memory. One [`AreaColumns::into_stats`] makes
/// both answers, so they are the same bytes.
#[derive(Debug, Default)]
pub(crate) struct AreaColumns<'a> {
    /// Frames inside the area, scored or not.
    pub total: i64,
    /// Frames inside per band 1–4 (`count(*) FILTER (WHERE band = b)`).
    pub band_counts: [i64; 4],
    pub idx: Vec<i64>,
    pub pcts: Vec<f64>,
    pub bands: Vec<Option<i16>>,
    pub suggested: Vec<Option<&'a str>>,
    pub shadows: Vec<Option<&'a str>>,
    pub reasons: Vec<&'a str>,
}

impl AreaColumns<'_> {
    /// The statistics of these frames.
    pub(crate) fn into_stats(self, evaluation: Uuid) -> Result<AreaStats> {
        let band_counts = (1..=4)
            .map(|b| (b.to_string(), self.band_counts[b - 1]))
            .collect();
        let mut unscored_by_reason = BTreeMap::new();
        for reason in self.reasons {
            *unscored_by_reason.entry(reason.to_owned()).or_insert(0) += 1;
        }
        let ordered = TimeOrdered::of_columns(
            &self.idx,
            &self.pcts,
            &self.bands,
            &self.suggested,
            &self.shadows,
        )?;
        let (estimate, band_shares, by_condition) = ordered.intervals();
        let scores = Scores::of(ordered.pcts);
        Ok(AreaStats {
            evaluation,
            frames_total: self.total,
            frames_scored: scores.count(),
            band_counts,
            mean_validation_pct: scores.mean(),
            mean_validation_pct_ci: estimate.and_then(|e| e.interval),
            effective_frames: estimate.map(|e| e.effective_n),
            band_shares,
            by_condition,
            median_validation_pct: scores.quantile(0.5),
            p10_validation_pct: scores.quantile(0.1),
            histogram: scores.histogram(),
            unscored_by_reason,
        })
    }
}

/// Region statistics over `$1` (uuid[]) and an area (`$2`, bound as its kind needs): the
/// function of migration 0006 as 0010 redefines it (the scored frames' aligned arrays), planned
/// once per connection.
macro_rules! area_stats {
    ($area:expr) => {
        concat!(
            "SELECT id, found, total, b1, b2, b3, b4, idx, pcts, bands, suggested, shadows, ",
            "reasons ",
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
const PAIRED_FRAMES: &str = include_str!("sql/paired_frames.sql");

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

/// Two evaluations of one recording compared frame by frame (b − a).
#[derive(Debug, Clone, PartialEq)]
pub struct PairedComparison {
    /// Over every frame both scored inside the area; none when there is none.
    pub overall: Option<Difference>,
    /// Per condition class (`suggested_condition=…`, `shadow_class=…`).
    pub by_condition: BTreeMap<String, Difference>,
    /// Per grid cell (i, j).
    pub by_cell: BTreeMap<(i64, i64), Difference>,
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
    /// The mean's 95 % interval and effective n (`roadtruth-stats`, frames in time order).
    pub mean_validation_pct_ci: Option<Interval>,
    pub effective_frames: Option<f64>,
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
        crate::cpu::heavy(|| area_stats_of_rows(rows))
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

    /// The paired comparison of `b` against `a` (b − a) on the frames both scored whose
    /// position in `a` lies inside `bbox`: overall, per condition class of a's frame
    /// (`suggested_condition=…`, `shadow_class=…`) and per cell of `cell` EPSG:3857 units
    /// (the grid of [`Store::compare_grid`]). Frames are matched by index, so only two
    /// evaluations of the same recording are paired; the caller checks that.
    pub async fn paired_comparison(
        &self,
        a: Uuid,
        b: Uuid,
        bbox: &Bbox,
        cell: f64,
    ) -> Result<PairedComparison> {
        let rows = sqlx::query(PAIRED_FRAMES)
            .persistent(false)
            .bind(a)
            .bind(b)
            .bind(bbox.corners().to_vec())
            .bind(cell)
            .fetch_all(&self.pool)
            .await?;
        let mut overall = Vec::with_capacity(rows.len());
        let mut by_condition = Vec::new();
        let mut by_cell = Vec::with_capacity(rows.len());
        for row in &rows {
            let (x, y): (f64, f64) = (row.try_get("a")?, row.try_get("b")?);
            overall.push((x, y));
            for field in ["suggested_condition", "shadow_class"] {
                if let Some(value) = row.try_get::<Option<String>, _>(field)? {
                    by_condition.push((format!("{field}={value}"), x, y));
                }
            }
            by_cell.push((
                (row.try_get::<i64, _>("i")?, row.try_get::<i64, _>("j")?),
                x,
                y,
            ));
        }
        let params = roadtruth_stats::Params::default();
        Ok(crate::cpu::heavy(|| PairedComparison {
            overall: roadtruth_stats::compare_paired(&overall, &params),
            by_condition: roadtruth_stats::compare_groups(&by_condition, &params),
            by_cell: roadtruth_stats::compare_groups(&by_cell, &params),
        }))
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
        crate::cpu::heavy(|| table_entries(&rows))
    }
}

/// Table II's entries from the rows of `COMPARISON_TABLE` (CPU-bound: an interval per entry).
fn table_entries(rows: &[sqlx::postgres::PgRow]) -> Result<Vec<TableEntry>> {
    rows.iter()
        .map(|row| {
            let pcts: Vec<f64> = row.try_get("pcts")?;
            let estimate =
                roadtruth_stats::estimate_mean(&pcts, &roadtruth_stats::Params::default());
            Ok(TableEntry {
                recording_id: row.try_get("recording_id")?,
                name: row.try_get("name")?,
                start_time: row.try_get("start_time")?,
                tags: row.try_get("tags")?,
                conditions: row.try_get("conditions")?,
                model_id: row.try_get("model_id")?,
                evaluation_id: row.try_get("evaluation_id")?,
                mean_validation_pct: row.try_get("mean")?,
                mean_validation_pct_ci: estimate.and_then(|e| e.interval),
                effective_frames: estimate.map(|e| e.effective_n),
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

/// The statistics of each row of `roadtruth_area_stats` (CPU-bound: the intervals' bootstraps).
fn area_stats_of_rows(rows: Vec<sqlx::postgres::PgRow>) -> Result<Vec<AreaStats>> {
    let mut out = Vec::with_capacity(rows.len());
    for row in rows {
        let evaluation: Uuid = row.try_get("id")?;
        if !row.try_get::<bool, _>("found")? {
            return Err(StoreError::NotFound {
                what: "evaluation",
                id: evaluation.to_string(),
            });
        }
        let mut band_counts = [0; 4];
        for (b, count) in band_counts.iter_mut().enumerate() {
            *count = row.try_get::<i64, _>(["b1", "b2", "b3", "b4"][b])?;
        }
        let suggested: Vec<Option<String>> = row.try_get("suggested")?;
        let shadows: Vec<Option<String>> = row.try_get("shadows")?;
        let reasons: Vec<String> = row.try_get("reasons")?;
        let columns = AreaColumns {
            total: row.try_get("total")?,
            band_counts,
            idx: row.try_get("idx")?,
            pcts: row.try_get("pcts")?,
            bands: row.try_get("bands")?,
            suggested: suggested.iter().map(Option::as_deref).collect(),
            shadows: shadows.iter().map(Option::as_deref).collect(),
            reasons: reasons.iter().map(String::as_str).collect(),
        };
        out.push(columns.into_stats(evaluation)?);
    }
    Ok(out)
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
    fn frames_come_in_time_order_with_each_condition_class_marking_its_own_frames() {
        let text = |v: &[Option<&'static str>]| -> Vec<Option<&'static str>> { v.to_vec() };
        // Frames 3, 1, 2, 0 as the scan may give them.
        let t = TimeOrdered::of_columns(
            &[3, 1, 2, 0],
            &[93.0, 91.0, 92.0, 90.0],
            &[Some(2), Some(1), None, Some(4)],
            &text(&[None, Some("dusk"), None, Some("dusk")]),
            &text(&[Some("none"), Some("strong"), Some("none"), None]),
        )
        .expect("aligned arrays");
        assert_eq!(t.pcts, vec![90.0, 91.0, 92.0, 93.0]);
        assert_eq!(t.bands, vec![3, 0, usize::MAX, 1]);
        assert_eq!(
            t.classes,
            vec![
                "shadow_class=none",
                "shadow_class=strong",
                "suggested_condition=dusk"
            ]
        );
        assert_eq!(
            t.groups,
            vec![
                vec![false, false, true, true],
                vec![false, true, false, false],
                vec![true, true, false, false],
            ]
        );
        let short = TimeOrdered::of_columns(&[0, 1], &[90.0], &[None, None], &[], &[]);
        assert!(
            matches!(&short, Err(StoreError::Invalid(m)) if m.contains("different lengths")),
            "{:?}",
            short.err()
        );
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
