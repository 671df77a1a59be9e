//! Evaluations: recording × model × params, with live progress and the summary (SPEC §5).

use chrono::{DateTime, Utc};
use serde::Serialize;
use uuid::Uuid;

use crate::queue::{ClaimedJob, JobKind, enqueue_in, succeed_in};
use crate::{Result, Store, StoreError};

/// An evaluation to run.
#[derive(Debug, Clone)]
pub struct NewEvaluation {
    pub recording_id: Uuid,
    pub model_id: Uuid,
    /// The pipeline parameters, as JSON.
    pub params: serde_json::Value,
    /// sha256 of the canonical params (the same one `summary.json` carries).
    pub params_hash: String,
}

/// A stored evaluation.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Evaluation {
    pub id: Uuid,
    pub recording_id: Uuid,
    pub model_id: Uuid,
    pub params_hash: String,
    pub status: String,
    pub frames_total: Option<i64>,
    pub frames_done: i64,
    pub frames_scored: i64,
    pub warnings: i64,
    pub error: Option<String>,
    pub created_at: DateTime<Utc>,
    pub started_at: Option<DateTime<Utc>>,
    pub finished_at: Option<DateTime<Utc>>,
}

/// The stored results of an evaluation, beside its row.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationDetails {
    pub params: serde_json::Value,
    pub summary: Option<serde_json::Value>,
    pub provenance: Option<serde_json::Value>,
}

/// Which evaluations to list.
#[derive(Debug, Clone, Default)]
pub struct EvaluationFilter {
    pub recording: Option<Uuid>,
    pub model: Option<Uuid>,
    pub status: Option<String>,
    /// Only evaluations of recordings with this tag.
    pub tag: Option<String>,
    /// The last id of the previous page.
    pub after: Option<Uuid>,
    pub limit: i64,
}

/// What a finished evaluation stores.
#[derive(Debug, Clone)]
pub struct Finished {
    pub frames_total: i64,
    /// One past the last frame index written: rows at or past it are an earlier run's. With
    /// frame sampling the indices are sparse, so this is not `frames_total`.
    pub frames_end: i64,
    pub frames_scored: i64,
    pub warnings: i64,
    pub summary: serde_json::Value,
    pub provenance: serde_json::Value,
}

macro_rules! columns {
    () => {
        "id, recording_id, model_id, params_hash, status, frames_total, frames_done, \
         frames_scored, warnings, error, created_at, started_at, finished_at"
    };
}
pub(crate) use columns;

impl Store {
    /// Creates an evaluation and queues its job; asking again for the same recording, model
    /// and params returns the existing one (`false`), queued again if it had failed or been
    /// cancelled.
    pub async fn add_evaluation(&self, new: &NewEvaluation) -> Result<(Evaluation, bool)> {
        let mut tx = self.pool.begin().await?;
        let inserted: Option<Uuid> = sqlx::query_scalar(
            "INSERT INTO evaluations (id, recording_id, model_id, params, params_hash)
             VALUES ($1, $2, $3, $4, $5)
             ON CONFLICT ON CONSTRAINT evaluations_once DO NOTHING RETURNING id",
        )
        .bind(Uuid::now_v7())
        .bind(new.recording_id)
        .bind(new.model_id)
        .bind(&new.params)
        .bind(&new.params_hash)
        .fetch_optional(&mut *tx)
        .await
        .map_err(|e| foreign_key(e, new))?;
        let id = if let Some(id) = inserted {
            enqueue_in(&mut tx, JobKind::Evaluate, None, Some(id)).await?;
            id
        } else {
            let (id, status): (Uuid, String) = sqlx::query_as(
                "SELECT id, status FROM evaluations
                 WHERE recording_id = $1 AND model_id = $2 AND params_hash = $3
                 FOR UPDATE",
            )
            .bind(new.recording_id)
            .bind(new.model_id)
            .bind(&new.params_hash)
            .fetch_one(&mut *tx)
            .await?;
            if status == "failed" || status == "cancelled" {
                sqlx::query(
                    "UPDATE evaluations SET status = 'queued', error = NULL, finished_at = NULL
                     WHERE id = $1",
                )
                .bind(id)
                .execute(&mut *tx)
                .await?;
                enqueue_in(&mut tx, JobKind::Evaluate, None, Some(id)).await?;
            }
            id
        };
        tx.commit().await?;
        let evaluation = self.evaluation(id).await?.ok_or(StoreError::NotFound {
            what: "evaluation",
            id: id.to_string(),
        })?;
        Ok((evaluation, inserted.is_some()))
    }

    /// The evaluation with this id.
    pub async fn evaluation(&self, id: Uuid) -> Result<Option<Evaluation>> {
        Ok(sqlx::query_as::<_, Evaluation>(concat!(
            "SELECT ",
            columns!(),
            " FROM evaluations WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// The evaluations of `ids` that exist, in no particular order.
    pub async fn evaluations_by_id(&self, ids: &[Uuid]) -> Result<Vec<Evaluation>> {
        Ok(sqlx::query_as::<_, Evaluation>(concat!(
            "SELECT ",
            columns!(),
            " FROM evaluations WHERE id = ANY($1::uuid[])"
        ))
        .bind(ids)
        .fetch_all(&self.pool)
        .await?)
    }

    /// The recording's and the model's names of each evaluation of `ids` that exists, as
    /// `(evaluation, recording name, model name)`.
    pub async fn evaluation_names(&self, ids: &[Uuid]) -> Result<Vec<(Uuid, String, String)>> {
        Ok(sqlx::query_as(
            "SELECT e.id, r.name, m.name FROM evaluations e
             JOIN recordings r ON r.id = e.recording_id
             JOIN models m ON m.id = e.model_id
             WHERE e.id = ANY($1::uuid[])",
        )
        .bind(ids)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Its params, summary and provenance.
    pub async fn evaluation_details(&self, id: Uuid) -> Result<Option<EvaluationDetails>> {
        let row: Option<(
            serde_json::Value,
            Option<serde_json::Value>,
            Option<serde_json::Value>,
        )> = sqlx::query_as("SELECT params, summary, provenance FROM evaluations WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.map(|(params, summary, provenance)| EvaluationDetails {
            params,
            summary,
            provenance,
        }))
    }

    /// Evaluations, newest first, filtered.
    pub async fn evaluations(&self, filter: &EvaluationFilter) -> Result<Vec<Evaluation>> {
        Ok(sqlx::query_as::<_, Evaluation>(concat!(
            "SELECT ",
            columns!(),
            " FROM evaluations
             WHERE ($1::uuid IS NULL OR recording_id = $1)
               AND ($2::uuid IS NULL OR model_id = $2)
               AND ($3::text IS NULL OR status = $3)
               AND ($4::uuid IS NULL
                    OR (created_at, id) < (SELECT created_at, id FROM evaluations WHERE id = $4))
               AND ($6::text IS NULL OR EXISTS (
                    SELECT 1 FROM recordings r WHERE r.id = recording_id AND $6 = ANY (r.tags)))
             ORDER BY created_at DESC, id DESC LIMIT $5"
        ))
        .bind(filter.recording)
        .bind(filter.model)
        .bind(&filter.status)
        .bind(filter.after)
        .bind(if filter.limit <= 0 {
            100
        } else {
            filter.limit.min(1000)
        })
        .bind(&filter.tag)
        .fetch_all(&self.pool)
        .await?)
    }

    /// The evaluation's job started: it is `running`, with this many frames expected.
    pub async fn start_evaluation(&self, id: Uuid, frames_total: Option<i64>) -> Result<()> {
        sqlx::query(
            "UPDATE evaluations SET status = 'running', started_at = now(), error = NULL,
                 frames_total = coalesce($2, frames_total), frames_done = 0, frames_scored = 0
             WHERE id = $1",
        )
        .bind(id)
        .bind(frames_total)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Live progress.
    pub async fn evaluation_progress(&self, id: Uuid, done: i64, scored: i64) -> Result<()> {
        sqlx::query("UPDATE evaluations SET frames_done = $2, frames_scored = $3 WHERE id = $1")
            .bind(id)
            .bind(done)
            .bind(scored)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Ends a held evaluation job: summary stored, frames past the last one (left by an
    /// earlier, different run) removed, job and evaluation `succeeded` — all or nothing.
    /// `false` when the lease was lost (then nothing changed).
    pub async fn finish_evaluation(&self, job: &ClaimedJob, finished: &Finished) -> Result<bool> {
        let id = job.evaluation_id.ok_or_else(|| {
            StoreError::Invalid(format!("job {} is not an evaluation job", job.id))
        })?;
        let mut tx = self.pool.begin().await?;
        if !succeed_in(&mut tx, job).await? {
            tx.rollback().await?;
            return Ok(false);
        }
        sqlx::query("DELETE FROM frames WHERE evaluation_id = $1 AND frame_index >= $2")
            .bind(id)
            .bind(finished.frames_end)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "UPDATE evaluations SET status = 'succeeded', finished_at = now(), error = NULL,
                 frames_total = $2, frames_done = $2, frames_scored = $3, warnings = $4,
                 summary = $5, provenance = $6
             WHERE id = $1",
        )
        .bind(id)
        .bind(finished.frames_total)
        .bind(finished.frames_scored)
        .bind(finished.warnings)
        .bind(&finished.summary)
        .bind(&finished.provenance)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Ends a held index job with what it found. `false` when the lease was lost.
    pub async fn finish_index(
        &self,
        job: &ClaimedJob,
        indexed: &crate::recordings::Indexed,
    ) -> Result<bool> {
        let id = job
            .recording_id
            .ok_or_else(|| StoreError::Invalid(format!("job {} is not an index job", job.id)))?;
        let mut tx = self.pool.begin().await?;
        if !succeed_in(&mut tx, job).await? {
            tx.rollback().await?;
            return Ok(false);
        }
        crate::recordings::set_indexed_in(&mut tx, id, indexed).await?;
        tx.commit().await?;
        Ok(true)
    }
}

/// A missing recording or model is the caller's mistake, not a database failure.
fn foreign_key(e: sqlx::Error, new: &NewEvaluation) -> StoreError {
    if let sqlx::Error::Database(db) = &e {
        match db.constraint() {
            Some("evaluations_recording_id_fkey") => {
                return StoreError::NotFound {
                    what: "recording",
                    id: new.recording_id.to_string(),
                };
            }
            Some("evaluations_model_id_fkey") => {
                return StoreError::NotFound {
                    what: "model",
                    id: new.model_id.to_string(),
                };
            }
            _ => {}
        }
    }
    StoreError::Database(e)
}
