//! `roadtruth migrate`: applies the migrations and says where the database stands.

use super::service;
use crate::cli::MigrateArgs;
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &MigrateArgs) -> Result<(), Failure> {
    let (url, cluster) = service::database(&args.service)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let service = service::open(&args.service, &url).await?;
        let ready = service.store.readiness().await;
        tracing::info!(
            "migrations applied; PostGIS {}",
            ready.postgis_version.as_deref().unwrap_or("missing")
        );
        Ok(())
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}
