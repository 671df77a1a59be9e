//! `roadtruth token create`: a new API token, printed once.

use std::io::Write as _;

use anyhow::Context as _;
use roadtruth_store::tokens::Role;

use super::service;
use crate::cli::{TokenArgs, TokenCommand};
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &TokenArgs) -> Result<(), Failure> {
    let TokenCommand::Create(args) = &args.command;
    let role = Role::parse(&args.role).map_err(|e| Failure::BadInput(e.into()))?;
    let (url, cluster) = service::database(&args.service)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let service = service::open(&args.service, &url).await?;
        let (_, token) = service
            .store
            .create_token(role, &args.name)
            .await
            .context("creating the token")
            .map_err(Failure::Environment)?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "{token}")
            .context("writing the token")
            .map_err(Failure::Environment)
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}
