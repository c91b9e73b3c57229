#!/usr/bin/env python3
"""The Python module against its peers, from Python, in one run (issue 17):

1. ``shimmer.flow`` (TV-L1, its defaults = IPOL's settings) against OpenCV's
   ``cv2.optflow.DualTVL1OpticalFlow`` with IPOL-like settings (tau 0.25, lambda 0.15, theta
   0.3, 6 scales, scale step 0.5, 5 warps, epsilon 0.01, 30 x 10 = 300 iterations per warp, no
   median filtering: those of bench/flow_bench.py) on the Middlebury pairs with ground truth,
   both sides on the same number of threads (``cv2.setNumThreads(n)`` and
   ``shimmer.set_num_threads(n)``), frames already in memory (uint8 arrays on both sides).
   Each pair's time is the best of --repeat solves; the totals are compared.
2. ``shimmer.decompose(transform="wavelet3d")`` (db6, periodization, 3 levels, exactly 5
   iterations: tolerance 0, lambda = mu = 1) against PyWavelets running the same Algorithm 2
   loop in the coefficient domain (``pywt_coef_loop`` of bench/decompose_bench.py: one
   ``wavedecn``, elementwise iterations, two ``waverecn``) on the same complex64 volume.
   PyWavelets is single-threaded: shimmer runs on 1 thread (like for like) and on --threads.

Run it through bench/python_bench.sh, which builds the wheel and sets up bench/.venv-py:

    bench/python_bench.sh [--threads 2] [--repeat 3] [--volume 96x256x256] [--json FILE]
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pywt

import shimmer

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from decompose_bench import pywt_coef_loop  # noqa: E402  (the same loop as the earlier benchmark)
from flo import read_flo  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "flow" / "middlebury"


def epe(gt, f):
    known = (np.abs(gt) <= 1e9).all(axis=-1)
    return float(np.hypot(*(f[known] - gt[known]).T.astype(np.float64)).mean())


def best(repeat, call):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - t)
    return min(times), out


def bench_flow(threads, repeat):
    cv2.setNumThreads(threads)
    shimmer.set_num_threads(threads)
    tvl1 = cv2.optflow.DualTVL1OpticalFlow_create(0.25, 0.15, 0.3, 6, 5, 0.01, 30, 10, 0.5, 0.0, 1, False)
    rows = []
    for seq in sorted(p for p in DATA.iterdir() if (p / "flow10.flo").is_file()):
        frames = shimmer.read_frames(seq).astype(np.uint8)  # frame10.png, frame11.png: 8-bit grey
        gt = read_flo(seq / "flow10.flo")
        t_sh, f_sh = best(repeat, lambda: shimmer.flow(frames[0], frames[1]))
        t_cv, f_cv = best(repeat, lambda: tvl1.calc(frames[0], frames[1], None))
        rows.append({"pair": seq.name, "shimmer_s": t_sh, "opencv_s": t_cv, "shimmer_epe": epe(gt, f_sh), "opencv_epe": epe(gt, f_cv)})
        print(f"  {seq.name:<12} shimmer {t_sh:7.3f} s (EPE {rows[-1]['shimmer_epe']:.3f})   "
              f"OpenCV {t_cv:7.3f} s (EPE {rows[-1]['opencv_epe']:.3f})", flush=True)
    total = {k: sum(r[k] for r in rows) for k in ["shimmer_s", "opencv_s"]}
    mean = {k: sum(r[k] for r in rows) / len(rows) for k in ["shimmer_epe", "opencv_epe"]}
    return {"threads": threads, "pairs": rows, **total, **mean, "opencv_over_shimmer": total["opencv_s"] / total["shimmer_s"]}


def bench_decompose(shape, threads, repeat):
    t, h, w = shape
    rng = np.random.default_rng(1)
    f = (rng.standard_normal(shape, dtype=np.float32) + 1j * rng.standard_normal(shape, dtype=np.float32)).astype(np.complex64)
    out = {"shape": list(shape)}
    for n in sorted({1, threads}):
        shimmer.set_num_threads(n)
        secs, (u, v) = best(repeat, lambda: shimmer.decompose(f, transform="wavelet3d", iterations=5, tolerance=0.0))
        out[f"shimmer_{n}t_s"] = secs
    secs, (pu, pv) = best(repeat, lambda: pywt_coef_loop(f, 5))
    out["pywt_s"] = secs
    rel = lambda a, b: float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30))
    out["relative_difference"] = max(rel(u, pu), rel(v, pv))
    for n in sorted({1, threads}):
        out[f"pywt_over_shimmer_{n}t"] = out["pywt_s"] / out[f"shimmer_{n}t_s"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--volume", default="96x256x256", help="T x H x W of the decomposed volume")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    shape = tuple(int(x) for x in a.volume.lower().split("x"))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; shimmer {shimmer.__version__}, "
          f"OpenCV {cv2.__version__}, PyWavelets {pywt.__version__}, numpy {np.__version__}")
    print(f"flow: Middlebury pairs, TV-L1, {a.threads} thread(s) on both sides, best of {a.repeat}")
    fl = bench_flow(a.threads, a.repeat)
    print(f"  total: shimmer {fl['shimmer_s']:.3f} s, OpenCV {fl['opencv_s']:.3f} s: OpenCV / shimmer = "
          f"{fl['opencv_over_shimmer']:.2f}x; mean EPE {fl['shimmer_epe']:.4f} vs {fl['opencv_epe']:.4f}")
    print(f"decompose: wavelet3d db6, 3 levels, 5 iterations, {'x'.join(map(str, shape))} complex64, best of {a.repeat}")
    de = bench_decompose(shape, a.threads, a.repeat)
    for n in sorted({1, a.threads}):
        print(f"  shimmer {n} thread(s) {de[f'shimmer_{n}t_s']:.3f} s: PyWavelets ({de['pywt_s']:.3f} s, 1 thread) / "
              f"shimmer = {de[f'pywt_over_shimmer_{n}t']:.2f}x")
    print(f"  largest relative difference of u, v between the two: {de['relative_difference']:.1e}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"flow": fl, "decompose": de}, indent=2))


if __name__ == "__main__":
    main()
