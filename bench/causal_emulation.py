#!/usr/bin/env python3
"""Object contrast of causal wavelet decompositions with other temporal atoms (issue 16).

An emulation in numpy and PyWavelets, not shimmer's code: each field's compensated flow V_c
(a run's `--save-stages` output) goes through a 2-D DWT (db6, 3 levels), a 1-D DWT in time
over a window of N fields ending at it (causal) or centred on it, Algorithm 2's per-
coefficient iterations (5, λ = μ = 1, thresholds 2λ and 2μ times the window's range, the
coarsest band kept), and the inverses; the field's cartoon is the window's slice at the
field. For each variant it prints the median over the clip of the object's contrast
z = (mean |u| over its true box − the frame's median) / (1.4826 · MAD), of one field and of
the 5-field mean the real-time preset's detector thresholds (it needs z above 5).

    bench/.venv/bin/pip install PyWavelets
    shimmer simulate scene --preset field1 --seed 1 --size 192 --frames 48 --out sim
    printf 'preset = "realtime"\\n' > rt.toml
    shimmer detect sim/frames --out run --config rt.toml --save-stages
    bench/.venv/bin/python bench/causal_emulation.py run sim/gt.txt

Field k (the flow from frame k to k + 1, 0-based) is scored against the ground truth of
frame k (1-based k + 1 in the MOTChallenge file).
"""
import sys

import numpy as np
import pywt

import emulation
from emulation import boxes, compensated


def cshrink(x, t):
    a = np.abs(x)
    return np.where(a > t, x * (1 - t / np.maximum(a, 1e-30)), 0)


def iterate(z, t_mu, t_lambda, n=5):
    u = np.zeros_like(z)
    for _ in range(n):
        v = (z - u) - cshrink(z - u, t_mu)
        u = cshrink(z - v, t_lambda)
    return u


def main(run, gt_path):
    V = compensated(run)
    T, H, W = V.shape
    gt = boxes(gt_path)

    def spatial(f):
        re, sl = pywt.coeffs_to_array(pywt.wavedec2(f.real, "db6", mode="periodization", level=3))
        im, _ = pywt.coeffs_to_array(pywt.wavedec2(f.imag, "db6", mode="periodization", level=3))
        return re + 1j * im, sl

    S, sl = zip(*[spatial(V[k]) for k in range(T)])
    S, sl = np.stack(S), sl[0]
    approx = np.zeros(S.shape[1:], bool)
    approx[: sl[0][0].stop, : sl[0][1].stop] = True

    def back(a):
        part = lambda x: pywt.waverec2(pywt.array_to_coeffs(x, sl, output_format="wavedec2"), "db6", mode="periodization")
        return (part(a.real) + 1j * part(a.imag))[:H, :W]

    def cartoon(i, n, wavelet, pos):
        idx = [min(max(i - pos + j, 0), T - 1) for j in range(n)]
        win = S[idx]
        rng = max(np.ptp(np.concatenate([V[j].real.ravel(), V[j].imag.ravel()])) for j in set(idx))
        levels = max(1, int(np.log2(n)) if wavelet == "haar" else pywt.dwt_max_level(n, pywt.Wavelet(wavelet).dec_len))
        cr = pywt.wavedec(win.real, wavelet, mode="periodization", level=levels, axis=0)
        ci = pywt.wavedec(win.imag, wavelet, mode="periodization", level=levels, axis=0)
        out = []
        for lev, (r, im) in enumerate(zip(cr, ci)):
            z = r + 1j * im
            keep = approx[None] if lev == 0 else np.zeros((1,) + approx.shape, bool)
            out.append(np.where(keep, z, iterate(z, 2 * rng, 2 * rng)))
        ur = pywt.waverec([o.real for o in out], wavelet, mode="periodization", axis=0)
        ui = pywt.waverec([o.imag for o in out], wavelet, mode="periodization", axis=0)
        return back(ur[pos] + 1j * ui[pos])

    def contrast(u, k):
        return emulation.contrast(np.abs(u), gt[k]) if k in gt else None

    def median_of(zs):
        return np.median([z for z in zs if z is not None])

    print(f"V_c itself: z {median_of([contrast(V[k], k) for k in range(T)]):.2f}")
    for name, n, wavelet, pos in [
        ("causal Haar, 8", 8, "haar", 7),
        ("causal db2, 8", 8, "db2", 7),
        ("causal db4, 8", 8, "db4", 7),
        ("causal db4, 16", 16, "db4", 15),
        ("centred Haar, 8", 8, "haar", 4),
        ("centred db4, 16", 16, "db4", 8),
    ]:
        us = [cartoon(i, n, wavelet, pos) for i in range(T)]
        z1 = median_of([contrast(us[k], k) for k in range(T)])
        z5 = median_of([contrast(np.mean(us[max(0, k - 2) : k + 3], axis=0), k) for k in range(T)])
        print(f"{name:16s} z of one field {z1:.2f}, of the 5-field mean {z5:.2f}")


if __name__ == "__main__":
    import warnings

    warnings.simplefilter("ignore", UserWarning)  # PyWavelets: level 1 of 8 fields at db4
    main(*sys.argv[1:3])
