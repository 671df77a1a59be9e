#!/usr/bin/env bash
# Pipeline frames/s of two builds on the same drive, alternated in one run (old, new, old, new,
# …) so both see the same machine: the medians and every rep. Figures for BENCHMARKS.md.
#
#   scripts/bench_pipeline_ab.sh OLD_BENCH_PIPELINE NEW_BENCH_PIPELINE DRIVE [REPS (5)]
#
# The binaries are `target/release/examples/bench_pipeline` of each build (copy the old one out
# before building the new one into the same target directory). PYTHON (python3).
set -euo pipefail
old=${1:?usage: bench_pipeline_ab.sh OLD NEW DRIVE [REPS]}
new=${2:?usage: bench_pipeline_ab.sh OLD NEW DRIVE [REPS]}
drive=${3:?usage: bench_pipeline_ab.sh OLD NEW DRIVE [REPS]}
reps=${4:-5}
py=${PYTHON:-python3}
results=$(mktemp)
trap 'rm -f "$results"' EXIT
for rep in $(seq 1 "$reps"); do
    for side in old new; do
        bin=$old
        [[ $side == new ]] && bin=$new
        read -r load1 _ </proc/loadavg
        line=$("$bin" "$drive" | tail -n1)
        echo "$side $rep $load1 $line" >>"$results"
        echo "  $side rep $rep (load $load1): $(cut -c1-120 <<<"$line")" >&2
    done
done
"$py" - "$results" <<'PY'
import json, statistics, sys
runs = {"old": [], "new": []}
for line in open(sys.argv[1]):
    side, rep, load, js = line.split(" ", 3)
    d = json.loads(js)
    runs[side].append((d["frames_per_s"], d.get("peak_rss_mib") or d.get("vm_hwm_kib"), float(load)))
for side in ("old", "new"):
    fps = [r[0] for r in runs[side]]
    print(f"{side}: median {statistics.median(fps):.1f} frames/s (reps {', '.join(f'{f:.1f}' for f in fps)}); load {', '.join(str(r[2]) for r in runs[side])}")
o = statistics.median(r[0] for r in runs["old"]); n = statistics.median(r[0] for r in runs["new"])
print(f"new / old: {n / o:.3f} ({(n / o - 1) * 100:+.1f} %)")
PY
