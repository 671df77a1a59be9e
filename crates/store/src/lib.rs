//! The PostgreSQL/PostGIS store of the roadtruth service, and the only place with SQL
//! (SPEC §5, §6): recordings, models, evaluations, their frames, API tokens, resumable uploads,
//! and the job queue.
//!
//! Start from [`Store`] (a pool and the migrations), then [`queue`] (claim, heartbeat, finish,
//! retry) and [`frames`] (batched, idempotent writes of frame rows). Every statement is a
//! `&'static str` with bound parameters; nothing a client sends is spliced into SQL.
//!
//! Not here: what a job does (`roadtruth-worker`) and HTTP (`roadtruth-server`).

pub mod area;
pub mod cpu;
pub mod error;
pub mod evaluations;
pub mod frames;
pub mod kept_frames;
pub mod lifecycle;
pub mod models;
pub mod queue;
pub mod recordings;
pub mod regions;
pub mod search;
pub mod stats;
pub mod tiles;
pub mod tokens;
pub mod uploads;

use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgConnection, PgPool, PgPoolOptions};
use sqlx::{ConnectOptions as _, Connection as _};

pub use error::{Result, StoreError};
pub use evaluations::{Evaluation, EvaluationFilter, NewEvaluation};
pub use frames::FrameRow;
pub use lifecycle::{Deleter, Deletion};
pub use models::{Model, ModelDeletion, ModelKind, NewModel};
pub use queue::{ClaimedJob, Heartbeat, JobKind, JobStatus, QueueConfig};
pub use recordings::{NewRecording, Recording};
pub use regions::Region;
pub use search::FrameFilter;
pub use stats::{AreaStats, BandShare, ClassStats, PairedComparison};
pub use uploads::{NewUpload, Upload, UploadPart};

/// The migrations of `migrations/`, embedded in the binary.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations");

/// A pool of connections to one roadtruth database.
#[derive(Debug, Clone)]
pub struct Store {
    pool: PgPool,
}

/// Whether the store can serve (SPEC §7 `/readyz`).
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct Readiness {
    pub database: bool,
    pub migrations_applied: bool,
    pub postgis_version: Option<String>,
}

impl Store {
    /// Connects to `url` (`postgres://…`). The pool reconnects by itself after the server
    /// restarts: a dropped connection is replaced on the next acquire.
    pub async fn connect(url: &str, max_connections: u32) -> Result<Self> {
        let options: PgConnectOptions = url.parse()?;
        let pool = PgPoolOptions::new()
            .max_connections(max_connections.max(1))
            .acquire_timeout(Duration::from_secs(10))
            .test_before_acquire(true)
            // No parallel query: its worker start-up (5–20 ms measured under load) is longer
            // than the API's indexed statements themselves (region statistics over 1 M
            // frames, a Gather of 20 ms around a 2 ms scan; BENCHMARKS.md).
            .connect_with(
                options
                    .application_name("roadtruth")
                    .options([("max_parallel_workers_per_gather", "0")]),
            )
            .await?;
        Ok(Self { pool })
    }

    /// A store over an existing pool (tests get theirs from `#[sqlx::test]`).
    #[must_use]
    pub fn from_pool(pool: PgPool) -> Self {
        Self { pool }
    }

    /// The underlying pool.
    #[must_use]
    pub fn pool(&self) -> &PgPool {
        &self.pool
    }

    /// Applies every migration not yet applied (idempotent).
    pub async fn migrate(&self) -> Result<()> {
        // On a connection of its own that logs no statements (a slow-statement warning would
        // print the schema's SQL) and is sent no NOTICEs (`relation "_sqlx_migrations" already
        // exists, skipping`, PostGIS's): a migration's chatter is no news to a user.
        let options = (*self.pool.connect_options())
            .clone()
            .options([("client_min_messages", "warning")])
            .disable_statement_logging();
        let mut connection = PgConnection::connect_with(&options).await?;
        MIGRATOR.run(&mut connection).await?;
        connection.close().await?;
        Ok(())
    }

    /// Reachable, migrated, PostGIS present.
    pub async fn readiness(&self) -> Readiness {
        let postgis: Option<String> = sqlx::query_scalar("SELECT postgis_lib_version()")
            .fetch_one(&self.pool)
            .await
            .ok();
        let database = postgis.is_some()
            || sqlx::query_scalar::<_, i32>("SELECT 1")
                .fetch_one(&self.pool)
                .await
                .is_ok();
        let latest = MIGRATOR.iter().map(|m| m.version).max().unwrap_or(0);
        let applied: Option<i64> =
            sqlx::query_scalar("SELECT max(version) FROM _sqlx_migrations WHERE success")
                .fetch_one(&self.pool)
                .await
                .ok()
                .flatten();
        Readiness {
            database,
            migrations_applied: applied.is_some_and(|v| v >= latest),
            postgis_version: postgis,
        }
    }
}

/// A hex sha256 of `bytes`.
#[must_use]
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in digest {
        use std::fmt::Write;
        let _ = write!(s, "{b:02x}");
    }
    s
}
