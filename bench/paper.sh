#!/usr/bin/env bash
# Reproduces the performance table of the README: builds haze-bench (Release)
# and runs the paper's configuration on examples/table plus the scaling
# sweeps. Output: OUT/table.md (also printed), OUT/results.json, OUT/*.svg.
#
#   bash bench/paper.sh [OUT] [extra haze-bench options, e.g. --quick or -j 2]
#
# Environment: BUILD_DIR (default build/bench), JOBS (build jobs, default nproc).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/bench}"
shift || true
BUILD_DIR="${BUILD_DIR:-build/bench}"
JOBS="${JOBS:-$(nproc)}"
start=$(date +%s)
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DHAZE_BUILD_TESTS=OFF -DHAZE_BUILD_BENCH=ON >/dev/null
ninja -C "$BUILD_DIR" -j "$JOBS" haze-bench haze_bench >/dev/null
echo "paper.sh: built in $(( $(date +%s) - start )) s; machine: $(nproc) CPUs, $(lscpu | sed -n 's/^Model name: *//p'), load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
"$BUILD_DIR/bench/haze-bench" examples/table/scene.gltf -o "$OUT" "$@"
echo "paper.sh: done in $(( $(date +%s) - start )) s; see $OUT/table.md" >&2
