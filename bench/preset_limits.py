#!/usr/bin/env python3
"""Where each simulated tune scene loses its object (issue 14, item 1).

For every simulated objects case of a manifest's tune split (default eval/tune.toml), simulates
it, runs `shimmer detect --save-stages` with the default pipeline (or --config), and measures
at each stage how visible the object is:

- speed: the object's true speed relative to the camera (px/field; the simulator's truth/flow
  minus truth/camera, mean over its box);
- flow EPE: the estimated flow's mean end-point error against the truth flow over the frame
  (turbulence the flow sees, plus the flow's own error);
- resid 1, resid 15: the compensated flow's error against the true relative flow (truth/flow
  minus truth/camera), mean magnitude over the frame, of one field and of the mean of 15
  consecutive fields: how much of the turbulence and the flow's error the detector's temporal
  integration removes (it falls as 1/15 where the turbulence's tilt telescopes);
- z 1, z 15: the object's contrast in the cartoon `u`: (mean |u| over its box − median |u| of
  the frame) / (1.4826 · MAD of |u|), for one field and for the mean of the 15 fields centred on
  it (the detector's `integrate`), median over the frames the object is in; the detector
  needs its peak above k = 5 and its region above grow_k = 3;
- det, trk: the fraction of the object's frames with a detection (detections.txt), with a
  reported track box (tracks.txt), whose centre lies in the object's box;
- F1, MOTA of the tracks (metrics.json).

Needs numpy. Usage:
    python3 bench/preset_limits.py [--shimmer target/release/shimmer] [--out bench/out/limits]
        [--manifest eval/tune.toml] [--config C.toml] [--only TEXT]
Prints a Markdown table (docs/choices.md, "Where each tune scene loses its object").
"""

import argparse
import json
import os
import subprocess
import sys
import tomllib

import numpy as np

from flo import read_flo

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def volume(folder):
    names = sorted(n for n in os.listdir(folder) if n.endswith(".flo"))
    if not names:
        raise SystemExit(f"{folder}: no .flo files")
    return np.stack([read_flo(os.path.join(folder, n)) for n in names])


def read_mot(path):
    rows = {}
    if not os.path.exists(path):
        return rows
    for line in open(path):
        a = line.strip().split(",")
        if len(a) >= 6:
            rows.setdefault(int(a[0]), []).append([float(x) for x in a[2:6]])
    return rows


def centre_in(boxes, box):
    x, y, w, h = box
    return any(x <= bx + bw / 2 <= x + w and y <= by + bh / 2 <= y + h for bx, by, bw, bh in boxes)


def flags(sim):
    out = []
    for k, v in sim.items():
        out += [f"--{k.replace('_', '-')}", str(v)]
    return out


def measure(shimmer, name, sim, out, config):
    scene, run = os.path.join(out, name, "scene"), os.path.join(out, name, "run")
    subprocess.run([shimmer, "simulate", "scene", "--out", scene, "-q", *flags(sim)], check=True)
    cmd = [shimmer, "detect", os.path.join(scene, "frames"), "--out", run, "--save-stages", "--no-report", "-q"]
    cmd += ["--truth", os.path.join(scene, "gt.txt")] + (["--config", config] if config else [])
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    flow, cam = volume(os.path.join(run, "stages", "flow")), volume(os.path.join(run, "stages", "camera"))
    cartoon = volume(os.path.join(run, "stages", "cartoon"))
    comp = volume(os.path.join(run, "stages", "compensated"))
    tflow, tcam = volume(os.path.join(scene, "truth", "flow")), volume(os.path.join(scene, "truth", "camera"))
    truth = read_mot(os.path.join(scene, "gt.txt"))
    dets, trks = read_mot(os.path.join(run, "detections.txt")), read_mot(os.path.join(run, "tracks.txt"))
    mag = np.hypot(cartoon[..., 0], cartoon[..., 1])
    z = cartoon[..., 0] + 1j * cartoon[..., 1]
    fields = mag.shape[0]
    integrated = np.stack(
        [np.abs(z[max(0, k - 7) : min(fields, k + 8)].mean(0)) for k in range(fields)]
    )
    err = comp - (tflow - tcam)
    resid15 = np.mean([np.hypot(*err[a : a + 15].mean(0).transpose(2, 0, 1)).mean() for a in range(0, fields - 14, 7)])
    speeds, z1, z15, det, trk = [], [], [], [], []
    for k in range(fields):
        for box in truth.get(k + 1, []):
            x, y, w, h = box
            sl = (slice(max(0, int(round(y))), int(round(y + h))), slice(max(0, int(round(x))), int(round(x + w))))
            if mag[k][sl].size == 0:
                continue
            rel = (tflow[k][sl] - tcam[k][sl]).mean((0, 1))
            speeds.append(float(np.hypot(*rel)))
            for m, acc in ((mag[k], z1), (integrated[k], z15)):
                med = np.median(m)
                sigma = 1.4826 * np.median(np.abs(m - med))
                acc.append((m[sl].mean() - med) / sigma)
            det.append(centre_in(dets.get(k + 1, []), box))
            trk.append(centre_in(trks.get(k + 1, []), box))
    scores = json.load(open(os.path.join(run, "metrics.json")))
    return {
        "name": name,
        "speed": float(np.median(speeds)),
        "flow_epe": float(np.hypot(*(flow - tflow).transpose(3, 0, 1, 2)).mean()),
        "resid1": float(np.hypot(*err.transpose(3, 0, 1, 2)).mean()),
        "resid15": float(resid15),
        "z1": float(np.median(z1)),
        "z15": float(np.median(z15)),
        "det": float(np.mean(det)),
        "trk": float(np.mean(trk)),
        "f1": scores["paper"]["rates"]["f1"],
        "mota": scores["mot"]["mota"],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--shimmer", default=os.path.join(ROOT, "target", "release", "shimmer"))
    ap.add_argument("--manifest", default=os.path.join(ROOT, "eval", "tune.toml"))
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "out", "limits"))
    ap.add_argument("--config")
    ap.add_argument("--only", default="")
    a = ap.parse_args()
    if not os.access(a.shimmer, os.X_OK):
        sys.exit(f"{a.shimmer}: no shimmer binary (cargo build --release)")
    with open(a.manifest, "rb") as f:
        cases = tomllib.load(f)["case"]
    cases = [
        c for c in cases
        if c.get("split") == "tune" and c.get("kind") == "objects" and "simulate" in c and a.only in c["name"]
    ]
    print("| case | speed (px/field) | flow EPE (px) | resid 1 | resid 15 | z 1 | z 15 | det | trk | F1 | MOTA |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for c in cases:
        r = measure(a.shimmer, c["name"], c["simulate"], a.out, a.config)
        num = lambda v: "–" if v is None else f"{v:.3f}".replace("-", "−")
        print(
            f"| {r['name']} | {r['speed']:.2f} | {r['flow_epe']:.2f} | {r['resid1']:.2f} | {r['resid15']:.2f} | {num(r['z1'])} | {num(r['z15'])} "
            f"| {r['det']:.2f} | {r['trk']:.2f} | {num(r['f1'])} | {num(r['mota'])} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
