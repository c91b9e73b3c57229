#!/usr/bin/env python3
"""DIS flow benchmark (issue 16): shimmer's `Dis` against OpenCV's `cv2.DISOpticalFlow`, one run.

    python3 -m venv bench/.venv
    bench/.venv/bin/pip install opencv-contrib-python-headless numpy
    bench/.venv/bin/python bench/dis_compare.py [--repeat N] [--rounds R] [--threads 1,2]
                                                [--data DIR] [--json OUT] [--no-build]

1. Builds the `dis_bench` example in release mode.
2. On the 8 Middlebury pairs with ground truth, for each preset (ultrafast, fast, medium) and
   each thread count, times the flow computation alone on both sides, the frames already read
   (8-bit grey PNGs, the same files): shimmer with `RAYON_NUM_THREADS=T` (the example times
   `Dis::compute` inside Rust), OpenCV with `cv2.setNumThreads(T)` (`calc` timed in Python,
   the flow buffer allocated by OpenCV as in shimmer). Each pair's time is the best of
   `--repeat` solves; the whole measurement is repeated `--rounds` times, the two sides
   alternating, and the best round per pair counts (the machine is shared: the best run is the
   least disturbed).
3. Scores each flow against the ground truth (Middlebury EPE over the known pixels, mean over
   the pairs) and prints one table: mean EPE and total time of the 8 pairs, both sides, their
   differences and the speed ratio, and the load average before and after.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from flo import read_flo

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "flow" / "middlebury"
PRESETS = [("ultrafast", cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST), ("fast", cv2.DISOPTICAL_FLOW_PRESET_FAST),
           ("medium", cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)]


def epe(gt, flow):
    """Middlebury endpoint error over the pixels of known ground truth."""
    tu, tv = np.moveaxis(gt, -1, 0)
    known = (np.abs(tu) <= 1e9) & (np.abs(tv) <= 1e9) & np.isfinite(tu) & np.isfinite(tv)
    du = flow[..., 0][known].astype(np.float64) - tu[known]
    dv = flow[..., 1][known].astype(np.float64) - tv[known]
    return float(np.hypot(du, dv).mean())


def opencv_run(pairs, threads, repeat):
    """{preset: {sequence: (best seconds, EPE)}} for OpenCV."""
    cv2.setNumThreads(threads)
    out = {}
    for name, code in PRESETS:
        dis = cv2.DISOpticalFlow_create(code)
        res = {}
        for seq, i0, i1, gt in pairs:
            best, flow = float("inf"), None
            for _ in range(repeat):
                t = time.perf_counter()
                flow = dis.calc(i0, i1, None)
                best = min(best, time.perf_counter() - t)
            res[seq] = (best, epe(gt, flow))
        out[name] = res
    return out


def shimmer_run(data, threads, repeat):
    """{preset: {sequence: (best seconds, EPE)}} for shimmer (the `dis_bench` example)."""
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    text = subprocess.run(
        [str(ROOT / "target/release/examples/dis_bench"), "--json", "--repeat", str(repeat), "--data", str(data)],
        cwd=ROOT, env=env, check=True, capture_output=True, text=True,
    ).stdout
    out = {}
    for rep in json.loads(text):
        out[rep["preset"]] = {p["sequence"]: (p["seconds"], p["epe"]) for p in rep["pairs"]}
    return out


def merge_best(acc, new):
    for preset, seqs in new.items():
        for seq, (t, e) in seqs.items():
            old = acc.setdefault(preset, {}).get(seq)
            acc[preset][seq] = (min(t, old[0]) if old else t, e)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10, help="solves per pair per round (the best counts)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds, the two sides alternating")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--json", type=Path, help="also write every figure here")
    ap.add_argument("--no-build", action="store_true")
    args = ap.parse_args()
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "shimmer", "--example", "dis_bench"], cwd=ROOT,
                       check=True)
    seqs = sorted(d.name for d in args.data.iterdir() if (d / "flow10.flo").is_file())
    pairs = [(s, cv2.imread(str(args.data / s / "frame10.png"), cv2.IMREAD_GRAYSCALE),
              cv2.imread(str(args.data / s / "frame11.png"), cv2.IMREAD_GRAYSCALE),
              read_flo(args.data / s / "flow10.flo")) for s in seqs]
    threads = [int(t) for t in args.threads.split(",")]
    load0 = os.getloadavg()
    results = {}
    for _ in range(args.rounds):
        for t in threads:
            merge_best(results.setdefault(("shimmer", t), {}), shimmer_run(args.data, t, args.repeat))
            merge_best(results.setdefault(("opencv", t), {}), opencv_run(pairs, t, args.repeat))
    load1 = os.getloadavg()

    print(f"OpenCV {cv2.__version__}, {len(pairs)} Middlebury pairs, best of {args.repeat} solves x {args.rounds} "
          f"rounds; load average {load0[0]:.1f} before, {load1[0]:.1f} after")
    print("| preset | threads | shimmer EPE | OpenCV EPE | EPE diff | shimmer ms (8 pairs) | OpenCV ms | "
          "OpenCV / shimmer time |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    table = []
    for name, _ in PRESETS:
        for t in threads:
            s, o = results[("shimmer", t)][name], results[("opencv", t)][name]
            se, oe = np.mean([v[1] for v in s.values()]), np.mean([v[1] for v in o.values()])
            st, ot = sum(v[0] for v in s.values()), sum(v[0] for v in o.values())
            print(f"| {name} | {t} | {se:.4f} | {oe:.4f} | {se - oe:+.4f} | {st * 1e3:.1f} | {ot * 1e3:.1f} | "
                  f"{ot / st:.2f}x |")
            table.append({"preset": name, "threads": t, "shimmer_epe": se, "opencv_epe": oe,
                          "shimmer_seconds": st, "opencv_seconds": ot,
                          "pairs": {seq: {"shimmer": s[seq], "opencv": o[seq]} for seq in s}})
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"opencv": cv2.__version__, "repeat": args.repeat, "rounds": args.rounds,
                                         "load_before": load0, "load_after": load1, "rows": table}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
