#!/usr/bin/env python3
"""Object contrast of trailing means of the compensated flow, plain and shifted along a velocity (issue 16).

An emulation in numpy, not shimmer's code: does integrating the compensated flow V_c along the
object's motion (the x-t direction a directional atom would follow) lift a weak object above
the detector's k = 5, where a plain trailing mean at fixed pixels does not? On a run's saved
V_c (`--save-stages`), for field k and a window of n fields ending at it, it prints the median
over the clip of the object's contrast

    z = (mean |u| over its true box - the field's median) / (1.4826 * MAD)

for three means u of fields k - n + 1 .. k:
- plain: the complex mean at fixed pixels (what `detect.integration = "trailing"` does to the
  cartoon);
- oracle: each field shifted bilinearly by j * v (j fields back), v the object's mean image
  velocity fitted to the ground truth (an upper bound for velocity-matched integration);
- bank: per pixel the largest |mean| over 49 shifts, velocities -1.5 .. 1.5 px a field in
  steps of 0.5 on each axis (what a detector could do without knowing v; the maximum over
  the bank raises the background too).

    shimmer simulate scene --preset field5 --seed 5 --size 192 --frames 48 --out sim
    printf 'preset = "realtime"\\n' > rt.toml
    shimmer detect sim/frames --out run --config rt.toml --save-stages
    bench/.venv/bin/python bench/velocity_emulation.py run sim/gt.txt

(docs/choices.md also gives field1 with --seed 1 and courtyard2 with --seed 3, made likewise.)

Field k (the flow from frame k to k + 1, 0-based) is scored against the ground truth of
frame k (1-based k + 1 in the MOTChallenge file).
"""
import sys

import numpy as np

import emulation
from emulation import boxes, compensated


def shifted(a, dy, dx):
    """`a` moved by (dy, dx) px, bilinearly, edges replicated."""
    h, w = a.shape
    yy, xx = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    ys, xs = np.clip(yy - dy, 0, h - 1), np.clip(xx - dx, 0, w - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = ys - y0, xs - x0
    return a[y0, x0] * (1 - fy) * (1 - fx) + a[y1, x0] * fy * (1 - fx) + a[y0, x1] * (1 - fy) * fx + a[y1, x1] * fy * fx


def main(run, gt_path):
    V = compensated(run)
    T = len(V)
    gt = boxes(gt_path)

    def contrast(m, k):
        return emulation.contrast(m, gt[k])

    def mean_along(k, n, vx, vy):
        return sum(shifted(V[k - j].real, vy * j, vx * j) + 1j * shifted(V[k - j].imag, vy * j, vx * j) for j in range(n)) / n

    frames = np.arange(T)
    cx = np.array([gt[k][0] + gt[k][2] / 2 for k in frames])
    cy = np.array([gt[k][1] + gt[k][3] / 2 for k in frames])
    vx, vy = np.polyfit(frames, cx, 1)[0], np.polyfit(frames, cy, 1)[0]
    print(f"{T} fields; the object's mean image velocity ({vx:.2f}, {vy:.2f}) px a field")
    bank = [(a, b) for a in np.arange(-1.5, 1.51, 0.5) for b in np.arange(-1.5, 1.51, 0.5)]
    for n in [5, 9, 15, 21]:
        ks = range(n - 1, T)
        plain = np.median([contrast(np.abs(V[k - n + 1 : k + 1].mean(0)), k) for k in ks])
        oracle = np.median([contrast(np.abs(mean_along(k, n, vx, vy)), k) for k in ks[::3]])
        line = f"trailing {n:2d}: z plain {plain:.2f}, oracle-shifted {oracle:.2f}"
        if n in (9, 15):
            best = [contrast(np.max([np.abs(mean_along(k, n, a, b)) for a, b in bank], axis=0), k) for k in ks[::4]]
            line += f", bank of {len(bank)} {np.median(best):.2f}"
        print(line)


if __name__ == "__main__":
    main(*sys.argv[1:3])
