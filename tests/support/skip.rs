//! The one way a test skips for a missing prerequisite (shared data, the Python venv, PostGIS,
//! ONNX Runtime, Chromium, a built dashboard), used by every test crate of the workspace: the
//! root tests through `support`, the others by path
//! (`#[path = "../../../tests/support/skip.rs"] mod skip;`).
//!
//! Outside CI the test prints `SKIP: <why>` and returns, for people without the optional parts.
//! Under CI (`CI` set, and not `false` or `0`) a missing prerequisite is a failure: the test
//! panics with `SKIP under CI: <why>`, so a broken install cannot turn into a green run.
//! Hardware the machine lacks (a CUDA device) is not such a prerequisite: [`not_here`].

/// Whether this is a CI run: `CI` is set to anything but empty, `false` or `0`.
#[must_use]
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.trim(), "" | "0" | "false" | "FALSE" | "False"))
}

/// Reports why the calling test cannot run here: prints `SKIP: <why>` (the caller then returns),
/// or, under CI, panics so the run fails naming what was missing.
#[allow(
    clippy::print_stderr,
    reason = "the SKIP line is the report of a skipped test"
)]
pub fn skip_or_fail(why: impl std::fmt::Display) {
    assert!(
        !under_ci(),
        "SKIP under CI: {why} (CI=true requires every prerequisite; unset CI to skip)"
    );
    eprintln!("SKIP: {why}");
}

/// Reports that the calling test's subject is hardware or a build this machine does not have
/// (a CUDA device, an ONNX Runtime library with a GPU provider; or, for a test of the CPU-only
/// path, one with it): prints `NOT HERE: <why>` and the caller returns. Not a missing
/// prerequisite that CI installs, so never a failure, under CI neither; everything the test
/// could not do without that hardware it has already checked.
#[allow(
    clippy::print_stderr,
    dead_code,
    reason = "the NOT HERE line is the report of a test that had nothing to run on; \
              only the crates with hardware-dependent tests call it"
)]
pub fn not_here(why: impl std::fmt::Display) {
    eprintln!("NOT HERE: {why}");
}

/// `rel` inside the shared test data (`ROADTRUTH_SHARED_DATA`, else `shared/data` beside the
/// workspace's folder), or `None` after [`skip_or_fail`] named what is absent.
#[allow(
    dead_code,
    reason = "only the crates with tests on the shared data call it"
)]
pub fn shared_data(rel: &str) -> Option<std::path::PathBuf> {
    let dir = std::env::var_os("ROADTRUTH_SHARED_DATA").map_or_else(
        || {
            let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
            let root = manifest
                .ancestors()
                .find(|a| a.join("Cargo.lock").is_file())
                .unwrap_or(manifest);
            root.join("../shared/data")
        },
        std::path::PathBuf::from,
    );
    let p = dir.join(rel);
    if p.exists() {
        Some(p)
    } else {
        skip_or_fail(format_args!(
            "{} is absent (set ROADTRUTH_SHARED_DATA)",
            p.display()
        ));
        None
    }
}
