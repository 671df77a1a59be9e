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

/// The bytes of one stored part of an upload (the object store's multipart part size): the most
/// an upload buffers, and the most a dropped connection can cost a checksummed request's client.
pub const UPLOAD_PART_BYTES: usize = roadtruth_objects::PART_SIZE_BYTES;

/// The largest upload when the server is given no cap (`--max-upload-bytes`).
pub const DEFAULT_MAX_UPLOAD_BYTES: u64 = 64 * 1024 * 1024 * 1024;

/// Upload requests (tus PATCH, plain POST) streaming at once when the server is told none
/// (`--upload-concurrency`); more are refused with 503 and Retry-After.
pub const DEFAULT_UPLOAD_CONCURRENCY: usize = 4;

/// How long an upload's body may stall before the server takes the connection for dropped
/// (and, for a tus PATCH, keeps what arrived).
pub const UPLOAD_IDLE_TIMEOUT: Duration = Duration::from_mins(1);

/// Seconds a client is told to wait when every upload slot is taken.
pub const UPLOAD_RETRY_AFTER_S: u32 = 10;
