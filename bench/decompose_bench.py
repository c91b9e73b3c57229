"""Issue 5 benchmarks: the wavelet3d decomposition (Algorithm 2) against a PyWavelets
implementation of the same loop, and the Gaussian camera model against OpenCV's GaussianBlur
with the same kernel. Not a test: run it by hand when the machine is quiet.

    python3 -m venv bench/.venv && bench/.venv/bin/pip install PyWavelets numpy opencv-python-headless
    bench/.venv/bin/python bench/decompose_bench.py            # full sizes (several minutes)
    bench/.venv/bin/python bench/decompose_bench.py --quick    # small sizes, to try the script

Each timed run is its own process under /usr/bin/time -v, so its peak resident set size is
measured too. Results go to bench/out/decompose_bench.json and a Markdown table on stdout.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "bench", "out")
EXE = os.path.join(ROOT, "target", "release", "examples", "decompose_bench")


def timed(cmd):
    """Runs cmd under /usr/bin/time -v: (stdout, wall seconds, peak RSS in bytes)."""
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{p.stderr}")
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1)) * 1024
    return p.stdout, wall, rss


# ---------------------------------------------------------------- the PyWavelets peer

def shrink(z, t):
    m = np.abs(z)
    return z * (np.maximum(m - t, 0) / np.maximum(m, 1e-30)).astype(z.real.dtype)


def shrink_residual(z, t):
    m = np.abs(z)
    return z * np.minimum(1, t / np.maximum(m, 1e-30)).astype(z.real.dtype)


def project(x, t, residual, pywt):
    """P(x, t) = W*(CShrink(W x, t)), or x − P(x, t) with residual=True."""
    c = pywt.wavedecn(x, "db6", mode="periodization", level=3)
    if residual:
        c[0] = np.zeros_like(c[0])
    for d in c[1:]:
        for k in d:
            d[k] = shrink_residual(d[k], t) if residual else shrink(d[k], t)
    return pywt.waverecn(c, "db6", mode="periodization")


def pywt_loop(f, iterations, lam=1.0, mu=1.0):
    """Algorithm 2 as shimmer runs it (same normalisation by the range, Gauss-Seidel order)."""
    import pywt

    lo = min(f.real.min(), f.imag.min())
    hi = max(f.real.max(), f.imag.max())
    scale = hi - lo if hi > lo else 1.0
    f = f / f.real.dtype.type(scale)
    u = np.zeros_like(f)
    v = np.zeros_like(f)
    for _ in range(iterations):
        v_new = project(f - u, 2 * mu, True, pywt)
        dv = np.linalg.norm(v_new - v)
        v = v_new
        u_new = project(f - v, 2 * lam, False, pywt)
        du = np.linalg.norm(u_new - u)
        u = u_new
    return u * scale, v * scale


def peer_main(argv):
    """`--peer T H W ITER [IN OUT_PREFIX]`: the timed PyWavelets run, in its own process."""
    t, h, w, it = map(int, argv[:4])
    if len(argv) > 4:
        f = np.fromfile(argv[4], dtype=np.complex64).reshape(t, h, w)
    else:
        rng = np.random.default_rng(1)
        f = (rng.standard_normal((t, h, w), dtype=np.float32) + 1j * rng.standard_normal((t, h, w), dtype=np.float32)).astype(np.complex64)
    t0 = time.perf_counter()
    c0 = time.process_time()
    u, v = pywt_loop(f, it)
    secs = time.perf_counter() - t0
    cpu = time.process_time() - c0
    if len(argv) > 5:
        u.astype(np.complex64).tofile(argv[5] + ".u.c64")
        v.astype(np.complex64).tofile(argv[5] + ".v.c64")
    print(json.dumps({"stage": "pywt", "seconds": secs, "cpu_seconds": cpu, "dtype": str(f.dtype)}))


# ---------------------------------------------------------------- checks and timings

def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def check_wavelet(shape):
    """Same volume through PyWavelets and both shimmer loops: relative L2 differences."""
    t, h, w = shape
    rng = np.random.default_rng(7)
    f = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)
    z, y, x = np.meshgrid(np.arange(t), np.arange(h), np.arange(w), indexing="ij")
    f += (4 * np.exp(-((x - w / 3 - z) ** 2 + (y - h / 2) ** 2) / 50.0)).astype(np.complex64)
    path = os.path.join(OUT, "check.c64")
    f.tofile(path)
    subprocess.run([sys.executable, __file__, "--peer", *map(str, shape), "5", path, os.path.join(OUT, "pywt")], check=True, capture_output=True)
    pu = np.fromfile(os.path.join(OUT, "pywt.u.c64"), dtype=np.complex64)
    pv = np.fromfile(os.path.join(OUT, "pywt.v.c64"), dtype=np.complex64)
    res = {}
    for loop in ["coef", "signal"]:
        subprocess.run([EXE, "wavelet", *map(str, shape), loop, "5", path, os.path.join(OUT, loop)], check=True, capture_output=True)
        su = np.fromfile(os.path.join(OUT, loop + ".u.c64"), dtype=np.complex64)
        sv = np.fromfile(os.path.join(OUT, loop + ".v.c64"), dtype=np.complex64)
        res[loop] = {"cartoon_rel_diff": rel(su, pu), "texture_rel_diff": rel(sv, pv)}
    for name in ["check.c64", "pywt.u.c64", "pywt.v.c64", "coef.u.c64", "coef.v.c64", "signal.u.c64", "signal.v.c64"]:
        os.remove(os.path.join(OUT, name))
    return res


def bench_wavelet(shape):
    t, h, w = shape
    volume_bytes = t * h * w * 8
    rows = {}
    for loop in ["coef", "signal"]:
        out, wall, rss = timed([EXE, "wavelet", *map(str, shape), loop, "5"])
        r = json.loads(out)
        rows["shimmer " + loop] = {"seconds": r["seconds"], "cpu_seconds": r["cpu_seconds"], "peak_rss_bytes": rss, "volume_copies": rss / volume_bytes, "transform": r["transform"]}
    out, wall, rss = timed([sys.executable, __file__, "--peer", *map(str, shape), "5"])
    r = json.loads(out)
    rows["pywt " + r["dtype"]] = {"seconds": r["seconds"], "cpu_seconds": r["cpu_seconds"], "peak_rss_bytes": rss, "volume_copies": rss / volume_bytes}
    out, _, _ = timed([EXE, "transform", *map(str, shape), "3"])
    rows["shimmer transform"] = json.loads(out)
    return rows


def bench_padded(shape):
    """A size the wavelet must pad (no PyWavelets peer: its odd-length periodization is
    another transform): decompose_volume (padded volume, coefficient loop)."""
    t, h, w = shape
    out, wall, rss = timed([EXE, "wavelet", *map(str, shape), "volume", "5"])
    r = json.loads(out)
    return {"shape": list(shape), "seconds": r["seconds"], "cpu_seconds": r["cpu_seconds"], "peak_rss_bytes": rss,
            "volume_copies": rss / (t * h * w * 8), "transform": r["transform"]}


def bench_gaussian(h, w, reps):
    import cv2

    rng = np.random.default_rng(3)
    # A camera-like field plus noise, u then v.
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    u = (2 + 0.001 * xx + 0.5 * rng.standard_normal((h, w))).astype(np.float32)
    v = (-1 + 0.002 * yy + 0.5 * rng.standard_normal((h, w))).astype(np.float32)
    path = os.path.join(OUT, "field.f32")
    np.concatenate([u.ravel(), v.ravel()]).tofile(path)
    sy, sx = round(h / 7), round(w / 7)
    ksize = (2 * int(np.ceil(2 * sx)) + 1, 2 * int(np.ceil(2 * sy)) + 1)
    best = float("inf")
    c0 = time.process_time()
    for _ in range(reps):
        t0 = time.perf_counter()
        cu = cv2.GaussianBlur(u, ksize, sigmaX=sx, sigmaY=sy, borderType=cv2.BORDER_REPLICATE)
        best = min(best, time.perf_counter() - t0)
    cv_cpu = (time.process_time() - c0) / reps
    cv_v = cv2.GaussianBlur(v, ksize, sigmaX=sx, sigmaY=sy, borderType=cv2.BORDER_REPLICATE)
    out_path = os.path.join(OUT, "smoothed.f32")
    out, _, rss = timed([EXE, "gaussian", str(h), str(w), str(max(reps, 3)), path, out_path])
    r = json.loads(out)
    s = np.fromfile(out_path, dtype=np.float32)
    su, sv = s[: h * w].reshape(h, w), s[h * w :].reshape(h, w)
    max_flow = float(np.max(np.hypot(u, v)))
    diff = max(float(np.max(np.abs(su - cu))), float(np.max(np.abs(sv - cv_v)))) / max_flow
    os.remove(path)
    os.remove(out_path)
    return {
        "size": [h, w],
        "sigma": [sy, sx],
        "ksize_wh": list(ksize),
        "opencv_seconds_per_component": best,
        "opencv_cpu_seconds_per_component": cv_cpu,
        "shimmer_cpu_seconds_per_frame_both_components": r["frame_cpu_seconds"],
        "opencv_threads": cv2.getNumThreads(),
        "shimmer_seconds_per_frame_both_components": r["frame_seconds"],
        "shimmer_plan_seconds": r["plan_seconds"],
        "speedup_per_component": best / (r["frame_seconds"] / 2),
        "max_diff_over_max_flow": diff,
    }


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--peer":
        return peer_main(sys.argv[2:])
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "shimmer", "--example", "decompose_bench"], cwd=ROOT, check=True)
    shape = (32, 128, 128) if a.quick else (128, 512, 512)
    gsize = (270, 480) if a.quick else (1080, 1920)
    res = {
        "machine": f"{os.cpu_count()} cores",
        "load_before": os.getloadavg(),
        "check_96": check_wavelet((96, 96, 96)),
        "wavelet": bench_wavelet(shape),
        "wavelet_shape": shape,
        "padded": bench_padded((30, 120, 214) if a.quick else (100, 480, 854)),
        "gaussian": bench_gaussian(*gsize, 2 if a.quick else 3),
    }
    with open(os.path.join(OUT, "decompose_bench.json"), "w") as f:
        json.dump(res, f, indent=2)
    wv = res["wavelet"]
    peer = next(v for k, v in wv.items() if k.startswith("pywt"))
    print(f"\nwavelet3d db6, 3 levels, 5 iterations, {shape[0]}×{shape[1]}×{shape[2]} complex, {res['machine']}")
    print("| run | wall (s) | CPU (s) | × PyWavelets (wall) | × PyWavelets (CPU) | peak RSS (GiB) | volume copies |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for k, v in wv.items():
        if "seconds" in v:
            print(f"| {k} | {v['seconds']:.2f} | {v['cpu_seconds']:.2f} | {peer['seconds'] / v['seconds']:.1f} | "
                  f"{peer['cpu_seconds'] / v['cpu_seconds']:.1f} | {v['peak_rss_bytes'] / 2**30:.2f} | {v['volume_copies']:.2f} |")
    pd = res["padded"]
    print(f"| shimmer decompose_volume, {pd['shape']} ({pd['transform']}) | {pd['seconds']:.2f} | {pd['cpu_seconds']:.2f} | | | "
          f"{pd['peak_rss_bytes'] / 2**30:.2f} | {pd['volume_copies']:.2f} |")
    print(f"one wavelet3d transform: forward {wv['shimmer transform']['forward']:.3f} s, inverse {wv['shimmer transform']['inverse']:.3f} s")
    print("agreement with PyWavelets on 96³ (relative L2):", json.dumps(res["check_96"]))
    g = res["gaussian"]
    print(f"\nGaussian camera model {g['size'][1]}×{g['size'][0]}, σ = {g['sigma']}, kernel {g['ksize_wh']}")
    print(f"OpenCV GaussianBlur: {g['opencv_seconds_per_component']:.3f} s wall, {g['opencv_cpu_seconds_per_component']:.3f} s CPU per component ({g['opencv_threads']} threads)")
    print(f"shimmer: {g['shimmer_seconds_per_frame_both_components']:.4f} s wall, {g['shimmer_cpu_seconds_per_frame_both_components']:.4f} s CPU per frame (both components): "
          f"{g['speedup_per_component']:.1f}× per component (wall), "
          f"{g['opencv_cpu_seconds_per_component'] / (g['shimmer_cpu_seconds_per_frame_both_components'] / 2):.1f}× (CPU); "
          f"max difference {g['max_diff_over_max_flow']:.2e} of max |flow|")
    print("load average:", os.getloadavg())


if __name__ == "__main__":
    main()
