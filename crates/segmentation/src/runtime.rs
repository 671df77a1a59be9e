//! Finding and loading the ONNX Runtime shared library, once per process.
//!
//! `ort` is built with `load-dynamic` and no default features, so nothing is ever downloaded:
//! the library comes from the PyPI `onnxruntime` wheel that `make setup` installs into `.venv`.
//! Its own fallback (a bare `dlopen("libonnxruntime.so")`) panics when the library is absent, so
//! roadtruth always resolves a path itself and calls `ort::init_from`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::SegError;

/// Environment variable naming the library explicitly (also the CLI's `--ort-library`).
pub const LIBRARY_ENV: &str = "ROADTRUTH_ORT_LIBRARY";
/// `ort`'s own variable, honoured second.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Environment variable turning ONNX Runtime's intra-op spinning back on (`1`); off otherwise.
pub const SPINNING_ENV: &str = "ROADTRUTH_ORT_SPINNING";

/// Environment variable that, set to `ort`, runs every node on ONNX Runtime's own kernels
/// (no [`crate::kernels`]): for comparing the two.
pub const KERNELS_ENV: &str = "ROADTRUTH_ORT_KERNELS";

/// How to run ONNX models.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RuntimeOptions {
    /// Intra-op threads per session; 0: the cores divided among the sessions (at least one).
    pub intra_threads: usize,
    /// Sessions of a model run at once, each on its own frames ([`crate::SessionPool`]);
    /// 0: [`auto_sessions`] for the device.
    pub sessions: usize,
    /// Let ONNX Runtime's waiting intra-op threads spin (its default) instead of sleeping.
    pub intra_spinning: bool,
    /// The `libonnxruntime.so` to load; `None` searches (see [`resolve_library`]).
    pub ort_library: Option<PathBuf>,
    /// The execution provider (`--device`).
    pub device: crate::Device,
    /// Frames per inference call where the graph's batch axis is dynamic (0 or 1: one).
    pub batch: usize,
    /// Run every node on ONNX Runtime's kernels, none on roadtruth's own ([`crate::kernels`],
    /// used on the CPU provider otherwise).
    pub ort_kernels_only: bool,
}

impl RuntimeOptions {
    /// Sessions and intra-op threads per session, 0s resolved for this machine's cores.
    #[must_use]
    pub fn resolved(&self) -> (usize, usize) {
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        let sessions = if self.sessions > 0 {
            self.sessions
        } else {
            auto_sessions(self.device, cores)
        };
        let intra = if self.intra_threads > 0 {
            self.intra_threads
        } else {
            (cores / sessions).max(1)
        };
        (sessions, intra)
    }

    /// `intra_spinning` from [`SPINNING_ENV`] (`1`, `true`: on).
    #[must_use]
    pub fn spinning_from_env() -> bool {
        std::env::var(SPINNING_ENV).is_ok_and(|v| matches!(v.trim(), "1" | "true"))
    }

    /// `ort_kernels_only` from [`KERNELS_ENV`] (`ort`: only ONNX Runtime's kernels).
    #[must_use]
    pub fn ort_kernels_only_from_env() -> bool {
        std::env::var(KERNELS_ENV).is_ok_and(|v| v.trim() == "ort")
    }
}

/// Sessions when none are asked for: on the CPU one per two cores (each then gets two intra-op
/// threads) but at least two where there are two cores, at most [`MAX_AUTO_SESSIONS`]; one on an
/// accelerator (it runs one call at a time anyway). On 2 cores two sessions of one thread each
/// run ESPNet ~20 % faster than one of two threads (an operator split over two threads waits
/// for the slower half), and since the pose topics are read ahead and the last `ConvTranspose`
/// runs without its column buffer they fit the 400 MB the defaults are held to: 348–357 MiB
/// on a 108-frame KITTI drive (BENCHMARKS.md, issue 24).
#[must_use]
pub fn auto_sessions(device: crate::Device, cores: usize) -> usize {
    match device {
        crate::Device::Cpu => (cores / 2).max(cores.min(2)).clamp(1, MAX_AUTO_SESSIONS),
        _ => 1,
    }
}

/// At most this many sessions by default (each holds its own activations: ~115 MiB for ESPNet).
pub const MAX_AUTO_SESSIONS: usize = 4;

/// Where a library path came from, for messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LibrarySource {
    Explicit,
    RoadtruthEnv,
    OrtEnv,
    Venv,
}

impl LibrarySource {
    fn describe(self) -> &'static str {
        match self {
            Self::Explicit => "--ort-library",
            Self::RoadtruthEnv => LIBRARY_ENV,
            Self::OrtEnv => ORT_DYLIB_ENV,
            Self::Venv => "the .venv search",
        }
    }
}

const FIX: &str = "run `make setup` (it installs the pinned onnxruntime wheel into .venv), or set \
ROADTRUTH_ORT_LIBRARY to a libonnxruntime.so of ONNX Runtime ≥ 1.24 (e.g. \
.venv/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.31.1)";

/// The library to load: `explicit`, else `$ROADTRUTH_ORT_LIBRARY`, else `$ORT_DYLIB_PATH`, else
/// a `.venv` in a folder above the executable or the current directory.
pub fn resolve_library(explicit: Option<&Path>) -> Result<(PathBuf, LibrarySource), SegError> {
    let from_env = |name: &str| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    let given = explicit
        .map(|p| (p.to_path_buf(), LibrarySource::Explicit))
        .or_else(|| from_env(LIBRARY_ENV).map(|p| (p, LibrarySource::RoadtruthEnv)))
        .or_else(|| from_env(ORT_DYLIB_ENV).map(|p| (p, LibrarySource::OrtEnv)));
    if let Some((path, source)) = given {
        let path = absolute(&path);
        return if path.is_file() {
            Ok((path, source))
        } else {
            Err(SegError::Runtime(format!(
                "the ONNX Runtime library {} (from {}) does not exist; {FIX}",
                path.display(),
                source.describe()
            )))
        };
    }
    let mut roots = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    if let Ok(cwd) = std::env::current_dir() {
        roots.extend(cwd.ancestors().map(Path::to_path_buf));
    }
    for root in roots {
        if let Some(found) = venv_library(&root.join(".venv")) {
            return Ok((found, LibrarySource::Venv));
        }
    }
    Err(SegError::Runtime(format!(
        "no ONNX Runtime library found (no --ort-library, {LIBRARY_ENV} or {ORT_DYLIB_ENV}, and no \
         .venv with onnxruntime above the executable or the current directory); {FIX}"
    )))
}

/// A relative path from `ORT_DYLIB_PATH` means the executable's folder first (as `ort` reads it),
/// then the current directory.
fn absolute(path: &Path) -> PathBuf {
    if path.is_absolute() {
        return path.to_path_buf();
    }
    if let Some(beside_exe) = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join(path)))
        .filter(|p| p.exists())
    {
        return beside_exe;
    }
    std::env::current_dir().map_or_else(|_| path.to_path_buf(), |d| d.join(path))
}

/// `<venv>/lib/python3.*/site-packages/onnxruntime/capi/libonnxruntime.so*`.
fn venv_library(venv: &Path) -> Option<PathBuf> {
    let mut pythons: Vec<PathBuf> = std::fs::read_dir(venv.join("lib"))
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("python3"))
        })
        .collect();
    pythons.sort();
    for py in pythons {
        let capi = py.join("site-packages/onnxruntime/capi");
        let Ok(entries) = std::fs::read_dir(&capi) else {
            continue;
        };
        let mut libs: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("libonnxruntime.so"))
            })
            .collect();
        // The versioned name is the real file; prefer it over a bare `.so` symlink.
        libs.sort_by_key(|p| std::cmp::Reverse(p.as_os_str().len()));
        if let Some(lib) = libs.into_iter().next() {
            return Some(lib);
        }
    }
    None
}

/// The loaded runtime: its environment and the library it came from.
#[derive(Debug)]
pub struct Runtime {
    pub(crate) env: ort::environment::Environment,
    /// The library file that was loaded.
    pub library: PathBuf,
}

static RUNTIME: OnceLock<Result<Runtime, String>> = OnceLock::new();

/// Loads ONNX Runtime on first use (the first caller's library choice wins, as the library is
/// process-global) and returns it; every later call returns the same runtime or the same error.
pub fn runtime(options: &RuntimeOptions) -> Result<&'static Runtime, SegError> {
    RUNTIME
        .get_or_init(|| load(options.ort_library.as_deref()).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| SegError::Runtime(e.clone()))
}

fn load(explicit: Option<&Path>) -> Result<Runtime, SegError> {
    let (library, source) = resolve_library(explicit)?;
    let builder = ort::init_from(&library).map_err(|e| {
        SegError::Runtime(format!(
            "could not load ONNX Runtime from {} (from {}): {e}; {FIX}",
            library.display(),
            source.describe()
        ))
    })?;
    let env = builder
        .with_name("roadtruth")
        .build()
        .map_err(|e| SegError::ort("creating the environment", e))?;
    tracing::debug!(library = %library.display(), "ONNX Runtime loaded");
    Ok(Runtime { env, library })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_and_threads_resolve_for_the_cores() {
        use crate::Device;
        assert_eq!(auto_sessions(Device::Cpu, 1), 1);
        assert_eq!(auto_sessions(Device::Cpu, 2), 2, "one thread each");
        assert_eq!(auto_sessions(Device::Cpu, 3), 2);
        assert_eq!(auto_sessions(Device::Cpu, 4), 2, "two threads each");
        assert_eq!(auto_sessions(Device::Cpu, 8), 4);
        assert_eq!(auto_sessions(Device::Cpu, 64), MAX_AUTO_SESSIONS);
        assert_eq!(auto_sessions(Device::Cuda, 8), 1);
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        let asked = RuntimeOptions {
            sessions: 2,
            ..RuntimeOptions::default()
        };
        assert_eq!(asked.resolved(), (2, (cores / 2).max(1)));
        let explicit = RuntimeOptions {
            sessions: 3,
            intra_threads: 5,
            ..RuntimeOptions::default()
        };
        assert_eq!(explicit.resolved(), (3, 5));
        let (s, t) = RuntimeOptions::default().resolved();
        assert_eq!(s, auto_sessions(Device::Cpu, cores));
        assert!(
            s * t <= cores.max(s),
            "{s} sessions × {t} threads on {cores} cores"
        );
    }

    #[test]
    fn a_venv_library_is_found_under_any_python3_folder() {
        let dir = tempfile::tempdir().expect("tempdir");
        let capi = dir
            .path()
            .join(".venv/lib/python3.12/site-packages/onnxruntime/capi");
        std::fs::create_dir_all(&capi).expect("mkdir");
        std::fs::write(capi.join("libonnxruntime.so.1.31.1"), b"").expect("write");
        std::fs::write(capi.join("libonnxruntime_providers_shared.so"), b"").expect("write");
        let found = venv_library(&dir.path().join(".venv")).expect("found");
        assert!(
            found.ends_with("libonnxruntime.so.1.31.1"),
            "{}",
            found.display()
        );
    }

    #[test]
    fn an_explicit_missing_library_names_the_path_and_the_fix() {
        let e = resolve_library(Some(Path::new("/nonexistent/libonnxruntime.so")))
            .expect_err("missing");
        let msg = e.to_string();
        assert!(
            msg.contains("/nonexistent/libonnxruntime.so") && msg.contains("make setup"),
            "{msg}"
        );
        assert!(e.is_environment());
    }
}
