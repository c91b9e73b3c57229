#!/usr/bin/env python3
"""Real-time preset benchmark: shimmer `--preset realtime` against shimmer's offline default
pipeline and an OpenCV peer (bench/realtime_peer.py), on one simulated clip, in one run.

Usage:
  bench/.venv/bin/python bench/realtime_bench.py [--frames 300] [--size 512] [--repeat 1]
      [--skip-offline] [--json bench/out/realtime_bench.json]
Needs target/release/shimmer (`cargo build --release`) and opencv-contrib-python-headless in
bench/.venv. The clip is made if missing: `shimmer simulate scene --preset courtyard1 --size
SIZE --frames FRAMES --seed 3 -q --out bench/out/rtSIZE` (`rtSIZE_FRAMES` when FRAMES != 300).

Pipelines (each reads the frames from disk; 2 threads each: RAYON_NUM_THREADS=2 for shimmer,
cv2.setNumThreads(2) for the peer):
  realtime  `shimmer detect FRAMES --preset realtime --out OUT -q --no-report`
  offline   `shimmer detect FRAMES --out OUT -q --no-report` (the paper's defaults; slow)
  peer      realtime_peer.run: OpenCV DIS (the preset's parameters), Gaussian camera model, pooled
            mean + 5 sigma over 5 fields, open r=1 / close r=2, 8-connected, area >= 10.
What is timed: for shimmer, the wall time of the whole `detect` process (start-up, reading,
flow, decomposition, detection, tracking, writing tracks.txt); for the peer, from before
reading the first frame to after the detections file is closed (in this process: interpreter
and cv2 import excluded). No pipeline gets --truth: every output (shimmer's tracks.txt and
detections.txt, the peer's detections) is scored afterwards, untimed, by `shimmer evaluate
--json` (pooled paper F1, centre in box). With --repeat R the pipelines run R rounds,
alternating, and the best wall time of each is kept. CPU seconds (user + system, all threads,
from getrusage) are given too: the machine is shared, so the load average is printed.
frames/s = frames of the clip / wall; "wall / realtime" = wall / the realtime preset's wall.
The shimmer binary is copied to a temporary folder first and that copy runs everything (clip,
runs, scoring), so a rebuild of target/release/shimmer during the run cannot mix two builds.

Latency (realtime preset, one more run, untimed in the table): `shimmer detect ... --preset
realtime -q --no-report --jsonl -` under subprocess.Popen; each stdout line is one frame that
became final ({"frame" 1-based, "time" (video time, null for a folder of frames),
"detections", "tracks"}; lines with "late": true, earlier frames that a kept track adds states
to, are counted but left out). t = arrival time of a line, measured from just before Popen.
Reported: (a) t of the first line and its frame; (b) mean and max gap between consecutive
lines; (c) the steady rate r = (n - 1) / (t_last - t_first) lines/s and the worst lag behind a
uniform schedule at that rate: max_i (t_i - (t_first + i / r)), in seconds and in frames
(x r): how bursty the output is. How many frames had been read when a line came out is not
observable from outside, so the true frames of delay are not measured here.
"""
import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import realtime_peer  # noqa: E402

ENV = dict(os.environ, RAYON_NUM_THREADS="2")


def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def self_cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def ensure_clip(shimmer, clip, size, frames, seed):
    frames_dir = os.path.join(clip, "frames")
    if os.path.isdir(frames_dir) and os.path.isfile(os.path.join(clip, "gt.txt")):
        return
    print(f"making the clip {clip} ...", flush=True)
    subprocess.run([shimmer, "simulate", "scene", "--preset", "courtyard1", "--size", str(size),
                    "--frames", str(frames), "--seed", str(seed), "--out", clip, "-q"],
                   check=True, env=ENV)


def run_shimmer(shimmer, frames_dir, out, preset):
    shutil.rmtree(out, ignore_errors=True)
    cmd = [shimmer, "detect", frames_dir] + (["--preset", preset] if preset else []) + \
        ["--out", out, "-q", "--no-report"]
    load = os.getloadavg()[0]
    cpu0, t0 = child_cpu(), time.perf_counter()
    p = subprocess.run(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wall, cpu = time.perf_counter() - t0, child_cpu() - cpu0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr}")
    return {"wall_s": wall, "cpu_s": cpu, "load1_before": load, "cmd": " ".join(cmd),
            "stdout": p.stdout.strip()}


def run_peer(frames_dir, out):
    os.makedirs(out, exist_ok=True)
    load = os.getloadavg()[0]
    cpu0 = self_cpu()
    r = realtime_peer.run(frames_dir, os.path.join(out, "detections.txt"), threads=2)
    r.update(cpu_s=self_cpu() - cpu0, load1_before=load)
    return r


def score(shimmer, truth, pred):
    """Pooled paper F1 (centre in box), MOTA and rows / distinct ids of a MOTChallenge file."""
    rows, ids = 0, set()
    with open(pred) as f:
        for line in f:
            if line.strip():
                rows += 1
                ids.add(line.split(",")[1])
    p = subprocess.run([shimmer, "evaluate", "--truth", truth, "--pred", pred, "--json"],
                       check=True, stdout=subprocess.PIPE, text=True, env=ENV)
    d = json.loads(p.stdout)
    return {"f1": d["paper"]["rates"]["f1"], "mota": d["mot"]["mota"], "rows": rows,
            "ids": len(ids - {"-1"})}


def latency(shimmer, frames_dir, out):
    shutil.rmtree(out, ignore_errors=True)
    cmd = [shimmer, "detect", frames_dir, "--preset", "realtime", "--out", out, "-q",
           "--no-report", "--jsonl", "-"]
    arrivals, late, other, keys = [], 0, [], set()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for raw in proc.stdout:
        t = time.perf_counter() - t0
        try:
            d = json.loads(raw)
        except ValueError:
            other.append(raw.decode(errors="replace").strip())
            continue
        keys |= set(d)
        if d.get("late"):
            late += 1
        else:
            arrivals.append((t, d["frame"], d.get("time")))
    err = proc.stderr.read().decode(errors="replace")
    rc = proc.wait()
    t_end = time.perf_counter() - t0
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({rc}):\n{err}")
    if len(arrivals) < 2:
        return {"cmd": " ".join(cmd), "lines": len(arrivals), "wall_s": t_end}
    ts = [a[0] for a in arrivals]
    gaps = [b - a for a, b in zip(ts, ts[1:])]
    rate = (len(ts) - 1) / (ts[-1] - ts[0]) if ts[-1] > ts[0] else float("inf")
    lag = max(t - (ts[0] + i / rate) for i, t in enumerate(ts))
    frames = [a[1] for a in arrivals]
    return {"cmd": " ".join(cmd), "wall_s": t_end, "lines": len(ts), "late_lines": late,
            "other_lines": other, "fields": sorted(keys), "first_s": ts[0],
            "first_frame": frames[0], "last_frame": frames[-1], "last_s": ts[-1],
            "in_order": all(b > a for a, b in zip(frames, frames[1:])),
            "time_field_values": sorted({str(a[2]) for a in arrivals})[:3],
            "gap_mean_s": sum(gaps) / len(gaps), "gap_max_s": max(gaps), "rate_fps": rate,
            "max_lag_s": lag, "max_lag_frames": lag * rate}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="frames of the clip (300)")
    ap.add_argument("--size", type=int, default=512, help="frame side in pixels (512)")
    ap.add_argument("--seed", type=int, default=3, help="simulation seed (3)")
    ap.add_argument("--repeat", type=int, default=1, help="rounds; best wall time kept (1)")
    ap.add_argument("--skip-offline", action="store_true", help="skip the slow offline pipeline")
    ap.add_argument("--json", help="write every figure to this file")
    ap.add_argument("--shimmer", default=os.path.join(ROOT, "target/release/shimmer"))
    ap.add_argument("--out", default=os.path.join(ROOT, "bench/out/realtime_bench"))
    a = ap.parse_args()
    if not os.access(a.shimmer, os.X_OK):
        sys.exit(f"{a.shimmer} missing: run `cargo build --release` first")
    # Time one build: the binary is copied first (another engineer may rebuild it meanwhile).
    built = os.stat(a.shimmer).st_mtime
    tmp = tempfile.mkdtemp(prefix="shimmer-bench-")
    try:
        bench(a, shutil.copy2(a.shimmer, os.path.join(tmp, "shimmer")), built)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def bench(a, exe, built):
    name = f"rt{a.size}" + ("" if a.frames == 300 else f"_{a.frames}")
    clip = os.path.join(ROOT, "bench/out", name)
    ensure_clip(exe, clip, a.size, a.frames, a.seed)
    frames_dir, truth = os.path.join(clip, "frames"), os.path.join(clip, "gt.txt")
    n_frames = len(realtime_peer.frame_paths(frames_dir))
    load_before = os.getloadavg()

    names = ["realtime"] + ([] if a.skip_offline else ["offline"]) + ["peer"]
    runs = {n: [] for n in names}
    for r in range(a.repeat):
        for n in names:
            out = os.path.join(a.out, n)
            if n == "peer":
                res = run_peer(frames_dir, out)
            else:
                res = run_shimmer(exe, frames_dir, out, "realtime" if n == "realtime" else None)
            runs[n].append(res)
            print(f"round {r + 1}/{a.repeat} {n}: {res['wall_s']:.2f} s", flush=True)
    lat = latency(exe, frames_dir, os.path.join(a.out, "latency"))
    lat["cmd"] = lat["cmd"].replace(exe, a.shimmer)
    load_after = os.getloadavg()
    rebuilt = os.stat(a.shimmer).st_mtime != built

    rows = {}
    for n in names:
        best = min(runs[n], key=lambda x: x["wall_s"])
        out = os.path.join(a.out, n)
        row = {"wall_s": best["wall_s"], "cpu_s": best["cpu_s"], "fps": n_frames / best["wall_s"],
               "walls_s": [x["wall_s"] for x in runs[n]]}
        if n == "peer":
            row["tracks"] = None
            row["detections"] = score(exe, truth, os.path.join(out, "detections.txt"))
        else:
            row["tracks"] = score(exe, truth, os.path.join(out, "tracks.txt"))
            row["detections"] = score(exe, truth, os.path.join(out, "detections.txt"))
            row["cmd"] = best["cmd"].replace(exe, a.shimmer)
        rows[n] = row
    base = rows["realtime"]["wall_s"]

    print(f"\nClip {clip}: {n_frames} frames of {a.size}x{a.size}; best of {a.repeat}; "
          f"shimmer: a copy of {a.shimmer}, OpenCV {realtime_peer.cv2.__version__}")
    print("\n| pipeline | wall (s) | CPU (s) | frames/s | wall / realtime | F1 tracks | "
          "F1 detections | tracks | detections |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for n, r in rows.items():
        t, d = r["tracks"], r["detections"]
        print(f"| {n} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['fps']:.1f} | "
              f"{r['wall_s'] / base:.2f} | {t['f1']:.4f} | {d['f1']:.4f} | "
              f"{t['ids']} ({t['rows']} rows) | {d['rows']} |" if t else
              f"| {n} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['fps']:.1f} | "
              f"{r['wall_s'] / base:.2f} | {d['f1']:.4f} (its detections) | {d['f1']:.4f} | "
              f"- | {d['rows']} |")
    print("\n(peer: F1 tracks = F1 of its detections, it has no tracker)")
    print(f"\nload average (1, 5, 15 min): before {', '.join(f'{x:.2f}' for x in load_before)}; "
          f"after {', '.join(f'{x:.2f}' for x in load_after)}")
    print(f"shimmer binary built {time.ctime(built)}, copied before the first run" +
          ("; target/release/shimmer was rebuilt since" if rebuilt else ""))
    # shimmer's own measure (run.json, results.latency): per field, from its frame's arrival
    # (read from the input) to its detections being written and flushed, in frames read
    # since and in seconds, over the fields made final while frames still arrive.
    with open(os.path.join(a.out, "realtime", "run.json")) as f:
        own = json.load(f)["results"].get("latency")
    if own:
        lat["own"] = own
        fr, sec = own["frames"], own["seconds"]
        print(f"\nLatency, realtime preset, shimmer's own measure over {own['fields']} fields: frames "
              f"mean {fr['mean']:.1f}, max {fr['max']}; seconds mean {sec['mean']:.3f}, "
              f"p95 {sec['p95']:.3f}, max {sec['max']:.3f}")
    if "first_s" in lat:
        print(f"\nLatency, realtime preset with --jsonl - ({lat['lines']} lines, "
              f"{lat['late_lines']} late, fields {', '.join(lat['fields'])}; whole run "
              f"{lat['wall_s']:.2f} s):")
        print("| first line (s) | first frame | mean gap (ms) | max gap (ms) | rate (lines/s) | "
              "max lag (s) | max lag (frames) |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        print(f"| {lat['first_s']:.3f} | {lat['first_frame']} | {1e3 * lat['gap_mean_s']:.1f} | "
              f"{1e3 * lat['gap_max_s']:.1f} | {lat['rate_fps']:.1f} | {lat['max_lag_s']:.3f} | "
              f"{lat['max_lag_frames']:.1f} |")
        if lat["other_lines"]:
            print(f"non-JSON stdout lines: {lat['other_lines']}")
    else:
        print(f"\nLatency: fewer than 2 JSON lines ({lat})")
    if a.json:
        os.makedirs(os.path.dirname(os.path.abspath(a.json)), exist_ok=True)
        with open(a.json, "w") as f:
            json.dump({"clip": clip, "frames": n_frames, "size": a.size, "repeat": a.repeat,
                       "load_before": load_before, "load_after": load_after,
                       "shimmer_mtime": built, "rebuilt_during_run": rebuilt, "rows": rows,
                       "runs": runs, "latency": lat, "opencv": realtime_peer.cv2.__version__},
                      f, indent=1)
        print(f"\nwrote {a.json}")


if __name__ == "__main__":
    main()
