//! The server's caps, in one place (SPEC §7 "Limits").

use std::time::Duration;

/// The largest request body the JSON routes read (uploads get their own routes and caps).
pub const BODY_LIMIT_BYTES: usize = 1024 * 1024;

/// How long a request may take until its response starts; the streamed exports are exempt.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// The page size of a list when the client asks for none.
pub const DEFAULT_PAGE: u32 = 100;

/// The largest page size a client may ask for.
pub const MAX_PAGE: u32 = 500;

/// Frames fetched from the store per page of a streamed GeoJSON export.
pub const EXPORT_PAGE_FRAMES: i64 = 2000;

/// The largest ONNX weights file `POST /api/v1/models` takes.
pub const MODEL_LIMIT_BYTES: usize = 1 << 30;

/// The largest model manifest (TOML) it takes.
pub const MANIFEST_LIMIT_BYTES: usize = 1 << 20;

/// How long storing a model may take (ONNX Runtime loads it and runs its golden cases).
pub const MODEL_TIMEOUT: Duration = Duration::from_mins(5);

/// The most evaluations one region-statistics request may name.
pub const MAX_STATS_EVALUATIONS: usize = 50;

/// The side of a comparison's grid cells, EPSG:3857 metres: the least and greatest allowed.
pub const MIN_CELL_M: f64 = 10.0;
pub const MAX_CELL_M: f64 = 5000.0;

/// The most cells a comparison's bbox may span at its cell size.
pub const MAX_COMPARE_CELLS: f64 = 250_000.0;

/// The most models one comparison table may have as columns.
pub const MAX_TABLE_MODELS: usize = 20;
