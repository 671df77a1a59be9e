#!/usr/bin/env bash
# Region statistics before and after a change, in the same minutes: two bench_api binaries
# (server/examples/bench_api.rs, release builds of two commits) each fill their own database of
# one throwaway cluster (scripts/with-test-db.sh) with the same 1 M frames, then wrk takes turns
# on them: region statistics of a 500 m polygon moved at random per request (the statistics
# cache never holds it) and of the same polygon (kept after the first), ROUNDS times each,
# alternating A, B, A, B … so both see the same load. p50/p99 per run from wrk --latency;
# LATENCY_CHECK=1 follows each wrk run with the same load timed per request on the monotonic
# clock (scripts/bench_latency.py; its rows add a busy share, which cannot exceed 1).
#
#   scripts/bench_api_ab.sh BEFORE_BIN AFTER_BIN
#
# Environment: API_BENCH_DATA (default target/bench-api-ab), BENCH_DURATION (12s),
# BENCH_CONNECTIONS (16), BENCH_THREADS (2), ROUNDS (3). Results in $DATA/results.md.
set -euo pipefail
SELF="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"
cd "$(dirname "$0")/.."

if [[ "${BENCH_AB_INNER:-0}" != 1 ]]; then
    [[ $# -eq 2 && -x "$1" && -x "$2" ]] || { echo "usage: $0 BEFORE_BIN AFTER_BIN (bench_api release binaries)" >&2; exit 2; }
    command -v wrk >/dev/null || { echo "bench_api_ab: wrk not found (apt-get install -y wrk)" >&2; exit 3; }
    command -v psql >/dev/null || { echo "bench_api_ab: psql not found (postgresql-client)" >&2; exit 3; }
    BENCH_AB_INNER=1 exec scripts/with-test-db.sh "$SELF" "$(realpath "$1")" "$(realpath "$2")"
fi

before="$1"
after="$2"
DATA="${API_BENCH_DATA:-target/bench-api-ab}"
mkdir -p "$DATA"
DATA="$(cd "$DATA" && pwd)"
DURATION="${BENCH_DURATION:-12s}"
CONNECTIONS="${BENCH_CONNECTIONS:-16}"
THREADS="${BENCH_THREADS:-2}"
ROUNDS="${ROUNDS:-3}"
pids=()
trap 'for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done' EXIT

start() { # name binary: its own database, filled on first start; waits for its targets
    local name=$1 bin=$2 url
    psql -q "$DATABASE_URL" -c "CREATE DATABASE bench_$name" 2>/dev/null || true
    url="${DATABASE_URL%/*}/bench_$name"
    rm -f "$DATA/targets-$name.json"
    DATABASE_URL="$url" BENCH_TARGETS="$DATA/targets-$name.json" "$bin" > "$DATA/server-$name.log" 2>&1 &
    pids+=($!)
    for _ in $(seq 1 1200); do
        [[ -s "$DATA/targets-$name.json" ]] && return 0
        kill -0 "${pids[-1]}" 2>/dev/null || { cat "$DATA/server-$name.log" >&2; exit 3; }
        sleep 0.5
    done
    echo "bench_api_ab: $name did not start" >&2
    exit 3
}

scripts() { # name: the kept and the moving polygon's wrk scripts (as bench_api.sh)
    scripts/bench_api_lua.py "$DATA/targets-$1.json" "$DATA/kept-$1.lua" "$DATA/moving-$1.lua"
}

echo "== bench_api_ab: filling and starting before ($before) and after ($after)"
start before "$before"
start after "$after"
scripts before
scripts after
base() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['base'])" "$DATA/targets-$1.json"; }

{
    echo "| round | binary | request | requests/s | p50 | p99 | non-2xx |"
    echo "| --- | --- | --- | --- | --- | --- | --- |"
} > "$DATA/results.md"
for round in $(seq 1 "$ROUNDS"); do
    for kind in moving kept; do
        for name in before after; do
            out="$DATA/wrk-$round-$kind-$name.txt"
            WRK_SEED=$round wrk -t"$THREADS" -c"$CONNECTIONS" -d"$DURATION" --latency -s "$DATA/$kind-$name.lua" \
                "$(base "$name")/api/v1/regions/stats" > "$out"
            rps=$(awk '/Requests\/sec/ {print $2}' "$out")
            p50=$(awk '$1 == "50%" {print $2}' "$out")
            p99=$(awk '$1 == "99%" {print $2}' "$out")
            bad=$(awk '/Non-2xx/ {print $NF}' "$out")
            echo "| $round | $name | $kind polygon | $rps | $p50 | $p99 | ${bad:-0} |" | tee -a "$DATA/results.md"
            if [[ "${LATENCY_CHECK:-0}" == 1 ]]; then
                # The same load timed per request on the monotonic clock (scripts/bench_latency.py).
                python3 scripts/bench_latency.py "$DATA/targets-$name.json" --connections "$CONNECTIONS" \
                    --duration "${DURATION%s}" --seed "$((round + 1000))" --row "$round | $name | $kind polygon" --ab \
                    $([[ $kind == kept ]] && echo --kept) | tee -a "$DATA/results.md"
            fi
        done
    done
done
echo "$(nproc) cores; load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$DATA/results.md"
