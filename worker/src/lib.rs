//! The job runner of the roadtruth service (SPEC §6): a [`Worker`] claims queued jobs from the
//! store, runs them, and writes their results, `concurrency` jobs at a time.
//!
//! Workers are stateless: all they need is the database and the object store, so any number
//! of them can run on any number of machines. A job holds a lease that a heartbeat renews
//! while it runs; when the heartbeat finds the job cancelled or taken over, the job stops. A
//! job's error or panic fails that job (retried when it may pass), never the worker.
//!
//! Start from [`Worker::run`]; the two kinds of job are in [`index`] and [`evaluate`].

pub mod evaluate;
pub mod fetch;
pub mod index;
mod job;
pub mod submit;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use roadtruth_objects::Objects;
use roadtruth_store::{ClaimedJob, QueueConfig, Store};
use tokio::sync::{Notify, watch};

pub use job::{JobError, Outcome, Stop};

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Names the worker in leases and logs (host and pid by default).
    pub name: String,
    /// Jobs run at once.
    pub concurrency: usize,
    pub queue: QueueConfig,
    /// Idle workers look for due jobs at least this often (NOTIFY wakes them sooner).
    pub poll: Duration,
    /// Where recordings and models from a remote object store are downloaded for a job (each
    /// job gets its own folder, removed when it ends).
    pub scratch_dir: PathBuf,
    /// An overlay JPEG for every n-th frame (0: none).
    pub overlay_every: u64,
    /// Frames written to the database per batch.
    pub batch_frames: usize,
    /// How ONNX models run.
    pub runtime: roadtruth_evaluate::RuntimeOptions,
}

impl WorkerConfig {
    /// Defaults: one job at a time, overlays of every frame. The jobs' pipelines share the
    /// process's rayon pool (one thread per core unless the binary sizes it).
    #[must_use]
    pub fn new(scratch_dir: PathBuf) -> Self {
        Self {
            name: default_name(),
            concurrency: 1,
            queue: QueueConfig::default(),
            poll: Duration::from_secs(5),
            scratch_dir,
            overlay_every: 1,
            batch_frames: 200,
            runtime: roadtruth_evaluate::RuntimeOptions::default(),
        }
    }
}

fn default_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map_or_else(|_| "host".into(), |h| h.trim().to_owned());
    format!("{host}:{}", std::process::id())
}

/// A pool of job slots over one store and one object store.
#[derive(Debug, Clone)]
pub struct Worker {
    store: Store,
    objects: Objects,
    config: Arc<WorkerConfig>,
}

impl Worker {
    #[must_use]
    pub fn new(store: Store, objects: Objects, config: WorkerConfig) -> Self {
        Self {
            store,
            objects,
            config: Arc::new(config),
        }
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &WorkerConfig {
        &self.config
    }

    /// Runs `concurrency` slots until `shutdown` turns true. Then no new job is claimed, and
    /// running jobs are stopped and given back to the queue (another worker picks them up).
    pub async fn run(&self, shutdown: watch::Receiver<bool>) {
        let wake = Arc::new(Notify::new());
        let listener = tokio::spawn(listen(self.store.clone(), wake.clone(), shutdown.clone()));
        let mut slots = tokio::task::JoinSet::new();
        for slot in 0..self.config.concurrency.max(1) {
            let worker = self.clone();
            let wake = wake.clone();
            let shutdown = shutdown.clone();
            slots.spawn(async move { worker.slot(slot, wake, shutdown).await });
        }
        tracing::info!(
            worker = %self.config.name,
            concurrency = self.config.concurrency,
            "worker started"
        );
        while slots.join_next().await.is_some() {}
        listener.abort();
        tracing::info!(worker = %self.config.name, "worker stopped");
    }

    /// One slot: claim, run, repeat; sleep when idle; back off while the database is away.
    async fn slot(&self, slot: usize, wake: Arc<Notify>, mut shutdown: watch::Receiver<bool>) {
        let mut backoff = Duration::from_millis(250);
        let owner = format!("{}#{slot}", self.config.name);
        loop {
            if *shutdown.borrow() {
                return;
            }
            match self.store.claim(&owner, &self.config.queue).await {
                Ok(Some(job)) => {
                    backoff = Duration::from_millis(250);
                    self.run_job(job, shutdown.clone()).await;
                }
                Ok(None) => {
                    let due = self.store.next_due().await.ok().flatten();
                    let wait = due.map_or(self.config.poll, |d| {
                        d.min(self.config.poll).max(Duration::from_millis(20))
                    });
                    tokio::select! {
                        () = wake.notified() => {}
                        () = tokio::time::sleep(wait) => {}
                        _ = shutdown.changed() => {}
                    }
                }
                Err(e) => {
                    tracing::warn!(worker = %owner, "cannot claim jobs ({e}); retrying in {backoff:?}");
                    tokio::select! {
                        () = tokio::time::sleep(backoff) => {}
                        _ = shutdown.changed() => {}
                    }
                    backoff = (backoff * 2).min(Duration::from_secs(5));
                }
            }
        }
    }

    /// Claims one due job and runs it to its end (`None`: nothing was due).
    pub async fn run_next(&self) -> Result<Option<Outcome>, roadtruth_store::StoreError> {
        let Some(job) = self
            .store
            .claim(&self.config.name, &self.config.queue)
            .await?
        else {
            return Ok(None);
        };
        let (_keep, never) = watch::channel(false);
        Ok(Some(self.run_job(job, never).await))
    }

    async fn run_job(&self, job: ClaimedJob, shutdown: watch::Receiver<bool>) -> Outcome {
        job::run(self, job, shutdown).await
    }
}

/// Wakes idle slots on `NOTIFY roadtruth_jobs`; reconnects when the connection drops.
async fn listen(store: Store, wake: Arc<Notify>, mut shutdown: watch::Receiver<bool>) {
    loop {
        match store.listen().await {
            Ok(mut listener) => loop {
                tokio::select! {
                    note = listener.recv() => match note {
                        Ok(_) => wake.notify_waiters(),
                        Err(e) => {
                            tracing::debug!("job notifications interrupted ({e}); reconnecting");
                            break;
                        }
                    },
                    _ = shutdown.changed() => return,
                }
            },
            Err(e) => tracing::debug!("cannot listen for jobs ({e}); polling meanwhile"),
        }
        tokio::select! {
            () = tokio::time::sleep(Duration::from_secs(1)) => {}
            _ = shutdown.changed() => return,
        }
    }
}
