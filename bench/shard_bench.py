#!/usr/bin/env python3
"""Shards of one video (issue 18): overhead, merge time, expected speed-up, and which overlap
makes the merged run equal to the single-process one.

Runs, with the release `shimmer` binary:
  1. the single-process run of the clip (`shimmer detect`), timed, with its peak memory;
  2. for each overlap K of --overlaps, the N shards one after the other (`detect --shard i/N
     --shard-overlap K`), each timed with its peak memory, then `shimmer merge --compare` of them
     against the single run (its agreement: same tracks, box differences outside and at the
     seams), timed;
  3. figures: the overhead of the shards (their summed wall time over the single run's, minus 1,
     and the frames they read over the video's), the merge's time, and the speed-up to expect on
     n nodes, S(n) = T1 / (T1·(1/n + (2K + W + 1)/T) + s) (W: the stream's window, 0 without),
     with T1 the single run's CPU time and s the
     measured serial part (the merge's CPU time plus each shard's fixed cost, fitted over every
     shard of every K as the intercept of shard CPU time against frames read, 0 when negative),
     for the clip's T and for a 10-minute clip at 30 fps (T = 18,000). CPU seconds are used for
     the model because the development machine is shared: its load inflates wall times, not CPU
     times.

Every process uses both cores of this machine (rayon), as a cluster task would use its node's.
Needs ../shared/data (the default clip is the left half of the street video at half size).

  python3 bench/shard_bench.py --json bench/out/shard_bench.json
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def measured(cmd):
    """(wall seconds, peak resident MiB, CPU seconds) of one process, measured by a wrapper that
    waits for it with wait4 (its own peak RSS, not the maximum over all children)."""
    wrapper = (
        "import os,sys,time,json,subprocess;"
        "t=time.perf_counter();p=subprocess.Popen(sys.argv[1:],stdout=subprocess.PIPE,stderr=subprocess.PIPE);"
        "o,e=p.communicate();w=time.perf_counter()-t;"
        "import resource;r=resource.getrusage(resource.RUSAGE_CHILDREN);"
        "print(json.dumps({'rc':p.returncode,'wall':w,'cpu':r.ru_utime+r.ru_stime,'maxrss_kib':r.ru_maxrss,'out':o.decode(),'err':e.decode()}))"
    )
    res = subprocess.run([sys.executable, "-c", wrapper, *map(str, cmd)], capture_output=True, text=True, check=True)
    r = json.loads(res.stdout)
    if r["rc"] != 0:
        sys.exit(f"failed ({r['rc']}): {' '.join(map(str, cmd))}\n{r['err']}")
    return r["wall"], r["maxrss_kib"] / 1024.0, r["cpu"]


def fit_line(xs, ys):
    """Least-squares y = a + b·x."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx > 0 else 0.0
    return my - b * mx, b


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clip", default="../shared/data/video/street_side_by_side.mp4")
    ap.add_argument("--crop", default="0,0,826,356")
    ap.add_argument("--scale", default="0.5")
    ap.add_argument("--shards", type=int, default=4)
    ap.add_argument("--overlaps", default="8,16,32")
    ap.add_argument("--config", default=None, help="a detect --config file for every run")
    ap.add_argument("--out", default="bench/out/shards")
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-build", action="store_true")
    args = ap.parse_args()
    os.chdir(ROOT)
    if not Path(args.clip).exists():
        sys.exit(f"{args.clip}: absent (the shared data is needed)")
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "--locked", "-p", "shimmer-cli"], check=True)
    exe = ROOT / "target/release/shimmer"
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    read = ["--crop", args.crop, "--scale", args.scale] + (["--config", args.config] if args.config else [])
    n = args.shards

    single = out / "single"
    t1, mem1, cpu1 = measured([exe, "detect", args.clip, *read, "--out", single, "--no-report", "--quiet"])
    total = json.loads((single / "run.json").read_text())["frames_done"]
    window = json.loads((single / "run.json").read_text())["parameters"]["stream"]["window"]
    print(f"single process: {t1:.1f} s wall, {cpu1:.1f} s CPU, {mem1:.0f} MiB peak, {total} frames")

    rows = []
    for k in [int(x) for x in args.overlaps.split(",")]:
        walls, mems, reads, cpus = [], [], [], []
        for i in range(n):
            d = out / f"k{k}" / f"shard{i}"
            w, m, c = measured(
                [exe, "detect", args.clip, *read, "--shard", f"{i}/{n}", "--shard-overlap", k, "--out", d,
                 "--no-report", "--quiet"]
            )
            rec = json.loads((d / "run.json").read_text())
            walls.append(w)
            mems.append(m)
            cpus.append(c)
            reads.append(rec["shard"]["read"][1] - rec["shard"]["read"][0])
        merged = out / f"k{k}" / "merged"
        dirs = [out / f"k{k}" / f"shard{i}" for i in range(n)]
        wm, mm, cm = measured([exe, "merge", *dirs, "--out", merged, "--compare", single, "--no-report", "--quiet"])
        rec = json.loads((merged / "run.json").read_text())
        merge_stage = next(s["seconds"] for s in rec["stages"] if s["stage"] == "merge")
        cmp = rec["results"]["compare"]
        seams = rec["results"]["seams"]
        row = {
            "overlap": k,
            "shards": n,
            "frames": total,
            "single_s": t1,
            "single_mib": mem1,
            "shard_s": walls,
            "shard_mib": mems,
            "shard_frames": reads,
            "single_cpu_s": cpu1,
            "shard_cpu_s": cpus,
            "merge_cpu_s": cm,
            "overhead_time": sum(walls) / t1 - 1.0,
            "overhead_cpu": sum(cpus) / cpu1 - 1.0,
            "overhead_frames": sum(reads) / total - 1.0,
            "merge_s": wm,
            "merge_stage_s": merge_stage,
            "merge_mib": mm,
            "speedup_measured_layout": t1 / (max(walls) + wm),
            "compare": cmp,
            "seams": seams,
        }
        rows.append(row)
        print(
            f"K={k:3}: shards {' '.join(f'{w:.1f}' for w in walls)} s (sum {sum(walls):.1f}), overhead "
            f"{row['overhead_time']:+.1%} wall / {row['overhead_cpu']:+.1%} CPU / {row['overhead_frames']:+.1%} frames, merge {wm:.2f} s "
            f"(join {merge_stage * 1e3:.2f} ms), peak {max(mems):.0f} MiB; same tracks {cmp['same_tracks']} "
            f"({cmp['paired']}/{cmp['tracks_a']}/{cmp['tracks_b']}, ids {cmp['same_ids']}, frames differ "
            f"{cmp['frames_differ']}), boxes ≤ {cmp['max_box_diff_outside']:.2f} px outside seams, "
            f"{cmp['max_box_diff_at_seams']:.2f} px at seams, {cmp['frames_over_1px']} frames > 1 px"
        )
    # The model, in CPU seconds (the machine's other load inflates wall times, not CPU times).
    xs = [f for r in rows for f in r["shard_frames"]]
    ys = [c for r in rows for c in r["shard_cpu_s"]]
    a, b = fit_line(xs, ys)
    fixed = max(a, 0.0)
    model = {"shard_fixed_cpu_s": fixed, "cpu_s_per_frame_read": b, "single_cpu_s_per_frame": cpu1 / total}
    print(f"shard CPU = {a:.2f} s + {b:.4f} s per frame read (single run: {cpu1 / total:.4f} s per frame)")
    for r in rows:
        k = r["overlap"]
        serial = r["merge_cpu_s"] + fixed
        r["serial_cpu_s"] = serial
        for frames in (total, 18000):
            t1_cpu = cpu1 / total * frames  # the single run's work grows with the frames
            # Frames a shard reads beyond its own: 2K, plus, on a streamed pipeline's window grid,
            # on average W + 1 (its start moves back to a window start before own − K − O/2,
            # its end on to the end of the window whose final fields reach own + K).
            extra = 2.0 * k + (window + 1 if window else 0)
            s_n = {str(m): t1_cpu / (t1_cpu * (1.0 / m + extra / frames) + serial) for m in (2, 4, 8, 16, 32)}
            r[f"speedup_T{frames}"] = s_n
            print(f"K={k:3}, T={frames}: speed-up on n nodes " + ", ".join(f"{m}: {v:.2f}" for m, v in s_n.items()))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(
            json.dumps({"clip": args.clip, "read": [str(x) for x in read], "model": model, "rows": rows}, indent=2)
            + "\n"
        )


if __name__ == "__main__":
    main()
