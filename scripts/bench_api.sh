#!/usr/bin/env bash
# The API benchmark of the geospatial reads (SPEC §10: "region statistics and tiles over ≥ 1 M
# frames answer in tens of milliseconds, p99 under concurrent load"), on a throwaway PostgreSQL
# + PostGIS cluster (scripts/with-test-db.sh):
#  1. server/examples/bench_api.rs fills it with 1 M frames over 20 evaluations and serves the
#     API (release build) on loopback;
#  2. each request runs once with auto_explain on (its plan, with row counts and timings, is
#     copied out of the PostgreSQL log), then the server restarts without it;
#  3. wrk (Debian `wrk`) with 16 connections for 30 s on each of: region statistics of a
#     500 m polygon (4 evaluations; the same polygon, then one moved at random per request so
#     the statistics cache never holds it), a zoom-16 tile, a filtered frames page; p50 and p99
#     from --latency, and the load average;
#  4. the dashboard (web/tests/perf.mjs, headless Chromium) at city zoom over that database.
# Results land in $DATA (plans.txt, wrk-*.txt, results.md).
#
# Environment: API_BENCH_DATA (default target/bench-api), BENCH_DURATION (30s),
# BENCH_CONNECTIONS (16), BENCH_THREADS (2), CARGO_TARGET_DIR.
set -euo pipefail
SELF="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"
cd "$(dirname "$0")/.."

DATA="${API_BENCH_DATA:-target/bench-api}"
DURATION="${BENCH_DURATION:-30s}"
CONNECTIONS="${BENCH_CONNECTIONS:-16}"
THREADS="${BENCH_THREADS:-2}"
TARGET="${CARGO_TARGET_DIR:-target}"

if [[ "${BENCH_API_INNER:-0}" != 1 ]]; then
    command -v wrk >/dev/null || { echo "bench_api: wrk not found (apt-get install -y wrk)" >&2; exit 3; }
    command -v psql >/dev/null || { echo "bench_api: psql not found (postgresql-client)" >&2; exit 3; }
    command -v curl >/dev/null || { echo "bench_api: curl not found" >&2; exit 3; }
    # --workspace, not -p: the same features as every other build, so no dependency rebuilds.
    cargo build --release --locked --workspace --example bench_api
    mkdir -p "$DATA"
    cp "$TARGET/release/examples/bench_api" "$DATA/bench_api"
    BENCH_API_INNER=1 exec scripts/with-test-db.sh "$SELF"
fi

DATA="$(cd "$DATA" && pwd)"
targets="$DATA/targets.json"
log="${ROADTRUTH_TEST_PG_DIR:?run through scripts/with-test-db.sh}/postgres.log"
server_pid=""

start_server() {
    rm -f "$targets"
    BENCH_TARGETS="$targets" "$DATA/bench_api" > "$DATA/server-$1.log" 2>&1 &
    server_pid=$!
    for _ in $(seq 1 1200); do
        [[ -s "$targets" ]] && return 0
        kill -0 "$server_pid" 2>/dev/null || { cat "$DATA/server-$1.log" >&2; exit 3; }
        sleep 0.5
    done
    echo "bench_api: the server did not start" >&2
    exit 3
}

stop_server() {
    kill -INT "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
}
trap stop_server EXIT

field() { python3 -c "import json,sys; print(json.load(open('$targets'))[sys.argv[1]])" "$1"; }

request() { # name: one request with curl, printing its status and time
    local base token
    base="$(field base)"
    token="$(field token)"
    case "$1" in
        stats) curl -s -o /dev/null -w "stats %{http_code} %{time_total}s\n" -H "Authorization: Bearer $token" \
                   -H 'Content-Type: application/json' --data "$(python3 -c "import json; print(json.dumps(json.load(open('$targets'))['stats_body']))")" \
                   "$base/api/v1/regions/stats" ;;
        # The polygon moved by ~10 m: not the kept answer of the request before.
        stats-fresh) curl -s -o /dev/null -w "stats (polygon moved) %{http_code} %{time_total}s\n" -H "Authorization: Bearer $token" \
                   -H 'Content-Type: application/json' --data "$(python3 -c "
import json
body = json.load(open('$targets'))['stats_body']
body['polygon']['coordinates'] = [[[x + 1e-4, y] for x, y in ring] for ring in body['polygon']['coordinates']]
print(json.dumps(body))")" \
                   "$base/api/v1/regions/stats" ;;
        tile) curl -s -o /dev/null -w "tile %{http_code} %{time_total}s %{size_download} bytes\n" -H "Authorization: Bearer $token" "$base$(field tile_path)" ;;
        frames) curl -s -o /dev/null -w "frames %{http_code} %{time_total}s\n" -H "Authorization: Bearer $token" "$base$(field frames_path)" ;;
    esac
}

# 1–2: fill (first start), then each request once with its plan logged.
echo "== bench_api: filling and starting (first run fills 1 M frames)"
start_server fill
stop_server
psql -q "$DATABASE_URL" -c "ALTER DATABASE postgres SET session_preload_libraries = 'auto_explain'" \
    -c "ALTER DATABASE postgres SET auto_explain.log_min_duration = 0" \
    -c "ALTER DATABASE postgres SET auto_explain.log_analyze = on" \
    -c "ALTER DATABASE postgres SET auto_explain.log_buffers = on" \
    -c "ALTER DATABASE postgres SET auto_explain.log_nested_statements = on"
start_server explain
: > "$DATA/plans.txt"
for name in stats tile frames; do
    request "$name" > /dev/null   # warm
    from=$(wc -l < "$log")
    # Statistics asked again are the kept answer (no statement): the plan is a moved polygon's.
    request "$([[ $name == stats ]] && echo stats-fresh || echo "$name")" | tee -a "$DATA/plans.txt"
    sleep 0.5
    tail -n +"$((from + 1))" "$log" | grep -v 'api_tokens\|SELECT .* FROM evaluations WHERE id\|EXISTS (SELECT 1 FROM regions' \
        | sed -n '/duration: .* plan:/,$p' >> "$DATA/plans.txt" || true
done
stop_server
psql -q "$DATABASE_URL" -c "ALTER DATABASE postgres RESET ALL"

# 3: load.
start_server load
base="$(field base)"
token="$(field token)"
python3 - "$targets" "$DATA/stats.lua" <<'EOF'
import json, sys
spec = json.load(open(sys.argv[1]))
body = json.dumps(spec["stats_body"]).replace("\\", "\\\\").replace('"', '\\"')
open(sys.argv[2], "w").write(
    'wrk.method = "POST"\n'
    f'wrk.body = "{body}"\n'
    'wrk.headers["Content-Type"] = "application/json"\n'
    f'wrk.headers["Authorization"] = "Bearer {spec["token"]}"\n')
EOF
# The same statistics for a polygon moved by up to ±50 m at random on every request: each is new
# to the server's cache of finished evaluations' statistics, so this measures the statement.
python3 - "$targets" "$DATA/stats-moving.lua" <<'EOF'
import json, sys
spec = json.load(open(sys.argv[1]))
ring = spec["stats_body"]["polygon"]["coordinates"][0]
lons = [p[0] for p in ring]; lats = [p[1] for p in ring]
w, e, s, n = min(lons), max(lons), min(lats), max(lats)
jitter_lon = (e - w) / 5.0   # the square is 500 m: ±50 m
jitter_lat = (n - s) / 5.0
evaluations = json.dumps(spec["stats_body"]["evaluations"])
open(sys.argv[2], "w").write(f"""
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
wrk.headers["Authorization"] = "Bearer {spec['token']}"
-- A seed per wrk thread (setup numbers them): threads seeded alike would ask for the same
-- polygons, and the second asking of each would be served from the statistics cache.
local threads = 0
setup = function(thread) thread:set("tid", threads); threads = threads + 1 end
init = function(args) math.randomseed(7 * 100 + tid) end
request = function()
  local dx = (math.random() - 0.5) * {jitter_lon!r}
  local dy = (math.random() - 0.5) * {jitter_lat!r}
  local w, e, s, n = {w!r} + dx, {e!r} + dx, {s!r} + dy, {n!r} + dy
  local body = string.format('{{"polygon":{{"type":"Polygon","coordinates":[[[%.9f,%.9f],[%.9f,%.9f],[%.9f,%.9f],[%.9f,%.9f],[%.9f,%.9f]]]}},"evaluations":%s}}',
    w, s, e, s, e, n, w, n, w, s, '{evaluations}')
  return wrk.format(nil, nil, nil, body)
end
""")
EOF
run() { # name path [script]
    local args=(-t"$THREADS" -c"$CONNECTIONS" -d"$DURATION" --latency)
    [[ -n "${3:-}" ]] && args+=(-s "$3") || args+=(-H "Authorization: Bearer $token")
    echo "== wrk $1: $2"
    wrk "${args[@]}" "$base$2" | tee "$DATA/wrk-$1.txt"
    echo "load average after $1: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$DATA/wrk-$1.txt"
}
run stats /api/v1/regions/stats "$DATA/stats.lua"
run stats-moving /api/v1/regions/stats "$DATA/stats-moving.lua"
run tile "$(field tile_path)"
run frames "$(field frames_path)"

{
    echo "| request | requests/s | p50 | p99 | non-2xx |"
    echo "| --- | --- | --- | --- | --- |"
    for name in stats stats-moving tile frames; do
        f="$DATA/wrk-$name.txt"
        rps=$(awk '/Requests\/sec/ {print $2}' "$f")
        p50=$(awk '$1 == "50%" {print $2}' "$f")
        p99=$(awk '$1 == "99%" {print $2}' "$f")
        bad=$(awk '/Non-2xx/ {print $NF}' "$f")
        echo "| $name | $rps | $p50 | $p99 | ${bad:-0} |"
    done
    echo
    echo "$(nproc) cores; uptime: $(uptime)"
} | tee "$DATA/results.md"

# 4: the dashboard at city zoom over the same database (web/tests/perf.mjs, headless Chromium).
if command -v node >/dev/null && [[ -d web/node_modules/playwright-core ]] && command -v chromium >/dev/null; then
    echo "== dashboard at city zoom (web/tests/perf.mjs)"
    (cd web && node tests/perf.mjs "$base" "$token" "$(field evaluation)" "$DATA/dashboard") \
        | tee "$DATA/dashboard.json"
else
    echo "== dashboard: SKIP (needs node, web/node_modules from npm ci, and chromium)"
fi
