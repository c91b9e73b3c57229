#!/bin/bash
# One shard of a long video: task I of a job array of N runs `shimmer detect --shard I/N`.
#
#   sbatch --array=0-$((N-1)) --export=ALL,SHIMMER_SHARDS=N deploy/slurm/shard.sbatch INPUT OUT [detect options…]
#
# (deploy/slurm/submit.sh does this and submits the merge job after it.) Each task writes
# OUT/shard-I/. A task whose folder already holds its finished output skips its work, so a
# failed array is resubmitted as it is. A shard streams: it needs about 100 bytes per pixel and
# field of a window (W = 64: 475 MiB at 413 × 178, whatever its length) and 0.28 CPU-s per frame
# read at 413 × 178 (bench/README.md, "Shards"); the requests below cover frames up to about
# 640 × 480, and about 12,000 frames of 413 × 178 in time. Scale --mem with the pixels per frame
# and --time with a shard's frames × pixels (deploy/slurm/README.md).
#SBATCH --job-name=shimmer-shard
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=shimmer-shard-%A_%a.out
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?submit as a job array: sbatch --array=0-(N-1) …}"
: "${SHIMMER_SHARDS:?set SHIMMER_SHARDS=N, the number of shards (sbatch --export=ALL,SHIMMER_SHARDS=N)}"
if [ $# -lt 2 ]; then
  echo "usage: sbatch --array=0-(N-1) $0 INPUT OUT [shimmer detect options…]" >&2
  exit 2
fi
input=$1
out=$2
shift 2
# Use the CPUs Slurm gave the task, no more.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
exec "${SHIMMER:-shimmer}" detect "$input" --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
  --shard "$SLURM_ARRAY_TASK_ID/$SHIMMER_SHARDS" --no-report --quiet "$@"
