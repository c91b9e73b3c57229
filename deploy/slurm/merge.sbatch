#!/bin/bash
# Joins the N shards of a video into one run, after the array (submit it with
# --dependency=afterok:ARRAY_JOB_ID, as deploy/slurm/submit.sh does):
#
#   sbatch --dependency=afterok:JOB --export=ALL,SHIMMER_SHARDS=N deploy/slurm/merge.sbatch OUT [merge options…]
#
# Writes OUT/merged/. The merge reads the shards' tracks only: measured at well under a second
# and a few MiB for 4 shards (bench/README.md, "Shards").
#SBATCH --job-name=shimmer-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=00:10:00
#SBATCH --output=shimmer-merge-%j.out
set -euo pipefail
: "${SHIMMER_SHARDS:?set SHIMMER_SHARDS=N, the number of shards}"
if [ $# -lt 1 ]; then
  echo "usage: sbatch --dependency=afterok:JOB $0 OUT [shimmer merge options…]" >&2
  exit 2
fi
out=$1
shift
shards=()
for ((i = 0; i < SHIMMER_SHARDS; i++)); do
  shards+=("$out/shard-$i")
done
exec "${SHIMMER:-shimmer}" merge "${shards[@]}" --out "$out/merged" "$@"
