#!/usr/bin/env python3
"""Independent reference for roadtruth's ONNX segmentation: Python onnxruntime + numpy running the
same manifest (read with tomllib), written from the manifest format in models/README.md and the
ESPNet MANIFEST.md, not from the Rust code.

  espnet_reference.py MANIFEST --out DIR IMAGE...   road masks (0 not road, 1 road, 255 ignored) at
                                                    each image's size, DIR/<stem>.mask.png, and
                                                    DIR/summary.json
  espnet_reference.py MANIFEST --golden R,G,B [--pixel ROW,COL ...]
                                                    a constant-colour image at the input size:
                                                    input values, logits, argmax histogram, road
                                                    fraction of the bottom half, as JSON
"""
import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import onnxruntime as ort
from PIL import Image


def load_manifest(path):
    path = Path(path)
    with open(path, "rb") as f:
        m = tomllib.load(f)
    onnx = Path(m["onnx"])
    if not onnx.is_absolute():
        onnx = path.parent / onnx
    m["onnx"] = str(onnx)
    return m


def steps_of(inp):
    """[(op, float32[3])] in order."""
    out = []
    for t in inp.get("normalize", []):
        ((op, v),) = t.items()
        k = np.array(v if isinstance(v, list) else [v] * 3, dtype=np.float32)
        out.append((op, k))
    return out


def axis_taps(src, dst, method):
    d = np.arange(dst, dtype=np.float64)
    scale = src / dst
    if method == "nearest":
        i = np.minimum(np.floor((d + 0.5) * scale).astype(np.int64), src - 1)
        return i, i, np.zeros(dst, dtype=np.float32)
    s = np.maximum((d + 0.5) * scale - 0.5, 0.0)  # OpenCV INTER_LINEAR, half-pixel centres
    i0 = np.floor(s).astype(np.int64)
    edge = i0 >= src - 1
    i0 = np.where(edge, src - 1, i0)
    i1 = np.where(edge, src - 1, i0 + 1)
    w = np.where(edge, 0.0, s - i0).astype(np.float32)
    return i0, i1, w


def preprocess(rgb, m):
    """HxWx3 uint8 RGB -> CHW or HWC float32 tensor (no batch axis)."""
    inp = m["input"]
    h, w = rgb.shape[:2]
    order = [2, 1, 0] if inp["channel_order"] == "BGR" else [0, 1, 2]
    img = rgb[:, :, order].astype(np.float32)
    x0, x1, wx = axis_taps(w, inp["width"], inp["resize"])
    y0, y1, wy = axis_taps(h, inp["height"], inp["resize"])
    wx = wx[None, :, None]
    wy = wy[:, None, None]
    top = img[y0][:, x0] * (1 - wx) + img[y0][:, x1] * wx
    bot = img[y1][:, x0] * (1 - wx) + img[y1][:, x1] * wx
    x = (top * (1 - wy) + bot * wy).astype(np.float32)
    for op, k in steps_of(inp):
        if op == "subtract":
            x = x - k
        elif op == "add":
            x = x + k
        elif op == "multiply":
            x = x * k
        elif op == "divide":
            x = x / k
        else:
            raise SystemExit(f"unknown step {op}")
    x = x.astype(np.float32)
    if inp["layout"] == "NCHW":
        x = np.ascontiguousarray(x.transpose(2, 0, 1))
    return x


def session(m, threads):
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(m["onnx"], so, providers=["CPUExecutionProvider"])


def run(sess, m, tensor):
    out = sess.run([m["output"]["name"]], {m["input"]["name"]: tensor[None]})[0]
    return out


def class_map(out, m):
    o = m["output"]
    if o["kind"] == "logits":
        axis = 1 if o.get("layout", "NCHW") == "NCHW" else 3
        return np.argmax(out, axis=axis)[0]
    ids = out[0]
    return ids.reshape(ids.shape[-2:]) if ids.ndim == 3 and ids.shape[0] == 1 else ids.squeeze()


def to_mask(ids, m, w, h):
    o = m["output"]
    oh, ow = ids.shape
    ys = np.minimum(np.floor((np.arange(h, dtype=np.float64) + 0.5) * oh / h).astype(np.int64), oh - 1)
    xs = np.minimum(np.floor((np.arange(w, dtype=np.float64) + 0.5) * ow / w).astype(np.int64), ow - 1)
    full = ids[ys][:, xs]
    mask = np.zeros((h, w), dtype=np.uint8)
    mask[np.isin(full, o.get("ignore_ids", []))] = 255
    mask[np.isin(full, o["road_ids"])] = 1
    return mask


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("manifest")
    ap.add_argument("images", nargs="*")
    ap.add_argument("--out")
    ap.add_argument("--golden")
    ap.add_argument("--pixel", action="append", default=[])
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_intermixed_args()
    m = load_manifest(a.manifest)
    sess = session(m, a.threads)
    road = m["output"]["road_ids"]
    if a.golden:
        rgb = np.array([int(v) for v in a.golden.split(",")], dtype=np.uint8)
        img = np.broadcast_to(rgb, (m["input"]["height"], m["input"]["width"], 3))
        t = preprocess(np.ascontiguousarray(img), m)
        out = run(sess, m, t)
        ids = class_map(out, m)
        vals = [float(t[c, 0, 0]) if m["input"]["layout"] == "NCHW" else float(t[0, 0, c]) for c in range(3)]
        logits = []
        for p in a.pixel:
            r, c = (int(v) for v in p.split(","))
            logits.append({"row": r, "col": c, "values": [round(float(v), 4) for v in out[0, :, r, c]]})
        hist = np.bincount(ids.ravel())
        half = ids[ids.shape[0] // 2:]
        print(json.dumps({
            "onnxruntime": ort.__version__,
            "input_values": vals,
            "logits": logits,
            "argmax_histogram": [[int(k), int(n)] for k, n in enumerate(hist) if n],
            "road_fraction_bottom_half": float(np.isin(half, road).mean()),
        }, indent=1))
        return
    if not a.out:
        sys.exit("--out DIR is needed with images")
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = []
    for path in a.images:
        rgb = np.asarray(Image.open(path).convert("RGB"))
        t0 = time.perf_counter()
        t = preprocess(rgb, m)
        out = run(sess, m, t)
        ids = class_map(out, m)
        mask = to_mask(ids, m, rgb.shape[1], rgb.shape[0])
        ms = (time.perf_counter() - t0) * 1e3
        Image.fromarray(mask).save(out_dir / (Path(path).stem + ".mask.png"))
        summary.append({"image": path, "road_fraction": float((mask == 1).mean()),
                        "input_shape": [1, *t.shape], "output_shape": list(out.shape), "ms": ms})
    (out_dir / "summary.json").write_text(json.dumps({"onnxruntime": ort.__version__, "images": summary}, indent=1))


if __name__ == "__main__":
    main()
