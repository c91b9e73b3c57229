"""Issue 5 benchmarks: the wavelet3d decomposition (Algorithm 2) against PyWavelets
implementations of the same two loops (signal domain: 4 transforms per iteration; coefficient
domain: one forward, elementwise iterations, two inverses), each timed against the shimmer
loop doing the same work, shimmer on 1 and on 2 threads (PyWavelets is single-threaded); and
the Gaussian camera model against FFT convolutions (SciPy `fftconvolve`, 2-D and separable;
OpenCV's DFT-based `filter2D`) and OpenCV's direct `GaussianBlur`, with the same truncated
kernel and replicated borders, on 1 and 2 threads. Not a test: run it by hand when the
machine is quiet.

    python3 -m venv bench/.venv && bench/.venv/bin/pip install PyWavelets numpy scipy opencv-contrib-python-headless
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


def timed(cmd, threads=None):
    """Runs cmd under /usr/bin/time -v (with RAYON_NUM_THREADS=threads when given):
    (stdout, wall seconds, peak RSS in bytes)."""
    env = dict(os.environ)
    if threads is not None:
        env["RAYON_NUM_THREADS"] = str(threads)
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, capture_output=True, text=True, env=env)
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


def normalised(f):
    """f divided by its range over both components (1 when constant), as shimmer does."""
    lo = min(f.real.min(), f.imag.min())
    hi = max(f.real.max(), f.imag.max())
    scale = hi - lo if hi > lo else 1.0
    return f / f.real.dtype.type(scale), scale


def pywt_loop(f, iterations, lam=1.0, mu=1.0):
    """Algorithm 2 in the signal domain as shimmer's `decompose_signal_domain` runs it (same
    normalisation by the range, Gauss-Seidel order): 2 forward + 2 inverse transforms per
    iteration."""
    import pywt

    f, scale = normalised(f)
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


def pywt_coef_loop(f, iterations, lam=1.0, mu=1.0, tolerance=0.0):
    """Algorithm 2 in the coefficient domain, as shimmer's default `decompose` runs it for an
    orthonormal plan (periodised db6 on sizes divisible by 2^3: W W* = I, so P(x, t) =
    W*(CShrink(W x, t)) becomes CShrink on the coefficients and the norms are kept): one
    forward `wavedecn`, the iterations elementwise on the coefficient arrays (the coarsest
    band goes wholly to u), one `waverecn` each for u and v."""
    import pywt

    f, scale = normalised(f)
    c = pywt.wavedecn(f, "db6", mode="periodization", level=3)
    t_mu, t_lam = f.real.dtype.type(2 * mu), f.real.dtype.type(2 * lam)
    keys = [(lvl, k) for lvl in range(1, len(c)) for k in c[lvl]]
    z = [c[lvl][k] for lvl, k in keys]
    u = [np.zeros_like(a) for a in z]
    v = [np.zeros_like(a) for a in z]
    coarse2 = float(np.vdot(c[0], c[0]).real)
    changes = []
    for it in range(iterations):
        du2, dv2 = coarse2 if it == 0 else 0.0, 0.0
        for j, zj in enumerate(z):
            v_new = shrink_residual(zj - u[j], t_mu)
            u_new = shrink(zj - v_new, t_lam)
            dv, du = v_new - v[j], u_new - u[j]
            dv2 += float(np.vdot(dv, dv).real)
            du2 += float(np.vdot(du, du).real)
            u[j], v[j] = u_new, v_new
        changes.append((np.sqrt(du2), np.sqrt(dv2)))
        if max(changes[-1]) < tolerance:
            break
    cu = [c[0]] + [dict() for _ in c[1:]]
    cv = [np.zeros_like(c[0])] + [dict() for _ in c[1:]]
    for (lvl, k), a, b in zip(keys, u, v):
        cu[lvl][k] = a
        cv[lvl][k] = b
    del c, z, u, v
    uu = pywt.waverecn(cu, "db6", mode="periodization")
    del cu
    vv = pywt.waverecn(cv, "db6", mode="periodization")
    return uu * scale, vv * scale


def peer_main(argv):
    """`--peer LOOP T H W ITER [IN OUT_PREFIX]`: the timed PyWavelets run, in its own process;
    LOOP = signal (`pywt_loop`) | coef (`pywt_coef_loop`)."""
    loop = argv[0]
    argv = argv[1:]
    t, h, w, it = map(int, argv[:4])
    if len(argv) > 4:
        f = np.fromfile(argv[4], dtype=np.complex64).reshape(t, h, w)
    else:
        rng = np.random.default_rng(1)
        f = (rng.standard_normal((t, h, w), dtype=np.float32) + 1j * rng.standard_normal((t, h, w), dtype=np.float32)).astype(np.complex64)
    t0 = time.perf_counter()
    c0 = time.process_time()
    u, v = (pywt_coef_loop if loop == "coef" else pywt_loop)(f, it)
    secs = time.perf_counter() - t0
    cpu = time.process_time() - c0
    if len(argv) > 5:
        u.astype(np.complex64).tofile(argv[5] + ".u.c64")
        v.astype(np.complex64).tofile(argv[5] + ".v.c64")
    print(json.dumps({"stage": "pywt", "loop": loop, "seconds": secs, "cpu_seconds": cpu, "dtype": str(f.dtype), "threads": 1}))


# ---------------------------------------------------------------- checks and timings

def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def check_wavelet(shape):
    """Same volume through both PyWavelets loops and both shimmer loops: relative L2
    differences, like for like (same loop) and across loops."""
    t, h, w = shape
    rng = np.random.default_rng(7)
    f = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)
    z, y, x = np.meshgrid(np.arange(t), np.arange(h), np.arange(w), indexing="ij")
    f += (4 * np.exp(-((x - w / 3 - z) ** 2 + (y - h / 2) ** 2) / 50.0)).astype(np.complex64)
    path = os.path.join(OUT, "check.c64")
    f.tofile(path)
    out = {}
    for loop in ["coef", "signal"]:
        prefix = os.path.join(OUT, "pywt_" + loop)
        subprocess.run([sys.executable, __file__, "--peer", loop, *map(str, shape), "5", path, prefix], check=True, capture_output=True)
        prefix = os.path.join(OUT, "shimmer_" + loop)
        subprocess.run([EXE, "wavelet", *map(str, shape), loop, "5", path, prefix], check=True, capture_output=True)
    for side in ["pywt", "shimmer"]:
        for loop in ["coef", "signal"]:
            for part in ["u", "v"]:
                name = os.path.join(OUT, f"{side}_{loop}.{part}.c64")
                out[(side, loop, part)] = np.fromfile(name, dtype=np.complex64)
                os.remove(name)
    os.remove(path)

    def pair(a, b):
        return {"cartoon_rel_diff": rel(out[a + ("u",)], out[b + ("u",)]), "texture_rel_diff": rel(out[a + ("v",)], out[b + ("v",)])}

    return {
        "shape": list(shape),
        "shimmer coef vs pywt coef (same loop)": pair(("shimmer", "coef"), ("pywt", "coef")),
        "shimmer signal vs pywt signal (same loop)": pair(("shimmer", "signal"), ("pywt", "signal")),
        "shimmer coef vs pywt signal": pair(("shimmer", "coef"), ("pywt", "signal")),
        "pywt coef vs pywt signal": pair(("pywt", "coef"), ("pywt", "signal")),
    }


def bench_wavelet(shape):
    """Each loop on both sides; shimmer on 1 and 2 threads, PyWavelets (single-threaded)."""
    t, h, w = shape
    volume_bytes = t * h * w * 8
    rows = {}
    for loop in ["coef", "signal"]:
        for threads in [1, 2]:
            out, wall, rss = timed([EXE, "wavelet", *map(str, shape), loop, "5"], threads)
            r = json.loads(out)
            rows[f"shimmer {loop} {r['threads']}t"] = {"side": "shimmer", "loop": loop, "threads": r["threads"], "seconds": r["seconds"],
                                                      "cpu_seconds": r["cpu_seconds"], "peak_rss_bytes": rss, "volume_copies": rss / volume_bytes,
                                                      "transform": r["transform"]}
    for loop in ["coef", "signal"]:
        out, wall, rss = timed([sys.executable, __file__, "--peer", loop, *map(str, shape), "5"])
        r = json.loads(out)
        rows[f"pywt {loop} 1t"] = {"side": "pywt", "loop": loop, "threads": 1, "dtype": r["dtype"], "seconds": r["seconds"],
                                   "cpu_seconds": r["cpu_seconds"], "peak_rss_bytes": rss, "volume_copies": rss / volume_bytes}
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
            "volume_copies": rss / (t * h * w * 8), "transform": r["transform"], "threads": r["threads"]}


def gaussian_kernel(sigma, truncate=2.0):
    """shimmer's `gaussian_kernel`: exp(−k²/2σ²) for |k| ≤ ceil(truncate·σ), normalised (f64)."""
    r = int(np.ceil(truncate * sigma))
    k = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-k * k / (2.0 * sigma * sigma))
    return g / g.sum()


def best_of(reps, f):
    """Best wall time of `reps` calls of f, mean CPU time (this process, all threads) per
    call, and the last result."""
    best, out = float("inf"), None
    c0 = time.process_time()
    for _ in range(reps):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, (time.process_time() - c0) / reps, out


def bench_gaussian(h, w, reps):
    """One frame (u and v) through shimmer's GaussianSmoother on 1 and 2 threads and through
    the peers, all with σ = round(size/7), the kernel truncated at ceil(2σ) and replicated
    borders; times are per frame (both components: shimmer smooths u + i·v in one complex
    pass, the peers u then v)."""
    import cv2
    from scipy import signal

    rng = np.random.default_rng(3)
    # A camera-like field plus noise, u then v.
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    u = (2 + 0.001 * xx + 0.5 * rng.standard_normal((h, w))).astype(np.float32)
    v = (-1 + 0.002 * yy + 0.5 * rng.standard_normal((h, w))).astype(np.float32)
    path = os.path.join(OUT, "field.f32")
    np.concatenate([u.ravel(), v.ravel()]).tofile(path)
    sy, sx = round(h / 7), round(w / 7)
    ky, kx = gaussian_kernel(sy), gaussian_kernel(sx)
    ry, rx = len(ky) // 2, len(kx) // 2
    ksize = (len(kx), len(ky))  # OpenCV's (width, height)
    max_flow = float(np.max(np.hypot(u, v)))

    shimmer = {}
    out_path = os.path.join(OUT, "smoothed.f32")
    for threads in [1, 2]:
        out, _, rss = timed([EXE, "gaussian", str(h), str(w), str(max(reps, 10)), path, out_path], threads)
        r = json.loads(out)
        shimmer[threads] = {"seconds_per_frame": r["frame_seconds"], "cpu_seconds_per_frame": r["frame_cpu_seconds"],
                            "plan_seconds": r["plan_seconds"], "threads": r["threads"]}
    s = np.fromfile(out_path, dtype=np.float32)
    su, sv = s[: h * w].reshape(h, w), s[h * w :].reshape(h, w)
    os.remove(path)
    os.remove(out_path)

    k2 = np.outer(ky, kx).astype(np.float32)
    ky32, kx32 = ky.astype(np.float32)[:, None], kx.astype(np.float32)[None, :]

    def fft2d(x):
        return signal.fftconvolve(np.pad(x, ((ry, ry), (rx, rx)), mode="edge"), k2, mode="valid")

    def fft_separable(x):
        a = signal.fftconvolve(np.pad(x, ((0, 0), (rx, rx)), mode="edge"), kx32, mode="valid", axes=1)
        return signal.fftconvolve(np.pad(a, ((ry, ry), (0, 0)), mode="edge"), ky32, mode="valid", axes=0)

    def gaussian_blur(x):
        return cv2.GaussianBlur(x, ksize, sigmaX=sx, sigmaY=sy, borderType=cv2.BORDER_REPLICATE)

    def filter2d(x):
        # Correlation with the (symmetric) 2-D kernel; OpenCV runs it through its DFT for
        # kernels this large.
        return cv2.filter2D(x, cv2.CV_32F, k2, borderType=cv2.BORDER_REPLICATE)

    peers = [
        ("scipy fftconvolve 2-D (padded frame * 2-D kernel)", fft2d, None),
        ("scipy fftconvolve separable (rows then columns, 1-D FFTs)", fft_separable, None),
        ("OpenCV filter2D (DFT)", filter2d, 1),
        ("OpenCV filter2D (DFT)", filter2d, 2),
        ("OpenCV GaussianBlur (direct separable)", gaussian_blur, 1),
        ("OpenCV GaussianBlur (direct separable)", gaussian_blur, 2),
    ]
    default_cv_threads = cv2.getNumThreads()
    rows = []
    for name, fn, cv_threads in peers:
        if cv_threads is not None:
            cv2.setNumThreads(cv_threads)
            threads = cv2.getNumThreads()
        else:
            threads = 1  # scipy.fft with its default workers=1
        secs, cpu, (pu, pv) = best_of(reps, lambda: (fn(u), fn(v)))
        diff = max(float(np.max(np.abs(su - pu))), float(np.max(np.abs(sv - pv)))) / max_flow
        rows.append({"peer": name, "threads": threads, "seconds_per_frame": secs, "cpu_seconds_per_frame": cpu,
                     "max_diff_over_max_flow": diff})
    cv2.setNumThreads(default_cv_threads)
    return {"size": [h, w], "sigma": [sy, sx], "radii": [ry, rx], "ksize_wh": list(ksize), "reps": reps,
            "shimmer": shimmer, "peers": rows}


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--peer":
        return peer_main(sys.argv[2:])
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "shimmer", "--example", "decompose_bench"], cwd=ROOT, check=True)
    # db6 on 3 levels needs every axis ≥ 12 · 2^3 = 96 for both sides to run the same transform.
    shape = (96, 128, 128) if a.quick else (128, 512, 512)
    gsize = (270, 480) if a.quick else (1080, 1920)
    res = {"machine": f"{os.cpu_count()} cores", "load_before": os.getloadavg()}
    res["check"] = check_wavelet((96, 96, 96))  # 3 levels on both sides (db6 needs 96/2^3 ≥ 12)
    res["load_after_check"] = os.getloadavg()
    res["wavelet_shape"] = shape
    res["wavelet"] = bench_wavelet(shape)
    res["load_after_wavelet"] = os.getloadavg()
    res["padded"] = bench_padded((30, 120, 214) if a.quick else (100, 480, 854))
    res["load_after_padded"] = os.getloadavg()
    res["gaussian"] = bench_gaussian(*gsize, 2 if a.quick else 3)
    res["load_after"] = os.getloadavg()
    with open(os.path.join(OUT, "decompose_bench.json"), "w") as f:
        json.dump(res, f, indent=2)

    wv = res["wavelet"]
    print(f"\nwavelet3d db6, 3 levels, 5 iterations, {shape[0]}×{shape[1]}×{shape[2]} complex64, {res['machine']}, "
          f"load {res['load_before'][0]:.2f} → {res['load_after_wavelet'][0]:.2f}")
    print("| run | threads | wall (s) | CPU (s) | peer, same loop | × peer, wall | × peer, CPU | peak RSS (GiB) | volume copies |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for k, v in wv.items():
        if "seconds" not in v:
            continue
        peer = wv[f"pywt {v['loop']} 1t"]
        print(f"| {k} | {v['threads']} | {v['seconds']:.2f} | {v['cpu_seconds']:.2f} | pywt {v['loop']} | {peer['seconds'] / v['seconds']:.1f} | "
              f"{peer['cpu_seconds'] / v['cpu_seconds']:.1f} | {v['peak_rss_bytes'] / 2**30:.2f} | {v['volume_copies']:.2f} |")
    mixed = wv["pywt signal 1t"]["seconds"] / wv["shimmer coef 2t"]["seconds"]
    print(f"not the same work: pywt signal loop / shimmer coef loop on 2 threads = {mixed:.1f}×")
    pd = res["padded"]
    print(f"shimmer decompose_volume, {pd['shape']} ({pd['transform']}, {pd['threads']} threads): {pd['seconds']:.2f} s, "
          f"{pd['cpu_seconds']:.2f} s CPU, {pd['peak_rss_bytes'] / 2**30:.2f} GiB, {pd['volume_copies']:.2f} copies")
    print(f"one wavelet3d transform: forward {wv['shimmer transform']['forward']:.3f} s, inverse {wv['shimmer transform']['inverse']:.3f} s")
    print("agreement (relative L2):", json.dumps(res["check"], indent=1))

    g = res["gaussian"]
    print(f"\nGaussian camera model {g['size'][1]}×{g['size'][0]}, σ = {g['sigma']}, kernel {g['ksize_wh']} (w × h), "
          f"per frame (u and v), best of {g['reps']}, load {res['load_after_padded'][0]:.2f} → {res['load_after'][0]:.2f}")
    print("| run | threads | wall per frame (s) | CPU per frame (s) | ÷ shimmer 1 thread, wall | ÷ shimmer 2 threads, wall | max diff / max flow |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    s1, s2 = g["shimmer"][1]["seconds_per_frame"], g["shimmer"][2]["seconds_per_frame"]
    for t in [1, 2]:
        r = g["shimmer"][t]
        print(f"| shimmer GaussianSmoother | {r['threads']} | {r['seconds_per_frame']:.4f} | {r['cpu_seconds_per_frame']:.4f} | | | |")
    for r in g["peers"]:
        print(f"| {r['peer']} | {r['threads']} | {r['seconds_per_frame']:.4f} | {r['cpu_seconds_per_frame']:.4f} | "
              f"{r['seconds_per_frame'] / s1:.1f} | {r['seconds_per_frame'] / s2:.1f} | {r['max_diff_over_max_flow']:.2e} |")
    print("load average:", os.getloadavg())


if __name__ == "__main__":
    main()
