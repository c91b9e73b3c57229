#!/usr/bin/env bash
# Benchmark of shimmer's curvelet transforms against the PyPI `curvelets` package (UDCT),
# run in the same script on the same machine. Each line of output is one JSON record:
# set-up ("plan"), forward and inverse, wall and CPU seconds, redundancy, round-trip error
# and the process's peak memory (VmHWM / ru_maxrss).
#
# usage: bench/curvelet_bench.sh [T H W]   (default 128 512 512, the issue's size)
#   PEER_SHAPE="64 256 256"  also (or only, with PEER_FULL=0) runs the peer at that size;
#   ours runs at every size the peer runs at.
#   The peer's venv: python3 -m venv bench/.venv && bench/.venv/bin/pip install curvelets
#   Then the whole curvelet decomposition (Algorithm 2, default curvelet3d plan, λ = μ = 1,
#   exactly 5 iterations) of a synthetic DECOMPOSE_SHAPE volume (default 100 512 512) under
#   /usr/bin/time -v: the example's JSON line, then one with time's wall, CPU and peak RSS.
#   DECOMPOSE=0 skips it, DECOMPOSE=only runs nothing else.
set -euo pipefail
cd "$(dirname "$0")/.."
shape=(${@:-128 512 512})
cargo build --release -q -p shimmer --example curvelet_bench
bin=target/release/examples/curvelet_bench
py=bench/.venv/bin/python
echo "# $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
sizes=("${shape[*]}")
if [[ -n "${PEER_SHAPE:-}" ]]; then sizes+=("$PEER_SHAPE"); fi
if [[ "${DECOMPOSE:-1}" == only ]]; then sizes=(); fi
for s in "${sizes[@]}"; do
  # shellcheck disable=SC2086
  "$bin" 3d $s 2
  # shellcheck disable=SC2086
  "$bin" 2d $s 2
  if [[ -x "$py" ]] && { [[ "$s" != "${shape[*]}" ]] || [[ "${PEER_FULL:-1}" == 1 ]]; }; then
    # shellcheck disable=SC2086
    "$py" bench/curvelet_peer.py $s 3
  fi
done
if [[ "${DECOMPOSE:-1}" != 0 ]]; then
  dshape=(${DECOMPOSE_SHAPE:-100 512 512})
  tv=$(mktemp)
  /usr/bin/time -v -o "$tv" "$bin" decompose "${dshape[@]}" 5
  awk -F': ' '/Elapsed \(wall clock\)/ {w = $2} /User time/ {u = $2} /System time/ {s = $2}
    /Maximum resident set size/ {m = $2}
    END {printf "{\"run\": \"decompose under /usr/bin/time -v\", \"wall\": \"%s\", \"cpu_s\": %.2f, \"user_s\": %.2f, \"sys_s\": %.2f, \"max_rss_mib\": %.0f}\n", w, u + s, u, s, m / 1024}' "$tv"
  rm -f "$tv"
  echo "# load at the end $(cut -d' ' -f1-3 /proc/loadavg)"
fi
