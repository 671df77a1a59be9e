//! Saved regions: named (Multi)Polygons in WGS 84, validated on the way in ([`Shape`]).

use chrono::{DateTime, Utc};
use serde::Serialize;
use uuid::Uuid;

use crate::area::Shape;
use crate::{Result, Store, StoreError};

/// The longest region name, in characters (the table's check).
pub const MAX_NAME_CHARS: usize = 256;

/// A saved region, without its geometry (lists).
#[derive(Debug, Clone, PartialEq, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Region {
    pub id: Uuid,
    pub name: String,
    /// `[min_lon, min_lat, max_lon, max_lat]`.
    pub bbox: Vec<f64>,
    /// Area on the ground, square metres (on the WGS 84 spheroid).
    pub area_m2: f64,
    pub created_at: DateTime<Utc>,
}

macro_rules! columns {
    () => {
        "id, name, ARRAY[ST_XMin(geom), ST_YMin(geom), ST_XMax(geom), ST_YMax(geom)] AS bbox,
         ST_Area(geom::geography) AS area_m2, created_at"
    };
}

impl Store {
    /// Saves a region; a name in use is `InUse`.
    pub async fn add_region(&self, name: &str, shape: &Shape) -> Result<Region> {
        let name = name.trim();
        let chars = name.chars().count();
        if chars == 0 || chars > MAX_NAME_CHARS {
            return Err(StoreError::Invalid(format!(
                "a region name has 1 to {MAX_NAME_CHARS} characters; this one has {chars}"
            )));
        }
        if name.chars().any(char::is_control) {
            return Err(StoreError::Invalid(
                "a region name may not hold control characters".into(),
            ));
        }
        sqlx::query_as::<_, Region>(concat!(
            "INSERT INTO regions (id, name, geom)
             VALUES ($1, $2, ST_Multi(ST_SetSRID(ST_GeomFromGeoJSON($3), 4326)))
             RETURNING ",
            columns!()
        ))
        .bind(Uuid::now_v7())
        .bind(name)
        .bind(shape.geojson())
        .fetch_one(&self.pool)
        .await
        .map_err(|e| name_taken(e, name))
    }

    /// Regions in id (creation) order, `limit` after the id `after`.
    pub async fn regions(&self, after: Option<Uuid>, limit: i64) -> Result<Vec<Region>> {
        Ok(sqlx::query_as::<_, Region>(concat!(
            "SELECT ",
            columns!(),
            " FROM regions WHERE $1::uuid IS NULL OR id > $1 ORDER BY id LIMIT $2"
        ))
        .bind(after)
        .bind(limit.clamp(1, 1000))
        .fetch_all(&self.pool)
        .await?)
    }

    /// A region and its geometry (a GeoJSON MultiPolygon).
    pub async fn region(&self, id: Uuid) -> Result<Option<(Region, serde_json::Value)>> {
        let row: Option<(Region, sqlx::types::Json<serde_json::Value>)> = sqlx::query(concat!(
            "SELECT ",
            columns!(),
            ", ST_AsGeoJSON(geom, 9)::jsonb AS geometry FROM regions WHERE id = $1"
        ))
        .bind(id)
        .try_map(|row: sqlx::postgres::PgRow| {
            use sqlx::{FromRow as _, Row as _};
            Ok((Region::from_row(&row)?, row.try_get("geometry")?))
        })
        .fetch_optional(&self.pool)
        .await?;
        Ok(row.map(|(r, g)| (r, g.0)))
    }

    /// Deletes a region; `false` when there was none.
    pub async fn delete_region(&self, id: Uuid) -> Result<bool> {
        let done = sqlx::query("DELETE FROM regions WHERE id = $1")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() > 0)
    }

    /// Frames of an evaluation inside a region as RFC 7946 Features (JSON text), in frame
    /// order, `limit` after the frame index `after` (the pages of a region's frames.geojson).
    pub async fn region_frame_features(
        &self,
        region: Uuid,
        evaluation: Uuid,
        after: Option<i64>,
        limit: i64,
    ) -> Result<Vec<(i64, String)>> {
        Ok(sqlx::query_as(concat!(
            "SELECT f.frame_index, ",
            crate::frames::feature_json!(),
            " FROM frames f, regions r
             WHERE r.id = $1 AND f.evaluation_id = $2 AND f.frame_index > coalesce($3, -1)
               AND ST_Intersects(f.geom, r.geom)
             ORDER BY f.frame_index LIMIT $4"
        ))
        .bind(region)
        .bind(evaluation)
        .bind(after)
        .bind(limit.clamp(1, 100_000))
        .fetch_all(&self.pool)
        .await?)
    }
}

/// A second region of the same name is the caller's conflict, not a database failure.
fn name_taken(e: sqlx::Error, name: &str) -> StoreError {
    if let sqlx::Error::Database(db) = &e
        && db.constraint() == Some("regions_name_key")
    {
        return StoreError::InUse(format!("a region named {name:?} exists already"));
    }
    StoreError::Database(e)
}
