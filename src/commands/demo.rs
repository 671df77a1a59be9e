//! `roadtruth demo`: the whole service on this machine in one process. It starts the embedded
//! database, simulates a drive, stores it, queues evaluations with two of the simulator's
//! label models (the exact truth, and `shadow_blind`, which misses shaded road), prints the
//! URL and a token, and serves until Ctrl-C while its workers run the evaluations.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use roadtruth_pipeline::params::Params;
use roadtruth_store::tokens::Role;
use roadtruth_worker::submit;

use super::service;
use crate::cli::DemoArgs;
use crate::exit::Failure;

/// The simulator's label topics the demo evaluates.
pub const DEMO_MODELS: [&str; 2] = ["/segmentation/truth", "/segmentation/shadow_blind"];

/// Runs the command.
pub fn run(args: &DemoArgs) -> Result<(), Failure> {
    if !(args.seconds.is_finite() && args.seconds >= 5.0) {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--seconds must be at least 5, not {}",
            args.seconds
        )));
    }
    let (url, cluster) = service::database(&args.service)?;
    let runtime = service::runtime()?;
    let result = runtime.block_on(async {
        let service = service::open(&args.service, &url).await?;
        let drive = simulate(&service.data_dir, args.seconds).await?;
        let (store, objects) = (&service.store, &service.objects);
        let environment = |e: submit::SubmitError| Failure::Environment(e.into());
        let (recording, _) = submit::recording(store, objects, &drive, None, &["demo".to_owned()])
            .await
            .map_err(environment)?;
        for topic in DEMO_MODELS {
            let spec = roadtruth_evaluate::Model::LabelTopic(topic.to_owned());
            let (model, _) = submit::model(store, objects, &spec, None)
                .await
                .map_err(environment)?;
            submit::evaluation(store, &recording, &model, &Params::default())
                .await
                .map_err(environment)?;
        }
        let (_, token) = store
            .create_token(Role::Admin, "demo")
            .await
            .context("creating the demo token")
            .map_err(Failure::Environment)?;
        let listener = super::serve::bind(&args.listen).await?;
        let address = listener
            .local_addr()
            .context("reading the listening address")
            .map_err(Failure::Environment)?;
        {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "roadtruth demo is serving at http://{address}");
            let _ = writeln!(out, "token: {token}");
            let _ = writeln!(
                out,
                "try: curl -H 'Authorization: Bearer {token}' http://{address}/api/v1/evaluations"
            );
            let _ = out.flush();
        }
        let shutdown = service::shutdown_signal();
        let worker = super::work::worker(&service, &args.worker, args.workers)?;
        let workers = {
            let shutdown = shutdown.clone();
            tokio::spawn(async move { worker.run(shutdown).await })
        };
        super::serve::serve(
            &service,
            &args.uploads,
            listener,
            shutdown,
            roadtruth_server::cors::Cors::Off,
            &args.dashboard,
        )
        .await?;
        let _ = workers.await;
        Ok(())
    });
    drop(runtime);
    service::stop_cluster(cluster);
    result
}

/// The demo drive in the data directory, simulated once per length (the same seed gives the
/// same bytes, so a second demo finds it stored already).
async fn simulate(data_dir: &std::path::Path, seconds: f64) -> Result<PathBuf, Failure> {
    let dir = data_dir.join("demo");
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("creating {}", dir.display()))
        .map_err(Failure::Environment)?;
    let path = dir.join(format!("drive-{seconds:.0}s.mcap"));
    if path.is_file() {
        return Ok(path);
    }
    tracing::info!("simulating a {seconds:.0} s drive into {}", path.display());
    let partial = dir.join(format!("drive-{seconds:.0}s.mcap.partial"));
    let params = roadtruth_simulator::drive::Params {
        seconds,
        ..roadtruth_simulator::drive::Params::default()
    };
    let out = partial.clone();
    tokio::task::spawn_blocking(move || {
        roadtruth_simulator::drive::write_drive(
            &params,
            &out,
            roadtruth_simulator::output::Format::Mcap,
            &mut |_| {},
        )
    })
    .await
    .context("the simulator panicked")
    .map_err(Failure::Environment)?
    .context("simulating the demo drive")
    .map_err(Failure::Environment)?;
    std::fs::rename(&partial, &path)
        .with_context(|| format!("moving the drive to {}", path.display()))
        .map_err(Failure::Environment)?;
    Ok(path)
}
