#!/usr/bin/env bash
# One-time setup of a fresh machine: system packages, the Python reference venv, and a build.
# Safe to re-run; every step checks before it installs. Needs only the package registries.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\033[1m==> %s\033[0m\n' "$*"; }

# PostgreSQL 15 is on the machine; PostGIS comes from Debian (used by the service; SPEC §5).
if ! ls /usr/share/postgresql/15/extension/postgis.control >/dev/null 2>&1; then
  say "installing PostGIS (postgresql-15-postgis-3) from Debian"
  if command -v apt-get >/dev/null; then
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq && $SUDO apt-get install -y -qq postgresql-15-postgis-3 >/dev/null \
      || echo "warning: PostGIS could not be installed; the service commands will say so when run" >&2
  else
    echo "warning: no apt-get; install PostGIS 3 for PostgreSQL 15 by hand" >&2
  fi
fi

# GDAL's ogrinfo reads the GeoJSON exports in the server's tests (an independent reader).
if ! command -v ogrinfo >/dev/null; then
  say "installing gdal-bin (ogrinfo) from Debian"
  if command -v apt-get >/dev/null; then
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq && $SUDO apt-get install -y -qq gdal-bin >/dev/null \
      || echo "warning: gdal-bin could not be installed; the ogrinfo test will print SKIP" >&2
  fi
fi

# Independent Python references used by tests and benchmarks (pinned versions).
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import rosbags, mcap, mcap_ros2, numpy, onnxruntime, pypatchworkpp, moto, moto.server, schemathesis, tusclient' 2>/dev/null; then
  say "creating .venv with the Python references (rosbags, mcap, numpy, onnxruntime: its libonnxruntime.so is the one roadtruth loads)"
  python3 -m venv .venv
  .venv/bin/pip install -q --disable-pip-version-check -r scripts/requirements.txt
fi

# The map dashboard (SPEC §8): web/ is built into web/dist, which the binary embeds; a binary
# built without it serves a page saying to run this. Chromium is for its browser test.
if command -v npm >/dev/null; then
  say "building the map dashboard (web/: npm ci && npm run build)"
  (cd web && npm ci --no-audit --no-fund && npm run build)
else
  echo "warning: no npm (Node.js 20); the binary will serve a placeholder instead of the dashboard" >&2
fi
if ! command -v chromium >/dev/null && command -v apt-get >/dev/null; then
  say "installing Chromium (the dashboard's browser test)"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  ($SUDO apt-get update -qq && $SUDO apt-get install -y -qq chromium chromium-driver >/dev/null) \
    || echo "warning: Chromium could not be installed; the dashboard test will SKIP" >&2
fi

say "building roadtruth"
cargo build --release --locked --workspace --bin roadtruth
say "setup done"
