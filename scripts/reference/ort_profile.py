#!/usr/bin/env python3
"""Where ONNX Runtime's time goes in one model, by operator type and by node.

Runs MODEL on a random input of its declared shape (dynamic axes taken as 1) RUNS times with
ONNX Runtime's profiler on, then prints each operator type's share of the kernels' time, its
nodes per run, output elements per run and ns per output element, and the slowest nodes. Used
for BENCHMARKS.md (issue 24: ESPNet's PRelu at 2.16 ns an element against 0.5-0.8 for Add,
BatchNormalization and Concat).

    .venv/bin/python scripts/reference/ort_profile.py MODEL.onnx [--threads 1] [--runs 6]
"""

import argparse
import collections
import json
import math
import os
import tempfile

import numpy as np
import onnxruntime as ort


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        so = ort.SessionOptions()
        so.enable_profiling = True
        so.profile_file_prefix = os.path.join(tmp, "profile")
        so.intra_op_num_threads = args.threads
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        s = ort.InferenceSession(args.model, so, providers=["CPUExecutionProvider"])
        inp = s.get_inputs()[0]
        shape = [d if isinstance(d, int) and d > 0 else 1 for d in inp.shape]
        x = (np.random.default_rng(0).random(shape, dtype=np.float32) * 0.01).astype(np.float32)
        for _ in range(args.runs):
            s.run(None, {inp.name: x})
        with open(s.end_profiling()) as f:
            events = json.load(f)
    time_us = collections.Counter()
    elements = collections.Counter()
    nodes = collections.Counter()
    by_node = collections.Counter()
    op_of = {}
    for e in events:
        if e.get("cat") != "Node" or not e["name"].endswith("_kernel_time"):
            continue
        a = e["args"]
        op = a["op_name"]
        out = sum(math.prod(list(d.values())[0]) for d in a.get("output_type_shape", []))
        time_us[op] += e["dur"]
        elements[op] += out
        nodes[op] += 1
        by_node[e["name"][: -len("_kernel_time")]] += e["dur"]
        op_of[e["name"][: -len("_kernel_time")]] = op
    total = sum(time_us.values())
    print(f"{total / args.runs / 1000:.1f} ms of kernels per run ({args.threads} thread(s))")
    print(f"{'operator':22s} {'share':>6s} {'nodes':>6s} {'Melem':>8s} {'ns/elem':>8s}")
    for op, t in time_us.most_common():
        per = t * 1000 / elements[op] if elements[op] else float("nan")
        print(
            f"{op:22s} {100 * t / total:5.1f}% {nodes[op] / args.runs:6.0f} "
            f"{elements[op] / args.runs / 1e6:8.1f} {per:8.2f}"
        )
    print()
    for name, t in by_node.most_common(args.top):
        print(f"{100 * t / total:5.1f}%  {op_of[name]:18s} {name}")


if __name__ == "__main__":
    main()
