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
