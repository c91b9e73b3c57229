#!/bin/bash
# Submits the N shards of a video as a job array and the merge job that waits for them.
#
#   deploy/slurm/submit.sh INPUT OUT N [shimmer detect options…] [-- shimmer merge options…]
#
# e.g. deploy/slurm/submit.sh street.mp4 runs/street 8 --crop 0,0,826,356 -- --truth gt.txt
# Prints the two job ids ("ARRAY MERGE"). Extra sbatch options (partition, account, resources)
# go in $SBATCH_SHARD_OPTIONS and $SBATCH_MERGE_OPTIONS; the binary is $SHIMMER (default: shimmer
# on the PATH of the compute nodes). Resubmitting the same command after a failure reruns only
# the shards that did not finish.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 INPUT OUT N [detect options…] [-- merge options…]" >&2
  exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
input=$1
out=$2
n=$3
shift 3
detect_opts=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do
  detect_opts+=("$1")
  shift
done
[ "${1:-}" = "--" ] && shift
merge_opts=("$@")
case $n in
  '' | *[!0-9]* | 0) echo "$0: N must be a whole number ≥ 1, not '$n'" >&2; exit 2 ;;
esac
mkdir -p "$out/logs"
# shellcheck disable=SC2086 # the options variables are lists of words
array=$(sbatch --parsable --array="0-$((n - 1))" --export="ALL,SHIMMER_SHARDS=$n" \
  --output="$out/logs/shard-%A_%a.out" ${SBATCH_SHARD_OPTIONS:-} \
  "$here/shard.sbatch" "$input" "$out" "${detect_opts[@]}")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --export="ALL,SHIMMER_SHARDS=$n" --output="$out/logs/merge-%j.out" ${SBATCH_MERGE_OPTIONS:-} \
  "$here/merge.sbatch" "$out" "${merge_opts[@]}")
merge=${merge%%;*}
echo "$array $merge"
