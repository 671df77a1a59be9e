//! One claimed job, from its lease to its end: the heartbeat, the work, and what the queue is
//! told afterwards. Errors and panics end here, as the job's outcome.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::time::Duration;

use roadtruth_store::{ClaimedJob, Heartbeat, JobKind, JobStatus};
use tokio::sync::watch;

use crate::Worker;

/// Why a job did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The input is bad (a corrupt recording, an invalid model): trying again cannot help.
    #[error("{0}")]
    Permanent(String),
    /// The environment failed (database, object store, runtime library): may pass.
    #[error("{0}")]
    Transient(String),
    /// The job was asked to stop (cancelled, lease lost, worker shutting down).
    #[error("stopped")]
    Stopped,
}

impl From<roadtruth_store::StoreError> for JobError {
    fn from(e: roadtruth_store::StoreError) -> Self {
        if e.is_transient() {
            JobError::Transient(e.to_string())
        } else {
            JobError::Permanent(e.to_string())
        }
    }
}

impl From<roadtruth_objects::ObjectsError> for JobError {
    fn from(e: roadtruth_objects::ObjectsError) -> Self {
        // A missing object may appear (eventual consistency, an upload still being finished):
        // retried like the network, up to the job's attempts.
        if e.is_transient() || e.is_not_found() {
            JobError::Transient(e.to_string())
        } else {
            JobError::Permanent(e.to_string())
        }
    }
}

/// How a job ended, for this worker.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Succeeded,
    /// Failed; `retrying` when it was queued again.
    Failed {
        error: String,
        retrying: bool,
    },
    Cancelled,
    /// Another worker has it now (this one's lease ran out).
    LeaseLost,
    /// Given back to the queue because this worker is shutting down.
    Released,
}

/// Why the work is being stopped, set by the heartbeat or the shutdown signal.
const RUNNING: u8 = 0;
const CANCELLED: u8 = 1;
const LOST: u8 = 2;
const SHUTDOWN: u8 = 3;

/// The stop signal a job's work checks.
#[derive(Debug, Clone)]
pub struct Stop {
    flag: Arc<AtomicBool>,
    why: Arc<AtomicU8>,
}

impl Stop {
    fn new() -> Self {
        Self {
            flag: Arc::new(AtomicBool::new(false)),
            why: Arc::new(AtomicU8::new(RUNNING)),
        }
    }

    fn set(&self, why: u8) {
        let _ = self
            .why
            .compare_exchange(RUNNING, why, Ordering::SeqCst, Ordering::SeqCst);
        self.flag.store(true, Ordering::SeqCst);
    }

    /// The flag the pipeline polls.
    #[must_use]
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.flag.clone()
    }

    /// True once the job should stop.
    #[must_use]
    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

pub(crate) async fn run(
    worker: &Worker,
    job: ClaimedJob,
    mut shutdown: watch::Receiver<bool>,
) -> Outcome {
    let store = worker.store.clone();
    let config = worker.config.clone();
    let stop = Stop::new();
    tracing::info!(
        job = job.id,
        kind = job.kind.as_str(),
        attempt = job.attempt,
        "claimed"
    );

    let beat = {
        let store = store.clone();
        let job = job.clone();
        let stop = stop.clone();
        let queue = config.queue;
        tokio::spawn(async move {
            let every = (queue.lease / 3).max(Duration::from_millis(100));
            loop {
                tokio::select! {
                    () = tokio::time::sleep(every) => {}
                    _ = shutdown.changed() => { stop.set(SHUTDOWN); return; }
                }
                match store.heartbeat(&job, &queue).await {
                    Ok(Heartbeat::Held) => {}
                    Ok(Heartbeat::CancelRequested) => {
                        stop.set(CANCELLED);
                        return;
                    }
                    Ok(Heartbeat::Lost) => {
                        stop.set(LOST);
                        return;
                    }
                    // The database is away: keep working, keep trying; if the lease runs out
                    // meanwhile, the next heartbeat says so.
                    Err(e) => tracing::warn!("heartbeat failed ({e}); retrying"),
                }
            }
        })
    };

    let work = {
        let worker = worker.clone();
        let job = job.clone();
        let stop = stop.clone();
        tokio::spawn(async move {
            match job.kind {
                JobKind::Index => crate::index::run(&worker, &job, &stop).await,
                JobKind::Evaluate => Box::pin(crate::evaluate::run(&worker, &job, &stop)).await,
            }
        })
    };
    let result = match work.await {
        Ok(result) => result,
        Err(e) if e.is_panic() => Err(JobError::Permanent(format!(
            "the job panicked: {}",
            panic_message(&*e.into_panic())
        ))),
        Err(e) => Err(JobError::Transient(format!("the job was aborted: {e}"))),
    };
    beat.abort();

    let outcome = match result {
        Ok(()) => Outcome::Succeeded,
        Err(JobError::Stopped) => match stop.why.load(Ordering::SeqCst) {
            CANCELLED => {
                settle(|| store.cancelled(&job)).await;
                Outcome::Cancelled
            }
            SHUTDOWN => {
                settle(|| store.release(&job)).await;
                Outcome::Released
            }
            _ => Outcome::LeaseLost,
        },
        Err(e) => {
            let retry = matches!(e, JobError::Transient(_));
            let error = e.to_string();
            let status = settle(|| store.fail(&job, &error, retry, &config.queue)).await;
            match status {
                Some(None) => Outcome::LeaseLost,
                Some(Some(s)) => Outcome::Failed {
                    error,
                    retrying: s == JobStatus::Queued,
                },
                None => Outcome::Failed {
                    error,
                    retrying: true,
                },
            }
        }
    };
    match &outcome {
        Outcome::Failed { error, retrying } => {
            tracing::warn!(job = job.id, retrying, "failed: {error}");
        }
        Outcome::Succeeded => tracing::info!(job = job.id, "succeeded"),
        Outcome::Cancelled => tracing::info!(job = job.id, "cancelled"),
        Outcome::LeaseLost => {
            tracing::info!(job = job.id, "another worker has it now (lease lost)");
        }
        Outcome::Released => {
            tracing::info!(job = job.id, "given back to the queue (shutting down)");
        }
    }
    outcome
}

/// Tells the queue how a job ended, retrying for a while if the database is away. `None` when
/// it could not be told: the lease then runs out and the job is claimed again.
async fn settle<T, F, Fut>(mut call: F) -> Option<T>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = roadtruth_store::Result<T>>,
{
    let mut wait = Duration::from_millis(200);
    for _ in 0..8 {
        match call().await {
            Ok(v) => return Some(v),
            Err(e) if e.is_transient() => {
                tracing::warn!("cannot record the job's end ({e}); retrying in {wait:?}");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(Duration::from_secs(5));
            }
            Err(e) => {
                tracing::error!("cannot record the job's end: {e}");
                return None;
            }
        }
    }
    None
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_owned()
    }
}
