#!/usr/bin/env bash
# Bounded memory and throughput of the streaming pipeline (issue 15).
#
# 1. The same 512² scene (courtyard1, seed 3; SIZE=N for N², e.g. SIZE=128 for a run of a few
#    minutes) at 100, 400 and 1,600 frames (long scenes: the simulator makes any length, in
#    bounded memory, docs/formats.md "Long sequences"): peak RSS of
#    `shimmer detect` (/usr/bin/time -v) with the default windows, and its growth from the
#    shortest to the longest (issue 15's bound: at most 10 %).
# 2. Throughput: the same 400-frame clip, streamed (default windows) against one window
#    (`--window 0`, the whole-clip pipeline), frames per second, in the same run.
# 3. Optionally (--street) the shared street video's left half (826 × 356 × 297 frames):
#    streamed against one window, peak RSS and time.
#
# Usage: [SIZE=N] bench/stream_memory.sh [--street] [OUT_DIR]   (release build; at 512² about an
# hour on 2 cores, most of it detecting the 1,600 frames)
# Needs GNU time (Debian package `time`).
set -euo pipefail
cd "$(dirname "$0")/.."
street=0
if [ "${1:-}" = "--street" ]; then street=1; shift; fi
out=${1:-bench/out/stream_memory}
size=${SIZE:-512}
mkdir -p "$out"
cargo build --release --locked -p shimmer-cli >/dev/null
bin=target/release/shimmer
[ -x /usr/bin/time ] || { echo "bench: /usr/bin/time is missing (apt install time)" >&2; exit 2; }

peak() { # peak RSS in MiB and wall seconds of a command, as "MIB SECONDS"
  /usr/bin/time -v "$@" 2> "$out/time.txt" >/dev/null
  awk -F': ' '/Maximum resident set size/ {kb=$2} /Elapsed \(wall clock\)/ {t=$2}
    END {n=split(t, p, ":"); s=0; for (i=1; i<=n; i++) s=s*60+p[i]; printf "%.0f %.1f\n", kb/1024, s}' "$out/time.txt"
}

echo "| courtyard1 ${size}², frames | peak RSS (MiB) | s | frames/s |"
echo "| --- | --- | --- | --- |"
first=""
for n in 100 400 1600; do
  sim="$out/sim-$size-$n"
  [ -d "$sim/frames" ] || $bin simulate scene --preset courtyard1 --size "$size" --frames "$n" --seed 3 --out "$sim" -q
  read -r mib s < <(peak $bin detect "$sim/frames" --out "$out/run-$n" --no-report -q)
  echo "| $n | $mib | $s | $(awk -v n="$n" -v s="$s" 'BEGIN {printf "%.2f", n/s}') |"
  [ -n "$first" ] || first=$mib
  last=$mib
done
echo
echo "growth of peak RSS from 100 to 1,600 frames: $(awk -v a="$first" -v b="$last" 'BEGIN {printf "%+.1f %%", 100*(b-a)/a}')"
echo
echo "| 400 frames | peak RSS (MiB) | s | frames/s |"
echo "| --- | --- | --- | --- |"
for w in default 0; do
  args=(); [ "$w" = default ] || args=(--window "$w")
  read -r mib s < <(peak $bin detect "$out/sim-$size-400/frames" --out "$out/tp-$w" --no-report -q "${args[@]}")
  echo "| window $w | $mib | $s | $(awk -v s="$s" 'BEGIN {printf "%.2f", 400/s}') |"
done
if [ "$street" = 1 ]; then
  clip=../shared/data/video/street_side_by_side.mp4
  echo
  echo "| street 826×356×297 | peak RSS (MiB) | s |"
  echo "| --- | --- | --- |"
  for w in default 0; do
    args=(); [ "$w" = default ] || args=(--window "$w")
    read -r mib s < <(peak $bin detect "$clip" --crop 0,0,826,356 --out "$out/street-$w" --no-report -q "${args[@]}")
    echo "| window $w | $mib | $s |"
  done
fi
