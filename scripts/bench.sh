#!/usr/bin/env bash
# The reader benchmark (`make bench`): roadtruth's `bench_read --typed` beside the Python
# `rosbags` reader on the same recordings, in the same run, alternating, and `zstd -d` on the
# zstd files' own compressed chunk payloads. Prints a table; results land in $DATA/results.*.
#
# Environment: VENV (default .venv), BENCH_DATA (default target/bench-data), BENCH_REPS (3),
# BENCH_FILES (which recordings, default all five),
# BENCH_FRAMES (440 lidar+camera frames ≈ 1.1 GB per bulk file), BENCH_HEAVY_SECONDS (3600 s of
# Imu/NavSatFix/TF ≈ 576k messages), ROADTRUTH_SHARED_DATA (default ../shared/data; its KITTI
# excerpt supplies real scans and PNGs, otherwise they are synthetic), CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."

PY="${VENV:-.venv}/bin/python"
DATA="${BENCH_DATA:-target/bench-data}"
REPS="${BENCH_REPS:-3}"
FRAMES="${BENCH_FRAMES:-440}"
HEAVY_SECONDS="${BENCH_HEAVY_SECONDS:-3600}"
SHARED="${ROADTRUTH_SHARED_DATA:-../shared/data}"
KITTI="$SHARED/kitti/raw/2011_09_26_drive_0052_sync"
TARGET="${CARGO_TARGET_DIR:-target}"
BIN="$TARGET/release/examples"

[[ -x "$PY" ]] || { echo "bench: $PY not found (run make setup, or set VENV)" >&2; exit 3; }
command -v zstd >/dev/null || { echo "bench: zstd not found" >&2; exit 3; }
[[ -x /usr/bin/time ]] || { echo "bench: /usr/bin/time not found" >&2; exit 3; }

cargo build --release --locked --workspace --example bench_gen --example bench_read

# --- data (regenerated only when absent or made with other parameters) ----------------------
kitti_arg=()
[[ -d "$KITTI/velodyne_points/data" ]] && kitti_arg=(--kitti "$KITTI")
stamp="v1 frames=$FRAMES heavy_seconds=$HEAVY_SECONDS kitti=$([[ ${#kitti_arg[@]} -gt 0 ]] && echo yes || echo no)"
if [[ "$(cat "$DATA/.generated" 2>/dev/null)" != "$stamp" ]]; then
    echo "bench: generating data in $DATA ($stamp)"
    rm -rf "$DATA"
    mkdir -p "$DATA"
    "$BIN/bench_gen" --out "$DATA" "${kitti_arg[@]}" --frames "$FRAMES" \
        --heavy-seconds "$HEAVY_SECONDS"
    for name in bulk heavy; do
        "$PY" scripts/bench_gen.py "$DATA/${name}_ros1.stream" "$DATA/${name}_ros1.bag"
        rm "$DATA/${name}_ros1.stream"
    done
    echo "$stamp" >"$DATA/.generated"
fi

# --- runs --------------------------------------------------------------------------------------
# Two cores: anything else running skews the parallel reader more than the serial one.
read -r load1 _ </proc/loadavg
if awk -v l="$load1" 'BEGIN { exit !(l > 0.5) }'; then
    echo "bench: warning: load average is $load1 before the run; timings will be skewed" >&2
fi
RESULTS="$DATA/results.jsonl"
: >"$RESULTS"
TIMEV="$DATA/.time-v"

# run KIND FILE REP CMD...: runs CMD under /usr/bin/time -v, appends its JSON line + peak RSS.
run() {
    local kind=$1 file=$2 rep=$3
    shift 3
    local out
    out=$(/usr/bin/time -v -o "$TIMEV" "$@") || {
        echo "bench: $kind failed on $file" >&2
        cat "$TIMEV" >&2
        exit 2
    }
    local rss
    rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$TIMEV")
    [[ "$rep" == warmup ]] && return
    "$PY" -c 'import json,sys; d=json.loads(sys.argv[1]); d.update(runner=sys.argv[5], file=sys.argv[2], rep=int(sys.argv[3]), rss_kb=int(sys.argv[4])); print(json.dumps(d))' \
        "$(tail -n1 <<<"$out")" "$file" "$rep" "$rss" "$kind" >>"$RESULTS"
    echo "  $kind rep $rep: $(tail -n1 <<<"$out" | cut -c1-160)… rss ${rss} kB" >&2
}

# zstd_run FILE REP ZST: times `zstd -d -c ZST > /dev/null`.
zstd_run() {
    local file=$1 rep=$2 zst=$3 t0 t1
    t0=$(date +%s%N)
    zstd -q -d -c "$zst" >/dev/null
    t1=$(date +%s%N)
    [[ "$rep" == warmup ]] && return
    "$PY" -c 'import json,os,sys; s=(int(sys.argv[3])-int(sys.argv[2]))/1e9; print(json.dumps(dict(runner="zstd -d", file=sys.argv[1], rep=int(sys.argv[4]), seconds=s, zst_bytes=os.path.getsize(sys.argv[5]))))' \
        "$file" "$t0" "$t1" "$rep" "$zst" >>"$RESULTS"
}

read -r -a FILES <<<"${BENCH_FILES:-bulk_mcap_zstd bulk_mcap_plain bulk_ros1.bag heavy_mcap_zstd heavy_ros1.bag}"
for file in "${FILES[@]}"; do
    path="$DATA/$file"
    echo "bench: $file" >&2
    zst="$DATA/$file.chunks.zst"
    for rep in warmup $(seq 1 "$REPS"); do
        run roadtruth "$file" "$rep" "$BIN/bench_read" "$path" --typed
        [[ "$file" == bulk* ]] &&
            run roadtruth+rings "$file" "$rep" "$BIN/bench_read" "$path" --typed --derive-rings
        run rosbags "$file" "$rep" "$PY" scripts/bench_rosbags.py "$path"
        [[ -f "$zst" ]] && zstd_run "$file" "$rep" "$zst"
    done
done

# --- table -------------------------------------------------------------------------------------
"$PY" - "$RESULTS" "$DATA/results.md" <<'EOF'
import json
import statistics
import sys

rows = [json.loads(line) for line in open(sys.argv[1])]
files = list(dict.fromkeys(r['file'] for r in rows))
# Targets from the brief: bulk ≥ 2× rosbags uncompressed, ≥ 1.5× with zstd; message-heavy
# ≥ 20× msgs/s; roadtruth peak RSS < 200 MB.
def target(file):
    if file.startswith('heavy'):
        return 'msgs_per_s', 20.0
    return 'mb_per_s', 1.5 if 'zstd' in file else 2.0

def pick(file, runner, key):
    return [r[key] for r in rows if r['file'] == file and r['runner'] == runner and key in r]

def med(file, runner, key):
    vals = pick(file, runner, key)
    return statistics.median(vals) if vals else None

def mb(kb):
    return f'{kb / 1024:,.0f}'

lines = [
    '| recording | size MB | messages | roadtruth | rosbags | ratio (target) | '
    'roadtruth + rings | ratio | roadtruth peak RSS MB (time -v / anon) | '
    'rosbags peak RSS MB | zstd -d | roadtruth / zstd -d |',
    '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|',
]
ok = True
for f in files:
    key, goal = target(f)
    unit = 'MB/s' if key == 'mb_per_s' else 'msgs/s'
    rt, py = med(f, 'roadtruth', key), med(f, 'rosbags', key)
    rings = med(f, 'roadtruth+rings', key)
    size = med(f, 'roadtruth', 'bytes')
    msgs = {m for runner in ('roadtruth', 'roadtruth+rings', 'rosbags')
            for m in pick(f, runner, 'messages')}
    points = {p for runner in ('roadtruth', 'roadtruth+rings', 'rosbags')
              for p in pick(f, runner, 'points')}
    rss_rt = max(pick(f, 'roadtruth', 'rss_kb') + pick(f, 'roadtruth+rings', 'rss_kb'))
    anon_rt = max(pick(f, 'roadtruth', 'rss_anon_peak_kb')
                  + pick(f, 'roadtruth+rings', 'rss_anon_peak_kb'))
    rss_py = max(pick(f, 'rosbags', 'rss_kb'))
    ratio = rt / py
    ok &= ratio >= goal and rss_rt < 200 * 1024
    zsec = med(f, 'zstd -d', 'seconds')
    if zsec:
        zmb = size / 1e6 / zsec
        zcol = f'{zmb:,.0f} MB/s ({zsec:.2f} s)'
        zratio = f'{med(f, "roadtruth", "mb_per_s") / zmb:.2f}×'
    else:
        zcol = zratio = '–'
    rcol = f'{rings:,.0f} {unit}' if rings else '–'
    rratio = f'{rings / py:.1f}×' if rings else '–'
    count = '/'.join(f'{m:,}' for m in sorted(msgs))
    if len(points) > 1 or (points and max(points) > 0):
        count += ' (' + '/'.join(f'{p / 1e6:.2f}M' for p in sorted(points)) + ' points)'
    lines.append(
        f'| {f} | {size / 1e6:,.0f} | {count} | {rt:,.0f} {unit} | {py:,.0f} {unit} | '
        f'**{ratio:.1f}×** ({goal:g}×) | {rcol} | {rratio} | {mb(rss_rt)} / {mb(anon_rt)} | '
        f'{mb(rss_py)} | {zcol} | {zratio} |'
    )
lines.append('')
lines.append(
    'Medians of the repetitions; peak RSS is the maximum over them. MB = 10^6 bytes on disk '
    '(RSS: MiB). roadtruth = `bench_read --typed` (payloads decoded as recorded, like rosbags); '
    '+ rings = `--derive-rings`, what `Recording::open` does by default for clouds without a '
    'ring field. time -v RSS counts the pages of the memory-mapped file the reader touched; '
    'anon = peak anonymous RSS (sampled every 2 ms), the memory the reader itself holds. '
    'zstd -d decompresses the same compressed chunk payloads (one thread); its MB/s is computed '
    'on the recording size so the ratio compares like with like.')
table = '\n'.join(lines)
print(table)
open(sys.argv[2], 'w').write(table + '\n')
if not ok:
    print('\nbench: at least one target is missed (see the ratio and RSS columns)')
EOF
