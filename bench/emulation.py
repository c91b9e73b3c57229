"""What the emulation scripts (`causal_emulation.py`, `velocity_emulation.py`) share: a run's
saved compensated flow, the ground-truth boxes, and the object's contrast."""
import glob

import numpy as np

from flo import read_flo


def compensated(run):
    """The compensated flow `V_c` a run saved (`--save-stages`), as a complex `(T, H, W)` array."""
    V = np.stack([read_flo(p) for p in sorted(glob.glob(f"{run}/stages/compensated/*.flo"))])
    return V[..., 0] + 1j * V[..., 1]


def boxes(gt_path):
    """Field k's true box `(x, y, w, h)` from a MOTChallenge file (frame k + 1, 1-based)."""
    gt = {}
    for line in open(gt_path):
        v = line.split(",")
        gt[int(v[0]) - 1] = tuple(int(float(x)) for x in v[2:6])
    return gt


def contrast(m, box):
    """`(mean of m over box − median(m)) / (1.4826 · MAD(m))`, `m` a field's magnitudes."""
    med = np.median(m)
    mad = 1.4826 * np.median(np.abs(m - med))
    x, y, w, h = box
    return (m[y : y + h, x : x + w].mean() - med) / mad
