#!/usr/bin/env python3
"""Peer of crates/shimmer/benches/detect_track.rs: the same detection with SciPy, checked
against shimmer's detections, and py-motmetrics timed on TUD-Stadtmitte.

Usage: bench/.venv-mot/bin/python bench/detect_track_peer.py OUT_DIR DATA_DIR [OUT_DIR_2 ...]
(bench/detect_track.sh runs it with shimmer's 1-thread run as OUT_DIR and its 2-thread run as
OUT_DIR_2; every OUT_DIR's rust.json gives a row of the ratios). SciPy and py-motmetrics run on
one thread. Detection here: pooled mean + k·σ over the window (float64, two-pass per field),
mask > T, scipy.ndimage binary opening then closing with the same Euclidean disks (erosion
treats pixels beyond the border as foreground, dilation as background, as imageproc does),
8-connected labelling, areas / centroids (pixel centres at +0.5) / boxes, area ≥ min_area.
"""
import json
import os
import sys
import time

import numpy as np
from scipy import ndimage


def disk(r):
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return (x * x + y * y) <= r * r


def open_close(mask, r_open, r_close):
    if r_open > 0:
        d = disk(r_open)
        mask = ndimage.binary_erosion(mask, d, border_value=1)
        mask = ndimage.binary_dilation(mask, d, border_value=0)
    if r_close > 0:
        d = disk(r_close)
        mask = ndimage.binary_dilation(mask, d, border_value=0)
        mask = ndimage.binary_erosion(mask, d, border_value=1)
    return mask


def detect(mag, p):
    t = mag.shape[0]
    stats = []
    for i in range(t):
        x = mag[i].astype(np.float64)
        m = x.mean()
        stats.append((x.size, m, ((x - m) ** 2).sum()))
    thresholds, dets = [], []
    eight = np.ones((3, 3), bool)
    for i in range(t):
        n, mean, m2 = 0, 0.0, 0.0
        for nb, mb, m2b in stats[max(0, i + 1 - p["window"]):i + 1]:  # Chan et al. merge
            if n == 0:
                n, mean, m2 = nb, mb, m2b
                continue
            nn = n + nb
            d = mb - mean
            mean, m2, n = mean + d * nb / nn, m2 + m2b + d * d * n * nb / nn, nn
        std = np.sqrt(m2 / (n - 1)) if n > 1 else 0.0
        thr = mean + p["k"] * std
        thresholds.append(thr)
        mask = open_close(mag[i].astype(np.float64) > thr, p["open_radius"], p["close_radius"])
        labels, count = ndimage.label(mask, structure=eight)
        if count == 0:
            continue
        idx = np.arange(1, count + 1)
        areas = ndimage.sum_labels(np.ones_like(labels), labels, idx)
        rows, cols = np.indices(labels.shape)
        sy = ndimage.sum_labels(rows + 0.5, labels, idx)
        sx = ndimage.sum_labels(cols + 0.5, labels, idx)
        for k, sl in enumerate(ndimage.find_objects(labels)):
            a = int(areas[k])
            if a < p["min_area"]:
                continue
            r, c = sl
            dets.append({"frame": i, "cx": sx[k] / a, "cy": sy[k] / a, "area": a,
                         "bbox": [c.start, r.start, c.stop - c.start, r.stop - r.start]})
    return thresholds, dets


def median_time(n, f):
    ts, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return sorted(ts)[n // 2], out


def main():
    out, data = sys.argv[1], sys.argv[2]
    runs = [json.load(open(os.path.join(d, "rust.json"))) for d in [out] + sys.argv[3:]]
    rust = runs[0]
    t, h, w = rust["shape"]
    mag = np.fromfile(os.path.join(out, "mag.f32"), dtype="<f4").reshape(t, h, w)
    secs, (thr, dets) = median_time(3, lambda: detect(mag, rust["params"]))  # median of 3, as shimmer's
    # Agreement with shimmer: thresholds to 1e-9 relative (float64 sums in another order),
    # detections identical (integer areas and boxes; centroids to 1e-9 px).
    for r in runs:
        assert np.allclose(thr, r["thresholds"], rtol=1e-9, atol=0), "thresholds differ"
        assert len(dets) == len(r["detections"]), (len(dets), len(r["detections"]))
        for a, b in zip(dets, r["detections"]):
            assert a["frame"] == b["frame"] and a["area"] == b["area"] and a["bbox"] == b["bbox"], (a, b)
            assert abs(a["cx"] - b["cx"]) < 1e-9 and abs(a["cy"] - b["cy"]) < 1e-9, (a, b)
    print(f"scipy.ndimage detect {t}x{h}x{w} (1 thread, median of 3): {secs:.3f} s, {len(dets)} detections, identical to shimmer's")
    for r in runs:
        print(f"  shimmer detect_volume, {r['threads']} thread(s): {r['seconds']['detect']:.3f} s: "
              f"SciPy / shimmer = {secs / r['seconds']['detect']:.2f}×")
    res = {"detect_scipy": secs, "shimmer": [{"threads": r["threads"], "seconds": r["seconds"]} for r in runs]}
    st = os.path.join(data, "mot_reference", "TUD-Stadtmitte")
    if os.path.isdir(st):
        import motmetrics as mm

        paths = os.path.join(st, "gt.txt"), os.path.join(st, "test.txt")

        def load():
            return mm.io.loadtxt(paths[0]), mm.io.loadtxt(paths[1])

        def score(gt, ts):
            acc = mm.utils.compare_to_groundtruth(gt, ts, "iou", distth=0.5)
            return mm.metrics.create().compute(acc, metrics=mm.metrics.motchallenge_metrics, name="s")

        # Files already loaded (outside the timer): accumulate + metrics alone.
        gt, ts = load()
        secs_loaded, s = median_time(5, lambda: score(gt, ts))
        # Loading inside the timer.
        secs_loading, _ = median_time(5, lambda: score(*load()))
        secs_load_only, _ = median_time(5, load)
        print(f"py-motmetrics TUD-Stadtmitte (1 thread): accumulate + metrics, files loaded: {secs_loaded:.4f} s; "
              f"load + accumulate + metrics: {secs_loading:.4f} s (load alone {secs_load_only:.4f} s); "
              f"MOTA {float(s['mota'].iloc[0]):.6f} IDF1 {float(s['idf1'].iloc[0]):.6f}")
        for r in runs:
            e, el = r["seconds"]["evaluate_stadtmitte"], r["seconds"].get("evaluate_stadtmitte_with_loading")
            line = f"  shimmer evaluate, {r['threads']} thread(s): files read {e * 1e3:.3f} ms ({secs_loaded / e:.0f}×)"
            if el:
                line += f"; reading included {el * 1e3:.3f} ms ({secs_loading / el:.0f}×)"
            print(line)
        res["evaluate_py_motmetrics_files_loaded"] = secs_loaded
        res["evaluate_py_motmetrics_with_loading"] = secs_loading
        res["py_motmetrics_load_only"] = secs_load_only
    json.dump(res, open(os.path.join(out, "peer.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
