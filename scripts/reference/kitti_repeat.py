#!/usr/bin/env python3
"""Makes a longer KITTI raw drive out of a short excerpt, for benchmarks: the excerpt's frames
repeated (symlinked, not copied) to N frames at 10 Hz, with the OXTS track carried on from where
each repetition ends (each repetition moved by the excerpt's own displacement per frame), so the
vehicle keeps driving forward and every frame stays scoreable. Calibration files are linked.

    scripts/reference/kitti_repeat.py SRC_DRIVE_FOLDER DST_FOLDER N
"""

import datetime
import os
import sys
from pathlib import Path


def main() -> None:
    src, dst, n = Path(sys.argv[1]).resolve(), Path(sys.argv[2]), int(sys.argv[3])
    frames = sorted(p.stem for p in (src / "image_02" / "data").glob("*.png"))
    oxts = [(src / "oxts" / "data" / f"{f}.txt").read_text().split() for f in frames]
    stamps = (src / "oxts" / "timestamps.txt").read_text().split("\n")[: len(frames)]
    k = len(frames)
    # Displacement per frame (lat, lon, alt) from the excerpt's first to its last frame.
    step = [(float(oxts[-1][i]) - float(oxts[0][i])) / (k - 1) for i in range(3)]
    for sub in ("image_02/data", "velodyne_points/data", "oxts/data"):
        (dst / sub).mkdir(parents=True, exist_ok=True)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt", "calib_imu_to_velo.txt"):
        target = dst / name
        if not target.exists():
            os.symlink(src / name, target)
    (dst / "oxts" / "dataformat.txt").write_text((src / "oxts" / "dataformat.txt").read_text())
    t0 = datetime.datetime.strptime(stamps[0][:26], "%Y-%m-%d %H:%M:%S.%f")
    lines = []
    for j in range(n):
        f = frames[j % k]
        out = f"{j:010d}"
        for sub, ext in (("image_02/data", "png"), ("velodyne_points/data", "bin")):
            link = dst / sub / f"{out}.{ext}"
            if not link.exists():
                os.symlink(src / sub / f"{f}.{ext}", link)
        values = list(oxts[j % k])
        shift = (j // k) * k
        for i in range(3):
            values[i] = repr(float(values[i]) + shift * step[i])
        (dst / "oxts" / "data" / f"{out}.txt").write_text(" ".join(values) + "\n")
        t = t0 + datetime.timedelta(seconds=0.1 * j)
        lines.append(t.strftime("%Y-%m-%d %H:%M:%S.%f") + "000")
    (dst / "oxts" / "timestamps.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
