#!/usr/bin/env bash
# Builds the shimmer wheel (release, maturin), installs it with the peers (OpenCV contrib,
# PyWavelets) into bench/.venv-py, and runs bench/python_bench.py with the given arguments.
#   bench/python_bench.sh [--threads 2] [--repeat 3] [--volume 96x256x256] [--json bench/out/python_bench.json]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=bench/.venv-py
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet maturin==1.16.0 numpy opencv-contrib-python-headless PyWavelets
fi
"$venv/bin/maturin" build --release --quiet -m crates/shimmer-py/Cargo.toml -o target/wheels-bench
"$venv/bin/pip" install --quiet --force-reinstall --no-deps target/wheels-bench/shimmer-*.whl
exec "$venv/bin/python" bench/python_bench.py "$@"
