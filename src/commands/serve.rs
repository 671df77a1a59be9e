//! `roadtruth serve`: the HTTP API (and in-process workers when asked).

use anyhow::Context as _;

use super::service::{self, Service};
use crate::cli::{DashboardArgs, ServeArgs, UploadArgs};
use crate::exit::Failure;

/// Runs the command until Ctrl-C or SIGTERM.
pub fn run(args: &ServeArgs) -> Result<(), Failure> {
    let (url, cluster) = service::database(&args.service)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let cors = roadtruth_server::cors::Cors::parse(&args.cors_origins)
            .map_err(|e| Failure::BadInput(e.into()))?;
        let service = service::open(&args.service, &url).await?;
        let listener = bind(&args.listen).await?;
        let shutdown = service::shutdown_signal();
        let workers = (args.workers > 0)
            .then(|| super::work::worker(&service, &args.worker, args.workers))
            .transpose()?
            .map(|w| {
                let shutdown = shutdown.clone();
                tokio::spawn(async move { w.run(shutdown).await })
            });
        serve(
            &service,
            &args.uploads,
            listener,
            shutdown,
            cors,
            &args.dashboard,
        )
        .await?;
        if let Some(w) = workers {
            let _ = w.await;
        }
        Ok(())
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}

/// Binds the listening socket.
pub async fn bind(address: &str) -> Result<tokio::net::TcpListener, Failure> {
    tokio::net::TcpListener::bind(address)
        .await
        .with_context(|| format!("cannot listen on {address}"))
        .map_err(Failure::Environment)
}

/// Serves the API and the dashboard until `shutdown` turns true.
pub async fn serve(
    service: &Service,
    uploads: &UploadArgs,
    listener: tokio::net::TcpListener,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
    cors: roadtruth_server::cors::Cors,
    dashboard: &DashboardArgs,
) -> Result<(), Failure> {
    let mut state = roadtruth_server::AppState::new(
        service.store.clone(),
        service.objects.clone(),
        env!("CARGO_PKG_VERSION"),
    );
    state.cors = cors;
    state
        .dashboard
        .basemap_style
        .clone_from(&dashboard.basemap_style);
    state.uploads = roadtruth_server::uploads::Uploads::new(
        uploads.max_upload_bytes,
        uploads.upload_concurrency,
    );
    let stop = async move {
        let _ = shutdown.wait_for(|stop| *stop).await;
    };
    roadtruth_server::serve(listener, state, stop)
        .await
        .context("serving HTTP")
        .map_err(Failure::Environment)
}
