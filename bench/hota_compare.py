#!/usr/bin/env python3
"""Compares shimmer's HOTA scores (`metrics::hota`) with PyPI trackeval 1.3.0's `HOTA` class.

For each MOTChallenge sequence in ../shared/data/mot_reference (TUD-Campus, TUD-Stadtmitte) it
feeds trackeval's `HOTA.eval_sequence` directly (no dataset class, so no preprocessing: every
row of gt.txt is a ground-truth object, every row of test.txt a tracker box, box IoU as
similarity via trackeval's own `_calculate_box_ious`), runs shimmer's `hota` example
(`cargo run -p shimmer --example hota -- GT TEST`, the dev profile, which this workspace
optimises; it prints the `HotaScores` JSON)
and prints both, per metric the largest absolute difference over the 19 alphas, and exits 1
when any difference exceeds 1e-6.

Setup (from the repository root):
    python3 -m venv bench/.venv
    bench/.venv/bin/pip install numpy scipy
    bench/.venv/bin/pip install --no-deps trackeval==1.3.0   # HOTA needs only numpy + scipy
Run:
    bench/.venv/bin/python bench/hota_compare.py

Timing: both sides are timed from the file paths to the scores (file reading and parsing
included on both sides); shimmer's figure is measured inside the example, so process start-up
and cargo are excluded, and trackeval's covers loading the text files, the IoUs and
`eval_sequence`.
"""
import json
import os
import subprocess
import sys
import time

import numpy as np

# trackeval predates NumPy 2 in places; restore the removed aliases before importing it.
for _name, _type in (("float", float), ("int", int), ("bool", bool)):
    if not hasattr(np, _name):
        setattr(np, _name, _type)

import io as _io  # noqa: E402
import contextlib  # noqa: E402

with contextlib.redirect_stdout(_io.StringIO()):  # trackeval prints a notice about BURST
    from trackeval.datasets._base_dataset import _BaseDataset  # noqa: E402
    from trackeval.metrics.hota import HOTA  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
DATA = os.path.join(ROOT, "..", "shared", "data", "mot_reference")
SEQUENCES = ["TUD-Campus", "TUD-Stadtmitte"]
TOL = 1e-6
# trackeval name -> shimmer JSON field, per-alpha arrays.
ARRAYS = [
    ("HOTA", "hota"), ("DetA", "det_a"), ("AssA", "ass_a"), ("DetRe", "det_re"),
    ("DetPr", "det_pr"), ("AssRe", "ass_re"), ("AssPr", "ass_pr"), ("LocA", "loc_a"),
    ("HOTA_TP", "tp"), ("HOTA_FN", "fn"), ("HOTA_FP", "fp"),
]
SCALARS = [("HOTA(0)", "hota_0"), ("LocA(0)", "loc_a_0"), ("HOTALocA(0)", "hota_loc_a_0")]


def load(path):
    """frame -> (ids, boxes xywh) in file order, as trackeval's MOTChallenge loader reads them."""
    rows = np.loadtxt(path, delimiter=",", ndmin=2)
    frames = {}
    for r in rows:
        f = int(r[0])
        frames.setdefault(f, ([], []))
        frames[f][0].append(int(r[1]))
        frames[f][1].append(r[2:6])
    return frames


def trackeval_scores(gt_path, test_path):
    gt, tr = load(gt_path), load(test_path)
    last = max(list(gt) + list(tr))
    gt_map = {g: i for i, g in enumerate(sorted({i for ids, _ in gt.values() for i in ids}))}
    tr_map = {t: i for i, t in enumerate(sorted({i for ids, _ in tr.values() for i in ids}))}
    data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": [],
            "num_gt_ids": len(gt_map), "num_tracker_ids": len(tr_map),
            "num_gt_dets": sum(len(v[0]) for v in gt.values()),
            "num_tracker_dets": sum(len(v[0]) for v in tr.values())}
    for f in range(1, last + 1):
        g_ids, g_box = gt.get(f, ([], []))
        t_ids, t_box = tr.get(f, ([], []))
        data["gt_ids"].append(np.array([gt_map[i] for i in g_ids], dtype=int))
        data["tracker_ids"].append(np.array([tr_map[i] for i in t_ids], dtype=int))
        gb = np.array(g_box, dtype=float).reshape(-1, 4)
        tb = np.array(t_box, dtype=float).reshape(-1, 4)
        data["similarity_scores"].append(_BaseDataset._calculate_box_ious(gb, tb, box_format="xywh"))
    return HOTA().eval_sequence(data)


def shimmer_scores(gt_path, test_path):
    out = subprocess.run(
        ["cargo", "run", "--quiet", "-p", "shimmer", "--example", "hota", "--", gt_path, test_path],
        cwd=ROOT, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main():
    worst = 0.0
    for seq in SEQUENCES:
        gt_path = os.path.join(DATA, seq, "gt.txt")
        test_path = os.path.join(DATA, seq, "test.txt")
        t0 = time.perf_counter()
        ref = trackeval_scores(gt_path, test_path)
        t_ref = time.perf_counter() - t0
        ours = shimmer_scores(gt_path, test_path)
        print(f"== {seq}")
        print(f"{'metric':<12} {'trackeval mean':>16} {'shimmer mean':>16} {'max |diff|':>10}")
        for te, sh in ARRAYS:
            a = np.asarray(ref[te], dtype=float)
            b = np.array([row[sh] for row in ours["per_alpha"]], dtype=float)
            d = float(np.max(np.abs(a - b)))
            worst = max(worst, d)
            mean_sh = ours[sh] if sh in ours else float(np.mean(b))
            print(f"{te:<12} {np.mean(a):16.9f} {mean_sh:16.9f} {d:10.3g}")
            if te in ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr"):
                dm = abs(float(np.mean(a)) - ours[sh])
                worst = max(worst, dm)
        for te, sh in SCALARS:
            d = abs(float(ref[te]) - ours[sh])
            worst = max(worst, d)
            print(f"{te:<12} {float(ref[te]):16.9f} {ours[sh]:16.9f} {d:10.3g}")
        print(f"time, files to scores: trackeval {t_ref * 1e3:.1f} ms, shimmer {ours['seconds'] * 1e3:.1f} ms")
    print(f"largest difference {worst:.3g} (tolerance {TOL:g})")
    return 0 if worst <= TOL else 1


if __name__ == "__main__":
    sys.exit(main())
