#!/usr/bin/env bash
# `make run`: until the full demo exists, show what roadtruth reads: `roadtruth inspect` on the
# real recordings in ../shared/data, or on a KITTI-style folder the script writes itself.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/roadtruth
[ -x "$bin" ] || cargo build --release --locked --bin roadtruth
data="${ROADTRUTH_SHARED_DATA:-../shared/data}"
if [ -d "$data/bags" ]; then
  for rec in "$data/bags/kitti_2011_09_26_0052_ros1_bz2.bag" \
             "$data/bags/kitti_2011_09_26_0052_mcap" \
             "$data/kitti/raw/2011_09_26_drive_0052_sync" \
             "$data/thirdparty/nebula_vlp16/1673400471837873222"; do
    [ -e "$rec" ] || continue
    printf '\n$ roadtruth inspect %s\n' "$rec"
    "$bin" inspect "$rec" --velodyne-calibration "$data/thirdparty/nebula_vlp16/VLP16.yaml" || true
  done
else
  echo "../shared/data is absent: nothing real to inspect. Point ROADTRUTH_SHARED_DATA at it." >&2
  exit 2
fi
