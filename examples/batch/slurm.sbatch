#!/usr/bin/env bash
# Slurm job array: one array task per shard. Submit with
#   sbatch --array=0-7 examples/batch/slurm.sbatch /path/to/jobs.json /shared/out
# Each task bakes shard I of N (N = the array size) and writes its own
# manifest.shard-I-of-N.json; rerunning a failed task resumes it (assets
# whose cache key is unchanged are skipped).
#SBATCH --job-name=haze-bake
#SBATCH --cpus-per-task=4
#SBATCH --output=haze-bake-%A_%a.log
set -euo pipefail
jobs=${1:?job manifest}
out=${2:?output folder on shared storage}
haze-bake --manifest "$jobs" -o "$out" \
  --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
  --threads "${SLURM_CPUS_PER_TASK}" --json
