//! `roadtruth add`: stores a local recording in the service and queues evaluations of it.

use std::io::Write as _;

use anyhow::Context as _;
use roadtruth_pipeline::params::Params;
use roadtruth_worker::submit::{self, SubmitError};
use serde_json::json;

use super::service;
use crate::cli::AddArgs;
use crate::exit::Failure;

/// Runs the command.
pub fn run(args: &AddArgs) -> Result<(), Failure> {
    let params = match &args.params {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))
                .map_err(Failure::BadInput)?;
            Params::from_toml(&text)
                .with_context(|| format!("params {}", path.display()))
                .map_err(Failure::BadInput)?
        }
        None => Params::default(),
    };
    let specs = args
        .models
        .iter()
        .map(|m| m.parse::<roadtruth_evaluate::Model>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure::BadInput(e.into()))?;
    let (url, cluster) = service::database(&args.service)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let service = service::open(&args.service, &url).await?;
        let (store, objects) = (&service.store, &service.objects);
        let (recording, created) =
            submit::recording(store, objects, &args.recording, args.name.as_deref(), &args.tags)
                .await
                .map_err(failure)?;
        let mut evaluations = Vec::new();
        for spec in &specs {
            let (model, _) = submit::model(store, objects, spec, None).await.map_err(failure)?;
            let (evaluation, _) = submit::evaluation(store, &recording, &model, &params)
                .await
                .map_err(failure)?;
            evaluations.push(json!({"id": evaluation.id, "model": model.name, "status": evaluation.status}));
        }
        let mut out = std::io::stdout().lock();
        let written = if args.json {
            writeln!(
                out,
                "{}",
                json!({"recording": {"id": recording.id, "name": recording.name, "created": created}, "evaluations": evaluations})
            )
        } else {
            writeln!(
                out,
                "recording {} {} ({})",
                recording.id,
                recording.name,
                if created { "stored; index job queued" } else { "already stored" }
            )
            .and_then(|()| {
                evaluations.iter().try_for_each(|e| {
                    writeln!(out, "evaluation {} with {} ({})", e["id"].as_str().unwrap_or(""), e["model"].as_str().unwrap_or(""), e["status"].as_str().unwrap_or(""))
                })
            })
        };
        written.context("writing the result").map_err(Failure::Environment)
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}

fn failure(e: SubmitError) -> Failure {
    match e {
        SubmitError::Input { .. } => Failure::BadInput(e.into()),
        _ => Failure::Environment(e.into()),
    }
}
