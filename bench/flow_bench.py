#!/usr/bin/env python3
"""Flow benchmark: shimmer's TV-L1 and Horn-Schunck against OpenCV's DualTVL1, one run.

    python3 -m venv bench/.venv
    bench/.venv/bin/pip install opencv-contrib-python-headless numpy
    bench/.venv/bin/python bench/flow_bench.py [--repeat N] [--no-sequence] [--data DIR]

1. Builds shimmer in release mode (the `flow_bench` example and the `shimmer` binary).
2. On the 8 Middlebury pairs with ground truth, times the solve of each pair (file reading
   excluded) for shimmer TV-L1 (defaults = IPOL's settings), OpenCV DualTVL1 with IPOL-like
   settings (tau 0.25, lambda 0.15, theta 0.3, 6 scales, scale step 0.5, 5 warps, epsilon
   0.01, at most 10 x 30 = 300 iterations per warp like IPOL, no median filtering) and shimmer
   Horn-Schunck; prints per-pair times and endpoint errors, the totals, the ratio and the mean
   EPE/AAE. With --repeat N each solver's total is the best of N runs.
3. Unless --no-sequence: writes a synthetic 512 x 512 x 100 sequence (a texture drifting and
   wobbling like turbulence) to bench/out/seq512 and times `shimmer flow` on it (TV-L1 and
   HS), as recorded in run.json (stage "flow": all 99 pairs, in parallel across pairs).

Wall times are what counts; CPU times are printed too because the machine is shared (on a
loaded machine wall times grow, CPU times much less). Threads: shimmer uses rayon's default
(all cores), OpenCV its default (all cores).
"""

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from flo import read_flo

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "flow" / "middlebury"


def sh(cmd, **kw):
    return subprocess.run(cmd, cwd=ROOT, check=True, **kw)


def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def accuracy(gt, u, v):
    """Middlebury EPE and AAE over pixels of known ground truth (Baker et al. 2011)."""
    tu, tv = np.moveaxis(gt, -1, 0)
    known = (np.abs(tu) <= 1e9) & (np.abs(tv) <= 1e9) & np.isfinite(tu) & np.isfinite(tv)
    tu, tv = tu[known].astype(np.float64), tv[known].astype(np.float64)
    u, v = u[known].astype(np.float64), v[known].astype(np.float64)
    epe = np.hypot(u - tu, v - tv).mean()
    cos = (1 + u * tu + v * tv) / (np.sqrt(1 + u * u + v * v) * np.sqrt(1 + tu * tu + tv * tv))
    aae = np.degrees(np.arccos(np.clip(cos, -1, 1))).mean()
    return float(epe), float(aae)


def shimmer_pairs(method, data):
    c0 = child_cpu()
    out = sh(
        [str(ROOT / "target/release/examples/flow_bench"), "--method", method, "--data", str(data), "--json"],
        capture_output=True,
        text=True,
    ).stdout
    rep = json.loads(out)
    rep["cpu_seconds"] = child_cpu() - c0
    return rep


def opencv_pairs(seqs):
    # IPOL-like settings; innnerIterations (sic, OpenCV's spelling) x outerIterations = 300.
    tvl1 = cv2.optflow.DualTVL1OpticalFlow_create(
        0.25,  # tau
        0.15,  # lambda
        0.3,  # theta
        6,  # nscales (what IPOL's rule gives for these sizes)
        5,  # warps
        0.01,  # epsilon
        30,  # inner iterations
        10,  # outer iterations
        0.5,  # scale step
        0.0,  # gamma (no illumination term)
        1,  # median filtering: kernel 1 = none
        False,  # no initial flow
    )
    rows, total, cpu = [], 0.0, 0.0
    for s in seqs:
        i0 = cv2.imread(str(s / "frame10.png"), cv2.IMREAD_GRAYSCALE)
        i1 = cv2.imread(str(s / "frame11.png"), cv2.IMREAD_GRAYSCALE)
        gt = read_flo(s / "flow10.flo")
        t, c = time.perf_counter(), time.process_time()
        flow = tvl1.calc(i0, i1, None)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        epe, aae = accuracy(gt, flow[..., 0], flow[..., 1])
        rows.append({"sequence": s.name, "seconds": dt, "epe": epe, "aae": aae})
        total += dt
        cpu += dc
    n = len(rows)
    return {
        "pairs": rows,
        "total_seconds": total,
        "cpu_seconds": cpu,
        "mean_epe": sum(r["epe"] for r in rows) / n,
        "mean_aae": sum(r["aae"] for r in rows) / n,
    }


def best_of(runs):
    return min(runs, key=lambda r: r["total_seconds"])


def make_sequence(folder, size=512, frames=100, seed=7):
    """A smooth random texture drifting by (0.4, -0.25) px per frame with a turbulence-like
    wobble (a smooth random displacement field of ~0.5 px, new each frame)."""
    folder.mkdir(parents=True, exist_ok=True)
    if len(list(folder.glob("*.png"))) == frames:
        return
    rng = np.random.default_rng(seed)
    big = size + 64
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (big, big)).astype(np.float32), (0, 0), 3.0)
    tex = cv2.normalize(tex, None, 10, 245, cv2.NORM_MINMAX)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    for k in range(frames):
        wob = [cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 12.0) for _ in range(2)]
        wob = [w * (0.5 / max(float(np.abs(w).max()), 1e-6)) for w in wob]
        mx = xx + 32 - 0.4 * k + wob[0]
        my = yy + 32 + 0.25 * k + wob[1]
        img = cv2.remap(tex, mx, my, cv2.INTER_CUBIC)
        cv2.imwrite(str(folder / f"{k:06d}.png"), np.clip(img, 0, 255).round().astype(np.uint8))


def shimmer_sequence(folder, method):
    out = ROOT / "bench" / "out" / f"seq512-{method}"
    c0, t0 = child_cpu(), time.perf_counter()
    sh([str(ROOT / "target/release/shimmer"), "-q", "flow", str(folder), "--out", str(out), "--method", method])
    wall, cpu = time.perf_counter() - t0, child_cpu() - c0
    rec = json.loads((out / "run.json").read_text())
    stage = {s["stage"]: s["seconds"] for s in rec["stages"]}
    return {"flow_seconds": stage["flow"], "command_seconds": wall, "cpu_seconds": cpu, "fields": rec["results"]["fields"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-sequence", action="store_true")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    a = ap.parse_args()
    seqs = sorted(p for p in a.data.iterdir() if (p / "flow10.flo").is_file())
    if len(seqs) != 8:
        sys.exit(f"{a.data}: expected the 8 Middlebury pairs with ground truth, found {len(seqs)}")
    sh(["cargo", "build", "--release", "--quiet", "-p", "shimmer", "--example", "flow_bench", "-p", "shimmer-cli"])
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; OpenCV {cv2.__version__}, "
          f"{cv2.getNumThreads()} threads")

    sh_tvl1, cv_tvl1, sh_hs = [], [], []
    for _ in range(a.repeat):
        sh_tvl1.append(shimmer_pairs("tvl1", a.data))
        cv_tvl1.append(opencv_pairs(seqs))
        sh_hs.append(shimmer_pairs("hs", a.data))
    st, ct, sh_h = best_of(sh_tvl1), best_of(cv_tvl1), best_of(sh_hs)

    print(f"\n{'pair':<12} {'shimmer TV-L1':>22} {'OpenCV DualTVL1':>22} {'shimmer HS':>22}")
    for r1, r2, r3 in zip(st["pairs"], ct["pairs"], sh_h["pairs"]):
        cell = lambda r: f"{r['seconds']:7.3f} s EPE {r['epe']:.3f}"
        print(f"{r1['sequence']:<12} {cell(r1):>22} {cell(r2):>22} {cell(r3):>22}")
    print()
    for name, r in [("shimmer TV-L1", st), ("OpenCV DualTVL1", ct), ("shimmer HS", sh_h)]:
        print(f"{name:<16} total {r['total_seconds']:7.3f} s wall ({r['cpu_seconds']:6.2f} s CPU)  "
              f"mean EPE {r['mean_epe']:.4f}  mean AAE {r['mean_aae']:.3f}°")
    ratio = ct["total_seconds"] / st["total_seconds"]
    print(f"\nTV-L1: shimmer is {ratio:.1f}x faster than OpenCV (wall; "
          f"{ct['cpu_seconds'] / st['cpu_seconds']:.1f}x in CPU time); target >= 5x at mean EPE <= 0.385: "
          f"{'met' if ratio >= 5 and st['mean_epe'] <= 0.385 else 'NOT met'}")

    result = {"shimmer_tvl1": st, "opencv_tvl1": ct, "shimmer_hs": sh_h, "ratio_wall": ratio}
    if not a.no_sequence:
        folder = ROOT / "bench" / "out" / "seq512"
        make_sequence(folder)
        for method in ["tvl1", "hs"]:
            r = shimmer_sequence(folder, method)
            result[f"sequence_{method}"] = r
            print(f"512x512x100 sequence, shimmer flow --method {method}: {r['fields']} fields, flow stage "
                  f"{r['flow_seconds']:.2f} s ({r['flow_seconds'] / r['fields'] * 1000:.0f} ms per field), "
                  f"whole command {r['command_seconds']:.2f} s wall, {r['cpu_seconds']:.2f} s CPU")
    if a.json:
        a.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
