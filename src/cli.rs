//! Command-line arguments. Every flag a deployment sets also reads a `ROADTRUTH_*` variable.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// roadtruth: lidar-derived ground truth for camera road segmentation, scored and mapped.
#[derive(Debug, Parser)]
#[command(name = "roadtruth", version, about, long_about = None)]
pub struct Cli {
    /// Write logs (stderr) as JSON lines.
    #[arg(long, global = true, env = "ROADTRUTH_LOG_JSON")]
    pub log_json: bool,

    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Summarise a recording: format, topics, roles and health warnings.
    Inspect(InspectArgs),
    /// Generate a synthetic drive with exact ground truth (MCAP or ROS1 bag).
    Simulate(SimulateArgs),
    /// Segmentation models: check an ONNX model's manifest against the graph and golden values.
    Model(ModelArgs),
    /// Score a segmentation model on one recording against the lidar road, offline.
    Eval(EvalArgs),
    /// Export the lidar road labels as a dataset: images, label PNGs, labelled points, a card.
    Labels(LabelsArgs),
    /// Apply the database migrations (serve, work and demo also do it at start).
    Migrate(MigrateArgs),
    /// Run jobs from the queue: index new recordings, run evaluations.
    Work(WorkArgs),
    /// Serve the HTTP API and the map (with in-process workers if asked).
    Serve(ServeArgs),
    /// Everything in one process on this machine: database, server, workers, a simulated drive
    /// evaluated with two models; prints the URL and a token.
    Demo(DemoArgs),
    /// Store a recording in the service, and queue evaluations of it.
    Add(AddArgs),
    /// API tokens.
    Token(TokenArgs),
}

/// Where the service keeps its data: shared by `serve`, `work`, `demo`, `add`, `token`.
#[derive(Debug, Clone, Args)]
pub struct ServiceArgs {
    /// PostgreSQL + PostGIS to use. Without it, a private cluster in the data directory is
    /// created and run with the system's PostgreSQL binaries.
    #[arg(long, env = "DATABASE_URL", hide_env_values = true)]
    pub database_url: Option<String>,

    /// The service's data directory (embedded database, local objects, scratch space).
    #[arg(long, env = "ROADTRUTH_DATA_DIR", default_value = "roadtruth-data")]
    pub data_dir: PathBuf,

    /// The object store: a directory, `file:///dir`, or `s3://bucket/prefix` (credentials and
    /// endpoint from the AWS_* variables). Default: `<data-dir>/objects`.
    #[arg(long, env = "ROADTRUTH_OBJECT_STORE")]
    pub object_store: Option<String>,

    /// Database connections of this process.
    #[arg(long, env = "ROADTRUTH_DB_CONNECTIONS", default_value_t = 8)]
    pub db_connections: u32,
}

/// `roadtruth migrate`.
#[derive(Debug, Args)]
pub struct MigrateArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
}

/// How workers run jobs (`work`, and the in-process workers of `serve` and `demo`).
#[derive(Debug, Clone, Args)]
pub struct WorkerArgs {
    /// Seconds a claimed job's lease lasts without a heartbeat (heartbeats come every third).
    #[arg(long, env = "ROADTRUTH_LEASE_S", default_value_t = 30.0)]
    pub lease_s: f64,

    /// First retry delay of a failed job, seconds (doubling per attempt).
    #[arg(long, env = "ROADTRUTH_RETRY_BACKOFF_S", default_value_t = 5.0)]
    pub retry_backoff_s: f64,

    /// Idle workers look for due jobs at least this often, seconds (NOTIFY wakes them sooner).
    #[arg(long, env = "ROADTRUTH_POLL_S", default_value_t = 5.0)]
    pub poll_s: f64,

    /// Pipeline threads of this process, shared by its jobs (default: one per core).
    #[arg(long, env = "ROADTRUTH_PIPELINE_THREADS")]
    pub pipeline_threads: Option<usize>,

    /// An overlay JPEG for every n-th frame (0: none).
    #[arg(long, env = "ROADTRUTH_OVERLAY_EVERY", default_value_t = 1)]
    pub overlay_every: u64,

    /// The ONNX Runtime library (libonnxruntime.so); by default `ORT_DYLIB_PATH`, then `.venv`.
    #[arg(long, env = "ROADTRUTH_ORT_LIBRARY")]
    pub ort_library: Option<PathBuf>,

    /// Intra-op threads of each ONNX session (0: the cores divided among the sessions).
    #[arg(long, env = "ROADTRUTH_INTRA_THREADS", default_value_t = 0)]
    pub intra_threads: usize,

    /// ONNX sessions of a model run at once, each on its own frames (0: one per two cores on
    /// the CPU but two on 2 or 3 cores, at most 4; one on a GPU).
    #[arg(long, env = "ROADTRUTH_SESSIONS", default_value_t = 0)]
    pub sessions: usize,

    /// Where ONNX models run: cpu, cuda, tensorrt, openvino, or auto (the best available).
    #[arg(long, env = "ROADTRUTH_DEVICE", default_value = "cpu")]
    pub device: roadtruth_segmentation::Device,

    /// Frames per ONNX inference call where the model's batch axis is dynamic.
    #[arg(long, env = "ROADTRUTH_BATCH", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=64))]
    pub batch: u64,
}

/// `roadtruth work`.
#[derive(Debug, Args)]
pub struct WorkArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    #[command(flatten)]
    pub worker: WorkerArgs,

    /// Jobs run at once by this process.
    #[arg(long, env = "ROADTRUTH_CONCURRENCY", default_value_t = 1)]
    pub concurrency: usize,
}

/// `roadtruth serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    #[command(flatten)]
    pub worker: WorkerArgs,

    /// Address to listen on.
    #[arg(long, env = "ROADTRUTH_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,

    #[command(flatten)]
    pub dashboard: DashboardArgs,

    /// Workers run inside the server process (0: none; run `roadtruth work` elsewhere).
    #[arg(long, env = "ROADTRUTH_WORKERS", default_value_t = 0)]
    pub workers: usize,

    /// Origins whose pages may call the API from a browser (`https://host[:port]`, or `*`
    /// for any; repeat or separate by commas). Default: none, same origin only.
    #[arg(
        long = "cors-origin",
        env = "ROADTRUTH_CORS_ORIGINS",
        value_delimiter = ','
    )]
    pub cors_origins: Vec<String>,

    #[command(flatten)]
    pub uploads: UploadArgs,
}

/// The upload caps of the HTTP server (`serve`, `demo`).
#[derive(Debug, Clone, Args)]
pub struct UploadArgs {
    /// The largest recording an upload may carry, bytes (tus `Upload-Length`, a plain POST's
    /// body); larger ones are refused with 413.
    #[arg(long, env = "ROADTRUTH_MAX_UPLOAD_BYTES",
        default_value_t = roadtruth_server::limits::DEFAULT_MAX_UPLOAD_BYTES)]
    pub max_upload_bytes: u64,

    /// Upload requests streaming at once; more are refused with 503 and Retry-After.
    #[arg(long, env = "ROADTRUTH_UPLOAD_CONCURRENCY",
        default_value_t = roadtruth_server::limits::DEFAULT_UPLOAD_CONCURRENCY)]
    pub upload_concurrency: usize,
}

/// The map dashboard's settings (`serve`, `demo`).
#[derive(Debug, Clone, Args)]
pub struct DashboardArgs {
    /// A MapLibre style URL for the dashboard's basemap (e.g. OpenStreetMap raster tiles).
    /// Without it the map draws frames and tracks on a plain background, which needs no
    /// network.
    #[arg(long, env = "ROADTRUTH_BASEMAP_STYLE")]
    pub basemap_style: Option<String>,
}

/// `roadtruth demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    #[command(flatten)]
    pub worker: WorkerArgs,

    /// Address to listen on (port 0: any free port).
    #[arg(long, env = "ROADTRUTH_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,

    #[command(flatten)]
    pub dashboard: DashboardArgs,

    /// Workers inside the demo process.
    #[arg(long, env = "ROADTRUTH_WORKERS", default_value_t = 2)]
    pub workers: usize,

    /// Length of the simulated drive, seconds.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,

    #[command(flatten)]
    pub uploads: UploadArgs,
}

/// `roadtruth add`.
#[derive(Debug, Args)]
pub struct AddArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    /// The recording: a ROS1 bag, MCAP file, rosbag2 folder or .db3, or a KITTI folder.
    pub recording: PathBuf,

    /// Its name in the service (default: the file name).
    #[arg(long)]
    pub name: Option<String>,

    /// Tags, e.g. `week:12` (repeatable).
    #[arg(long = "tag")]
    pub tags: Vec<String>,

    /// Queue an evaluation with this model (`label-topic:NAME`, `label-dir:PATH`,
    /// `onnx:MANIFEST`; repeatable).
    #[arg(long = "evaluate")]
    pub models: Vec<String>,

    /// Pipeline parameters of the evaluations (TOML; default: the defaults).
    #[arg(long)]
    pub params: Option<PathBuf>,

    /// Print the stored ids as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `roadtruth token`.
#[derive(Debug, Args)]
pub struct TokenArgs {
    #[command(subcommand)]
    pub command: TokenCommand,
}

/// The `token` subcommands.
#[derive(Debug, Subcommand)]
pub enum TokenCommand {
    /// Create a token and print it (it is shown only once).
    Create(TokenCreateArgs),
    /// List the tokens: id, role, name, created, last used, revoked (never the token).
    List(TokenListArgs),
    /// Revoke a token by its id (from `token list`); requests with it get 401 from then on.
    Revoke(TokenRevokeArgs),
}

/// `roadtruth token list`.
#[derive(Debug, Args)]
pub struct TokenListArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    /// Print the list as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `roadtruth token revoke`.
#[derive(Debug, Args)]
pub struct TokenRevokeArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    /// The token's id.
    pub id: uuid::Uuid,
}

/// `roadtruth token create`.
#[derive(Debug, Args)]
pub struct TokenCreateArgs {
    #[command(flatten)]
    pub service: ServiceArgs,

    /// viewer (reads), uploader (reads, uploads, evaluations) or admin (everything).
    #[arg(long, default_value = "viewer")]
    pub role: String,

    /// A name to remember it by.
    #[arg(long, default_value = "")]
    pub name: String,
}

/// `roadtruth inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A ROS1 bag, MCAP file, rosbag2 folder or .db3, or a KITTI raw/odometry folder.
    pub path: PathBuf,

    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,

    /// Velodyne laser calibration (YAML) for raw VelodyneScan packets; VLP-16 factory angles
    /// otherwise.
    #[arg(long, env = "ROADTRUTH_VELODYNE_CALIBRATION")]
    pub velodyne_calibration: Option<PathBuf>,
}

/// Container of `roadtruth simulate`'s output.
/// The number `eval --fail-under` gates on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FailUnderCi {
    /// The mean validation percentage.
    Mean,
    /// The lower bound of the mean's 95 % interval (summary.json's `mean_validation_pct_ci`).
    Lower,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SimFormat {
    /// MCAP, ROS2 CDR, zstd chunks.
    Mcap,
    /// ROS1 bag v2.0, lz4 chunks.
    Bag,
}

/// Lidar model of `roadtruth simulate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SimLidar {
    /// Velodyne VLP-16: 16 beams, −15° … +15°, ring 0 lowest.
    Vlp16,
    /// Velodyne HDL-32E: 32 beams, −30.67° … +10.67°, ring 0 lowest.
    Hdl32,
    /// Velodyne HDL-64E: 64 beams, −24.8° … +2.0°, ring 0 lowest.
    Hdl64,
    /// Ouster OS-64: 64 beams, ±22.5°, ring 0 HIGHEST (Ouster numbering).
    Os64,
}

/// `roadtruth simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The file to write (replaced if it exists).
    #[arg(long)]
    pub out: PathBuf,

    /// Container; by default from the extension (`.bag` → bag, otherwise MCAP).
    #[arg(long, value_enum)]
    pub format: Option<SimFormat>,

    /// Length of the drive in seconds.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,

    /// Seed of every noise source: the same seed gives the same bytes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,

    /// Start time, ISO-8601 with a zone (sets the sun's position).
    #[arg(long, default_value = roadtruth_simulator::drive::DEFAULT_START)]
    pub start: String,

    /// Latitude of the loop's centre (°, WGS84).
    #[arg(long, default_value_t = -33.888, allow_negative_numbers = true)]
    pub lat: f64,

    /// Longitude of the loop's centre (°, WGS84).
    #[arg(long, default_value_t = 151.187, allow_negative_numbers = true)]
    pub lon: f64,

    /// Camera width in pixels.
    #[arg(long, default_value_t = 960)]
    pub width: u32,

    /// Camera height in pixels.
    #[arg(long, default_value_t = 604)]
    pub height: u32,

    /// Camera frame rate (Hz; must divide 100). 10 Hz doubles the rendering time.
    #[arg(long, default_value_t = 5.0)]
    pub camera_hz: f64,

    /// Leave out the moving cars (the one ahead and the one cutting in): a static scene.
    #[arg(long)]
    pub no_moving_car: bool,

    /// Come to a standstill at this drive time (s) behind a queue of 3 stationary cars in the
    /// lane (replaces the default 3 s stop line; a queue drive has no moving cars).
    #[arg(long)]
    pub stop_at: Option<f64>,

    /// How long the stop of `--stop-at` lasts (s); then the queue pulls away and the vehicle
    /// follows.
    #[arg(long, default_value_t = 10.0, requires = "stop_at")]
    pub stop_for: f64,

    /// Come to a standstill behind a queue this many seconds before the end and stay stopped
    /// to the end.
    #[arg(long)]
    pub stop_at_end: Option<f64>,

    /// The lidar model (beams, elevations, ring numbering).
    #[arg(long, value_enum, default_value = "vlp16")]
    pub lidar: SimLidar,

    /// Yaw of the lidar on the vehicle (°, counter-clockwise seen from above: at 90 its +x
    /// points left). nuScenes-style (x right, y forward) is -90.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub lidar_yaw_deg: f64,

    /// Pitch of the lidar mount (°, positive tilts its front down).
    #[arg(long, default_value_t = 7.0, allow_negative_numbers = true)]
    pub lidar_pitch_deg: f64,

    /// Height of the lidar above the road (m, 1.5–2.5).
    #[arg(long, default_value_t = 1.9)]
    pub lidar_height_m: f64,

    /// Write no odometry: no `/odom`, `/tf` or `/truth/odom`.
    #[arg(long)]
    pub no_odometry: bool,

    /// Write no base_link edges: `/tf_static` holds only velodyne → camera.
    #[arg(long)]
    pub no_base_link_tf: bool,

    /// Write no `/gnss/fix`.
    #[arg(long)]
    pub no_gnss: bool,

    /// Paint zebra crossings across the road (one on each side of the loop; the first 33 m
    /// ahead of the start).
    #[arg(long)]
    pub zebra: bool,

    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `roadtruth model`.
#[derive(Debug, Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    pub command: ModelCommand,
}

/// The `model` subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Validate a manifest against its ONNX graph, compare the golden values, run one image (and
    /// write its road overlay with `--overlay`); prints the road fraction and timings.
    Check(ModelCheckArgs),
}

/// `roadtruth model check`.
#[derive(Debug, Args)]
pub struct ModelCheckArgs {
    /// The model manifest (TOML; see models/README.md).
    pub manifest: PathBuf,

    /// An image (PNG/JPEG) to run; without it, the first golden case's constant image.
    #[arg(long)]
    pub image: Option<PathBuf>,

    /// Write the road overlay PNG here (none without it).
    #[arg(long)]
    pub overlay: Option<PathBuf>,

    /// Use this ONNX file instead of the manifest's `onnx`.
    #[arg(long)]
    pub onnx: Option<PathBuf>,

    /// The ONNX Runtime library (libonnxruntime.so); by default `ORT_DYLIB_PATH`, then `.venv`.
    #[arg(long, env = "ROADTRUTH_ORT_LIBRARY")]
    pub ort_library: Option<PathBuf>,

    /// Where the model runs: cpu, cuda, tensorrt, openvino, or auto (the best available).
    #[arg(long, env = "ROADTRUTH_DEVICE", default_value = "cpu")]
    pub device: roadtruth_segmentation::Device,

    /// Intra-op threads of the session (0: one per core).
    #[arg(long, env = "ROADTRUTH_INTRA_THREADS", default_value_t = 2)]
    pub threads: usize,

    /// Timed runs of the image (the median is reported).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub runs: u32,

    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `roadtruth eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A ROS1 bag, MCAP file, rosbag2 folder or .db3, or a KITTI raw folder.
    #[arg(required_unless_present = "print_default_params")]
    pub recording: Option<PathBuf>,

    /// The segmentation source: `label-topic:NAME`, `label-dir:PATH` or `onnx:MANIFEST`.
    #[arg(long, required_unless_present = "print_default_params")]
    pub model: Option<String>,

    /// Pipeline parameters (TOML); unset keys keep their defaults.
    #[arg(long, env = "ROADTRUTH_PARAMS")]
    pub params: Option<PathBuf>,

    /// Write every default parameter as TOML on stdout and exit.
    #[arg(long)]
    pub print_default_params: bool,

    /// Folder for frames.csv, frames.geojson, summary.json and overlays/ (new or empty).
    #[arg(long, required_unless_present = "print_default_params")]
    pub out: Option<PathBuf>,

    /// Write into an `--out` folder that is not empty (the results' files are replaced).
    #[arg(long)]
    pub force: bool,

    /// Exit 1 when the mean validation percentage is below this.
    #[arg(long)]
    pub fail_under: Option<f64>,

    /// What `--fail-under` compares: the mean, or the lower bound of its 95 % interval
    /// (`lower`: fail unless the mean is above the threshold beyond its uncertainty).
    #[arg(long, value_enum, default_value_t = FailUnderCi::Mean, requires = "fail_under")]
    pub fail_under_ci: FailUnderCi,

    /// Threads for decoding, inference and overlays (0: one per core).
    #[arg(long, env = "ROADTRUTH_JOBS", default_value_t = 0)]
    pub jobs: usize,

    /// An overlay JPEG for every n-th frame (0: none).
    #[arg(long, default_value_t = 1)]
    pub overlay_every: u64,

    /// The lidar topic (default: discovered).
    #[arg(long)]
    pub lidar_topic: Option<String>,

    /// The camera image topic (default: discovered).
    #[arg(long)]
    pub camera_topic: Option<String>,

    /// The odometry topic (default: discovered).
    #[arg(long)]
    pub odometry_topic: Option<String>,

    /// The GNSS topic (default: discovered).
    #[arg(long)]
    pub gnss_topic: Option<String>,

    /// Ignore the odometry: score each frame from its own scan (no deskew, no accumulation).
    #[arg(long)]
    pub no_odometry: bool,

    /// Velodyne laser calibration (YAML) for raw VelodyneScan packets.
    #[arg(long, env = "ROADTRUTH_VELODYNE_CALIBRATION")]
    pub velodyne_calibration: Option<PathBuf>,

    /// The ONNX Runtime library (libonnxruntime.so); by default `ORT_DYLIB_PATH`, then `.venv`.
    #[arg(long, env = "ROADTRUTH_ORT_LIBRARY")]
    pub ort_library: Option<PathBuf>,

    /// Intra-op threads of each ONNX session (0: the cores divided among the sessions).
    #[arg(long, env = "ROADTRUTH_INTRA_THREADS", default_value_t = 0)]
    pub threads: usize,

    /// ONNX sessions of the model run at once, each on its own frames, results kept in frame
    /// order (0: one per two cores on the CPU but two on 2 or 3 cores, at most 4; one on a GPU).
    /// Each session holds its own activations (~115 MiB for ESPNet): on 2 cores `--sessions 1`
    /// needs less memory but is ~20 % slower.
    #[arg(long, env = "ROADTRUTH_SESSIONS", default_value_t = 0)]
    pub sessions: usize,

    /// Where an ONNX model runs: cpu, cuda, tensorrt, openvino, or auto (the best available,
    /// said in the log). A device asked for by name that is missing is an error (exit 3).
    #[arg(long, env = "ROADTRUTH_DEVICE", default_value = "cpu")]
    pub device: roadtruth_segmentation::Device,

    /// Frames per ONNX inference call, where the model's batch axis is dynamic.
    #[arg(long, env = "ROADTRUTH_BATCH", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=64))]
    pub batch: u64,

    /// Evaluate every n-th frame only (sampled-out frames are not rows).
    #[arg(long, conflicts_with_all = ["every_m", "every_s"], value_parser = clap::value_parser!(u64).range(1..))]
    pub every: Option<u64>,

    /// Evaluate a frame each time the vehicle has travelled another D metres, and one per stop.
    #[arg(long, value_name = "D", conflicts_with = "every_s")]
    pub every_m: Option<f64>,

    /// Evaluate a frame every T seconds of the recording.
    #[arg(long, value_name = "T")]
    pub every_s: Option<f64>,

    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `roadtruth labels`.
#[derive(Debug, Args)]
pub struct LabelsArgs {
    /// A ROS1 bag, MCAP file, rosbag2 folder or .db3, or a KITTI raw folder.
    pub recording: PathBuf,

    /// The dataset folder to create (it must not exist or be empty).
    #[arg(long)]
    pub out: PathBuf,

    /// Pipeline parameters (TOML); unset keys keep their defaults.
    #[arg(long, env = "ROADTRUTH_PARAMS")]
    pub params: Option<PathBuf>,

    /// Export every n-th frame (by the frame index `roadtruth eval` reports).
    #[arg(long, default_value_t = 1)]
    pub every: u64,

    /// Label PNG convention: `cityscapes` (grey: 0 road, 1 non-road, 255 unknown) or
    /// `kitti-road` (RGB: magenta road, red non-road, black unknown).
    #[arg(long, default_value = "cityscapes")]
    pub format: String,

    /// Also write the labelled points (KITTI `.bin` + SemanticKITTI `.label`), accumulated in
    /// the camera frame and the reference scan in the lidar frame.
    #[arg(long)]
    pub points: bool,

    /// Grow each labelled pixel into a disc of this radius over unknown pixels (0: off).
    #[arg(long, default_value_t = 0)]
    pub splat_px: u32,

    /// Threads for the pipeline and the encoding (0: one per core).
    #[arg(long, env = "ROADTRUTH_JOBS", default_value_t = 0)]
    pub jobs: usize,

    /// The lidar topic (default: discovered).
    #[arg(long)]
    pub lidar_topic: Option<String>,

    /// The camera image topic (default: discovered).
    #[arg(long)]
    pub camera_topic: Option<String>,

    /// The odometry topic (default: discovered).
    #[arg(long)]
    pub odometry_topic: Option<String>,

    /// Ignore the odometry: label each frame from its own scan (no deskew, no accumulation).
    #[arg(long)]
    pub no_odometry: bool,

    /// Velodyne laser calibration (YAML) for raw VelodyneScan packets.
    #[arg(long, env = "ROADTRUTH_VELODYNE_CALIBRATION")]
    pub velodyne_calibration: Option<PathBuf>,

    /// Print the card (dataset.json) on stdout.
    #[arg(long)]
    pub json: bool,
}
