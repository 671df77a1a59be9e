#!/usr/bin/env python3
"""Reads every message of a recording with `rosbags` and prints one JSON line of throughput.

The reference side of `scripts/bench.sh`: `rosbags.highlevel.AnyReader` over the recording,
`reader.deserialize(raw, conn.msgtype)` for every message, and each PointCloud2's `data` turned
into a typed `(N, 4) float32` array of x, y, z, intensity (a zero-copy view when the point
layout is the packed 16-byte one, as roadtruth's side produces `Vec<PointXyzi>`). Images stay
compressed bytes. Same JSON keys as `bench_read`; MB are 10^6 bytes on disk; the time includes
opening and indexing.

    scripts/bench_rosbags.py PATH
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

XYZI = ('x', 'y', 'z', 'intensity')
FLOAT32 = 7


def size_on_disk(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob('*') if p.is_file())


def xyzi(cloud: object) -> np.ndarray:
    """The cloud's points as an (N, 4) float32 array."""
    n = cloud.width * cloud.height
    offsets = {f.name: f.offset for f in cloud.fields if f.datatype == FLOAT32}
    if cloud.point_step == 16 and [offsets.get(k) for k in XYZI] == [0, 4, 8, 12]:
        return cloud.data.view(np.float32).reshape(n, 4)
    dtype = np.dtype(
        {'names': XYZI, 'formats': ['<f4'] * 4, 'offsets': [offsets[k] for k in XYZI],
         'itemsize': cloud.point_step},
    )
    records = cloud.data[: n * cloud.point_step].view(dtype)
    return np.stack([records[k] for k in XYZI], axis=1)


def main() -> None:
    if len(sys.argv) != 2:
        raise SystemExit('usage: bench_rosbags.py PATH')
    path = Path(sys.argv[1])
    messages = 0
    points = 0
    started = time.perf_counter()
    # The benchmark's MCAP files carry empty schemas: definitions come from this type store.
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            messages += 1
            if conn.msgtype == 'sensor_msgs/msg/PointCloud2':
                points += xyzi(msg).shape[0]
    seconds = time.perf_counter() - started
    size = size_on_disk(path)
    print(json.dumps({
        'reader': 'rosbags',
        'typed': True,
        'path': str(path),
        'bytes': size,
        'messages': messages,
        'seconds': seconds,
        'mb_per_s': size / 1e6 / seconds,
        'msgs_per_s': messages / seconds,
        'points': points,
    }))


if __name__ == '__main__':
    main()
