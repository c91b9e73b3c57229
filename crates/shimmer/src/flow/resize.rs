//! Image resampling as OpenCV's `cv::resize` does it for the DIS solver (OpenCV
//! `modules/imgproc/src/resize.cpp`), on row-major `f32` grids:
//! - [`area`]: `INTER_AREA` reduction, each output pixel the mean of the input area it covers
//!   (pixel `x` of the output covers `[x·s, (x + 1)·s)` of the input, `s = n / n'`), so an
//!   exact factor of 2 is the 2 × 2 box mean;
//! - [`linear`]: `INTER_LINEAR`, bilinear with pixel centres aligned
//!   (`x_src = (x + ½)·s − ½`), coordinates clamped to the edge pixels.
//!
//! OpenCV rounds `INTER_AREA` results to 8 bits when the input is 8-bit; here grey levels stay
//! `f32`.

use rayon::prelude::*;

use super::{avx2_dispatch, Exec};

/// One output sample's taps along an axis: input indices and weights (summing to 1).
type Taps = Vec<(usize, f32)>;

/// Area taps for reducing `n` samples to `nn ≤ n`: output `x` averages `[x·s, (x + 1)·s)`.
fn area_taps(n: usize, nn: usize) -> Vec<Taps> {
    let s = n as f64 / nn as f64;
    (0..nn)
        .map(|x| {
            let (a, b) = (x as f64 * s, ((x + 1) as f64 * s).min(n as f64));
            let mut taps = Vec::new();
            let mut k = a.floor() as usize;
            while (k as f64) < b && k < n {
                let overlap = b.min(k as f64 + 1.0) - a.max(k as f64);
                if overlap > 1e-9 {
                    taps.push((k, (overlap / s) as f32));
                }
                k += 1;
            }
            taps
        })
        .collect()
}

/// `src` (`w × h`) reduced to `nw × nh` (`nw ≤ w`, `nh ≤ h`, both ≥ 1) by area averaging.
pub(crate) fn area(src: &[f32], w: usize, h: usize, nw: usize, nh: usize, exec: Exec) -> Vec<f32> {
    let tx = area_taps(w, nw);
    let ty = area_taps(h, nh);
    // Along rows first (h × nw), then along columns, each output row a weighted sum of rows.
    // An exact factor (every output the mean of `f` whole samples, one weight) skips the
    // taps: the same products summed in the same order, so the same values.
    let factor = w
        .is_multiple_of(nw)
        .then_some(w / nw)
        .filter(|f| matches!(f, 2 | 4 | 8));
    let mut mid = vec![0.0f32; nw * h];
    mid.par_chunks_mut(nw)
        .with_min_len(exec.min_rows())
        .enumerate()
        .for_each(|(r, out)| {
            let row = &src[r * w..(r + 1) * w];
            match factor {
                Some(f) => box_row(row, f, tx[0][0].1, out),
                None => taps_row(row, &tx, out),
            }
        });
    let mut out = vec![0.0f32; nw * nh];
    out.par_chunks_mut(nw)
        .with_min_len(exec.min_rows())
        .enumerate()
        .for_each(|(r, o)| {
            for &(k, wt) in &ty[r] {
                add_scaled(o, wt, &mid[k * nw..(k + 1) * nw]);
            }
        });
    out
}

/// `out[x] = Σ wt · row[k]` over output `x`'s taps, in order.
fn taps_row(row: &[f32], taps: &[Taps], out: &mut [f32]) {
    for (o, taps) in out.iter_mut().zip(taps) {
        *o = taps.iter().map(|&(k, wt)| wt * row[k]).sum();
    }
}

avx2_dispatch! {
    /// `out[x] = Σ_c wt · row[f·x + c]` over `c < f` in order, `f` 2, 4 or 8.
    fn box_row / box_row_avx2 => box_row_impl(row: &[f32], f: usize, wt: f32, out: &mut [f32])
}

#[inline(always)]
fn box_row_impl(row: &[f32], f: usize, wt: f32, out: &mut [f32]) {
    #[inline(always)]
    fn by<const F: usize>(row: &[f32], wt: f32, out: &mut [f32]) {
        for (o, c) in out.iter_mut().zip(row.chunks_exact(F)) {
            // −0 starts the sum as `Iterator::sum` does.
            let mut acc = -0.0f32;
            for &x in c {
                acc += wt * x;
            }
            *o = acc;
        }
    }
    match f {
        2 => by::<2>(row, wt, out),
        4 => by::<4>(row, wt, out),
        _ => by::<8>(row, wt, out),
    }
}

avx2_dispatch! {
    /// `o += wt · m`, lane by lane.
    fn add_scaled / add_scaled_avx2 => add_scaled_impl(o: &mut [f32], wt: f32, m: &[f32])
}

#[inline(always)]
fn add_scaled_impl(o: &mut [f32], wt: f32, m: &[f32]) {
    for (x, &m) in o.iter_mut().zip(m) {
        *x += wt * m;
    }
}

/// Bilinear taps along an axis: for output `x`, the two input indices and the weight of the
/// second, as OpenCV's `INTER_LINEAR` (clamped at the edges, where the weight is 0).
fn linear_taps(n: usize, nn: usize) -> Vec<(usize, usize, f32)> {
    let s = n as f64 / nn as f64;
    (0..nn)
        .map(|x| {
            let f = ((x as f64 + 0.5) * s - 0.5) as f32;
            let k = f.floor();
            let (k, t) = if k < 0.0 {
                (0, 0.0)
            } else if k as usize >= n - 1 {
                (n - 1, 0.0)
            } else {
                (k as usize, f - k)
            };
            (k, (k + 1).min(n - 1), t)
        })
        .collect()
}

/// Both components of a flow (`w × h`) resampled bilinearly onto `nw × nh` and multiplied by
/// `gain` (flows scale with the grid). Each output row blends two input rows (contiguous, so
/// it vectorises) into a row padded by its edge values, then interpolates along it: for a
/// factor of 2 or 4 with fixed weights per phase, otherwise through the taps.
#[allow(clippy::too_many_arguments)] // two grid sizes, the gain and the execution mode
pub(crate) fn linear(
    src: [&[f32]; 2],
    w: usize,
    h: usize,
    nw: usize,
    nh: usize,
    gain: f32,
    exec: Exec,
) -> [Vec<f32>; 2] {
    let tx = linear_taps(w, nw);
    let ty = linear_taps(h, nh);
    let factor = if nw.is_multiple_of(w) { nw / w } else { 0 };
    let (mut ou, mut ov) = (vec![0.0f32; nw * nh], vec![0.0f32; nw * nh]);
    ou.par_chunks_mut(nw)
        .zip(ov.par_chunks_mut(nw))
        .with_min_len(exec.min_rows())
        .enumerate()
        .for_each_init(
            || vec![0.0f32; 2 * (w + 2)],
            |tmp, (r, (a, b))| linear_row(src, w, ty[r], &tx, factor, gain, tmp, [a, b]),
        );
    [ou, ov]
}

avx2_dispatch! {
    /// Row `(k0, k1, t)` of [`linear`] for both components into `out`, `tmp` a scratch of
    /// `2 (w + 2)`.
    fn linear_row / linear_row_avx2 => linear_row_impl(
        src: [&[f32]; 2], w: usize, vertical: (usize, usize, f32), tx: &[(usize, usize, f32)],
        factor: usize, gain: f32, tmp: &mut [f32], out: [&mut [f32]; 2],
    )
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn linear_row_impl(
    src: [&[f32]; 2],
    w: usize,
    vertical: (usize, usize, f32),
    tx: &[(usize, usize, f32)],
    factor: usize,
    gain: f32,
    tmp: &mut [f32],
    out: [&mut [f32]; 2],
) {
    let (k0, k1, t) = vertical;
    for ((s, row), o) in src.iter().zip(tmp.chunks_mut(w + 2)).zip(out) {
        blend(
            &s[k0 * w..(k0 + 1) * w],
            &s[k1 * w..(k1 + 1) * w],
            t,
            gain,
            &mut row[1..w + 1],
        );
        row[0] = row[1];
        row[w + 1] = row[w];
        match factor {
            2 => phases::<2>(row, o),
            4 => phases::<4>(row, o),
            _ => {
                for (x, &(c0, c1, s)) in o.iter_mut().zip(tx) {
                    let (p, q) = (row[c0 + 1], row[c1 + 1]);
                    *x = p + s * (q - p);
                }
            }
        }
    }
}

/// `out = gain · (p + t (q − p))`.
#[inline(always)]
fn blend(p: &[f32], q: &[f32], t: f32, gain: f32, out: &mut [f32]) {
    let n = out.len();
    let (p, q) = (&p[..n], &q[..n]);
    for j in 0..n {
        out[j] = gain * (p[j] + t * (q[j] - p[j]));
    }
}

/// Interpolation along a row by the integer factor `F`: output `F k + m` sits at input
/// `k + (m + ½)/F − ½`, between the padded samples `k + s` and `k + s + 1` (`s` 0 or 1) at a
/// weight fixed per phase `m`; the padding repeats the edges, as the taps clamp there.
#[inline(always)]
fn phases<const F: usize>(padded: &[f32], out: &mut [f32]) {
    let ph: [(usize, f32); F] = std::array::from_fn(|m| {
        let d = (m as f32 + 0.5) / F as f32 - 0.5;
        if d < 0.0 {
            (0, 1.0 + d)
        } else {
            (1, d)
        }
    });
    for (k, o) in out.chunks_exact_mut(F).enumerate() {
        for (x, &(s, t)) in o.iter_mut().zip(&ph) {
            let (p, q) = (padded[k + s], padded[k + s + 1]);
            *x = p + t * (q - p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_by_two_is_the_box_mean_and_keeps_constants() {
        let (w, h) = (6, 4);
        let img: Vec<f32> = (0..w * h).map(|i| i as f32).collect();
        let out = area(&img, w, h, 3, 2, Exec::Sequential);
        // 2 × 2 means of integers: exact in f32 (quarters).
        assert_eq!(out, vec![3.5, 5.5, 7.5, 15.5, 17.5, 19.5]);
        // Odd size (OpenCV's floor(n / 2)): 7 → 3 covers 7/3 input pixels per output pixel.
        let flat = vec![42.0f32; 7 * 5];
        let out = area(&flat, 7, 5, 3, 2, Exec::Parallel);
        // Weights sum to 1 within f32 rounding of a few terms.
        assert!(out.iter().all(|x| (x - 42.0).abs() < 1e-4), "{out:?}");
    }

    #[test]
    fn exact_factors_take_the_box_path_with_the_taps_values() {
        // The box path must give the taps' sums bit for bit (same products, same order), on
        // values of every magnitude and sign.
        let mut seed = 7u64;
        for f in [2usize, 4, 8] {
            let nw = 13;
            let row: Vec<f32> = (0..f * nw)
                .map(|_| {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 10f32.powi((seed % 7) as i32 - 3)
                })
                .collect();
            let taps = area_taps(f * nw, nw);
            assert!(taps
                .iter()
                .flatten()
                .all(|&(_, wt)| wt.to_bits() == taps[0][0].1.to_bits()));
            let (mut by_taps, mut by_box) = (vec![0.0f32; nw], vec![0.0f32; nw]);
            taps_row(&row, &taps, &mut by_taps);
            box_row(&row, f, taps[0][0].1, &mut by_box);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&by_taps), bits(&by_box), "factor {f}");
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let mut plain = vec![0.0f32; nw];
                box_row_impl(&row, f, taps[0][0].1, &mut plain);
                assert_eq!(bits(&plain), bits(&by_box), "factor {f}, baseline and AVX2");
            }
            // And `area` itself (which takes the box path here) equals the taps' reduction of
            // the rows followed by its column pass, on a 3-row image reduced to 2 rows.
            let img: Vec<f32> = row
                .iter()
                .chain(&row)
                .chain(&row)
                .enumerate()
                .map(|(i, &x)| x + (i % 5) as f32)
                .collect();
            let w = f * nw;
            let mut mid = vec![0.0f32; 3 * nw];
            for (r, m) in mid.chunks_exact_mut(nw).enumerate() {
                taps_row(&img[r * w..(r + 1) * w], &taps, m);
            }
            let mut want = vec![0.0f32; 2 * nw];
            for (o, ty) in want.chunks_exact_mut(nw).zip(area_taps(3, 2)) {
                for (k, wt) in ty {
                    add_scaled_impl(o, wt, &mid[k * nw..(k + 1) * nw]);
                }
            }
            assert_eq!(
                bits(&area(&img, w, 3, nw, 2, Exec::Parallel)),
                bits(&want),
                "factor {f}, area"
            );
        }
        // All −0 sums to −0, as `Iterator::sum` does.
        let mut out = [1.0f32; 2];
        box_row(&[-0.0; 8], 4, 0.25, &mut out);
        assert!(out.iter().all(|x| x.to_bits() == (-0.0f32).to_bits()));
    }

    #[test]
    fn area_of_a_ramp_averages_the_covered_interval() {
        // 5 → 2: output 0 covers [0, 2.5): (0 + 1 + 0.5·2) / 2.5 = 0.8.
        let ramp = [0.0f32, 1.0, 2.0, 3.0, 4.0];
        let out = area(&ramp, 5, 1, 2, 1, Exec::Sequential);
        assert!((out[0] - 0.8).abs() < 1e-6 && (out[1] - 3.2).abs() < 1e-6, "{out:?}");
    }

    #[test]
    fn linear_doubles_with_aligned_centres_and_clamps() {
        let src = [0.0f32, 4.0];
        let [out, neg] = linear([&src, &[0.0, -4.0]], 2, 1, 4, 1, 1.0, Exec::Sequential);
        // Output centres at input −0.25, 0.25, 0.75, 1.25: clamped, ¼, ¾, clamped.
        assert_eq!(out, vec![0.0, 1.0, 3.0, 4.0]);
        assert_eq!(neg, vec![0.0, -1.0, -3.0, -4.0]);
        let [out, _] = linear([&[1.5f32; 6], &[0.0; 6]], 3, 2, 6, 4, 2.0, Exec::Parallel);
        assert!(out.iter().all(|&x| x == 3.0));
    }

    #[test]
    fn integer_factors_equal_the_taps() {
        // Factors 2 and 4 take the fixed-phase path; 3 (and 4 over a width not divisible)
        // the taps. Both compute the same products: bit-identical.
        let (w, h) = (7, 3);
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32 - 3.5).collect();
        for f in [2, 3, 4] {
            let [fast, _] = linear([&src, &src], w, h, f * w, 2 * h, 1.0, Exec::Sequential);
            let tx = linear_taps(w, f * w);
            let ty = linear_taps(h, 2 * h);
            for r in 0..2 * h {
                for c in 0..f * w {
                    let at = |k: usize, j: usize| src[k * w + j];
                    let (k0, k1, t) = ty[r];
                    let (c0, c1, s) = tx[c];
                    let row = |j: usize| 1.0 * (at(k0, j) + t * (at(k1, j) - at(k0, j)));
                    let want = row(c0) + s * (row(c1) - row(c0));
                    assert_eq!(fast[r * f * w + c], want, "factor {f} ({c}, {r})");
                }
            }
        }
    }
}
