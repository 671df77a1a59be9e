#!/usr/bin/env python3
"""Python counterpart of crates/segmentation/examples/bench_onnx.rs: onnxruntime with the same
thread count on the same images, numpy preprocessing (espnet_reference.py) and argmax + mask
included; images decoded once up front. Prints one JSON line.

  espnet_bench.py MANIFEST [--threads 2] [--passes 2] IMAGE...
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))
import espnet_reference as ref  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("manifest")
    ap.add_argument("images", nargs="+")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--passes", type=int, default=2)
    a = ap.parse_intermixed_args()
    m = ref.load_manifest(a.manifest)
    sess = ref.session(m, a.threads)
    imgs = [np.asarray(Image.open(p).convert("RGB")) for p in a.images]

    def one(rgb):
        t0 = time.perf_counter()
        t = ref.preprocess(rgb, m)
        t1 = time.perf_counter()
        out = ref.run(sess, m, t)
        t2 = time.perf_counter()
        ref.to_mask(ref.class_map(out, m), m, rgb.shape[1], rgb.shape[0])
        return t1 - t0, t2 - t1, time.perf_counter() - t2

    for rgb in imgs[:2]:
        one(rgb)
    pre = inf = post = 0.0
    start = time.perf_counter()
    for _ in range(a.passes):
        for rgb in imgs:
            p, i, q = one(rgb)
            pre, inf, post = pre + p, inf + i, post + q
    secs = time.perf_counter() - start
    n = a.passes * len(imgs)
    print(json.dumps({"side": "python", "images": n, "images_per_s": round(n / secs, 4),
                      "ms_per_image": round(1e3 * secs / n, 1), "preprocess_ms": round(1e3 * pre / n, 1),
                      "inference_ms": round(1e3 * inf / n, 1), "postprocess_ms": round(1e3 * post / n, 1)}))


if __name__ == "__main__":
    main()
