#!/usr/bin/env bash
# The pipeline benchmark: frames per second of the pipeline alone (decode to scores, the label
# images inside the recording as the model, so no inference) on a simulated VLP-16 drive with
# the default 20 past + 5 future scans, and peak memory over a long drive. Prints a table;
# results land in $DATA/results.jsonl and $DATA/results.md.
#
# Environment: PIPELINE_BENCH_DATA (default target/bench-data/pipeline), BENCH_REPS (3),
# BENCH_SHORT_SECONDS (60: the drive timed BENCH_REPS times), BENCH_LONG_SECONDS (600: the drive
# whose memory is watched, ≈ 5 GB and ≈ 8 minutes to simulate on 2 cores), BENCH_KEEP_LONG (0:
# the long drive is deleted after its run; 1 keeps it), PYTHON (python3), CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA="${PIPELINE_BENCH_DATA:-target/bench-data/pipeline}"
REPS="${BENCH_REPS:-3}"
SHORT="${BENCH_SHORT_SECONDS:-60}"
LONG="${BENCH_LONG_SECONDS:-600}"
PY="${PYTHON:-python3}"
TARGET="${CARGO_TARGET_DIR:-target}"

command -v "$PY" >/dev/null || { echo "bench_pipeline: $PY not found (set PYTHON)" >&2; exit 3; }
[[ -x /usr/bin/time ]] || { echo "bench_pipeline: /usr/bin/time not found" >&2; exit 3; }

# One command: an example brings in dev-dependencies, and a second build without it would
# resolve other features and compile the workspace again.
cargo build --release --locked --workspace --bin roadtruth --example bench_pipeline
mkdir -p "$DATA"
# Copies, so another build into a shared target directory cannot swap them mid-run.
# (copy + rename: a copy still running from an earlier run keeps its old file)
for bin in roadtruth:release/roadtruth bench_pipeline:release/examples/bench_pipeline; do
    cp "$TARGET/${bin#*:}" "$DATA/${bin%%:*}.bin.tmp"
    mv -f "$DATA/${bin%%:*}.bin.tmp" "$DATA/${bin%%:*}.bin"
done

# drive SECONDS: the simulated drive of that length (default seed), written when absent.
drive() {
    local path="$DATA/drive_${1}s.mcap"
    if [[ ! -f "$path" ]]; then
        echo "bench_pipeline: simulating $1 s into $path" >&2
        "$DATA/roadtruth.bin" simulate --out "$path.part" --seconds "$1" --json >"$DATA/drive_${1}s.json"
        mv "$path.part" "$path"
    fi
    echo "$path"
}
short=$(drive "$SHORT")
long=$(drive "$LONG")

# --- runs --------------------------------------------------------------------------------------
read -r load1 load5 load15 _ </proc/loadavg
echo "bench_pipeline: load average $load1 $load5 $load15 before the runs" >&2
if awk -v l="$load1" 'BEGIN { exit !(l > 0.5) }'; then
    echo "bench_pipeline: warning: the machine is busy; timings will be skewed" >&2
fi
RESULTS="$DATA/results.jsonl"
: >"$RESULTS"
TIMEV="$DATA/.time-v"

# run KIND REP ARGS...: bench_pipeline under /usr/bin/time -v; appends its JSON + max RSS.
run() {
    local kind=$1 rep=$2
    shift 2
    local out rss
    read -r load1 _ </proc/loadavg
    out=$(/usr/bin/time -v -o "$TIMEV" "$DATA/bench_pipeline.bin" "$@") || {
        echo "bench_pipeline: $kind run failed" >&2
        cat "$TIMEV" >&2
        exit 2
    }
    rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$TIMEV")
    "$PY" -c 'import json,sys; d=json.loads(sys.argv[1]); d.update(kind=sys.argv[2], rep=int(sys.argv[3]), time_v_max_rss_kb=int(sys.argv[4]), load1=float(sys.argv[5])); print(json.dumps(d))' \
        "$(tail -n1 <<<"$out")" "$kind" "$rep" "$rss" "$load1" >>"$RESULTS"
    echo "  $kind rep $rep: $(tail -n1 <<<"$out" | cut -c1-140)… max RSS ${rss} kB" >&2
}

for rep in $(seq 1 "$REPS"); do
    run short "$rep" "$short"
done
run phases 1 "$short" --phases
run long 1 "$long"
if [[ "${BENCH_KEEP_LONG:-0}" != 1 ]]; then
    rm -f "$long" "$DATA/drive_${LONG}s.json"
fi

# --- table -------------------------------------------------------------------------------------
"$PY" - "$RESULTS" "$DATA/results.md" <<'EOF'
import json
import statistics
import sys

rows = [json.loads(line) for line in open(sys.argv[1])]
short = [r for r in rows if r['kind'] == 'short']
phases = next(r for r in rows if r['kind'] == 'phases')
long = next(r for r in rows if r['kind'] == 'long')
fps = sorted(r['frames_per_s'] for r in short)
med = statistics.median(fps)
mib = lambda kb: f'{kb / 1024:,.0f}'

lines = [
    '| drive | frames (scored) | scans | runs | frames/s median (min–max, spread) | wall s | '
    'frames per CPU s of the evaluating thread (median) | process CPU s | '
    'peak RSS MiB (time -v / VmHWM) | VmRSS MiB at frame 100 → middle → last (max) | RssAnon max MiB |',
    '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|',
]
for name, group in (('short', short), ('long', [long])):
    r = group[0]
    rates = sorted(g['frames_per_s'] for g in group)
    m = statistics.median(rates)
    rate = f'**{m:,.1f}**'
    if len(rates) > 1:
        rate += f' ({rates[0]:,.1f}–{rates[-1]:,.1f}, ±{(rates[-1] - rates[0]) / 2 / m * 100:.1f} %)'
    seconds = statistics.median(g['seconds'] for g in group)
    peak = max(g['time_v_max_rss_kb'] for g in group)
    hwm = max(g['vm_hwm_kb'] for g in group)
    series = r['rss_series_kb']
    samples = (f"{mib(series[1] if len(series) > 2 else series[0])} → {mib(r['rss_middle']['vm_rss_kb'])} → "
               f"{mib(r['rss_last']['vm_rss_kb'])} ({mib(r['rss_max_kb'])})")
    anon = max(g['rss_anon_max_kb'] for g in group)
    lines.append(
        f"| {r['drive']} | {r['frames']:,} ({r['scored']:,}) | {r['scans']:,} | {len(group)} | "
        f"{rate} | {seconds:.2f} | "
        f"{statistics.median(g['frames_per_main_thread_cpu_s'] for g in group):,.1f} | "
        f"{statistics.median(g['process_cpu_s'] for g in group):.2f} | {mib(peak)} / {mib(hwm)} | {samples} | {mib(anon)} |")
lines.append('')
p = phases['phases']
lines.append(
    f"Phases on {phases['drive']} (a separate run): open + Summary pass "
    f"{p['open_and_summary_s']:.2f} s, one read-and-decode pass over the evaluated topics "
    f"{p['read_and_decode_s']:.2f} s, the whole evaluation {phases['seconds']:.2f} s "
    f"(it reads the first 10 s for the roles, then does the read-and-decode pass itself; the rest is the engine, "
    f"label-to-mask, scoring and conditions).")
series = long['rss_series_kb']
lines.append('')
lines.append(f"VmRSS on {long['drive']} every 100 frames (MiB): "
             + ' '.join(mib(kb) for kb in series))
lines.append('')
lines.append(f"Target: ≥ 100 frames/s → {'met' if med >= 100 else 'missed'} ({med:,.1f}); "
             f"load average before the runs: "
             + ', '.join(f"{r['load1']:.2f}" for r in rows) + '.')
table = '\n'.join(lines)
print(table)
open(sys.argv[2], 'w').write(table + '\n')
EOF
