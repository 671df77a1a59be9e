//! Simulated drives shared by the tests of one `cargo nextest run`.

use std::path::PathBuf;

use roadtruth_simulator::drive::{Params as SimParams, write_drive};
use roadtruth_simulator::output::Format;

/// A simulated drive and the simulator's own per-frame shadow truth.
pub struct Drive {
    pub path: PathBuf,
    /// Per camera frame: (stamp ns, share of road pixels in strong shadow, share of road
    /// pixels under the car park's roof), from `FrameStats::shadowed_road` and `covered_road`.
    #[allow(dead_code, reason = "read by shade.rs, not by every test binary")]
    pub shadowed_road: Vec<(i64, f64, f64)>,
}

/// The drive `params` describe, simulated once for all the tests of this run (nextest runs
/// each test in its own process): the first test to get here writes it into the target's
/// temp dir, the others wait for it. `env` names an existing drive instead (with its
/// `<drive>.shade_truth.json` next to it, when `shadowed_road` is used).
pub fn shared_drive(name: &str, env: &str, params: &SimParams) -> Drive {
    let read = |path: PathBuf| {
        let stats = sidecar(&path);
        let shadowed_road = std::fs::read(&stats)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        Drive {
            path,
            shadowed_road,
        }
    };
    if let Some(p) = std::env::var_os(env) {
        return read(PathBuf::from(p));
    }
    // Keyed by the test runner's pid: one drive per `cargo nextest run`, so a changed
    // simulator is never read from an old file.
    let run = std::os::unix::process::parent_id();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join(format!("{name}-{run}.mcap"));
    let lock = dir.join(format!("{name}-{run}.lock"));
    for _ in 0..1200 {
        if path.is_file() {
            return read(path);
        }
        if std::fs::File::create_new(&lock).is_ok() {
            let partial = dir.join(format!("{name}.{}.partial", std::process::id()));
            let summary =
                write_drive(params, &partial, Format::Mcap, &mut |_| {}).expect("simulated");
            let shadowed: Vec<(i64, f64, f64)> = summary
                .frame_stats
                .iter()
                .map(|(stamp, s)| (*stamp, s.shadowed_road, s.covered_road))
                .collect();
            let json = serde_json::to_vec(&shadowed).expect("numbers");
            std::fs::write(sidecar(&path), json).expect("stats written");
            std::fs::rename(&partial, &path).expect("in place");
            let _ = std::fs::remove_file(&lock);
            return read(path);
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    panic!(
        "timed out waiting for {} (remove {} if a run was killed)",
        path.display(),
        lock.display()
    );
}

fn sidecar(drive: &std::path::Path) -> PathBuf {
    let mut s = drive.as_os_str().to_owned();
    s.push(".shade_truth.json");
    PathBuf::from(s)
}
