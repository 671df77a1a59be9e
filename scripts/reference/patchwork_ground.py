#!/usr/bin/env python3
"""Labels KITTI Velodyne scans ground / not ground with Patchwork++ (`pypatchworkpp`).

An independent reference for roadtruth's lidar road labels: Patchwork++ (Lee, Lim, Myung,
"Patchwork++: Fast and Robust Ground Segmentation Solving Partial Under-Segmentation Using 3D
Point Cloud", IROS 2022) is a published ground segmenter, so "road is a subset of ground" can be
checked against something roadtruth did not write. See docs/reference-patchwork.md.

For every `SCAN.bin` (N x 4 little-endian float32: x, y, z, reflectance; velodyne frame) this
writes `DIR/<stem>.ground.u8`, N bytes in the input point order, 1 = ground, 0 = not ground, and
prints one JSON line {stem, points, ground, nonground, seconds} on stdout (`seconds`: the
`estimateGround` call alone). With `--fov-stats` the line also says how many ground points fall
inside the image_02 field of view (KITTI devkit projection, calibration next to the drive).

By default one Patchwork++ instance runs over the scans in the order given, as the method is
published (its elevation/flatness thresholds and sensor height adapt from frame to frame), so
give consecutive frames in time order. `--independent` gives every scan a fresh instance.
The parameters are the package's KITTI defaults except one (see `kitti_parameters`);
`--package-defaults` uses them unchanged.

    scripts/reference/patchwork_ground.py --in A.bin --in B.bin --out DIR [--fov-stats]
    scripts/reference/patchwork_ground.py --list scans.txt --out DIR
"""

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

# KITTI HDL-64E, image_02 rectified size (calib_cam_to_cam.txt S_rect_02).
IMAGE_WIDTH = 1242
IMAGE_HEIGHT = 375


class InputError(Exception):
    """An input file is missing or malformed; the message names it."""


def kitti_parameters(pypatchworkpp, package_defaults: bool):
    """Patchwork++ parameters for KITTI's HDL-64E.

    The package defaults (the authors tuned them on SemanticKITTI), set explicitly so the choice
    is visible here and a future default change cannot alter the reference silently, with one
    exception unless `package_defaults`: reflected-noise removal (RNR) drops every point on a
    downward ray more than 0.8 m below the ground whatever its intensity. Drive 0052 has
    multipath reflections at z = -4.9 m with reflectance 0.3-0.8 (above the default 0.2 cut);
    as plane-fit seeds they tilt the patch 8-13 m ahead and its ~1000 road points per scan
    become "not ground". A point 0.8 m below the road cannot be ground.
    """
    p = pypatchworkpp.Parameters()
    p.verbose = False
    p.sensor_height = 1.723  # m above the ground; KITTI's Velodyne is mounted at ~1.73 m
    p.min_range = 2.7  # m; points nearer are the ego car and are labelled not ground
    p.max_range = 80.0  # m; points farther are labelled not ground
    p.num_iter = 3
    p.num_lpr = 20
    p.num_min_pts = 10
    p.num_zones = 4
    p.num_rings_each_zone = [2, 4, 4, 4]
    p.num_sectors_each_zone = [16, 32, 54, 32]
    p.num_rings_of_interest = 4
    p.th_seeds = 0.125
    p.th_dist = 0.125
    p.th_seeds_v = 0.25
    p.th_dist_v = 0.1
    p.uprightness_thr = 0.707
    p.adaptive_seed_selection_margin = -1.2
    p.elevation_thr = [0.0, 0.0, 0.0, 0.0]
    p.flatness_thr = [0.0, 0.0, 0.0, 0.0]
    p.max_elevation_storage = 1000
    p.max_flatness_storage = 1000
    p.enable_RNR = True
    p.RNR_ver_angle_thr = -15.0  # deg
    # KITTI reflectance is in [0, 1]; the package default is 0.2.
    p.RNR_intensity_thr = 0.2 if package_defaults else math.inf
    p.enable_RVPF = True
    p.enable_TGR = True
    return p


def read_scan(path: Path) -> np.ndarray:
    """The scan as an (N, 4) float32 array."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(f'{path}: cannot read: {e}') from e
    if len(raw) % 16 != 0:
        raise InputError(f'{path}: {len(raw)} bytes is not a multiple of 16 (x, y, z, r float32)')
    return np.frombuffer(raw, dtype='<f4').reshape(-1, 4).astype(np.float32)


def ground_labels(pp, points: np.ndarray, path: Path) -> tuple[np.ndarray, float]:
    """Runs Patchwork++ on one scan; returns (labels in input order, seconds)."""
    start = time.perf_counter()
    pp.estimateGround(points)
    seconds = time.perf_counter() - start

    ground_idx = np.asarray(pp.getGroundIndices(), dtype=np.int64).ravel()
    nonground_idx = np.asarray(pp.getNongroundIndices(), dtype=np.int64).ravel()
    n = len(points)
    # Every input point must come back exactly once, else a label would be invented.
    counts = np.bincount(np.concatenate([ground_idx, nonground_idx]), minlength=n)
    if len(counts) != n or not np.all(counts == 1):
        missing = int(np.sum(counts[:n] == 0))
        raise RuntimeError(
            f'{path}: Patchwork++ returned {len(ground_idx)} ground + {len(nonground_idx)} '
            f'non-ground indices for {n} points ({missing} points missing or duplicated)')
    # The indices must name the rows whose coordinates were returned.
    for name, idx, xyz in (('ground', ground_idx, pp.getGround()),
                           ('non-ground', nonground_idx, pp.getNonground())):
        if not np.array_equal(points[idx, :3], np.asarray(xyz), equal_nan=True):
            raise RuntimeError(f'{path}: Patchwork++ {name} coordinates differ from the input '
                               'rows at the returned indices')
    labels = np.zeros(n, dtype=np.uint8)
    labels[ground_idx] = 1
    return labels, seconds


def read_calib_file(path: Path) -> dict[str, np.ndarray]:
    values = {}
    for line in path.read_text().splitlines():
        key, sep, rest = line.partition(':')
        if not sep:
            continue
        try:
            values[key.strip()] = np.array([float(v) for v in rest.split()])
        except ValueError:
            continue  # calib_time is a date, not numbers
    return values


def find_calib(scan: Path, name: str) -> Path:
    # KITTI raw: DRIVE/velodyne_points/data/X.bin; calib files in DRIVE or its parent (the day).
    parents = scan.resolve().parents
    if len(parents) < 3:
        raise InputError(f'{scan}: not inside DRIVE/velodyne_points/data/')
    drive = parents[2]
    for d in (drive, drive.parent):
        if (d / name).is_file():
            return d / name
    raise InputError(f'{scan}: no {name} in {drive} or {drive.parent}')


def velo_to_image(scan: Path) -> np.ndarray:
    """3 x 4 matrix P_rect_02 . R_rect_00 . [R|T]_velo_to_cam (KITTI devkit convention)."""
    cam = read_calib_file(find_calib(scan, 'calib_cam_to_cam.txt'))
    velo = read_calib_file(find_calib(scan, 'calib_velo_to_cam.txt'))
    try:
        p_rect = cam['P_rect_02'].reshape(3, 4)
        r_rect = np.eye(4)
        r_rect[:3, :3] = cam['R_rect_00'].reshape(3, 3)
        rt = np.eye(4)
        rt[:3, :3] = velo['R'].reshape(3, 3)
        rt[:3, 3] = velo['T'].reshape(3)
    except (KeyError, ValueError) as e:
        raise InputError(f'{scan}: calibration lacks or mis-sizes a field: {e}') from e
    return p_rect @ r_rect @ rt


def in_image(points: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Mask of points in front of camera 2 that project inside the image."""
    xyz1 = np.hstack([points[:, :3].astype(np.float64), np.ones((len(points), 1))])
    uvw = xyz1 @ p.T
    front = uvw[:, 2] > 0
    with np.errstate(divide='ignore', invalid='ignore'):
        u = uvw[:, 0] / uvw[:, 2]
        v = uvw[:, 1] / uvw[:, 2]
    return front & (u >= 0) & (u < IMAGE_WIDTH) & (v >= 0) & (v < IMAGE_HEIGHT)


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--in', dest='inputs', action='append', default=[], type=Path,
                    help='a KITTI .bin scan (repeatable)')
    ap.add_argument('--list', type=Path, help='file with one .bin path per line')
    ap.add_argument('--out', required=True, type=Path, help='directory for <stem>.ground.u8')
    ap.add_argument('--independent', action='store_true',
                    help='a fresh Patchwork++ per scan instead of one over the sequence')
    ap.add_argument('--package-defaults', action='store_true',
                    help="pypatchworkpp's own defaults (reflected-noise cut at intensity 0.2)")
    ap.add_argument('--fov-stats', action='store_true',
                    help='also count ground points inside the image_02 field of view')
    return ap.parse_args(argv)


def main(argv) -> int:
    args = parse_args(argv)
    # The C++ library writes to fd 1 (e.g. "INITIALIZATION COMPLETE"); keep stdout for JSON.
    sys.stdout.flush()
    json_out = os.fdopen(os.dup(1), 'w')
    os.dup2(2, 1)

    scans = list(args.inputs)
    try:
        if args.list:
            scans += [Path(s) for s in args.list.read_text().splitlines() if s.strip()]
    except OSError as e:
        print(f'error: {args.list}: cannot read: {e}', file=sys.stderr)
        return 2
    if not scans:
        print('error: no scans given (--in or --list)', file=sys.stderr)
        return 2
    stems = [s.stem for s in scans]
    if len(set(stems)) != len(stems):
        print('error: two scans share a file stem; their outputs would overwrite each other',
              file=sys.stderr)
        return 2

    try:
        import pypatchworkpp
    except ImportError as e:
        print(f'error: pypatchworkpp is not installed: {e}', file=sys.stderr)
        return 3

    args.out.mkdir(parents=True, exist_ok=True)
    params = kitti_parameters(pypatchworkpp, args.package_defaults)
    pp = None
    try:
        for scan in scans:
            points = read_scan(scan)
            if pp is None or args.independent:
                pp = pypatchworkpp.patchworkpp(params)
            labels, seconds = ground_labels(pp, points, scan)
            (args.out / f'{scan.stem}.ground.u8').write_bytes(labels.tobytes())
            ground = int(labels.sum())
            record = {'stem': scan.stem, 'points': len(points), 'ground': ground,
                      'nonground': len(points) - ground, 'seconds': round(seconds, 6)}
            if args.fov_stats:
                fov = in_image(points, velo_to_image(scan))
                in_fov = int(np.sum(fov & (labels == 1)))
                record.update({
                    'fov_points': int(fov.sum()),
                    'ground_in_fov': in_fov,
                    'ground_in_fov_fraction': round(in_fov / ground, 6) if ground else None,
                    'fov_ground_fraction': round(in_fov / int(fov.sum()), 6) if fov.any() else None,
                })
            print(json.dumps(record), file=json_out, flush=True)
    except InputError as e:
        print(f'error: {e}', file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f'error: {e}', file=sys.stderr)
        return 3
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
