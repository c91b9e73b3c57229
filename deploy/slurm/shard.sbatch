#!/bin/bash
# One shard of a long video: task I of a job array of N runs `shimmer detect --shard I/N`.
#
#   sbatch --array=0-$((N-1)) --export=ALL,SHIMMER_SHARDS=N deploy/slurm/shard.sbatch INPUT OUT [detect options…]
#
# (deploy/slurm/submit.sh does this and submits the merge job after it.) Each task writes
# OUT/shard-I/. A task whose folder already holds its finished output skips its work, so a
# failed array is resubmitted as it is. A shard needs about 100 bytes per pixel and frame it
# reads and 0.3 CPU-s per frame at 413 × 178 (bench/README.md, "Shards": 0.77 GiB, 28 CPU-s for
# 106 frames); the requests below cover about 290 such frames, or 70 of 640 × 480. Scale --mem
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
