#!/usr/bin/env bash
# ESPNet p2_q8 at 512×1024, 2 intra-op threads on both sides, the 9 KITTI images (1242×375,
# resized by the manifest's bilinear step), preprocessing and argmax included: roadtruth (Rust,
# release) beside Python onnxruntime, alternating, REPEAT times each. Prints every run's JSON and
# the median and spread of images/s per side.
#   scripts/bench_onnx.sh [REPEAT=3] [PASSES=2]
set -euo pipefail
cd "$(dirname "$0")/.."
REPEAT=${1:-3}
PASSES=${2:-2}
SHARED=${ROADTRUTH_SHARED_DATA:-../shared/data}
PY=${ROADTRUTH_PYTHON:-.venv/bin/python}
MANIFEST=models/espnet_p2_q8.toml
IMAGES=("$SHARED"/kitti/raw/2011_09_26_drive_0052_sync/image_02/data/*.png)
cargo build --release --locked --workspace --example bench_onnx >&2
BIN=${CARGO_TARGET_DIR:-target}/release/examples/bench_onnx
out=$(mktemp)
for i in $(seq "$REPEAT"); do
  "$BIN" "$MANIFEST" --threads 2 --passes "$PASSES" "${IMAGES[@]}" | tee -a "$out"
  "$PY" scripts/reference/espnet_bench.py "$MANIFEST" --threads 2 --passes "$PASSES" "${IMAGES[@]}" | tee -a "$out"
done
"$PY" - "$out" <<'PY'
import json, statistics, sys
runs = [json.loads(l) for l in open(sys.argv[1])]
for side in ("rust", "python"):
    v = sorted(r["images_per_s"] for r in runs if r["side"] == side)
    print(f"{side:6s} images/s: median {statistics.median(v):.3f}, min {v[0]:.3f}, max {v[-1]:.3f} ({len(v)} runs)")
PY
rm -f "$out"
