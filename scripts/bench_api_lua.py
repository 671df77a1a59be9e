#!/usr/bin/env python3
"""The wrk scripts of the region-statistics benchmarks (scripts/bench_api_ab.sh,
scripts/bench_stats_cpu.sh): from bench_api's targets file, the kept polygon's (the same body
every request) and the moving polygon's (moved at random on every request, seeded per wrk
thread and per run by WRK_SEED: threads or rounds seeded alike would ask for polygons asked
before, served from the statistics cache).

    scripts/bench_api_lua.py TARGETS_JSON KEPT_LUA MOVING_LUA
"""
import json, sys
spec = json.load(open(sys.argv[1]))
body = json.dumps(spec["stats_body"])
head = ('wrk.method = "POST"\nwrk.headers["Content-Type"] = "application/json"\n'
        f'wrk.headers["Authorization"] = "Bearer {spec["token"]}"\n')
escaped = body.replace("\\", "\\\\").replace('"', '\\"')
open(sys.argv[2], "w").write(head + f'wrk.body = "{escaped}"\n')
ring = spec["stats_body"]["polygon"]["coordinates"][0]
lons = [p[0] for p in ring]; lats = [p[1] for p in ring]
w, e, s, n = min(lons), max(lons), min(lats), max(lats)
ev = json.dumps(spec["stats_body"]["evaluations"])
# A seed per wrk thread and per run (WRK_SEED, set by the loop below): threads or rounds
# seeded alike would ask for polygons asked before, served from the statistics cache.
open(sys.argv[3], "w").write(head + f"""local threads = 0
setup = function(thread) thread:set("tid", threads); threads = threads + 1 end
init = function(args) math.randomseed(tonumber(os.getenv("WRK_SEED") or "7") * 100 + tid) end
request = function()
  local dx = (math.random() - 0.5) * {(e - w) / 5.0!r}
  local dy = (math.random() - 0.5) * {(n - s) / 5.0!r}
  local w, e, s, n = {w!r} + dx, {e!r} + dx, {s!r} + dy, {n!r} + dy
  local body = string.format('{{"polygon":{{"type":"Polygon","coordinates":[[[%.9f,%.9f],[%.9f,%.9f],[%.9f,%.9f],[%.9f,%.9f],[%.9f,%.9f]]]}},"evaluations":%s}}',
    w, s, e, s, e, n, w, n, w, s, '{ev}')
  return wrk.format(nil, nil, nil, body)
end
""")
