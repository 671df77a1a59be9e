#!/usr/bin/env bash
# `roadtruth eval` with ESPNet p2_q8 (2 intra-op threads) on the shared KITTI excerpt repeated
# to FRAMES frames (scripts/reference/kitti_repeat.py: the 9 frames symlinked over and over, the
# OXTS track carried on), against
#   (a) the model alone: the same eval run's session, its inference time (logged by eval), and
#   (b) Python onnxruntime + numpy (scripts/reference/espnet_bench.py) on the same images,
#       decoded up front, preprocessing + argmax + mask included,
# with --batch 1 and --batch BATCH, REPEAT times each, alternating in one run; peak RSS by
# /usr/bin/time. Prints every run, then a table of medians (and min–max).
#   [ROADTRUTH_BIN=…] scripts/bench_eval_onnx.sh [REPEAT=3] [FRAMES=108] [BATCH=4]
set -euo pipefail
cd "$(dirname "$0")/.."
REPEAT=${1:-3}
FRAMES=${2:-108}
BATCH=${3:-4}
SHARED=${ROADTRUTH_SHARED_DATA:-../shared/data}
PY=${ROADTRUTH_PYTHON:-.venv/bin/python}
MANIFEST=models/espnet_p2_q8.toml
# ROADTRUTH_BIN=target/debug/roadtruth skips the release build (the dev profile optimises every
# crate on this path at opt-level 2: see Cargo.toml).
if [[ -n "${ROADTRUTH_BIN:-}" ]]; then
  BIN=$ROADTRUTH_BIN
else
  cargo build --release --locked --bin roadtruth >&2
  BIN=${CARGO_TARGET_DIR:-target}/release/roadtruth
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
drive="$work/kitti_0052_x$FRAMES"
# The manifest's onnx path is relative to models/; point a copy at $SHARED when that is elsewhere.
if [[ ! -f models/../../shared/data/models/espnet_cityscapes/espnet_p2_q8.onnx ]]; then
  sed "s|^onnx = .*|onnx = \"$(realpath "$SHARED")/models/espnet_cityscapes/espnet_p2_q8.onnx\"|" \
    "$MANIFEST" >"$work/espnet_p2_q8.toml"
  MANIFEST="$work/espnet_p2_q8.toml"
fi
"$PY" scripts/reference/kitti_repeat.py "$SHARED/kitti/raw/2011_09_26_drive_0052_sync" "$drive" "$FRAMES"
runs="$work/runs.jsonl"
for i in $(seq "$REPEAT"); do
  for batch in 1 "$BATCH"; do
    out="$work/out-$i-$batch"
    /usr/bin/time -f '%M %e' -o "$work/time" \
      "$BIN" --log-json eval "$drive" --model "onnx:$MANIFEST" --sessions 1 --threads 2 --batch "$batch" \
      --overlay-every 0 --json --out "$out" >"$work/summary.json" 2>"$work/log"
    "$PY" - "$work/summary.json" "$work/log" "$work/time" "$batch" >>"$runs" <<'PY'
import json, sys
summary = json.load(open(sys.argv[1]))
rss_kb, wall = open(sys.argv[3]).read().split()[-2:]
busy = None
for line in open(sys.argv[2]):
    try:
        f = json.loads(line).get("fields", {})
    except ValueError:
        continue
    if "inference_s" in f:
        busy = float(f["inference_s"])
n, sent = summary["frames_total"], summary["frames_sent_to_model"]
print(json.dumps({"side": f"eval --batch {sys.argv[4]}", "frames": n, "sent": sent,
                  "wall_s": float(wall), "frames_per_s": n / float(wall),
                  "model_only_frames_per_s": sent / busy, "peak_rss_mib": int(rss_kb) / 1024}))
PY
    tail -n1 "$runs"
  done
  /usr/bin/time -f '%M %e' -o "$work/time" \
    "$PY" scripts/reference/espnet_bench.py "$MANIFEST" --threads 2 --passes 1 "$drive"/image_02/data/*.png >"$work/py.json"
  "$PY" - "$work/py.json" "$work/time" >>"$runs" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
rss_kb, wall = open(sys.argv[2]).read().split()[-2:]
print(json.dumps({"side": "python", "frames": r["images"], "frames_per_s": r["images_per_s"],
                  "wall_s": float(wall), "peak_rss_mib": int(rss_kb) / 1024}))
PY
  tail -n1 "$runs"
done
"$PY" - "$runs" <<'PY'
import json, statistics, sys
runs = [json.loads(l) for l in open(sys.argv[1])]
def cell(side, key):
    v = sorted(r[key] for r in runs if r["side"] == side and key in r)
    return f"{statistics.median(v):.3f} ({v[0]:.3f}–{v[-1]:.3f})" if v else "–"
sides = sorted({r["side"] for r in runs}, key=lambda s: (s == "python", s))
print("| side | frames/s | model alone, frames/s | peak RSS MiB |")
print("| --- | --- | --- | --- |")
for s in sides:
    print(f"| {s} | {cell(s, 'frames_per_s')} | {cell(s, 'model_only_frames_per_s')} | {cell(s, 'peak_rss_mib')} |")
for s in sides:
    if s == "python":
        continue
    e = statistics.median(r["frames_per_s"] for r in runs if r["side"] == s)
    m = statistics.median(r["model_only_frames_per_s"] for r in runs if r["side"] == s)
    p = statistics.median(r["frames_per_s"] for r in runs if r["side"] == "python")
    print(f"{s}: {e / m:.2f}× the model alone, {e / p:.2f}× Python")
PY
