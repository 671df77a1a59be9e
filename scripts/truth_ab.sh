#!/usr/bin/env bash
# The lidar truth of two builds on the shared KITTI recordings (the folders and the bags):
# per recording, frames scored and lidar road pixels per frame, old against new, with the same
# model. Figures for BENCHMARKS.md, not a test.
#
#   scripts/truth_ab.sh OLD_ROADTRUTH NEW_ROADTRUTH [OUT (target/truth-ab)]
#
# Environment: SHARED (../shared), MODEL (onnx:models/espnet_p2_q8.toml), PYTHON (python3).
set -euo pipefail
cd "$(dirname "$0")/.."
old=${1:?usage: truth_ab.sh OLD_ROADTRUTH NEW_ROADTRUTH [OUT]}
new=${2:?usage: truth_ab.sh OLD_ROADTRUTH NEW_ROADTRUTH [OUT]}
out=${3:-target/truth-ab}
shared=${SHARED:-../shared}
model=${MODEL:-onnx:models/espnet_p2_q8.toml}
py=${PYTHON:-python3}
recordings=(
    "$shared/data/kitti/raw/2011_09_26_drive_0052_sync"
    "$shared/data/kitti/raw/2011_09_26_drive_0052_stopped"
    "$shared/data/bags/kitti_2011_09_26_0052_ros1_bz2.bag"
    "$shared/data/bags/kitti_2011_09_26_0052_mcap"
    "$shared/data/bags/kitti_2011_09_26_0052_sqlite3"
)
for r in "${recordings[@]}"; do
    [[ -e "$r" ]] || { echo "truth_ab: $r is missing" >&2; exit 3; }
    name=$(basename "$r")
    for side in old new; do
        bin=$old
        [[ $side == new ]] && bin=$new
        dir="$out/$side/$name"
        rm -rf "$dir"
        mkdir -p "$(dirname "$dir")"
        extra=()
        [[ $side == new && -n "${NO_ODOMETRY:-}" ]] && extra=(--no-odometry)
        "$bin" eval "$r" --model "$model" --out "$dir" --overlay-every 1 --json "${extra[@]}" >"$dir.json" 2>"$dir.log" ||
            { echo "truth_ab: $side failed on $r (see $dir.log)" >&2; exit 2; }
    done
done
"$py" - "$out" "${recordings[@]}" <<'PY'
import csv, os, sys
out, recs = sys.argv[1], sys.argv[2:]
def frames(side, name):
    with open(os.path.join(out, side, name, "frames.csv")) as f:
        return {int(r["frame_index"]): r for r in csv.DictReader(f)}
print("| recording | frames | scored old → new | lidar road px per frame, old | new | new − old per frame (min … max) |")
print("|---|---|---|---|---|---|")
for r in recs:
    name = os.path.basename(r)
    o, n = frames("old", name), frames("new", name)
    px = lambda d: [int(d[k]["lidar_road_pixels"] or 0) for k in sorted(d)]
    scored = lambda d: sum(1 for v in d.values() if v["validation_pct"])
    po, pn = px(o), px(n)
    deltas = [int(n[k]["lidar_road_pixels"] or 0) - int(o[k]["lidar_road_pixels"] or 0) for k in sorted(o) if k in n]
    rng = lambda v: f"{min(v):,}–{max(v):,}" if v else "–"
    print(f"| {name} | {len(o)} | {scored(o)} → {scored(n)} | {rng(po)} | {rng(pn)} | {min(deltas):+,} … {max(deltas):+,} |")
PY
