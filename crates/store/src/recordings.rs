//! Recordings: stored once per content hash, indexed by an `index` job.

use chrono::{DateTime, Utc};
use serde::Serialize;
use uuid::Uuid;

use crate::queue::JobKind;
use crate::{Result, Store, StoreError};

/// A recording to store.
#[derive(Debug, Clone)]
pub struct NewRecording {
    pub name: String,
    pub size_bytes: u64,
    pub sha256: String,
    pub object_key: String,
    pub is_folder: bool,
    pub tags: Vec<String>,
    pub owner: Option<String>,
}

/// A stored recording.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Recording {
    pub id: Uuid,
    pub name: String,
    pub format: Option<String>,
    pub size_bytes: i64,
    pub sha256: String,
    #[serde(skip)]
    pub object_key: String,
    #[serde(skip)]
    pub is_folder: bool,
    pub status: String,
    pub error: Option<String>,
    pub start_time: Option<DateTime<Utc>>,
    pub end_time: Option<DateTime<Utc>>,
    pub duration_s: Option<f64>,
    pub tags: Vec<String>,
    /// Conditions noted by hand (weather, light …), free-form.
    #[schema(value_type = Object)]
    pub conditions: serde_json::Value,
    pub owner: Option<String>,
    pub created_at: DateTime<Utc>,
}

/// What an `index` job found.
#[derive(Debug, Clone)]
pub struct Indexed {
    pub format: String,
    pub summary: serde_json::Value,
    /// GNSS track as (longitude, latitude), in time order; fewer than two points: no track.
    pub track: Vec<(f64, f64)>,
    pub start_ns: Option<i64>,
    pub end_ns: Option<i64>,
    pub duration_s: f64,
}

/// The columns of [`Recording`], for `concat!` into static SQL.
macro_rules! columns {
    () => {
        "id, name, format, size_bytes, sha256, object_key, is_folder, status, error, \
         start_time, end_time, duration_s, tags, conditions, owner, created_at"
    };
}

impl Store {
    /// Stores a recording and queues its `index` job, unless one with the same content is
    /// stored already: then that one is returned and `false`.
    pub async fn add_recording(&self, new: &NewRecording) -> Result<(Recording, bool)> {
        if new.sha256.len() != 64 || !new.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(StoreError::Invalid(format!(
                "sha256 {:?} is not 64 hex digits",
                new.sha256
            )));
        }
        let size = i64::try_from(new.size_bytes)
            .map_err(|_| StoreError::Invalid("recording size over i64".into()))?;
        let mut tx = self.pool.begin().await?;
        let inserted: Option<Uuid> = sqlx::query_scalar(
            "INSERT INTO recordings (id, name, size_bytes, sha256, object_key, is_folder, tags, owner)
             VALUES ($1, $2, $3, lower($4), $5, $6, $7, $8)
             ON CONFLICT (sha256) DO NOTHING RETURNING id",
        )
        .bind(Uuid::now_v7())
        .bind(&new.name)
        .bind(size)
        .bind(&new.sha256)
        .bind(&new.object_key)
        .bind(new.is_folder)
        .bind(&new.tags)
        .bind(&new.owner)
        .fetch_optional(&mut *tx)
        .await?;
        let created = inserted.is_some();
        if let Some(id) = inserted {
            crate::queue::enqueue_in(&mut tx, JobKind::Index, Some(id), None).await?;
        }
        tx.commit().await?;
        let recording = self
            .recording_by_sha256(&new.sha256.to_ascii_lowercase())
            .await?
            .ok_or_else(|| StoreError::NotFound {
                what: "recording with sha256",
                id: new.sha256.clone(),
            })?;
        Ok((recording, created))
    }

    /// The recording with this id.
    pub async fn recording(&self, id: Uuid) -> Result<Option<Recording>> {
        Ok(sqlx::query_as::<_, Recording>(concat!(
            "SELECT ",
            columns!(),
            " FROM recordings WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// The recording whose bytes hash to `sha256` (lower-case hex), if one is stored.
    pub async fn recording_by_sha256(&self, sha256: &str) -> Result<Option<Recording>> {
        Ok(sqlx::query_as::<_, Recording>(concat!(
            "SELECT ",
            columns!(),
            " FROM recordings WHERE sha256 = $1"
        ))
        .bind(sha256)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// Recordings, newest first, `limit` after the cursor (the last id of the previous page).
    pub async fn recordings(&self, after: Option<Uuid>, limit: i64) -> Result<Vec<Recording>> {
        Ok(sqlx::query_as::<_, Recording>(concat!(
            "SELECT ",
            columns!(),
            " FROM recordings
             WHERE $1::uuid IS NULL
                OR (created_at, id) < (SELECT created_at, id FROM recordings WHERE id = $1)
             ORDER BY created_at DESC, id DESC LIMIT $2"
        ))
        .bind(after)
        .bind(limit.clamp(1, 1000))
        .fetch_all(&self.pool)
        .await?)
    }

    /// The summary an `index` job stored, and the track as GeoJSON.
    pub async fn recording_details(
        &self,
        id: Uuid,
    ) -> Result<Option<(Option<serde_json::Value>, Option<serde_json::Value>)>> {
        let row: Option<(Option<serde_json::Value>, Option<String>)> =
            sqlx::query_as("SELECT summary, ST_AsGeoJSON(track, 7) FROM recordings WHERE id = $1")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?;
        Ok(row.map(|(summary, track)| {
            let track = track.and_then(|t| serde_json::from_str(&t).ok());
            (summary, track)
        }))
    }

    /// Changes what a client may change: the display name, the tags, the manual conditions
    /// (each only when given). `None` when there is no such recording.
    pub async fn update_recording(
        &self,
        id: Uuid,
        name: Option<&str>,
        tags: Option<&[String]>,
        conditions: Option<&serde_json::Value>,
    ) -> Result<Option<Recording>> {
        Ok(sqlx::query_as::<_, Recording>(concat!(
            "UPDATE recordings SET name = coalesce($2, name), tags = coalesce($3, tags),
                 conditions = coalesce($4, conditions)
             WHERE id = $1 RETURNING ",
            columns!()
        ))
        .bind(id)
        .bind(name)
        .bind(tags)
        .bind(conditions)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// Marks a recording as being indexed.
    pub async fn set_recording_indexing(&self, id: Uuid) -> Result<()> {
        sqlx::query("UPDATE recordings SET status = 'indexing', error = NULL WHERE id = $1")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// The recording could not be read: the reader's error is kept.
    pub async fn set_recording_failed(&self, id: Uuid, error: &str) -> Result<()> {
        sqlx::query("UPDATE recordings SET status = 'failed', error = $2 WHERE id = $1")
            .bind(id)
            .bind(error)
            .execute(&self.pool)
            .await?;
        Ok(())
    }
}

/// Stores what the `index` job found, inside the caller's transaction; the recording is `ready`.
pub(crate) async fn set_indexed_in(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    id: Uuid,
    indexed: &Indexed,
) -> Result<()> {
    let (lons, lats): (Vec<f64>, Vec<f64>) = indexed.track.iter().copied().unzip();
    let time = |ns: Option<i64>| ns.map(DateTime::<Utc>::from_timestamp_nanos);
    sqlx::query(
        "UPDATE recordings SET status = 'ready', error = NULL, format = $2, summary = $3,
             start_time = $4, end_time = $5, duration_s = $6,
             track = CASE WHEN cardinality($7::float8[]) >= 2 THEN
                 ST_SetSRID(ST_MakeLine(ARRAY(
                     SELECT ST_MakePoint(p.lon, p.lat)
                     FROM unnest($7::float8[], $8::float8[]) WITH ORDINALITY AS p(lon, lat, n)
                     ORDER BY p.n)), 4326)
             END
         WHERE id = $1",
    )
    .bind(id)
    .bind(&indexed.format)
    .bind(&indexed.summary)
    .bind(time(indexed.start_ns))
    .bind(time(indexed.end_ns))
    .bind(indexed.duration_s)
    .bind(&lons)
    .bind(&lats)
    .execute(&mut **tx)
    .await?;
    Ok(())
}
