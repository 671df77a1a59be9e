#!/usr/bin/env bash
# The label export benchmark: frames per second of `roadtruth labels` (Cityscapes labels, then
# with --points) against `roadtruth eval` (the exact label topic as the model, no overlays) on
# the same simulated drive, release build. Each command runs BENCH_REPS times; prints a
# Markdown table of wall time, CPU time (user + sys), frames/s and peak RSS (median of the runs).
#
# Environment: LABELS_BENCH_DATA (default target/bench-data/labels), BENCH_REPS (3),
# BENCH_SECONDS (60: the drive's length), CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA="${LABELS_BENCH_DATA:-target/bench-data/labels}"
REPS="${BENCH_REPS:-3}"
SECONDS_DRIVE="${BENCH_SECONDS:-60}"
TARGET="${CARGO_TARGET_DIR:-target}"
[[ -x /usr/bin/time ]] || { echo "bench_labels: /usr/bin/time not found" >&2; exit 3; }

cargo build --release --locked --workspace --bin roadtruth
mkdir -p "$DATA"
# A copy, so another build into a shared target directory cannot swap it mid-run.
cp "$TARGET/release/roadtruth" "$DATA/roadtruth.bin.tmp"
mv -f "$DATA/roadtruth.bin.tmp" "$DATA/roadtruth.bin"
bin="$DATA/roadtruth.bin"

drive="$DATA/drive_${SECONDS_DRIVE}s.mcap"
if [[ ! -f "$drive" ]]; then
    echo "bench_labels: simulating $SECONDS_DRIVE s into $drive" >&2
    "$bin" simulate --out "$drive.part" --seconds "$SECONDS_DRIVE" >/dev/null
    mv "$drive.part" "$drive"
fi
read -r load1 load5 load15 _ </proc/loadavg
echo "bench_labels: load average $load1 $load5 $load15 before the runs; $(nproc) cores" >&2

# run NAME ARGS...: times the command REPS times; appends "name wall cpu rss frames" lines.
results="$DATA/results.txt"
: >"$results"
run() {
    local name="$1"; shift
    for i in $(seq "$REPS"); do
        local out="$DATA/out-$name"
        rm -rf "$out"
        /usr/bin/time -f "%e %U %S %M" -o "$DATA/time.txt" "$bin" "$@" --out "$out" >"$DATA/stdout.txt"
        read -r wall user sys rss <"$DATA/time.txt"
        local frames
        if [[ -f "$out/dataset.json" ]]; then
            frames=$(grep -m1 '"frames_total"' "$out/dataset.json" | tr -dc 0-9)
        else
            frames=$(grep -m1 '"frames_total"' "$out/summary.json" | tr -dc 0-9)
        fi
        echo "$name $wall $(echo "$user + $sys" | bc) $rss $frames" >>"$results"
        echo "bench_labels: $name run $i: ${wall} s wall, $frames frames" >&2
    done
}
run eval eval "$drive" --model label-topic:/segmentation/truth --overlay-every 0
run labels labels "$drive"
run labels-points labels "$drive" --points
run labels-kitti-road labels "$drive" --format kitti-road

python3 - "$results" <<'PY'
import statistics, sys
rows = {}
for line in open(sys.argv[1]):
    name, wall, cpu, rss, frames = line.split()
    rows.setdefault(name, []).append((float(wall), float(cpu), int(rss), int(frames)))
print("| command | frames | wall s (median) | CPU s (median) | frames/s (wall) | peak RSS MiB |")
print("|---|---|---|---|---|---|")
for name, r in rows.items():
    wall = statistics.median(x[0] for x in r)
    cpu = statistics.median(x[1] for x in r)
    rss = statistics.median(x[2] for x in r) / 1024
    frames = r[0][3]
    print(f"| {name} | {frames} | {wall:.2f} | {cpu:.2f} | {frames / wall:.1f} | {rss:.0f} |")
PY
