#!/usr/bin/env bash
# Bakes examples/batch/jobs.json as N parallel shards on one machine with
# xargs -P: every shard takes a deterministic, balanced subset of the assets,
# so together they cover every asset exactly once.
#   usage: examples/batch/xargs.sh HAZE_BAKE OUT_DIR [N]
set -euo pipefail
bake=${1:?path of haze-bake}
out=${2:?output folder}
shards=${3:-3}
here=$(cd "$(dirname "$0")" && pwd)
threads=$(( $(nproc) / shards )); [ "$threads" -ge 1 ] || threads=1
seq 0 $((shards - 1)) | xargs -P "$shards" -I{} \
  "$bake" --manifest "$here/jobs.json" -o "$out" --shard {}/"$shards" --threads "$threads" -q
