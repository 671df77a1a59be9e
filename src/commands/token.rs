//! `roadtruth token create|list|revoke`: API tokens. A token is printed once, at creation; the
//! database keeps only its sha256.

use std::fmt::Write as _;
use std::io::Write as _;

use anyhow::Context as _;
use roadtruth_store::tokens::Role;

use super::service;
use crate::cli::{ServiceArgs, TokenArgs, TokenCommand};
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &TokenArgs) -> Result<(), Failure> {
    match &args.command {
        TokenCommand::Create(a) => {
            let role = Role::parse(&a.role).map_err(|e| Failure::BadInput(e.into()))?;
            with_store(&a.service, async |store| {
                let (_, token) = store
                    .create_token(role, &a.name)
                    .await
                    .context("creating the token")
                    .map_err(Failure::Environment)?;
                print(&format!("{token}\n"))
            })
        }
        TokenCommand::List(a) => with_store(&a.service, async |store| {
            let tokens = store
                .tokens()
                .await
                .context("listing the tokens")
                .map_err(Failure::Environment)?;
            if a.json {
                let text = serde_json::to_string_pretty(&tokens)
                    .context("tokens as JSON")
                    .map_err(Failure::Environment)?;
                return print(&format!("{text}\n"));
            }
            let mut text = format!(
                "{:<36}  {:<8}  {:<20}  {:<20}  {:<20}  name\n",
                "id", "role", "created", "last used", "revoked"
            );
            let when = |t: Option<chrono::DateTime<chrono::Utc>>| {
                t.map_or_else(|| "-".to_owned(), |t| t.format("%F %T").to_string())
            };
            for t in &tokens {
                let _ = writeln!(
                    text,
                    "{:<36}  {:<8}  {:<20}  {:<20}  {:<20}  {}",
                    t.id,
                    t.role,
                    when(Some(t.created_at)),
                    when(t.last_used_at),
                    when(t.revoked_at),
                    t.name
                );
            }
            print(&text)
        }),
        TokenCommand::Revoke(a) => with_store(&a.service, async |store| {
            let revoked = store
                .revoke_token(a.id)
                .await
                .context("revoking the token")
                .map_err(Failure::Environment)?;
            if !revoked {
                return Err(Failure::BadInput(anyhow::anyhow!(
                    "no unrevoked token has the id {} (`roadtruth token list` shows them)",
                    a.id
                )));
            }
            print(&format!("revoked {}\n", a.id))
        }),
    }
}

fn print(text: &str) -> Result<(), Failure> {
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("writing to stdout")
        .map_err(Failure::Environment)
}

/// Runs `work` against the service's store (the embedded cluster started and stopped around it
/// when there is no `DATABASE_URL`).
fn with_store(
    args: &ServiceArgs,
    work: impl AsyncFnOnce(&roadtruth_store::Store) -> Result<(), Failure>,
) -> Result<(), Failure> {
    let (url, cluster) = service::database(args)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let service = service::open(args, &url).await?;
        work(&service.store).await
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}
