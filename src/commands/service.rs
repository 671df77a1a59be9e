//! What `serve`, `work`, `demo` and the other service commands share: the database (the given
//! `DATABASE_URL`, or the private cluster in the data directory), the object store, the
//! migrations, and the shutdown signal.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use roadtruth_objects::Objects;
use roadtruth_pgcluster::{Cluster, ClusterOptions};
use roadtruth_store::Store;
use tokio::sync::watch;

use crate::cli::ServiceArgs;
use crate::exit::Failure;

/// The service's connections.
pub struct Service {
    pub store: Store,
    pub objects: Objects,
    pub data_dir: PathBuf,
}

impl std::fmt::Debug for Service {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Service")
            .field("objects", &self.objects.redacted_url())
            .field("data_dir", &self.data_dir)
            .finish_non_exhaustive()
    }
}

/// A multi-threaded runtime for the service commands.
pub fn runtime() -> Result<tokio::runtime::Runtime, Failure> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("roadtruth-io")
        .build()
        .context("starting the async runtime")
        .map_err(Failure::Environment)
}

/// Starts the embedded cluster when needed (blocking), so it can be started before the runtime
/// and stopped after it.
pub fn database(args: &ServiceArgs) -> Result<(String, Option<Cluster>), Failure> {
    if let Some(url) = &args.database_url {
        return Ok((url.clone(), None));
    }
    let data_dir = absolute(&args.data_dir)?;
    std::fs::create_dir_all(&data_dir)
        .with_context(|| format!("creating the data directory {}", data_dir.display()))
        .map_err(Failure::Environment)?;
    let cluster = Cluster::start(&ClusterOptions::new(data_dir.join("postgres")))
        .context("starting the embedded PostgreSQL (set DATABASE_URL to use a server of your own)")
        .map_err(Failure::Environment)?;
    tracing::info!(
        "embedded PostgreSQL at {}{}",
        cluster.redacted_url(),
        if cluster.owned() {
            ""
        } else {
            " (already running; shared)"
        }
    );
    Ok((cluster.url().to_owned(), Some(cluster)))
}

/// Connects, migrates, opens the object store.
pub async fn open(args: &ServiceArgs, url: &str) -> Result<Service, Failure> {
    let data_dir = absolute(&args.data_dir)?;
    let store = Store::connect(url, args.db_connections)
        .await
        .context("connecting to PostgreSQL")
        .map_err(Failure::Environment)?;
    store
        .migrate()
        .await
        .context("applying the database migrations")
        .map_err(Failure::Environment)?;
    let objects_url = match &args.object_store {
        Some(url) => url.clone(),
        None => data_dir.join("objects").display().to_string(),
    };
    let objects = Objects::from_url(&objects_url)
        .context("opening the object store")
        .map_err(Failure::BadInput)?;
    Ok(Service {
        store,
        objects,
        data_dir,
    })
}

fn absolute(path: &Path) -> Result<PathBuf, Failure> {
    std::path::absolute(path)
        .with_context(|| format!("resolving {}", path.display()))
        .map_err(Failure::Environment)
}

/// A signal that turns true on Ctrl-C or SIGTERM.
pub fn shutdown_signal() -> watch::Receiver<bool> {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        let ctrl_c = tokio::signal::ctrl_c();
        #[cfg(unix)]
        {
            let mut term =
                match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                    Ok(s) => s,
                    Err(e) => {
                        tracing::warn!("cannot listen for SIGTERM: {e}");
                        let _ = ctrl_c.await;
                        let _ = tx.send(true);
                        return;
                    }
                };
            tokio::select! {
                _ = ctrl_c => {}
                _ = term.recv() => {}
            }
        }
        #[cfg(not(unix))]
        {
            let _ = ctrl_c.await;
        }
        tracing::info!("shutting down");
        let _ = tx.send(true);
    });
    rx
}

/// Stops the embedded cluster if this process started it.
pub fn stop_cluster(cluster: Option<Cluster>) {
    if let Some(cluster) = cluster
        && cluster.owned()
        && let Err(e) = cluster.stop()
    {
        tracing::warn!("stopping the embedded PostgreSQL: {e}");
    }
}
