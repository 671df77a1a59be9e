#!/usr/bin/env bash
# Region statistics over 1 M frames, before and after a change, on ONE database: the CPU a
# request costs (server + PostgreSQL, from /proc) and wrk's p50/p99, wrk taking turns on the two
# servers (before, after, before, after …) so both see the same load. Both are
# server/examples/bench_api.rs binaries; the before one fills the database of a throwaway
# cluster (scripts/with-test-db.sh) with the 1 M frames (20 evaluations), then both serve it,
# each with its own caches. The polygon (500 m, over the 4 evaluations of one drive) is moved
# at random on every request, with a seed per wrk thread and per run (WRK_SEED = 10 ×
# connections + round), so no run asks for a polygon asked before. Before the runs, 20 moved
# polygons and the kept one are asked of both servers and their answers compared byte for byte.
#
#   scripts/bench_stats_cpu.sh BEFORE_BIN AFTER_BIN
#
# Build the binaries as BENCHMARKS.md says (dev profile at opt-level 2):
#   CARGO_PROFILE_DEV_OPT_LEVEL=2 cargo build --locked -p roadtruth-server --example bench_api
#   cp target/debug/examples/bench_api /tmp/bench_api.before   # at the commit before, then again after
#
# Environment: STATS_BENCH_DATA (default target/bench-stats-cpu), BENCH_DURATION (10s),
# BENCH_CONNECTION_COUNTS ("1 2 16"), ROUNDS (3). Results in $STATS_BENCH_DATA/results.md.
# CPU per request = the process's user + system time over the run (/proc/PID/stat), divided by
# the requests wrk counted; PostgreSQL's is the postmaster's own and reaped children's time plus
# every live backend's. Unlike the latencies it does not depend on how long a process waited
# for a core, so it is the figure to compare on a shared machine.
# `busy share` = mean latency × requests / (connections × duration): at most 1 in a closed
# loop, so a row above it has mis-measured latencies. LATENCY_CHECK=1 follows every wrk run with
# the same load timed per request on the monotonic clock (scripts/bench_latency.py).
set -euo pipefail
SELF="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"
cd "$(dirname "$0")/.."

if [[ "${BENCH_STATS_INNER:-0}" != 1 ]]; then
    [[ $# -eq 2 && -x "$1" && -x "$2" ]] || { echo "usage: $0 BEFORE_BIN AFTER_BIN (bench_api binaries)" >&2; exit 2; }
    command -v wrk >/dev/null || { echo "bench_stats_cpu: wrk not found (apt-get install -y wrk)" >&2; exit 3; }
    command -v psql >/dev/null || { echo "bench_stats_cpu: psql not found (postgresql-client)" >&2; exit 3; }
    BENCH_STATS_INNER=1 exec scripts/with-test-db.sh "$SELF" "$(realpath "$1")" "$(realpath "$2")"
fi
[[ -n "${ROADTRUTH_TEST_PG_DIR:-}" ]] || { echo "bench_stats_cpu: no throwaway cluster (ROADTRUTH_TEST_PG_DIR)" >&2; exit 3; }

before="$1"
after="$2"
DATA="${STATS_BENCH_DATA:-target/bench-stats-cpu}"
mkdir -p "$DATA"
DATA="$(cd "$DATA" && pwd)"
DURATION="${BENCH_DURATION:-10s}"
COUNTS="${BENCH_CONNECTION_COUNTS:-1 2 16}"
ROUNDS="${ROUNDS:-3}"
declare -A pid
trap 'for p in "${pid[@]}"; do kill -INT "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done' EXIT

psql -q "$DATABASE_URL" -c "CREATE DATABASE bench_stats"
url="${DATABASE_URL%/*}/bench_stats"
start() { # name binary: serves the one database; waits for its targets
    local name=$1 bin=$2
    rm -f "$DATA/targets-$name.json"
    DATABASE_URL="$url" BENCH_TARGETS="$DATA/targets-$name.json" "$bin" > "$DATA/server-$name.log" 2>&1 &
    pid[$name]=$!
    for _ in $(seq 1 2400); do
        [[ -s "$DATA/targets-$name.json" ]] && return 0
        kill -0 "${pid[$name]}" 2>/dev/null || { cat "$DATA/server-$name.log" >&2; exit 3; }
        sleep 0.5
    done
    echo "bench_stats_cpu: $name did not start" >&2
    exit 3
}
echo "== bench_stats_cpu: filling with and starting before ($before), then after ($after)"
start before "$before"
start after "$after"

for name in before after; do
    scripts/bench_api_lua.py "$DATA/targets-$name.json" "$DATA/kept-$name.lua" "$DATA/moving-$name.lua"
done
base() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['base'])" "$DATA/targets-$1.json"; }

# The same bytes from both: the kept polygon and 20 moved ones (moved further than wrk moves them).
python3 - "$DATA/targets-before.json" "$DATA/targets-after.json" <<'EOF' | tee "$DATA/same.txt"
import json, random, sys, urllib.request
def ask(t, body):
    req = urllib.request.Request(t['base'] + '/api/v1/regions/stats', data=json.dumps(body).encode(),
        headers={'Content-Type': 'application/json', 'Authorization': 'Bearer ' + t['token']})
    return urllib.request.urlopen(req).read()
a, b = (json.load(open(p)) for p in sys.argv[1:3])
body = a['stats_body']; ring = body['polygon']['coordinates'][0]
rnd = random.Random(3); same = 0; frames = 0
for k in range(21):
    dx, dy = (0, 0) if k == 0 else ((rnd.random() - .5) * 0.004, (rnd.random() - .5) * 0.004)
    moved = dict(body, polygon={'type': 'Polygon', 'coordinates': [[[x + dx, y + dy] for x, y in ring]]})
    ra, rb = ask(a, moved), ask(b, moved)
    same += ra == rb
    frames += sum(e['frames_total'] for e in json.loads(rb)['evaluations'])
print(f'{same} of 21 answers byte-identical ({frames} frames inside over the 21 x 4 evaluations)')
EOF

PGMAIN=$(head -n1 "$ROADTRUTH_TEST_PG_DIR/data/postmaster.pid")
T=$(getconf CLK_TCK)
ticks() { awk '{print $14 + $15}' "/proc/$1/stat" 2>/dev/null || echo 0; }
pg_ticks() { # the postmaster, its reaped children, and every live backend
    local sum child
    sum=$(awk '{print $14 + $15 + $16 + $17}' "/proc/$PGMAIN/stat")
    for child in $(ps -o pid= --ppid "$PGMAIN"); do sum=$((sum + $(ticks "$child"))); done
    echo "$sum"
}
run() { # label name lua connections seed: one wrk run, one table line
    local label=$1 name=$2 lua=$3 c=$4 seed=$5 t out s0 s1 p0 p1 l0 l1
    t=$(( c < 2 ? 1 : 2 ))
    l0=$(cut -d' ' -f1 /proc/loadavg); s0=$(ticks "${pid[$name]}"); p0=$(pg_ticks)
    out=$(WRK_SEED="$seed" wrk -t"$t" -c"$c" -d"$DURATION" --latency -s "$lua" "$(base "$name")/api/v1/regions/stats")
    s1=$(ticks "${pid[$name]}"); p1=$(pg_ticks); l1=$(cut -d' ' -f1 /proc/loadavg)
    echo "$out" > "$DATA/wrk-$(echo "$label" | tr ' ,()' '____')-$c.txt"
    echo "$out" | awk -v label="$label" -v c="$c" -v l0="$l0" -v l1="$l1" -v ds=$((s1 - s0)) -v dp=$((p1 - p0)) -v T="$T" '
        function ms(v) { if (v ~ /us$/) return v / 1000; if (v ~ /ms$/) return v + 0; if (v ~ /s$/) return v * 1000; return v }
        /requests in/ {n = $1; d = $4 + 0} /Requests\/sec/ {rps = $2} $1 == "50%" {p50 = $2} $1 == "99%" {p99 = $2} /Non-2xx/ {bad = $NF}
        $1 == "Latency" && avg == "" {avg = ms($2)}
        END { printf "| %s | %d | %s–%s | %s | %s | %s | %.2f | %.2f | %d | %.2f |\n", label, c, l0, l1, rps, p50, p99, ds * 1000 / T / n, dp * 1000 / T / n, bad, avg * n / 1000 / (c * d) }'
    if [[ "${LATENCY_CHECK:-0}" == 1 ]]; then
        # The same load timed per request on the monotonic clock (scripts/bench_latency.py).
        python3 scripts/bench_latency.py "$DATA/targets-$name.json" --connections "$c" \
            --duration "${DURATION%s}" --seed "$((seed + 1000))" --row "$label" \
            $([[ $lua == *kept-* ]] && echo --kept)
    fi
}

{
    echo "| binary | connections | load (start–end) | requests/s | p50 | p99 | server CPU ms/req | PostgreSQL CPU ms/req | non-2xx | busy share |"
    echo "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
} | tee "$DATA/results.md"
for c in $COUNTS; do
    for r in $(seq 1 "$ROUNDS"); do
        for name in before after; do
            run "$name (round $r)" "$name" "$DATA/moving-$name.lua" "$c" $((c * 10 + r)) | tee -a "$DATA/results.md"
        done
    done
done
for name in before after; do
    run "$name, kept polygon" "$name" "$DATA/kept-$name.lua" 16 0 | tee -a "$DATA/results.md"
done
echo "$(nproc) cores; load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$DATA/results.md"
