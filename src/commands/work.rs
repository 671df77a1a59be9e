//! `roadtruth work`, and the worker settings `serve` and `demo` share.

use std::time::Duration;

use anyhow::anyhow;
use roadtruth_store::QueueConfig;
use roadtruth_worker::{Worker, WorkerConfig};

use super::service::{self, Service};
use crate::cli::{WorkArgs, WorkerArgs};
use crate::exit::Failure;

/// Runs the command: jobs until Ctrl-C or SIGTERM.
pub fn run(args: &WorkArgs) -> Result<(), Failure> {
    let (url, cluster) = service::database(&args.service)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let service = service::open(&args.service, &url).await?;
        let worker = worker(&service, &args.worker, args.concurrency)?;
        worker.run(service::shutdown_signal()).await;
        Ok(())
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}

/// A worker over the service's connections.
pub fn worker(service: &Service, args: &WorkerArgs, concurrency: usize) -> Result<Worker, Failure> {
    let seconds = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(Duration::from_secs_f64(v))
        } else {
            Err(Failure::BadInput(anyhow!(
                "--{name} must be a positive number of seconds, not {v}"
            )))
        }
    };
    let mut config = WorkerConfig::new(service.data_dir.join("scratch"));
    config.concurrency = concurrency.max(1);
    config.queue = QueueConfig {
        lease: seconds("lease-s", args.lease_s)?,
        backoff: seconds("retry-backoff-s", args.retry_backoff_s)?,
        ..QueueConfig::default()
    };
    config.poll = seconds("poll-s", args.poll_s)?;
    if let Some(threads) = args.pipeline_threads {
        // The jobs' pipelines share the global pool; size it before anything uses it.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build_global();
    }
    config.overlay_every = args.overlay_every;
    config.runtime = roadtruth_evaluate::RuntimeOptions {
        intra_threads: args.intra_threads,
        ort_library: args.ort_library.clone(),
        device: args.device,
        batch: usize::try_from(args.batch).unwrap_or(1),
        sessions: args.sessions,
        intra_spinning: roadtruth_evaluate::RuntimeOptions::spinning_from_env(),
        ort_kernels_only: roadtruth_evaluate::RuntimeOptions::ort_kernels_only_from_env(),
    };
    Ok(Worker::new(
        service.store.clone(),
        service.objects.clone(),
        config,
    ))
}
