//! The job queue in PostgreSQL (SPEC §6).
//!
//! A worker [`claim`](Store::claim)s one due job with `FOR UPDATE SKIP LOCKED`, so two workers
//! never get the same one; the claim holds a lease that [`heartbeat`](Store::heartbeat)
//! renews. A job whose lease expired (its worker died) is claimable again and counts as an
//! attempt. Every claim gets a fresh `lease_token`: only the holder of the current token can
//! finish, fail or cancel the job, so a worker that lost its lease cannot overwrite the work of
//! the one that took over. A failure that may pass is retried with exponential backoff up to
//! `max_attempts`; then the job, and its recording or evaluation, is `failed` with the error.
//! A job becoming due sends `NOTIFY roadtruth_jobs` (a trigger), which wakes idle workers.

use std::time::Duration;

use chrono::{DateTime, Utc};
use serde::Serialize;
use sqlx::{Postgres, Transaction};
use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// The channel idle workers LISTEN on.
pub const CHANNEL: &str = "roadtruth_jobs";

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// Inspect a new recording: its summary and GNSS track.
    Index,
    /// Run an evaluation.
    Evaluate,
}

impl JobKind {
    /// The kind as the `jobs.kind` column and the logs name it (`index`, `evaluate`).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            JobKind::Index => "index",
            JobKind::Evaluate => "evaluate",
        }
    }

    fn parse(s: &str) -> Result<Self> {
        match s {
            "index" => Ok(JobKind::Index),
            "evaluate" => Ok(JobKind::Evaluate),
            other => Err(StoreError::Invalid(format!("unknown job kind {other:?}"))),
        }
    }
}

/// Where a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "queued" => JobStatus::Queued,
            "running" => JobStatus::Running,
            "succeeded" => JobStatus::Succeeded,
            "failed" => JobStatus::Failed,
            "cancelled" => JobStatus::Cancelled,
            other => return Err(StoreError::Invalid(format!("unknown job status {other:?}"))),
        })
    }
}

/// Lease and retry timing.
#[derive(Debug, Clone, Copy)]
pub struct QueueConfig {
    /// A claim lasts this long without a heartbeat.
    pub lease: Duration,
    /// The first retry waits this long; each next one twice as long as the one before.
    pub backoff: Duration,
    /// No retry waits longer than this.
    pub max_backoff: Duration,
}

impl Default for QueueConfig {
    fn default() -> Self {
        Self {
            lease: Duration::from_secs(30),
            backoff: Duration::from_secs(5),
            max_backoff: Duration::from_mins(5),
        }
    }
}

impl QueueConfig {
    /// How long to wait before the next attempt after `attempt` failed.
    #[must_use]
    pub fn backoff_after(&self, attempt: i32) -> Duration {
        let doublings = attempt.saturating_sub(1).clamp(0, 20) as u32;
        self.backoff
            .saturating_mul(1u32 << doublings)
            .min(self.max_backoff)
    }
}

/// A job this worker holds.
#[derive(Debug, Clone)]
pub struct ClaimedJob {
    pub id: i64,
    pub kind: JobKind,
    pub recording_id: Option<Uuid>,
    pub evaluation_id: Option<Uuid>,
    /// 1 for the first attempt.
    pub attempt: i32,
    pub max_attempts: i32,
    pub lease_token: Uuid,
}

/// What a heartbeat found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heartbeat {
    /// The lease is renewed; carry on.
    Held,
    /// Someone asked to cancel the job: stop and call [`Store::cancelled`].
    CancelRequested,
    /// The lease expired and another worker has the job (or it was finished): stop, write
    /// nothing more.
    Lost,
}

/// A job as stored.
#[derive(Debug, Clone, Serialize)]
pub struct Job {
    pub id: i64,
    pub kind: JobKind,
    pub recording_id: Option<Uuid>,
    pub evaluation_id: Option<Uuid>,
    pub status: JobStatus,
    pub attempts: i32,
    pub max_attempts: i32,
    pub run_after: DateTime<Utc>,
    pub lease_owner: Option<String>,
    pub cancel_requested: bool,
    pub last_error: Option<String>,
    pub created_at: DateTime<Utc>,
    pub finished_at: Option<DateTime<Utc>>,
}

type JobRow = (
    i64,
    String,
    Option<Uuid>,
    Option<Uuid>,
    String,
    i32,
    i32,
    DateTime<Utc>,
    Option<String>,
    bool,
    Option<String>,
    DateTime<Utc>,
    Option<DateTime<Utc>>,
);

/// (recording, evaluation, new status, error) of a job whose lease ran out for good.
type EndedRow = (Option<Uuid>, Option<Uuid>, String, Option<String>);
/// (id, kind, recording, evaluation, attempt, max attempts) of a claimed job.
type ClaimRow = (i64, String, Option<Uuid>, Option<Uuid>, i32, i32);

fn job_of(row: JobRow) -> Result<Job> {
    let (
        id,
        kind,
        recording_id,
        evaluation_id,
        status,
        attempts,
        max_attempts,
        run_after,
        lease_owner,
        cancel_requested,
        last_error,
        created_at,
        finished_at,
    ) = row;
    Ok(Job {
        id,
        kind: JobKind::parse(&kind)?,
        recording_id,
        evaluation_id,
        status: JobStatus::parse(&status)?,
        attempts,
        max_attempts,
        run_after,
        lease_owner,
        cancel_requested,
        last_error,
        created_at,
        finished_at,
    })
}

/// Queues a job inside the caller's transaction (the trigger notifies at commit).
pub(crate) async fn enqueue_in(
    tx: &mut Transaction<'_, Postgres>,
    kind: JobKind,
    recording: Option<Uuid>,
    evaluation: Option<Uuid>,
) -> Result<i64> {
    Ok(sqlx::query_scalar(
        "INSERT INTO jobs (kind, recording_id, evaluation_id) VALUES ($1, $2, $3) RETURNING id",
    )
    .bind(kind.as_str())
    .bind(recording)
    .bind(evaluation)
    .fetch_one(&mut **tx)
    .await?)
}

/// Marks the job's recording or evaluation failed (the job failed for good).
async fn fail_target(
    tx: &mut Transaction<'_, Postgres>,
    recording: Option<Uuid>,
    evaluation: Option<Uuid>,
    error: &str,
) -> Result<()> {
    if let Some(id) = evaluation {
        sqlx::query(
            "UPDATE evaluations SET status = 'failed', error = $2, finished_at = now()
             WHERE id = $1",
        )
        .bind(id)
        .bind(error)
        .execute(&mut **tx)
        .await?;
    } else if let Some(id) = recording {
        sqlx::query("UPDATE recordings SET status = 'failed', error = $2 WHERE id = $1")
            .bind(id)
            .bind(error)
            .execute(&mut **tx)
            .await?;
    }
    Ok(())
}

/// Ends a job the caller holds as `succeeded`, inside the caller's transaction. `false` when
/// the lease was lost (then the caller must roll back).
pub(crate) async fn succeed_in(
    tx: &mut Transaction<'_, Postgres>,
    job: &ClaimedJob,
) -> Result<bool> {
    let done = sqlx::query(
        "UPDATE jobs SET status = 'succeeded', finished_at = now(), lease_owner = NULL,
             lease_token = NULL, lease_expires_at = NULL
         WHERE id = $1 AND lease_token = $2 AND status = 'running'",
    )
    .bind(job.id)
    .bind(job.lease_token)
    .execute(&mut **tx)
    .await?;
    Ok(done.rows_affected() == 1)
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

impl Store {
    /// Claims the next due job for `owner` (a name for logs: host, pid), or `None`.
    pub async fn claim(&self, owner: &str, config: &QueueConfig) -> Result<Option<ClaimedJob>> {
        let mut tx = self.pool.begin().await?;
        // Expired leases of jobs out of attempts, or asked to cancel, end here.
        let ended: Vec<EndedRow> = sqlx::query_as(
            "UPDATE jobs SET
                 status = CASE WHEN cancel_requested THEN 'cancelled' ELSE 'failed' END,
                 finished_at = now(), lease_owner = NULL, lease_token = NULL,
                 lease_expires_at = NULL,
                 last_error = CASE WHEN cancel_requested THEN last_error ELSE
                     concat_ws('; ', last_error, 'attempt ' || attempts
                         || ': the worker stopped renewing its lease (killed or cut off)') END
             WHERE id IN (SELECT id FROM jobs
                          WHERE status = 'running' AND lease_expires_at < now()
                            AND (attempts >= max_attempts OR cancel_requested)
                          FOR UPDATE SKIP LOCKED)
             RETURNING recording_id, evaluation_id, status, last_error",
        )
        .fetch_all(&mut *tx)
        .await?;
        for (recording, evaluation, status, error) in ended {
            if status == "cancelled" {
                if let Some(id) = evaluation {
                    mark_evaluation_cancelled(&mut tx, id).await?;
                }
            } else {
                fail_target(
                    &mut tx,
                    recording,
                    evaluation,
                    error.as_deref().unwrap_or(""),
                )
                .await?;
            }
        }
        let token = Uuid::new_v4();
        let row: Option<ClaimRow> = sqlx::query_as(
            "UPDATE jobs j SET status = 'running', attempts = j.attempts + 1,
                 lease_owner = $1, lease_token = $2,
                 lease_expires_at = now() + make_interval(secs => $3),
                 heartbeat_at = now(), started_at = coalesce(j.started_at, now()),
                 last_error = CASE WHEN j.status = 'running' THEN
                     concat_ws('; ', j.last_error, 'attempt ' || j.attempts
                         || ': the worker stopped renewing its lease (killed or cut off)')
                     ELSE j.last_error END
             FROM (SELECT id FROM jobs
                   WHERE (status = 'queued' AND run_after <= now())
                      OR (status = 'running' AND lease_expires_at < now())
                   ORDER BY run_after, id
                   LIMIT 1 FOR UPDATE SKIP LOCKED) next
             WHERE j.id = next.id
             RETURNING j.id, j.kind, j.recording_id, j.evaluation_id, j.attempts, j.max_attempts",
        )
        .bind(owner)
        .bind(token)
        .bind(secs(config.lease))
        .fetch_optional(&mut *tx)
        .await?;
        tx.commit().await?;
        let Some((id, kind, recording_id, evaluation_id, attempt, max_attempts)) = row else {
            return Ok(None);
        };
        Ok(Some(ClaimedJob {
            id,
            kind: JobKind::parse(&kind)?,
            recording_id,
            evaluation_id,
            attempt,
            max_attempts,
            lease_token: token,
        }))
    }

    /// Renews the lease of a job this worker holds.
    pub async fn heartbeat(&self, job: &ClaimedJob, config: &QueueConfig) -> Result<Heartbeat> {
        let cancel: Option<bool> = sqlx::query_scalar(
            "UPDATE jobs SET lease_expires_at = now() + make_interval(secs => $3),
                 heartbeat_at = now()
             WHERE id = $1 AND lease_token = $2 AND status = 'running'
             RETURNING cancel_requested",
        )
        .bind(job.id)
        .bind(job.lease_token)
        .bind(secs(config.lease))
        .fetch_optional(&self.pool)
        .await?;
        Ok(match cancel {
            None => Heartbeat::Lost,
            Some(true) => Heartbeat::CancelRequested,
            Some(false) => Heartbeat::Held,
        })
    }

    /// Ends a held `index`/other job as succeeded (no result to store with it). `false` when
    /// the lease was lost.
    pub async fn succeed(&self, job: &ClaimedJob) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let held = succeed_in(&mut tx, job).await?;
        tx.commit().await?;
        Ok(held)
    }

    /// A held job failed with `error`. When `retry` and attempts remain, it is queued again
    /// after the backoff; otherwise it and its recording or evaluation are `failed` with the
    /// error. Returns the job's new status (`None`: the lease was lost, nothing changed).
    pub async fn fail(
        &self,
        job: &ClaimedJob,
        error: &str,
        retry: bool,
        config: &QueueConfig,
    ) -> Result<Option<JobStatus>> {
        let again = retry && job.attempt < job.max_attempts;
        let wait = config.backoff_after(job.attempt);
        let mut tx = self.pool.begin().await?;
        let status: Option<String> = sqlx::query_scalar(
            "UPDATE jobs SET
                 status = CASE WHEN $3 THEN 'queued' ELSE 'failed' END,
                 run_after = CASE WHEN $3 THEN now() + make_interval(secs => $4) ELSE run_after END,
                 finished_at = CASE WHEN $3 THEN NULL ELSE now() END,
                 last_error = $5, lease_owner = NULL, lease_token = NULL, lease_expires_at = NULL
             WHERE id = $1 AND lease_token = $2 AND status = 'running'
             RETURNING status",
        )
        .bind(job.id)
        .bind(job.lease_token)
        .bind(again)
        .bind(secs(wait))
        .bind(error)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(status) = status else {
            return Ok(None);
        };
        if again {
            if let Some(id) = job.evaluation_id {
                sqlx::query("UPDATE evaluations SET status = 'queued', error = $2 WHERE id = $1")
                    .bind(id)
                    .bind(format!(
                        "attempt {} of {} failed, retrying in {:.0} s: {error}",
                        job.attempt,
                        job.max_attempts,
                        wait.as_secs_f64()
                    ))
                    .execute(&mut *tx)
                    .await?;
            }
        } else {
            fail_target(&mut tx, job.recording_id, job.evaluation_id, error).await?;
        }
        tx.commit().await?;
        Ok(Some(JobStatus::parse(&status)?))
    }

    /// Gives a held job back untouched (this worker is shutting down): queued again at once,
    /// the attempt not counted. `false` when the lease was lost.
    pub async fn release(&self, job: &ClaimedJob) -> Result<bool> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'queued', attempts = greatest(attempts - 1, 0),
                 run_after = now(), lease_owner = NULL, lease_token = NULL, lease_expires_at = NULL
             WHERE id = $1 AND lease_token = $2 AND status = 'running'",
        )
        .bind(job.id)
        .bind(job.lease_token)
        .execute(&self.pool)
        .await?;
        if let Some(id) = job.evaluation_id {
            sqlx::query(
                "UPDATE evaluations SET status = 'queued' WHERE id = $1 AND status = 'running'",
            )
            .bind(id)
            .execute(&self.pool)
            .await?;
        }
        Ok(done.rows_affected() == 1)
    }

    /// A held job stopped because it was asked to: it and its evaluation are `cancelled`.
    pub async fn cancelled(&self, job: &ClaimedJob) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let done = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at = now(), lease_owner = NULL,
                 lease_token = NULL, lease_expires_at = NULL
             WHERE id = $1 AND lease_token = $2 AND status = 'running'",
        )
        .bind(job.id)
        .bind(job.lease_token)
        .execute(&mut *tx)
        .await?;
        if done.rows_affected() == 1
            && let Some(id) = job.evaluation_id
        {
            mark_evaluation_cancelled(&mut tx, id).await?;
        }
        tx.commit().await?;
        Ok(done.rows_affected() == 1)
    }

    /// Asks to cancel an evaluation: a queued job is cancelled at once, a running one at its
    /// worker's next heartbeat. `false` when nothing was queued or running.
    pub async fn cancel_evaluation(&self, evaluation: Uuid) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let statuses: Vec<String> = sqlx::query_scalar(
            "UPDATE jobs SET cancel_requested = true,
                 status = CASE WHEN status = 'queued' THEN 'cancelled' ELSE status END,
                 finished_at = CASE WHEN status = 'queued' THEN now() ELSE finished_at END
             WHERE evaluation_id = $1 AND status IN ('queued', 'running')
             RETURNING status",
        )
        .bind(evaluation)
        .fetch_all(&mut *tx)
        .await?;
        if statuses.iter().any(|s| s == "cancelled") && !statuses.iter().any(|s| s == "running") {
            mark_evaluation_cancelled(&mut tx, evaluation).await?;
        }
        tx.commit().await?;
        Ok(!statuses.is_empty())
    }

    /// The job with this id.
    pub async fn job(&self, id: i64) -> Result<Option<Job>> {
        let row: Option<JobRow> = sqlx::query_as(
            "SELECT id, kind, recording_id, evaluation_id, status, attempts, max_attempts,
                    run_after, lease_owner, cancel_requested, last_error, created_at, finished_at
             FROM jobs WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
        row.map(job_of).transpose()
    }

    /// Every job of a recording or an evaluation, oldest first.
    pub async fn jobs_of(
        &self,
        recording: Option<Uuid>,
        evaluation: Option<Uuid>,
    ) -> Result<Vec<Job>> {
        let rows: Vec<JobRow> = sqlx::query_as(
            "SELECT id, kind, recording_id, evaluation_id, status, attempts, max_attempts,
                    run_after, lease_owner, cancel_requested, last_error, created_at, finished_at
             FROM jobs
             WHERE ($1::uuid IS NOT NULL AND recording_id = $1)
                OR ($2::uuid IS NOT NULL AND evaluation_id = $2)
             ORDER BY id",
        )
        .bind(recording)
        .bind(evaluation)
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(job_of).collect()
    }

    /// How long until the next queued job is due (`Some(ZERO)`: one is due now; `None`:
    /// nothing is queued). Idle workers sleep that long at most.
    pub async fn next_due(&self) -> Result<Option<Duration>> {
        let secs: Option<f64> = sqlx::query_scalar(
            "SELECT greatest(0, extract(epoch FROM min(t) - now()))::float8 FROM (
                 SELECT min(run_after) AS t FROM jobs WHERE status = 'queued'
                 UNION ALL
                 SELECT min(lease_expires_at) FROM jobs WHERE status = 'running') due",
        )
        .fetch_one(&self.pool)
        .await?;
        Ok(secs.map(|s| Duration::from_secs_f64(s.max(0.0))))
    }

    /// Counts of jobs by status (for tests, `/readyz`, the CLI).
    pub async fn job_counts(&self) -> Result<Vec<(String, i64)>> {
        Ok(
            sqlx::query_as("SELECT status, count(*) FROM jobs GROUP BY status ORDER BY status")
                .fetch_all(&self.pool)
                .await?,
        )
    }

    /// A listener on the queue's channel: it receives a notification whenever a job is due.
    pub async fn listen(&self) -> Result<sqlx::postgres::PgListener> {
        let mut listener = sqlx::postgres::PgListener::connect_with(&self.pool).await?;
        listener.listen(CHANNEL).await?;
        Ok(listener)
    }
}

async fn mark_evaluation_cancelled(tx: &mut Transaction<'_, Postgres>, id: Uuid) -> Result<()> {
    sqlx::query(
        "UPDATE evaluations SET status = 'cancelled', finished_at = now()
         WHERE id = $1 AND status IN ('queued', 'running')",
    )
    .bind(id)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_from_the_base_up_to_the_cap() {
        let c = QueueConfig {
            lease: Duration::from_secs(30),
            backoff: Duration::from_secs(5),
            max_backoff: Duration::from_mins(1),
        };
        assert_eq!(c.backoff_after(1), Duration::from_secs(5));
        assert_eq!(c.backoff_after(2), Duration::from_secs(10));
        assert_eq!(c.backoff_after(3), Duration::from_secs(20));
        assert_eq!(c.backoff_after(5), Duration::from_mins(1));
        assert_eq!(c.backoff_after(1000), Duration::from_mins(1));
    }
}
