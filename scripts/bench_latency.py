#!/usr/bin/env python3
"""Closed-loop latency of region statistics with a moving polygon, timed per request on the
monotonic clock: a check on wrk's figures. N connections (keep-alive HTTP/1.1 on asyncio, one
process, no threads) each send the next request as soon as the previous answer is read; the
polygon of every request is moved at random as scripts/bench_api_lua.py moves it for wrk.

Prints one JSON line: requests, requests/s, p50/p99/max (ms, nearest-rank over every request),
and `busy_share`, the summed latencies over connections × duration. In a closed loop a
connection has at most one request in flight, so busy_share cannot exceed 1: a figure above it
means the latencies were mis-measured.

    scripts/bench_latency.py TARGETS_JSON [--connections 16] [--duration 10] [--seed 1] [--kept] [--row LABEL]
"""
import argparse
import asyncio
import json
import random
import time
import urllib.parse


def bodies(spec, rnd, kept):
    if kept:
        body = json.dumps(spec["stats_body"]).encode()
        while True:
            yield body
    ring = spec["stats_body"]["polygon"]["coordinates"][0]
    lons = [p[0] for p in ring]
    lats = [p[1] for p in ring]
    w, e, s, n = min(lons), max(lons), min(lats), max(lats)
    evaluations = spec["stats_body"]["evaluations"]
    while True:
        dx = (rnd.random() - 0.5) * (e - w) / 5.0
        dy = (rnd.random() - 0.5) * (n - s) / 5.0
        x0, x1, y0, y1 = w + dx, e + dx, s + dy, n + dy
        polygon = {"type": "Polygon",
                   "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]}
        yield json.dumps({"polygon": polygon, "evaluations": evaluations}).encode()


async def read_response(reader):
    head = await reader.readuntil(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    length = None
    for line in lines[1:]:
        name, _, value = line.partition(":")
        if name.strip().lower() == "content-length":
            length = int(value.strip())
    if length is None:
        raise RuntimeError(f"no Content-Length in the answer: {lines[0]}")
    await reader.readexactly(length)
    return status


async def connection(url, token, gen, deadline, latencies, statuses):
    reader, writer = await asyncio.open_connection(url.hostname, url.port)
    path = url.path
    try:
        while time.perf_counter() < deadline:
            body = next(gen)
            request = (
                f"POST {path} HTTP/1.1\r\nHost: {url.netloc}\r\n"
                f"Authorization: Bearer {token}\r\nContent-Type: application/json\r\n"
                f"Content-Length: {len(body)}\r\n\r\n"
            ).encode() + body
            start = time.perf_counter()
            writer.write(request)
            await writer.drain()
            status = await read_response(reader)
            latencies.append(time.perf_counter() - start)
            statuses[status] = statuses.get(status, 0) + 1
    finally:
        writer.close()


async def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets")
    parser.add_argument("--connections", type=int, default=16)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--kept", action="store_true",
                        help="the same polygon every request (the kept answer), not a moving one")
    parser.add_argument("--row", metavar="LABEL",
                        help="print a row of scripts/bench_stats_cpu.sh's table instead of JSON")
    parser.add_argument("--ab", action="store_true",
                        help="with --row: in scripts/bench_api_ab.sh's columns")
    args = parser.parse_args()
    spec = json.load(open(args.targets))
    url = urllib.parse.urlsplit(spec["base"] + "/api/v1/regions/stats")
    gen = bodies(spec, random.Random(args.seed), args.kept)
    latencies, statuses = [], {}
    started = time.perf_counter()
    deadline = started + args.duration
    await asyncio.gather(*(connection(url, spec["token"], gen, deadline, latencies, statuses)
                           for _ in range(args.connections)))
    wall = time.perf_counter() - started
    ordered = sorted(latencies)

    def rank(q):
        return ordered[min(len(ordered) - 1, max(0, int(q * len(ordered) + 0.999999) - 1))]

    result = {
        "connections": args.connections,
        "requests": len(ordered),
        "requests_per_s": round(len(ordered) / wall, 1),
        "p50_ms": round(rank(0.5) * 1e3, 2),
        "p99_ms": round(rank(0.99) * 1e3, 2),
        "max_ms": round(ordered[-1] * 1e3, 2),
        "busy_share": round(sum(ordered) / (args.connections * wall), 3),
        "statuses": statuses,
    }
    if args.row is None:
        print(json.dumps(result))
        return
    bad = sum(n for status, n in statuses.items() if not 200 <= status < 300)
    if args.ab:
        # scripts/bench_api_ab.sh's columns: round | binary | request | requests/s | p50 | p99 | non-2xx
        print(f"| {args.row} (monotonic, busy share {result['busy_share']:.2f}) | "
              f"{result['requests_per_s']} | {result['p50_ms']}ms | {result['p99_ms']}ms | {bad} |")
        return
    print(f"| {args.row}, monotonic | {args.connections} | | {result['requests_per_s']} | "
          f"{result['p50_ms']}ms | {result['p99_ms']}ms | | | {bad} | {result['busy_share']:.2f} |")


if __name__ == "__main__":
    asyncio.run(main())
