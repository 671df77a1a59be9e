#!/usr/bin/env bash
# Runs every cargo-fuzz target for FUZZ_SECONDS (default 600) each, JOBS at a time (default 2),
# with a memory cap so an allocation larger than the input justifies is a finding. Seeds come
# from small recordings the project writes itself (`fuzz_seeds` example). Needs a nightly
# toolchain (rustup) and cargo-fuzz. The targets are built once, then the built binaries run,
# so editing sources during a run changes nothing.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${FUZZ_SECONDS:-600}"
jobs="${JOBS:-2}"
targets="${TARGETS:-ros1_bag mcap db3 rosbag2_metadata kitti messages}"
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
mkdir -p fuzz/corpus fuzz/logs
cargo run -q --release -p roadtruth-recording --example fuzz_seeds -- fuzz/corpus
(cd fuzz && cargo +nightly fuzz build -O)
bin="$(pwd)/fuzz/target/x86_64-unknown-linux-gnu/release"
run() {
  local t="$1"
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  if "$bin/$t" "fuzz/corpus/$t" -artifact_prefix="fuzz/artifacts/$t/" \
      -max_total_time="$secs" -max_len=65536 -malloc_limit_mb=512 -rss_limit_mb=1536 -timeout=20 \
      -print_final_stats=1 >"fuzz/logs/$t.log" 2>&1; then
    echo "$t: no finding in ${secs}s"
  else
    echo "$t: FINDING (see fuzz/logs/$t.log and fuzz/artifacts/$t)"
  fi
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb|stat::new_units_added" "fuzz/logs/$t.log" \
    | sed "s/^/  $t /" || true
}
export -f run; export secs bin
printf '%s\n' $targets | xargs -P "$jobs" -I{} bash -c 'run {}'
