#!/usr/bin/env bash
# Peak memory of `shimmer simulate scene` against the sequence's length (issue 15, item 6): the
# same 512² scene (the courtyard1 preset: hand-held camera, simulated turbulence, one car) at
# 100, 400 and 1600 frames, peak RSS from GNU time (`/usr/bin/time -v`; Debian's `time`
# package: `apt-get install -y time`), and its growth from the shortest to the longest run.
# Target: at most 10 % (issue 15's bound for the detector, aimed at for the simulator too).
#
# A 512² frame and its truth take about 6.5 MB (two PNGs, three .flo files, a mask), 10 GB for
# 1600 frames: the written frame files are deleted as they appear (only finished files, never
# the temporary ones the atomic writes rename), which does not change what the simulator holds.
# They are written to memory (/dev/shm) unless OUT says otherwise: the files of a frame wait in
# a bounded queue for the writer threads (two frames' worth), and on a shared disk its stalls
# decide how full that queue gets, moving the peak by up to ±8 MB from run to run whatever the
# length (OUT=bench/out/longsim measures that case).
#
# Usage: [OUT=DIR] bench/longsim_memory.sh [PRESET] [SIZE]   (default courtyard1 512)
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-courtyard1}
size=${2:-512}
if [ ! -x /usr/bin/time ]; then
    echo "longsim_memory: /usr/bin/time is missing (apt-get install -y time)" >&2
    exit 2
fi
cargo build --release --locked -q -p shimmer-cli
bin=target/release/shimmer
if [ -z "${OUT:-}" ] && [ -d /dev/shm ] && [ -w /dev/shm ]; then
    OUT=/dev/shm/shimmer-longsim
fi
out=${OUT:-bench/out/longsim}
mkdir -p "$out"

echo "machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $preset at ${size}²; output in $out"
printf '%8s %12s %10s %10s\n' frames "peak RSS" "wall (s)" "ms/frame"
first=
for frames in 100 400 1600; do
    dir="$out/$preset-$frames"
    rm -rf "$dir"
    log="$out/$preset-$frames.time"
    /usr/bin/time -v -o "$log" "$bin" -q simulate scene --preset "$preset" --size "$size" --frames "$frames" \
        --out "$dir" &
    pid=$!
    # Delete finished frame files (NNNNNN.png / NNNNNN.flo) while the run goes on.
    while kill -0 "$pid" 2>/dev/null; do
        find "$dir" -type f \( -name '[0-9]*.png' -o -name '[0-9]*.flo' \) -delete 2>/dev/null || true
        sleep 2
    done
    wait "$pid"
    rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$log")
    wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$log" | awk -F: '{s = 0; for (i = 1; i <= NF; i++) s = s * 60 + $i; print s}')
    boxes=$(grep -c . "$dir/gt.txt" || true)
    awk -v f="$frames" -v r="$rss" -v w="$wall" -v b="$boxes" \
        'BEGIN { printf "%8d %8.1f MiB %10.1f %10.1f   (%d truth boxes)\n", f, r / 1024, w, w * 1000 / f, b }'
    [ -z "$first" ] && first=$rss
    last=$rss
    rm -rf "$dir"
done
awk -v a="$first" -v z="$last" \
    'BEGIN { printf "peak RSS growth from 100 to 1600 frames: %+.1f %% (target: at most +10 %%)\n", 100 * (z - a) / a }'
