#!/usr/bin/env python3
"""Peer of shimmer's real-time preset in OpenCV: DIS flow, Gaussian camera model, pooled
mean + 5 sigma threshold, opening/closing, 8-connected components, boxes.

Usage: bench/.venv/bin/python bench/realtime_peer.py FRAMES_DIR OUT.txt [--threads 2]
(bench/realtime_bench.py imports `run` and times it next to shimmer's pipelines).

Per field k (flow from frame k to frame k+1, 0-based):
  * frames read with cv2.imread(..., IMREAD_UNCHANGED), each once (frame k+1 is kept for the
    next pair); both frames of the pair stretched to 8-bit grey by the pair's joint min and max,
    (x - lo) * 255 / (hi - lo), rounded and saturated (cv2.convertScaleAbs), as shimmer's DIS
    stretches a pair (identity for a constant pair);
  * flow = cv2.DISOpticalFlow_create(DISOPTICAL_FLOW_PRESET_ULTRAFAST) with setFinestScale(0)
    (the same DIS parameters as shimmer's real-time preset: patch 8, stride 4, 12 iterations,
    no variational refinement, down to full resolution), .calc(g_k, g_k+1);
  * camera = cv2.GaussianBlur of each component, sigma_y = rows/7, sigma_x = cols/7, kernel
    truncated at 2 sigma (size 2*ceil(2 sigma)+1), BORDER_REPLICATE;
  * magnitude of flow - camera; threshold = mean + 5 std of the magnitudes pooled over the last
    5 fields (this one included; population std from per-field cv2.meanStdDev);
  * mask = magnitude > threshold, opened with a radius-1 then closed with a radius-2 disk
    (cv2.MORPH_ELLIPSE of size 2r+1: the 5x5 ellipse is OpenCV's, a little fuller than the
    Euclidean disk x^2+y^2 <= 4);
  * 8-connected components (cv2.connectedComponentsWithStats), area >= 10 kept, each written as
    MOTChallenge `k+1,-1,left,top,width,height,1,-1,-1,-1`, as the field is done.
`run` returns the wall time from before reading the first frame to after the file is closed.
"""
import argparse
import collections
import math
import os
import re
import time

import cv2
import numpy as np

PARAMS = {"k": 5.0, "window": 5, "open_radius": 1, "close_radius": 2, "min_area": 10,
          "camera_sigma_fraction": 1.0 / 7.0, "truncate": 2.0}


def natural_key(name):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def frame_paths(folder):
    exts = (".png", ".tif", ".tiff", ".jpg", ".jpeg")
    names = [n for n in os.listdir(folder) if n.lower().endswith(exts)]
    return [os.path.join(folder, n) for n in sorted(names, key=natural_key)]


def read_grey(path):
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise RuntimeError(f"cannot read {path}")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return img


def stretch_pair(a, b):
    lo_a, hi_a, _, _ = cv2.minMaxLoc(a)
    lo_b, hi_b, _, _ = cv2.minMaxLoc(b)
    lo, hi = min(lo_a, lo_b), max(hi_a, hi_b)
    if hi > lo:
        k = 255.0 / (hi - lo)
        return (cv2.convertScaleAbs(a, alpha=k, beta=-lo * k),
                cv2.convertScaleAbs(b, alpha=k, beta=-lo * k))
    return cv2.convertScaleAbs(a), cv2.convertScaleAbs(b)


def disk(r):
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def run(frames_dir, out_path, threads=2, max_frames=None, p=PARAMS):
    """Detect on every field of `frames_dir`, write `out_path`; returns a dict of figures."""
    cv2.setNumThreads(threads)
    paths = frame_paths(frames_dir)
    if max_frames:
        paths = paths[:max_frames]
    if len(paths) < 2:
        raise RuntimeError(f"{frames_dir}: fewer than 2 frames")
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)
    dis.setFinestScale(0)
    k_open, k_close = disk(p["open_radius"]), disk(p["close_radius"])
    history = collections.deque(maxlen=p["window"])  # (mean, mean of squares) per field
    n_dets = 0
    t0 = time.perf_counter()
    prev = read_grey(paths[0])
    rows, cols = prev.shape
    sy, sx = rows * p["camera_sigma_fraction"], cols * p["camera_sigma_fraction"]
    ksize = (2 * math.ceil(p["truncate"] * sx) + 1, 2 * math.ceil(p["truncate"] * sy) + 1)
    with open(out_path, "w") as out:
        for k in range(len(paths) - 1):
            cur = read_grey(paths[k + 1])
            g0, g1 = stretch_pair(prev, cur)
            flow = dis.calc(g0, g1, None)
            camera = cv2.GaussianBlur(flow, ksize, sigmaX=sx, sigmaY=sy,
                                      borderType=cv2.BORDER_REPLICATE)
            comp = cv2.subtract(flow, camera)
            mag = cv2.magnitude(comp[..., 0].copy(), comp[..., 1].copy())
            m, s = cv2.meanStdDev(mag)
            m, s = float(m[0, 0]), float(s[0, 0])
            history.append((m, s * s + m * m))
            mean = sum(h[0] for h in history) / len(history)
            var = sum(h[1] for h in history) / len(history) - mean * mean
            thr = mean + p["k"] * math.sqrt(max(var, 0.0))
            mask = np.greater(mag, thr).view(np.uint8)
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k_open)
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, k_close)
            n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            lines = []
            for i in range(1, n):
                left, top, w, h, area = (int(v) for v in stats[i])
                if area >= p["min_area"]:
                    lines.append(f"{k + 1},-1,{left},{top},{w},{h},1,-1,-1,-1\n")
            out.writelines(lines)
            n_dets += len(lines)
            prev = cur
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "frames": len(paths), "fields": len(paths) - 1,
            "detections": n_dets, "threads": threads, "params": dict(p),
            "opencv": cv2.__version__}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("frames", help="folder of frames")
    ap.add_argument("out", help="MOTChallenge detections file to write")
    ap.add_argument("--threads", type=int, default=2, help="cv2.setNumThreads (default 2)")
    ap.add_argument("--frames-max", type=int, default=None, help="use only the first N frames")
    a = ap.parse_args()
    r = run(a.frames, a.out, a.threads, a.frames_max)
    print(f"{r['detections']} detections in {r['fields']} fields, {r['wall_s']:.2f} s "
          f"({r['frames'] / r['wall_s']:.1f} frames/s)")


if __name__ == "__main__":
    main()
