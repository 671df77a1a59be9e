#!/usr/bin/env bash
# `make run`: what roadtruth reads (`roadtruth inspect` on the real recordings in ../shared/data)
# and what it measures: a short synthetic drive simulated, inspected and evaluated, and ESPNet on KITTI.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/roadtruth
[ -x "$bin" ] || cargo build --release --locked --workspace --bin roadtruth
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
  echo "../shared/data is absent: skipping the real recordings (set ROADTRUTH_SHARED_DATA to show them)."
fi
mkdir -p target/demo
printf '\n$ roadtruth simulate --out target/demo/drive.mcap --seconds 10 --seed 1\n'
"$bin" simulate --out target/demo/drive.mcap --seconds 10 --seed 1
printf '\n$ roadtruth inspect target/demo/drive.mcap\n'
"$bin" inspect target/demo/drive.mcap
for model in truth shadow_blind; do
  printf '\n$ roadtruth eval target/demo/drive.mcap --model label-topic:/segmentation/%s --out target/demo/eval-%s\n' "$model" "$model"
  "$bin" eval target/demo/drive.mcap --model "label-topic:/segmentation/$model" --out "target/demo/eval-$model"
done
if [ -d "$data/kitti/raw/2011_09_26_drive_0052_sync" ]; then
  printf '\n$ roadtruth eval %s --model onnx:models/espnet_p2_q8.toml --out target/demo/eval-kitti-espnet\n' "$data/kitti/raw/2011_09_26_drive_0052_sync"
  "$bin" eval "$data/kitti/raw/2011_09_26_drive_0052_sync" --model onnx:models/espnet_p2_q8.toml \
    --out target/demo/eval-kitti-espnet || echo "(ONNX Runtime missing? run make setup)"
fi
echo
echo "Results (frames.csv, frames.geojson, summary.json, overlays/*.jpg) are in target/demo/eval-*."
