#!/bin/sh
# Detection, tracking and scoring timings, with SciPy / py-motmetrics peers on the same work.
# Run from the repository root once the code is final (release build; it competes for the CPU):
#   python3 -m venv bench/.venv-mot && bench/.venv-mot/bin/pip install motmetrics==1.4.0 "numpy<2" "pandas<2.3" scipy
#   sh bench/detect_track.sh
# (motmetrics 1.4 needs numpy < 2, hence its own venv beside bench/.venv; PEER_PYTHON picks
# another interpreter.) shimmer runs twice, on RAYON_NUM_THREADS=1 (like for like with the
# single-threaded peers) and 2, writing to $OUT/t1 and $OUT/t2.
set -e
OUT=bench/out/detect_track
DATA=${DATA:-../shared/data}
mkdir -p "$OUT/t1" "$OUT/t2"
# cargo runs benches from the crate folder: give it absolute paths.
for n in 1 2; do
  RAYON_NUM_THREADS=$n cargo bench -q -p shimmer --bench detect_track -- "$(pwd)/$OUT/t$n" "$(cd "$DATA" && pwd)"
done
PY=${PEER_PYTHON:-bench/.venv-mot/bin/python}
[ -x "$PY" ] || PY=bench/.venv/bin/python
if [ -x "$PY" ]; then
  "$PY" bench/detect_track_peer.py "$OUT/t1" "$DATA" "$OUT/t2"
else
  echo "no peer venv (bench/.venv-mot): peers skipped"
fi
