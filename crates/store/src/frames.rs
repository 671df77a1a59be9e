//! Frame rows: one per (evaluation, frame), written in batches, idempotent by key (SPEC §5).
//!
//! A row is a JSON object keyed by the field names of `frames.csv` (what
//! `FrameRecord::fields` gives, plus `overlay_key`); PostgreSQL unpacks a whole batch with
//! `jsonb_to_recordset` in one statement, so a batch costs one round trip.

use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// One frame's fields, by name.
pub type FrameRow = serde_json::Map<String, serde_json::Value>;

/// The columns a frame row may carry (the rest of a row's keys are refused).
pub const FRAME_FIELDS: &[&str] = &[
    "frame_index",
    "stamp_ns",
    "lat",
    "lon",
    "altitude_m",
    "heading_deg",
    "position_source",
    "validation_pct",
    "road_precision",
    "road_iou",
    "fp_rate",
    "band",
    "unscored_reason",
    "true_positive",
    "false_negative",
    "false_positive",
    "true_negative",
    "lidar_road_pixels",
    "lidar_non_road_pixels",
    "rings_used",
    "scans_accumulated",
    "lower_half_coverage",
    "pose_source",
    "deskewed",
    "largest_pose_gap_s",
    "scan_offset_s",
    "occluded_points",
    "path_source",
    "forward_source",
    "ego_lane_coverage",
    "mean_luma",
    "over_exposed_fraction",
    "under_exposed_fraction",
    "shadow_spread",
    "shadow_bimodality",
    "shadow_class",
    "sun_elevation_deg",
    "sun_azimuth_deg",
    "sun_azimuth_relative_deg",
    "sun_in_view",
    "suggested_condition",
    "overlay_key",
];

const UPSERT: &str = include_str!("sql/upsert_frames.sql");

/// The SQL of frame `f` as an RFC 7946 Feature (JSON text): the point, every column a property.
macro_rules! feature_json {
    () => {
        "json_build_object('type', 'Feature', 'geometry', ST_AsGeoJSON(f.geom, 9)::json,
             'properties', to_jsonb(f) - 'evaluation_id' - 'geom')::text"
    };
}
pub(crate) use feature_json;

impl Store {
    /// Writes a batch of frames of one evaluation; a frame written before is overwritten.
    /// Returns the number of rows written.
    pub async fn write_frames(&self, evaluation: Uuid, rows: &[FrameRow]) -> Result<u64> {
        if rows.is_empty() {
            return Ok(0);
        }
        for row in rows {
            if let Some(key) = row.keys().find(|k| !FRAME_FIELDS.contains(&k.as_str())) {
                return Err(StoreError::Invalid(format!(
                    "frame field {key:?} has no column in the frames table"
                )));
            }
            if !row
                .get("frame_index")
                .is_some_and(serde_json::Value::is_u64)
            {
                return Err(StoreError::Invalid(
                    "a frame row needs a non-negative integer frame_index".into(),
                ));
            }
        }
        let batch = serde_json::Value::Array(
            rows.iter()
                .cloned()
                .map(serde_json::Value::Object)
                .collect(),
        );
        let done = sqlx::query(UPSERT)
            .bind(evaluation)
            .bind(sqlx::types::Json(&batch))
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected())
    }

    /// Frames of an evaluation as JSON objects (every column, geometry as GeoJSON), in frame
    /// order, `limit` after `after` (a frame index).
    pub async fn frames(
        &self,
        evaluation: Uuid,
        after: Option<i64>,
        limit: i64,
    ) -> Result<Vec<serde_json::Value>> {
        let rows: Vec<sqlx::types::Json<serde_json::Value>> = sqlx::query_scalar(
            "SELECT (to_jsonb(f) - 'evaluation_id' - 'geom')
                    || jsonb_build_object('geom', ST_AsGeoJSON(f.geom, 9)::jsonb)
             FROM frames f
             WHERE evaluation_id = $1 AND frame_index > coalesce($2, -1)
             ORDER BY frame_index LIMIT $3",
        )
        .bind(evaluation)
        .bind(after)
        .bind(limit.clamp(1, 100_000))
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.into_iter().map(|j| j.0).collect())
    }

    /// Geolocated frames of an evaluation as RFC 7946 Features (JSON text), in frame order,
    /// `limit` after the frame index `after`: the pages of `frames.geojson`.
    pub async fn frame_features(
        &self,
        evaluation: Uuid,
        after: Option<i64>,
        limit: i64,
    ) -> Result<Vec<(i64, String)>> {
        Ok(sqlx::query_as(concat!(
            "SELECT f.frame_index, ",
            feature_json!(),
            " FROM frames f
             WHERE evaluation_id = $1 AND geom IS NOT NULL AND frame_index > coalesce($2, -1)
             ORDER BY frame_index LIMIT $3"
        ))
        .bind(evaluation)
        .bind(after)
        .bind(limit.clamp(1, 100_000))
        .fetch_all(&self.pool)
        .await?)
    }

    /// The overlay key of one frame: `None` when there is no such frame, `Some(None)` when
    /// the frame has no overlay.
    pub async fn overlay_key(
        &self,
        evaluation: Uuid,
        index: i64,
    ) -> Result<Option<Option<String>>> {
        Ok(sqlx::query_scalar(
            "SELECT overlay_key FROM frames WHERE evaluation_id = $1 AND frame_index = $2",
        )
        .bind(evaluation)
        .bind(index)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// How many frame rows an evaluation has.
    pub async fn frame_count(&self, evaluation: Uuid) -> Result<i64> {
        Ok(
            sqlx::query_scalar("SELECT count(*) FROM frames WHERE evaluation_id = $1")
                .bind(evaluation)
                .fetch_one(&self.pool)
                .await?,
        )
    }
}
