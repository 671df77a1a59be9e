//! Resumable uploads (migration 0002): an upload's length, the bytes stored so far and the parts
//! holding them. Every change of the offset is conditional on the offset the writer started
//! from, so two writers racing for one upload (two server processes, a client that reconnected
//! while its old request still runs) cannot both append: the second is told it lost.

use chrono::{DateTime, Utc};
use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// An upload to create.
#[derive(Debug, Clone)]
pub struct NewUpload {
    pub length_bytes: u64,
    /// A display name, already sanitised by the caller.
    pub filename: String,
    /// The serialised SHA-256 state of no bytes.
    pub sha256_state: Vec<u8>,
}

/// A stored upload.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Upload {
    pub id: Uuid,
    pub length_bytes: i64,
    pub offset_bytes: i64,
    pub filename: String,
    /// The running SHA-256 of bytes `[0, offset_bytes)`, serialised.
    pub sha256_state: Vec<u8>,
    /// The whole file's, once finished.
    pub sha256: Option<String>,
    /// `receiving` or `finished`.
    pub status: String,
    pub recording_id: Option<Uuid>,
    pub created_at: DateTime<Utc>,
    pub updated_at: DateTime<Utc>,
}

impl Upload {
    /// Whether every byte has arrived and the recording is stored.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.status == "finished"
    }
}

/// One stored part: bytes `[start_bytes, start_bytes + size_bytes)` of the upload.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct UploadPart {
    pub part_index: i32,
    pub start_bytes: i64,
    pub size_bytes: i64,
    pub object_key: String,
}

macro_rules! columns {
    () => {
        "id, length_bytes, offset_bytes, filename, sha256_state, sha256, status, recording_id, \
         created_at, updated_at"
    };
}

fn bytes(n: u64, what: &str) -> Result<i64> {
    i64::try_from(n).map_err(|_| StoreError::Invalid(format!("{what} {n} is over i64")))
}

impl Store {
    /// Creates an upload with nothing received.
    pub async fn create_upload(&self, new: &NewUpload) -> Result<Upload> {
        Ok(sqlx::query_as::<_, Upload>(concat!(
            "INSERT INTO uploads (id, length_bytes, filename, sha256_state) VALUES ($1, $2, $3, $4)
             RETURNING ",
            columns!()
        ))
        .bind(Uuid::now_v7())
        .bind(bytes(new.length_bytes, "upload length")?)
        .bind(&new.filename)
        .bind(&new.sha256_state)
        .fetch_one(&self.pool)
        .await?)
    }

    /// The upload with this id.
    pub async fn upload(&self, id: Uuid) -> Result<Option<Upload>> {
        Ok(sqlx::query_as::<_, Upload>(concat!(
            "SELECT ",
            columns!(),
            " FROM uploads WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// The stored parts of an upload, in order.
    pub async fn upload_parts(&self, id: Uuid) -> Result<Vec<UploadPart>> {
        Ok(sqlx::query_as::<_, UploadPart>(
            "SELECT part_index, start_bytes, size_bytes, object_key FROM upload_parts
             WHERE upload_id = $1 ORDER BY part_index",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Records `parts` (already stored as objects, contiguous from `from_offset`) and the
    /// running hash after them, if the upload is still receiving at `from_offset`. `false`:
    /// another writer moved the offset (or the upload is gone or finished), and nothing changed.
    pub async fn append_upload_parts(
        &self,
        id: Uuid,
        from_offset: u64,
        parts: &[UploadPart],
        sha256_state: &[u8],
    ) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        if !advance(&mut tx, id, from_offset, parts, Some(sha256_state), None).await? {
            return Ok(false);
        }
        insert_parts(&mut tx, id, parts).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Finishes an upload whose last bytes are `parts` (from `from_offset` to its length): it
    /// is `finished` with the file's `sha256` and its recording, and its part rows are removed.
    /// Returns the object keys of every part recorded before (to be deleted by the caller), or
    /// `None` when another writer moved the offset first (nothing changed).
    pub async fn finish_upload(
        &self,
        id: Uuid,
        from_offset: u64,
        parts: &[UploadPart],
        sha256: &str,
        recording_id: Uuid,
    ) -> Result<Option<Vec<String>>> {
        let mut tx = self.pool.begin().await?;
        if !advance(
            &mut tx,
            id,
            from_offset,
            parts,
            None,
            Some((sha256, recording_id)),
        )
        .await?
        {
            return Ok(None);
        }
        let keys: Vec<String> = sqlx::query_scalar(
            "DELETE FROM upload_parts WHERE upload_id = $1 RETURNING object_key",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(keys))
    }

    /// Deletes an upload; returns the object keys of its parts (to be deleted by the caller),
    /// or `None` when there was no such upload.
    pub async fn delete_upload(&self, id: Uuid) -> Result<Option<Vec<String>>> {
        let mut tx = self.pool.begin().await?;
        let keys: Vec<String> = sqlx::query_scalar(
            "DELETE FROM upload_parts WHERE upload_id = $1 RETURNING object_key",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        let deleted = sqlx::query("DELETE FROM uploads WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        tx.commit().await?;
        Ok((deleted > 0).then_some(keys))
    }
}

/// Moves the offset of a receiving upload from `from_offset` past `parts`; with `finished`, to
/// its length and `finished`. `false` when the upload is not at `from_offset` any more.
async fn advance(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    id: Uuid,
    from_offset: u64,
    parts: &[UploadPart],
    sha256_state: Option<&[u8]>,
    finished: Option<(&str, Uuid)>,
) -> Result<bool> {
    let from = bytes(from_offset, "upload offset")?;
    let mut to = from;
    for part in parts {
        if part.start_bytes != to || part.size_bytes <= 0 {
            return Err(StoreError::Invalid(format!(
                "upload {id}: part {} at {} is not contiguous with offset {to}",
                part.part_index, part.start_bytes
            )));
        }
        to += part.size_bytes;
    }
    let (sha256, recording) = finished.unzip();
    let done = sqlx::query(
        "UPDATE uploads SET offset_bytes = $3, sha256_state = coalesce($4, sha256_state),
             sha256 = coalesce($5, sha256), recording_id = coalesce($6, recording_id),
             status = CASE WHEN $5::text IS NULL THEN status ELSE 'finished' END,
             updated_at = now()
         WHERE id = $1 AND offset_bytes = $2 AND status = 'receiving' AND $3 <= length_bytes
           AND ($5::text IS NULL OR $3 = length_bytes)",
    )
    .bind(id)
    .bind(from)
    .bind(to)
    .bind(sha256_state)
    .bind(sha256)
    .bind(recording)
    .execute(&mut **tx)
    .await?
    .rows_affected();
    Ok(done == 1)
}

async fn insert_parts(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    id: Uuid,
    parts: &[UploadPart],
) -> Result<()> {
    if parts.is_empty() {
        return Ok(());
    }
    let indexes: Vec<i32> = parts.iter().map(|p| p.part_index).collect();
    let starts: Vec<i64> = parts.iter().map(|p| p.start_bytes).collect();
    let sizes: Vec<i64> = parts.iter().map(|p| p.size_bytes).collect();
    let keys: Vec<&str> = parts.iter().map(|p| p.object_key.as_str()).collect();
    sqlx::query(
        "INSERT INTO upload_parts (upload_id, part_index, start_bytes, size_bytes, object_key)
         SELECT $1, p.i, p.s, p.n, p.k
         FROM unnest($2::int4[], $3::int8[], $4::int8[], $5::text[]) AS p(i, s, n, k)",
    )
    .bind(id)
    .bind(&indexes)
    .bind(&starts)
    .bind(&sizes)
    .bind(&keys)
    .execute(&mut **tx)
    .await?;
    Ok(())
}
