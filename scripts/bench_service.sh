#!/usr/bin/env bash
# The service benchmark (SPEC §10 "the worker adds < 10 % over offline eval; frames insert in
# batches"), against a throwaway PostgreSQL + PostGIS cluster (scripts/with-test-db.sh):
#  1. frames written per second by Store::write_frames, by batch size, and rewritten
#     (worker/examples/bench_frames.rs);
#  2. the same simulated drive evaluated by `roadtruth eval` (offline, to a folder) and by
#     `roadtruth add` + `roadtruth work` (the service: the index job, then the evaluate job
#     streaming frames into PostGIS and overlays into the object store), alternating, with an
#     overlay for every frame and with none. The worker runs until the evaluation's status is
#     `succeeded`, then gets SIGTERM; its times come from the database's own timestamps
#     (jobs.started_at/finished_at, evaluations.finished_at), so polling adds no error.
# Prints a table; results land in $DATA/results.jsonl and $DATA/results.md.
#
# Environment: SERVICE_BENCH_DATA (default target/bench-service), BENCH_REPS (3),
# BENCH_SECONDS (60: the simulated drive), BENCH_FRAMES_N (100000: rows per batch size in 1.),
# BENCH_BATCHES (1,50,200,1000), BENCH_OVERLAYS ("1 0": the --overlay-every values of 2.),
# PYTHON (python3), CARGO_TARGET_DIR.
set -euo pipefail
SELF="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"
cd "$(dirname "$0")/.."

DATA="${SERVICE_BENCH_DATA:-target/bench-service}"
REPS="${BENCH_REPS:-3}"
DRIVE_SECONDS="${BENCH_SECONDS:-60}"
FRAMES_N="${BENCH_FRAMES_N:-100000}"
BATCHES="${BENCH_BATCHES:-1,50,200,1000}"
OVERLAYS="${BENCH_OVERLAYS:-1 0}"
PY="${PYTHON:-python3}"
TARGET="${CARGO_TARGET_DIR:-target}"
MODEL="label-topic:/segmentation/truth"

# --- outside the cluster: build, copy, simulate, then run again inside a throwaway cluster -----
if [[ "${BENCH_SERVICE_INNER:-0}" != 1 ]]; then
    command -v "$PY" >/dev/null || { echo "bench_service: $PY not found (set PYTHON)" >&2; exit 3; }
    command -v psql >/dev/null || { echo "bench_service: psql not found (postgresql-client)" >&2; exit 3; }
    [[ -x /usr/bin/time ]] || { echo "bench_service: /usr/bin/time not found" >&2; exit 3; }
    # One command: an example brings in dev-dependencies, and a second build without it would
    # resolve other features and compile the workspace again.
    cargo build --release --locked --workspace --bin roadtruth --example bench_frames
    mkdir -p "$DATA"
    # Copies, so another build into a shared target directory cannot swap them mid-run.
    for bin in roadtruth:release/roadtruth bench_frames:release/examples/bench_frames; do
        cp "$TARGET/${bin#*:}" "$DATA/${bin%%:*}.bin.tmp"
        mv -f "$DATA/${bin%%:*}.bin.tmp" "$DATA/${bin%%:*}.bin"
    done
    drive="$DATA/drive.mcap"
    if [[ ! -f "$drive" || "$(cat "$DATA/drive.seconds" 2>/dev/null)" != "$DRIVE_SECONDS" ]]; then
        echo "bench_service: simulating $DRIVE_SECONDS s into $drive" >&2
        "$DATA/roadtruth.bin" simulate --out "$DATA/drive.part.mcap" --seconds "$DRIVE_SECONDS" --json \
            >"$DATA/drive.json"
        mv "$DATA/drive.part.mcap" "$drive"
        echo "$DRIVE_SECONDS" >"$DATA/drive.seconds"
    fi
    # A DATABASE_URL of the caller's would be used as it is: this benchmark creates and drops
    # databases, so it always gets a cluster of its own.
    exec env -u DATABASE_URL BENCH_SERVICE_INNER=1 scripts/with-test-db.sh "$SELF" "$@"
fi

# --- inside: DATABASE_URL is a superuser on the `postgres` database of a throwaway cluster -----
[[ -n "${DATABASE_URL:-}" ]] || { echo "bench_service: no PostgreSQL + PostGIS cluster (see scripts/with-test-db.sh)" >&2; exit 3; }
drive="$DATA/drive.mcap"
RESULTS="$DATA/results.jsonl"
: >"$RESULTS"
TIMEV="$DATA/.time-v"
RT="$DATA/roadtruth.bin"
TICK=$(getconf CLK_TCK)
PG_PID=$(head -n1 "$ROADTRUTH_TEST_PG_DIR/data/postmaster.pid")

read -r load1 load5 load15 _ </proc/loadavg
echo "bench_service: load average $load1 $load5 $load15 before the runs" >&2
if awk -v l="$load1" 'BEGIN { exit !(l > 0.5) }'; then
    echo "bench_service: warning: the machine is busy; timings will be skewed" >&2
fi

loadavg() { cut -d' ' -f1-3 /proc/loadavg; }
now() { date +%s.%N; }
# cpu_s PID...: user + system CPU seconds of these processes (those gone are skipped).
cpu_s() {
    local ticks=0 pid f
    for pid in "$@"; do
        f=$(cut -d')' -f2- "/proc/$pid/stat" 2>/dev/null) || continue
        ticks=$((ticks + $(awk '{print $12 + $13}' <<<"$f")))
    done
    awk -v t="$ticks" -v h="$TICK" 'BEGIN { printf "%.2f", t / h }'
}
pg_pids() { echo "$PG_PID" $(ps -o pid= --ppid "$PG_PID"); }

# --- 1. frames per second into PostGIS ---------------------------------------------------------
echo "bench_service: frames into PostGIS ($FRAMES_N rows per batch size $BATCHES)" >&2
"$DATA/bench_frames.bin" --frames "$FRAMES_N" --batches "$BATCHES" --json >"$DATA/frames.out"
grep '^{' "$DATA/frames.out" | "$PY" -c '
import json, sys
for line in sys.stdin:
    d = json.loads(line); d["kind"] = "frames"; print(json.dumps(d))' >>"$RESULTS"

# --- 2. eval vs worker -------------------------------------------------------------------------
# eval_run OVERLAY REP: `roadtruth eval` into a fresh folder under /usr/bin/time -v.
eval_run() {
    local overlay=$1 rep=$2 out="$DATA/eval-out" load t0 t1
    rm -rf "$out"
    load=$(loadavg)
    t0=$(now)
    /usr/bin/time -v -o "$TIMEV" "$RT" eval "$drive" --model "$MODEL" --out "$out" \
        --overlay-every "$overlay" --json >"$DATA/eval.json" || {
        echo "bench_service: eval failed" >&2; cat "$TIMEV" >&2; exit 2; }
    t1=$(now)
    "$PY" - "$DATA/eval.json" "$TIMEV" "$out" "$overlay" "$rep" "$t0" "$t1" "$load" >>"$RESULTS" <<'EOF'
import json, os, re, sys
summary, timev, out, overlay, rep, t0, t1, load = sys.argv[1:]
s = json.load(open(summary))
tv = open(timev).read()
field = lambda name: re.search(re.escape(name) + r': (.*)', tv).group(1)
overlays = len(os.listdir(os.path.join(out, 'overlays'))) if os.path.isdir(os.path.join(out, 'overlays')) else 0
print(json.dumps(dict(kind='eval', overlay_every=int(overlay), rep=int(rep), wall_s=float(t1) - float(t0),
    frames=s['frames_total'], scored=s['frames_scored'], overlays=overlays,
    cpu_s=float(field('User time (seconds)')) + float(field('System time (seconds)')),
    max_rss_kb=int(field('Maximum resident set size (kbytes)')), load_average=load)))
EOF
    echo "  eval overlay-every $overlay rep $rep: $(tail -n1 "$RESULTS")" >&2
}

# worker_run OVERLAY REP: a fresh database and data folder, `roadtruth add`, then `roadtruth work`
# until the evaluation succeeded.
worker_run() {
    local overlay=$1 rep=$2 db="bench_service_o${1}_r${2}" dir="$DATA/service-run"
    local url="${DATABASE_URL%/*}/$db" load t_add t_work pg0 pid status index_status waited=0 id cpu pgcpu hwm
    local cpu_index=""
    psql "$DATABASE_URL" -qAt -v ON_ERROR_STOP=1 -c "SET client_min_messages = warning" \
        -c "DROP DATABASE IF EXISTS $db WITH (FORCE)" -c "CREATE DATABASE $db" >/dev/null
    rm -rf "$dir"
    mkdir -p "$dir"
    load=$(loadavg)
    pg0=$(cpu_s $(pg_pids))
    t_add=$(now)
    "$RT" add "$drive" --evaluate "$MODEL" --data-dir "$dir" --database-url "$url" --json \
        >"$dir/add.json" 2>"$dir/add.log" || { echo "bench_service: add failed" >&2; cat "$dir/add.log" >&2; exit 2; }
    id=$("$PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["evaluations"][0]["id"])' "$dir/add.json")
    t_work=$(now)
    "$RT" work --concurrency 1 --poll-s 0.2 --overlay-every "$overlay" --data-dir "$dir" \
        --database-url "$url" >"$dir/work.log" 2>&1 &
    pid=$!
    # One polling connection (a coprocess), so polling costs a query, not a psql start-up.
    coproc POLL { psql "$url" -qAt -F ' ' 2>&1; }
    while :; do
        echo "SELECT (SELECT status FROM jobs WHERE kind = 'index'), status FROM evaluations WHERE id = '$id';" >&"${POLL[1]}"
        read -r index_status status <&"${POLL[0]}"
        if [[ -z "$cpu_index" && "$index_status" == succeeded ]]; then
            cpu_index=$(cpu_s "$pid")
        fi
        case "$status" in
            succeeded) break ;;
            failed | cancelled)
                echo "bench_service: the evaluation $status" >&2
                psql "$url" -c "SELECT kind, status, last_error FROM jobs" >&2
                kill -TERM "$pid"; exit 2 ;;
        esac
        kill -0 "$pid" 2>/dev/null || { echo "bench_service: the worker exited" >&2; cat "$dir/work.log" >&2; exit 2; }
        if ((waited++ > 36000)); then echo "bench_service: no result after 30 min" >&2; kill -TERM "$pid"; exit 2; fi
        sleep 0.05
    done
    cpu=$(cpu_s "$pid")
    hwm=$(awk '/VmHWM/ {print $2}' "/proc/$pid/status")
    pgcpu=$(cpu_s $(pg_pids))
    eval "exec ${POLL[1]}>&-"
    wait "$POLL_PID" || true
    kill -TERM "$pid"
    wait "$pid" || true
    psql "$url" -qAt -v ON_ERROR_STOP=1 -c "
        SELECT json_build_object(
            'jobs', (SELECT json_agg(json_build_object('kind', kind, 'status', status,
                         'started', extract(epoch FROM started_at),
                         'finished', extract(epoch FROM finished_at)) ORDER BY id) FROM jobs),
            'frames', (SELECT count(*) FROM frames),
            'overlay_keys', (SELECT count(overlay_key) FROM frames),
            'evaluation', (SELECT json_build_object('frames_total', frames_total,
                         'frames_scored', frames_scored,
                         'finished', extract(epoch FROM finished_at)) FROM evaluations))" \
        >"$dir/db.json"
    "$PY" - "$dir/db.json" "$overlay" "$rep" "$t_add" "$t_work" "$load" "$cpu" "$cpu_index" "$pg0" "$pgcpu" "$hwm" \
        >>"$RESULTS" <<'EOF'
import json, sys
db, overlay, rep, t_add, t_work, load, cpu, cpu_index, pg0, pg1, hwm = sys.argv[1:]
d = json.load(open(db))
jobs = {j['kind']: j for j in d['jobs']}
assert all(j['status'] == 'succeeded' for j in d['jobs']), d['jobs']
e = d['evaluation']
span = lambda j: j['finished'] - j['started']
print(json.dumps(dict(kind='worker', overlay_every=int(overlay), rep=int(rep),
    add_to_done_s=e['finished'] - float(t_add), worker_to_done_s=e['finished'] - float(t_work),
    index_job_s=span(jobs['index']), evaluate_job_s=span(jobs['evaluate']),
    worker_start_to_index_claim_s=jobs['index']['started'] - float(t_work),
    gap_between_jobs_s=jobs['evaluate']['started'] - jobs['index']['finished'],
    add_s=float(t_work) - float(t_add),
    frames=e['frames_total'], scored=e['frames_scored'], frame_rows=d['frames'],
    overlay_keys=d['overlay_keys'], worker_cpu_s=float(cpu),
    worker_cpu_index_s=float(cpu_index), worker_cpu_evaluate_s=float(cpu) - float(cpu_index), postgres_cpu_s=float(pg1) - float(pg0),
    worker_vm_hwm_kb=int(hwm), load_average=load)))
EOF
    echo "  worker overlay-every $overlay rep $rep: $(tail -n1 "$RESULTS")" >&2
    rm -rf "$dir"
    psql "$DATABASE_URL" -qAt -v ON_ERROR_STOP=1 -c "DROP DATABASE $db WITH (FORCE)" >/dev/null
}

for overlay in $OVERLAYS; do
    for rep in $(seq 1 "$REPS"); do
        eval_run "$overlay" "$rep"
        worker_run "$overlay" "$rep"
    done
done
rm -rf "$DATA/eval-out"

# --- table -------------------------------------------------------------------------------------
"$PY" - "$RESULTS" "$DATA/results.md" <<'EOF'
import json
import statistics
import sys

rows = [json.loads(line) for line in open(sys.argv[1])]
med = statistics.median
lines = ['Frames into PostGIS (`Store::write_frames`, one batch after the other, one connection):', '',
         '| batch | frames | insert s | insert frames/s | CPU s client / server | rewrite (upsert) s | '
         'rewrite frames/s | CPU s client / server | load average at start |',
         '|---:|---:|---:|---:|---:|---:|---:|---:|---|']
for r in (r for r in rows if r['kind'] == 'frames'):
    lines.append(f"| {r['batch']:,} | {r['frames']:,} | {r['insert_s']:.2f} | {r['insert_frames_per_s']:,.0f} | "
                 f"{r['insert_client_cpu_s']:.1f} / {r['insert_server_cpu_s']:.1f} | "
                 f"{r['rewrite_s']:.2f} | {r['rewrite_frames_per_s']:,.0f} | "
                 f"{r['rewrite_client_cpu_s']:.1f} / {r['rewrite_server_cpu_s']:.1f} | {r['load_average']} |")
lines += ['', 'The same drive, `roadtruth eval` vs `roadtruth add` + `roadtruth work` (medians; ranges in brackets):', '',
          '| overlay every | runs | frames | eval s | eval frames/s | evaluate job s | evaluate job frames/s | '
          'overhead of the evaluate job | index job s | worker start → done s | overhead | add → done s | '
          'eval CPU s | evaluate job CPU s (overhead) | index job CPU s | postgres CPU s | '
          'eval / worker peak RSS MiB | load averages at start |',
          '|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|']
rng = lambda xs: f"{med(xs):.2f} ({min(xs):.2f}–{max(xs):.2f})"
for overlay in sorted({r['overlay_every'] for r in rows if r['kind'] == 'eval'}, reverse=True):
    ev = [r for r in rows if r['kind'] == 'eval' and r['overlay_every'] == overlay]
    wk = [r for r in rows if r['kind'] == 'worker' and r['overlay_every'] == overlay]
    frames = ev[0]['frames']
    e_s = med(r['wall_s'] for r in ev)
    j_s = med(r['evaluate_job_s'] for r in wk)
    w_s = med(r['worker_to_done_s'] for r in wk)
    e_cpu = med(r['cpu_s'] for r in ev)
    j_cpu = med(r['worker_cpu_evaluate_s'] for r in wk)
    pct = lambda x: f"{(x - e_s) / e_s * 100:+.1f} %"
    lines.append(
        f"| {overlay} | {len(ev)} + {len(wk)} | {frames} | {rng([r['wall_s'] for r in ev])} | {frames / e_s:.1f} | "
        f"{rng([r['evaluate_job_s'] for r in wk])} | {frames / j_s:.1f} | **{pct(j_s)}** | "
        f"{rng([r['index_job_s'] for r in wk])} | {rng([r['worker_to_done_s'] for r in wk])} | {pct(w_s)} | "
        f"{rng([r['add_to_done_s'] for r in wk])} | {e_cpu:.1f} | "
        f"{j_cpu:.1f} ({(j_cpu - e_cpu) / e_cpu * 100:+.1f} %) | "
        f"{med(r['worker_cpu_index_s'] for r in wk):.1f} | {med(r['postgres_cpu_s'] for r in wk):.1f} | "
        f"{max(r['max_rss_kb'] for r in ev) / 1024:.0f} / {max(r['worker_vm_hwm_kb'] for r in wk) / 1024:.0f} | "
        + '; '.join(r['load_average'] for r in sorted(ev + wk, key=lambda r: (r['rep'], r['kind']))) + ' |')
    for r in wk:
        assert r['frame_rows'] == frames and r['frames'] == frames, r
table = '\n'.join(lines)
print(table)
open(sys.argv[2], 'w').write(table + '\n')
EOF
