//! Frames of one evaluation picked by place, band, score and conditions, a page at a time in
//! frame order; and every frame as `frames.csv` lines, formatted as the offline
//! `roadtruth eval` writes them.
//!
//! The statements are sent unprepared (`persistent(false)`): PostgreSQL then plans each with
//! its parameters known, so an absent filter (`$5 IS NULL OR …`) folds away and the area
//! becomes a constant the GiST index and the row estimates can use. A cached generic plan
//! would keep every `OR` and walk the whole evaluation.

use serde_json::Value;
use sqlx::postgres::PgRow;
use sqlx::{Column as _, Row as _, TypeInfo as _};
use uuid::Uuid;

use crate::area::{Area, area_sql};
use crate::frames::FRAME_FIELDS;
use crate::{Result, Store};

/// Which frames of an evaluation to return; `None` is no filter.
#[derive(Debug, Clone, Default)]
pub struct FrameFilter {
    pub area: Option<Area>,
    /// Bands 1–4 (unscored frames have none).
    pub bands: Option<Vec<i16>>,
    pub min_pct: Option<f64>,
    pub max_pct: Option<f64>,
    /// `none`, `moderate`, `strong` (the frame's computed shadow class).
    pub shadow_classes: Option<Vec<String>>,
    /// `good_quality`, `poor_exposure`, `direct_sunlight` (the suggested condition class).
    pub suggested_conditions: Option<Vec<String>>,
    pub sun_in_view: Option<bool>,
    /// `gnss`, `dead_reckoning`, `none`.
    pub position_sources: Option<Vec<String>>,
    /// `true`: only unscored frames; `false`: only scored ones.
    pub unscored: Option<bool>,
}

/// The select list and the filters shared by both statements ($1 evaluation, $2 after, $3
/// limit, $4–$12 the filters).
macro_rules! filtered {
    ($($area:tt)*) => {
        concat!(
            "SELECT f.frame_index, (to_jsonb(f) - 'evaluation_id' - 'geom')
                 || jsonb_build_object('geom', ST_AsGeoJSON(f.geom, 9)::jsonb)
             FROM frames f
             WHERE f.evaluation_id = $1 AND f.frame_index > coalesce($2::bigint, -1)
               AND ($4::smallint[] IS NULL OR f.band = ANY($4))
               AND ($5::float8 IS NULL OR f.validation_pct >= $5)
               AND ($6::float8 IS NULL OR f.validation_pct <= $6)
               AND ($7::text[] IS NULL OR f.shadow_class = ANY($7))
               AND ($8::text[] IS NULL OR f.suggested_condition = ANY($8))
               AND ($9::boolean IS NULL OR f.sun_in_view = $9)
               AND ($10::text[] IS NULL OR f.position_source = ANY($10))
               AND ($11::boolean IS NULL OR (f.validation_pct IS NULL) = $11) ",
            $($area)*,
            " ORDER BY f.frame_index LIMIT $3"
        )
    };
}

const ANYWHERE: &str = filtered!("");
const IN_AREA: &str = filtered!("AND ST_Intersects(f.geom, ", area_sql!(12, 13, 14), ")");

/// The columns of `frames.csv`, in its order: every field of a frame row but the overlay key
/// (what the offline `FrameRecord::fields` lists).
pub const CSV_FIELDS: &[&str] = {
    let (fields, _overlay_key) = FRAME_FIELDS.split_at(FRAME_FIELDS.len() - 1);
    fields
};

const CSV_PAGE: &str = include_str!("sql/frames_csv.sql");

impl Store {
    /// Frames of an evaluation passing `filter`, `limit` after the frame index `after`, in
    /// frame order, each a JSON object of every column (the position as GeoJSON in `geom`).
    pub async fn search_frames(
        &self,
        evaluation: Uuid,
        filter: &FrameFilter,
        after: Option<i64>,
        limit: i64,
    ) -> Result<Vec<(i64, Value)>> {
        let sql = if filter.area.is_some() {
            IN_AREA
        } else {
            ANYWHERE
        };
        let mut query = sqlx::query_as::<_, (i64, sqlx::types::Json<Value>)>(sql)
            .persistent(false)
            .bind(evaluation)
            .bind(after)
            .bind(limit.clamp(1, 100_000))
            .bind(&filter.bands)
            .bind(filter.min_pct)
            .bind(filter.max_pct)
            .bind(&filter.shadow_classes)
            .bind(&filter.suggested_conditions)
            .bind(filter.sun_in_view)
            .bind(&filter.position_sources)
            .bind(filter.unscored);
        if let Some(area) = &filter.area {
            let (bbox, shape, region) = area.params();
            query = query.bind(bbox).bind(shape).bind(region);
        }
        let rows = query.fetch_all(&self.pool).await?;
        Ok(rows.into_iter().map(|(i, j)| (i, j.0)).collect())
    }

    /// Frames of an evaluation as `frames.csv` lines (each ending in `\n`; no header), in
    /// frame order, `limit` after the frame index `after`.
    pub async fn frame_csv_lines(
        &self,
        evaluation: Uuid,
        after: Option<i64>,
        limit: i64,
    ) -> Result<Vec<(i64, String)>> {
        let rows = sqlx::query(CSV_PAGE)
            .bind(evaluation)
            .bind(after)
            .bind(limit.clamp(1, 100_000))
            .fetch_all(&self.pool)
            .await?;
        rows.iter()
            .map(|row| Ok((row.try_get("frame_index")?, csv_line(row)?)))
            .collect()
    }
}

/// One row as a CSV line: each value as the offline writer writes it (the JSON text of the
/// value, strings bare unless they need RFC 4180 quotes, null empty).
fn csv_line(row: &PgRow) -> Result<String> {
    let mut out = String::with_capacity(400);
    for (i, column) in row.columns().iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let value = match column.type_info().name() {
            "FLOAT8" => row.try_get::<Option<f64>, _>(i)?.map(Value::from),
            "INT8" => row.try_get::<Option<i64>, _>(i)?.map(Value::from),
            "INT4" => row.try_get::<Option<i32>, _>(i)?.map(Value::from),
            "INT2" => row.try_get::<Option<i16>, _>(i)?.map(Value::from),
            "BOOL" => row.try_get::<Option<bool>, _>(i)?.map(Value::from),
            _ => row.try_get::<Option<String>, _>(i)?.map(Value::from),
        };
        match value {
            None | Some(Value::Null) => {}
            Some(Value::String(s)) if s.contains([',', '"', '\n']) => {
                out.push('"');
                out.push_str(&s.replace('"', "\"\""));
                out.push('"');
            }
            Some(Value::String(s)) => out.push_str(&s),
            Some(other) => out.push_str(&other.to_string()),
        }
    }
    out.push('\n');
    Ok(out)
}
