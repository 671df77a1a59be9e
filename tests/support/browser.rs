//! What the browser tests need on the machine: headless Chromium, Node.js, and the dashboard
//! built with its test dependencies. Shared by `tests/service.rs` (through `support`) and
//! `server/tests/dashboard_scale.rs` (which includes this file by path).

use std::path::{Path, PathBuf};
use std::process::Command;

/// Debian's Chromium, or `CHROMIUM`.
pub fn chromium() -> PathBuf {
    std::env::var_os("CHROMIUM").map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from)
}

/// Why the browser tests cannot run here, if they cannot (`root`: the workspace).
pub fn missing_browser(root: &Path) -> Option<String> {
    let web = root.join("web");
    if !chromium().exists() {
        return Some(format!(
            "{} is absent (apt-get install -y chromium)",
            chromium().display()
        ));
    }
    if Command::new("node").arg("--version").output().is_err() {
        return Some("node is not on PATH (Node.js 20)".into());
    }
    if !web.join("dist/index.html").exists() {
        return Some("web/dist is not built (cd web && npm ci && npm run build)".into());
    }
    if !web.join("node_modules/playwright-core").exists() {
        return Some("web/node_modules has no playwright-core (cd web && npm ci)".into());
    }
    None
}
