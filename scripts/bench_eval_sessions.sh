#!/usr/bin/env bash
# `roadtruth eval` with ESPNet p2_q8 on the shared KITTI excerpt repeated to FRAMES frames
# (scripts/reference/kitti_repeat.py), with each session layout of CONFIGS (SESSIONSxTHREADS:
# sessions run at once × intra-op threads each; default "1x2 2x1": one session of two threads,
# the default on 2 cores, and two sessions of one thread each, `--sessions 2 --threads 1`),
# against
#   (a) the model alone: in the same eval run, frames ÷ the wall time some session was running
#       (logged by eval as inference_wall_s), and, separately, the same session layout with
#       nothing else running (crates/segmentation/examples/bench_onnx.rs --sessions N on the
#       excerpt's images twice over, decoded up front; preprocessing, argmax and mask included),
#   (b) Python onnxruntime + numpy (scripts/reference/espnet_bench.py, 2 intra-op threads, ORT's
#       defaults otherwise) on the same FRAMES images, decoded up front,
# REPEAT rounds, each running every side once, alternating in one run. Per run: wall and CPU
# (user + sys, /usr/bin/time) seconds, peak RSS, the 1-min load average before and after.
# Prints every run as JSON, then a table of medians (min–max).
#   [ROADTRUTH_BIN=…] [BENCH_ONNX_BIN=…] [CONFIGS="1x2 2x1"] \
#     scripts/bench_eval_sessions.sh [REPEAT=3] [FRAMES=108]
set -euo pipefail
cd "$(dirname "$0")/.."
REPEAT=${1:-3}
FRAMES=${2:-108}
CONFIGS=${CONFIGS:-1x2 2x1}
SHARED=${ROADTRUTH_SHARED_DATA:-../shared/data}
PY=${ROADTRUTH_PYTHON:-.venv/bin/python}
MANIFEST=models/espnet_p2_q8.toml
if [[ -z "${ROADTRUTH_BIN:-}" ]]; then
  cargo build --release --locked --bin roadtruth >&2
fi
if [[ -z "${BENCH_ONNX_BIN:-}" ]]; then
  cargo build --release --locked -p roadtruth-segmentation --example bench_onnx >&2
fi
BIN=${ROADTRUTH_BIN:-${CARGO_TARGET_DIR:-target}/release/roadtruth}
BENCH=${BENCH_ONNX_BIN:-${CARGO_TARGET_DIR:-target}/release/examples/bench_onnx}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
drive="$work/kitti_0052_x$FRAMES"
if [[ ! -f models/../../shared/data/models/espnet_cityscapes/espnet_p2_q8.onnx ]]; then
  sed "s|^onnx = .*|onnx = \"$(realpath "$SHARED")/models/espnet_cityscapes/espnet_p2_q8.onnx\"|" \
    "$MANIFEST" >"$work/espnet_p2_q8.toml"
  MANIFEST="$work/espnet_p2_q8.toml"
fi
"$PY" scripts/reference/kitti_repeat.py "$SHARED/kitti/raw/2011_09_26_drive_0052_sync" "$drive" "$FRAMES"
excerpt=("$SHARED"/kitti/raw/2011_09_26_drive_0052_sync/image_02/data/*.png)
runs="$work/runs.jsonl"
load() { cut -d' ' -f1 /proc/loadavg; }
# side, frames, time file, load before, [extra JSON fields] -> one JSON line
record() {
  "$PY" - "$@" >>"$runs" <<'PY'
import json, sys
side, frames, tfile, load0 = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
extra = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}
rss_kb, wall, user, sys_s = open(tfile).read().split()[-4:]
wall, cpu = float(wall), float(user) + float(sys_s)
load1 = float(open("/proc/loadavg").read().split()[0])
r = {"side": side, "frames": frames, "wall_s": wall, "frames_per_s": frames / wall,
     "cpu_s_per_frame": cpu / frames, "peak_rss_mib": int(rss_kb) / 1024,
     "load": f"{load0:.1f}–{load1:.1f}"}
r.update(extra)
print(json.dumps(r))
PY
  tail -n1 "$runs"
}
for i in $(seq "$REPEAT"); do
  for cfg in $CONFIGS; do
    sessions=${cfg%x*} threads=${cfg#*x}
    out="$work/out-$i-$cfg" l0=$(load)
    /usr/bin/time -f '%M %e %U %S' -o "$work/time" \
      "$BIN" --log-json eval "$drive" --model "onnx:$MANIFEST" --sessions "$sessions" \
      --threads "$threads" --batch 1 --overlay-every 0 --json --out "$out" \
      >"$work/summary.json" 2>"$work/log"
    extra=$("$PY" - "$work/summary.json" "$work/log" <<'PY'
import json, sys
summary = json.load(open(sys.argv[1]))
wall = None
for line in open(sys.argv[2]):
    try:
        f = json.loads(line).get("fields", {})
    except ValueError:
        continue
    if "inference_wall_s" in f:
        wall = float(f["inference_wall_s"])
sent = summary["frames_sent_to_model"]
print(json.dumps({"sent": sent, "model_in_eval_frames_per_s": sent / wall}))
PY
)
    record "eval ${cfg}" "$(jq -r .frames_total "$work/summary.json")" "$work/time" "$l0" "$extra"
    sha=$(sha256sum "$out/frames.csv" | cut -c1-16)
    echo "frames.csv sha256 $sha ($cfg, round $i)" >>"$work/sha"
    l0=$(load)
    /usr/bin/time -f '%M %e %U %S' -o "$work/time" \
      "$BENCH" "$MANIFEST" --sessions "$sessions" --threads "$threads" --passes 2 "${excerpt[@]}" \
      >"$work/bench.json"
    record "model alone ${cfg}" "$(jq -r .images "$work/bench.json")" "$work/time" "$l0" \
      "{\"model_frames_per_s\": $(jq -r .images_per_s "$work/bench.json")}"
  done
  l0=$(load)
  /usr/bin/time -f '%M %e %U %S' -o "$work/time" \
    "$PY" scripts/reference/espnet_bench.py "$MANIFEST" --threads 2 --passes 1 \
    "$drive"/image_02/data/*.png >"$work/py.json"
  record "python" "$(jq -r .images "$work/py.json")" "$work/time" "$l0" \
    "{\"py_frames_per_s\": $(jq -r .images_per_s "$work/py.json")}"
done
cat "$work/sha"
"$PY" - "$runs" <<'PY'
import json, statistics, sys
runs = [json.loads(l) for l in open(sys.argv[1])]
def vals(side, key):
    return sorted(r[key] for r in runs if r["side"] == side and key in r)
def cell(side, key, fmt="{:.3f}"):
    v = vals(side, key)
    if not v:
        return "–"
    return f"{fmt.format(statistics.median(v))} ({fmt.format(v[0])}–{fmt.format(v[-1])})"
def med(side, key):
    v = vals(side, key)
    return statistics.median(v) if v else float("nan")
sides = list(dict.fromkeys(r["side"] for r in runs))
print("| side | frames/s (own clock) | frames/s (process wall) | model in eval, frames/s | CPU s/frame | peak RSS MiB | load |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for s in sides:
    own = "model_frames_per_s" if s.startswith("model") else "py_frames_per_s" if s == "python" else "frames_per_s"
    loads = ", ".join(r["load"] for r in runs if r["side"] == s)
    print(f"| {s} | {cell(s, own)} | {cell(s, 'frames_per_s')} | {cell(s, 'model_in_eval_frames_per_s')} "
          f"| {cell(s, 'cpu_s_per_frame')} | {cell(s, 'peak_rss_mib', '{:.0f}')} | {loads} |")
p = med("python", "py_frames_per_s")
for s in sides:
    if not s.startswith("eval"):
        continue
    cfg = s.split()[1]
    e = med(s, "frames_per_s")
    print(f"{s}: {e / med(s, 'model_in_eval_frames_per_s'):.2f}× the model in the same run, "
          f"{e / med('model alone ' + cfg, 'model_frames_per_s'):.2f}× the model alone, {e / p:.2f}× Python "
          f"(per round: {', '.join(f'{a / b:.2f}' for a, b in zip([r['frames_per_s'] for r in runs if r['side'] == s], [r['py_frames_per_s'] for r in runs if r['side'] == 'python']))})")
PY
