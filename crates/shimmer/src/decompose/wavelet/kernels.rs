//! One-level periodised analysis and synthesis kernels on plain `f32` slices.
//!
//! Two shapes of work, both vectorisable by the compiler:
//! - *lines*: `n` lines of `lanes` floats each (the lanes are many independent signals side by
//!   side: a row of complex samples seen as `2 · width` floats). Blocks of 16 lanes gather
//!   every tap in registers before one store. Used along `y` inside a frame and along `t`
//!   across frames.
//! - *rows*: one contiguous row of complex samples, filtered along itself with the polyphase
//!   split (even and odd samples), again over blocks of contiguous floats.
//!
//! Both implement, for an even length `n` and the filters of [`FilterPair`],
//! `a[j] = Σ_k h[k] x[(2j + k + shift) mod n]`, `d[j] = Σ_k g[k] x[(2j + k + shift) mod n]`,
//! and synthesis as the exact transpose, which is the inverse because the filter bank is
//! orthonormal. Lengths shorter than the filter wrap around several times (periodisation of
//! the filter), which keeps the transform orthonormal.

use super::filters::FilterPair;
use crate::core::Complex;

/// Lanes per register block of the line kernels: 16 floats are two AVX2 vectors (four SSE2
/// ones) per accumulator.
const CH: usize = 16;

/// The longest filter (db6).
const MAX_TAPS: usize = 12;

/// `q mod n` for any integer `q`, cheap when `q` is already in range.
#[inline(always)]
fn wrap(q: isize, n: usize) -> usize {
    let n = n as isize;
    if (0..n).contains(&q) {
        q as usize
    } else {
        q.rem_euclid(n) as usize
    }
}

/// The samples of `s` as interleaved `re, im` floats.
#[inline(always)]
pub(crate) fn as_f32(s: &[Complex]) -> &[f32] {
    // SAFETY: `num_complex::Complex<f32>` is `#[repr(C)]` with fields `re, im: f32` (documented
    // by num-complex), so a slice of `len` complex numbers is `2 · len` contiguous f32 values
    // with the same alignment.
    unsafe { std::slice::from_raw_parts(s.as_ptr().cast::<f32>(), s.len() * 2) }
}

/// The samples of `s` as interleaved `re, im` floats, mutably.
#[inline(always)]
pub(crate) fn as_f32_mut(s: &mut [Complex]) -> &mut [f32] {
    // SAFETY: as in `as_f32`; the borrow of `s` is moved into the result.
    unsafe { std::slice::from_raw_parts_mut(s.as_mut_ptr().cast::<f32>(), s.len() * 2) }
}

/// Analysis along lines. `input` holds `n` lines (`n` even) of `lanes` floats, line `i` at
/// `input[i * in_stride ..]`; the `n / 2` approximation lines go to `lo` and the detail lines
/// to `hi`, line `j` at `[j * out_stride ..]`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn analysis_lines_impl(
    fp: &FilterPair,
    input: &[f32],
    in_stride: usize,
    n: usize,
    lanes: usize,
    lo: &mut [f32],
    hi: &mut [f32],
    out_stride: usize,
) {
    debug_assert!(n >= 2 && n.is_multiple_of(2) && fp.len() <= MAX_TAPS);
    let taps = fp.len();
    let mut offs = [0usize; MAX_TAPS];
    for j in 0..n / 2 {
        for (k, o) in offs.iter_mut().enumerate().take(taps) {
            *o = wrap(2 * j as isize + k as isize + fp.shift, n) * in_stride;
        }
        let lo_j = &mut lo[j * out_stride..j * out_stride + lanes];
        let hi_j = &mut hi[j * out_stride..j * out_stride + lanes];
        // Blocks of CH lanes accumulate every tap in registers before one store.
        let mut c = 0;
        while c + CH <= lanes {
            let (mut al, mut ah) = ([0f32; CH], [0f32; CH]);
            for k in 0..taps {
                let src: &[f32; CH] = input[offs[k] + c..offs[k] + c + CH].try_into().expect("CH lanes");
                let (hk, gk) = (fp.h[k], fp.g[k]);
                for l in 0..CH {
                    al[l] += hk * src[l];
                    ah[l] += gk * src[l];
                }
            }
            lo_j[c..c + CH].copy_from_slice(&al);
            hi_j[c..c + CH].copy_from_slice(&ah);
            c += CH;
        }
        for l in c..lanes {
            let (mut a, mut b) = (0f32, 0f32);
            for k in 0..taps {
                let x = input[offs[k] + l];
                a += fp.h[k] * x;
                b += fp.g[k] * x;
            }
            lo_j[l] = a;
            hi_j[l] = b;
        }
    }
}

/// Synthesis along lines, the transpose of [`analysis_lines`]: `n / 2` lines of `lo` and of
/// `hi` (stride `in_stride`) give `n` lines of `out` (stride `out_stride`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn synthesis_lines_impl(
    fp: &FilterPair,
    lo: &[f32],
    hi: &[f32],
    in_stride: usize,
    n: usize,
    lanes: usize,
    out: &mut [f32],
    out_stride: usize,
) {
    debug_assert!(n >= 2 && n.is_multiple_of(2) && fp.len() <= MAX_TAPS);
    let half = n / 2;
    let taps2 = fp.len() / 2;
    // x[i] receives h[k]·a[j] + g[k]·d[j] for every j with 2j + k + shift ≡ i (mod n). For
    // i ≡ shift (mod 2) the even taps k = 2m reach x[i] from j = (i − 2m − shift)/2 and the odd
    // taps 2m + 1 reach x[i + 1] from the same j: one pass over those (a[j], d[j]) makes both.
    let first = fp.shift.rem_euclid(2) as usize;
    let mut offs = [0usize; MAX_TAPS / 2];
    for p in 0..half {
        let i0 = 2 * p + first;
        let i1 = (i0 + 1) % n;
        for (m, o) in offs.iter_mut().enumerate().take(taps2) {
            *o = wrap((i0 as isize - 2 * m as isize - fp.shift) / 2, half) * in_stride;
        }
        let offs = &offs[..taps2];
        let (o0, o1) = two_lines(out, i0 * out_stride, i1 * out_stride, lanes);
        let mut c = 0;
        while c + CH <= lanes {
            let (mut acc0, mut acc1) = ([0f32; CH], [0f32; CH]);
            for (m, &off) in offs.iter().enumerate() {
                let a: &[f32; CH] = lo[off + c..off + c + CH].try_into().expect("CH lanes");
                let d: &[f32; CH] = hi[off + c..off + c + CH].try_into().expect("CH lanes");
                let (h0, g0, h1, g1) = (fp.h[2 * m], fp.g[2 * m], fp.h[2 * m + 1], fp.g[2 * m + 1]);
                for l in 0..CH {
                    acc0[l] += h0 * a[l] + g0 * d[l];
                    acc1[l] += h1 * a[l] + g1 * d[l];
                }
            }
            o0[c..c + CH].copy_from_slice(&acc0);
            o1[c..c + CH].copy_from_slice(&acc1);
            c += CH;
        }
        for l in c..lanes {
            let (mut acc0, mut acc1) = (0f32, 0f32);
            for (m, &off) in offs.iter().enumerate() {
                let (a, d) = (lo[off + l], hi[off + l]);
                acc0 += fp.h[2 * m] * a + fp.g[2 * m] * d;
                acc1 += fp.h[2 * m + 1] * a + fp.g[2 * m + 1] * d;
            }
            o0[l] = acc0;
            o1[l] = acc1;
        }
    }
}

/// Two disjoint lines `[a, a + len)` and `[b, b + len)` of `out`, mutably.
#[inline(always)]
fn two_lines(out: &mut [f32], a: usize, b: usize, len: usize) -> (&mut [f32], &mut [f32]) {
    if a < b {
        let (x, y) = out.split_at_mut(b);
        (&mut x[a..a + len], &mut y[..len])
    } else {
        let (x, y) = out.split_at_mut(a);
        let (p, q) = (&mut y[..len], &mut x[b..b + len]);
        (p, q)
    }
}

/// Work buffers for the row kernels, sized on first use.
#[derive(Debug, Default)]
pub(crate) struct RowScratch {
    even: Vec<Complex>,
    odd: Vec<Complex>,
}

/// Analysis of one contiguous row `x` of even length `n` into `lo` and `hi` (`n / 2` each).
#[inline(always)]
fn analysis_row_impl(fp: &FilterPair, x: &[Complex], lo: &mut [Complex], hi: &mut [Complex], s: &mut RowScratch) {
    let n = x.len();
    debug_assert!(n >= 2 && n.is_multiple_of(2));
    let half = n / 2;
    let taps2 = fp.len() / 2;
    // Polyphase: with e[p] = x[2p + shift], o[p] = x[2p + 1 + shift] (periodic),
    // a[j] = Σ_m h[2m]·e[j + m] + h[2m + 1]·o[j + m].
    let ext = half + taps2;
    s.even.resize(ext, Complex::default());
    s.odd.resize(ext, Complex::default());
    // Inside the row the pairs (x[2p + shift], x[2p + 1 + shift]) are consecutive samples.
    let p0 = ((-fp.shift).max(0) as usize).div_ceil(2);
    let p1 = (((n as isize - 1 - fp.shift) / 2).max(0) as usize).min(ext).max(p0);
    if p1 > p0 {
        let base = (2 * p0 as isize + fp.shift) as usize;
        let pairs = x[base..base + 2 * (p1 - p0)].chunks_exact(2);
        for ((e, o), pair) in s.even[p0..p1].iter_mut().zip(&mut s.odd[p0..p1]).zip(pairs) {
            *e = pair[0];
            *o = pair[1];
        }
    }
    for p in (0..p0).chain(p1..ext) {
        s.even[p] = x[wrap(2 * p as isize + fp.shift, n)];
        s.odd[p] = x[wrap(2 * p as isize + 1 + fp.shift, n)];
    }
    let (e, o) = (as_f32(&s.even), as_f32(&s.odd));
    let (lo, hi) = (as_f32_mut(lo), as_f32_mut(hi));
    let len = 2 * half;
    let mut c = 0;
    while c + CH <= len {
        let (mut al, mut ah) = ([0f32; CH], [0f32; CH]);
        for m in 0..taps2 {
            let (h0, h1, g0, g1) = (fp.h[2 * m], fp.h[2 * m + 1], fp.g[2 * m], fp.g[2 * m + 1]);
            let es: &[f32; CH] = e[2 * m + c..2 * m + c + CH].try_into().expect("CH lanes");
            let os: &[f32; CH] = o[2 * m + c..2 * m + c + CH].try_into().expect("CH lanes");
            for l in 0..CH {
                al[l] += h0 * es[l] + h1 * os[l];
                ah[l] += g0 * es[l] + g1 * os[l];
            }
        }
        lo[c..c + CH].copy_from_slice(&al);
        hi[c..c + CH].copy_from_slice(&ah);
        c += CH;
    }
    for l in c..len {
        let (mut a, mut b) = (0f32, 0f32);
        for m in 0..taps2 {
            let (ev, ov) = (e[2 * m + l], o[2 * m + l]);
            a += fp.h[2 * m] * ev + fp.h[2 * m + 1] * ov;
            b += fp.g[2 * m] * ev + fp.g[2 * m + 1] * ov;
        }
        lo[l] = a;
        hi[l] = b;
    }
}

/// Synthesis of one row, the transpose of [`analysis_row`]: `lo` and `hi` (`n / 2` each)
/// give `out` (`n`).
#[inline(always)]
fn synthesis_row_impl(fp: &FilterPair, lo: &[Complex], hi: &[Complex], out: &mut [Complex], s: &mut RowScratch) {
    let n = out.len();
    debug_assert!(n >= 2 && n.is_multiple_of(2) && lo.len() == n / 2 && hi.len() == n / 2);
    let half = n / 2;
    let taps2 = fp.len() / 2;
    // The full upsampled convolution y[q] = Σ_{2j + k = q} h[k]·a[j] + g[k]·d[j], split into
    // its even (y[2r]) and odd (y[2r + 1]) samples, r < half + taps2 − 1; then folded:
    // x[(q + shift) mod n] += y[q].
    let ext = half + taps2;
    s.even.resize(ext, Complex::default());
    s.odd.resize(ext, Complex::default());
    {
        let (ye, yo) = (as_f32_mut(&mut s.even), as_f32_mut(&mut s.odd));
        let (a, d) = (as_f32(lo), as_f32(hi));
        // y[r] = Σ_m h[·]·a[r − m] + g[·]·d[r − m] over the m with 0 ≤ r − m < half, in
        // floats (2 per sample). Inside, every m counts: blocks of CH floats in registers.
        let (inner0, inner1) = (2 * (taps2 - 1), 2 * half);
        let mut c = inner0;
        while c + CH <= inner1 {
            let (mut ae, mut ao) = ([0f32; CH], [0f32; CH]);
            for m in 0..taps2 {
                let (h0, h1, g0, g1) = (fp.h[2 * m], fp.h[2 * m + 1], fp.g[2 * m], fp.g[2 * m + 1]);
                let src = c - 2 * m;
                let av: &[f32; CH] = a[src..src + CH].try_into().expect("CH lanes");
                let dv: &[f32; CH] = d[src..src + CH].try_into().expect("CH lanes");
                for l in 0..CH {
                    ae[l] += h0 * av[l] + g0 * dv[l];
                    ao[l] += h1 * av[l] + g1 * dv[l];
                }
            }
            ye[c..c + CH].copy_from_slice(&ae);
            yo[c..c + CH].copy_from_slice(&ao);
            c += CH;
        }
        for f in (0..inner0).chain(c..2 * ext) {
            let (r, part) = (f / 2, f % 2);
            let (mut se, mut so) = (0f32, 0f32);
            for m in 0..taps2 {
                if r >= m && r - m < half {
                    let src = 2 * (r - m) + part;
                    se += fp.h[2 * m] * a[src] + fp.g[2 * m] * d[src];
                    so += fp.h[2 * m + 1] * a[src] + fp.g[2 * m + 1] * d[src];
                }
            }
            ye[f] = se;
            yo[f] = so;
        }
    }
    // Folded: x[(2r + shift) mod n] = Σ_k y_even[r + k·half] (several terms only where the
    // row is shorter than the filter), the same for the odd samples at 2r + 1 + shift.
    for r in 0..half {
        let (mut e, mut o) = (s.even[r], s.odd[r]);
        let mut q = r + half;
        while q < ext {
            e += s.even[q];
            o += s.odd[q];
            q += half;
        }
        out[wrap(2 * r as isize + fp.shift, n)] = e;
        out[wrap(2 * r as isize + 1 + fp.shift, n)] = o;
    }
}

// Entry points: each kernel is compiled twice from the same source, for the baseline target
// and with AVX2 (chosen at run time). Vectorisation runs across lanes only, so both compute
// every output as the same sum in the same order: results are bit-identical.
macro_rules! dispatch {
    ($(#[$m:meta])* fn $name:ident / $avx:ident => $imp:ident ($($arg:ident : $ty:ty),* $(,)?)) => {
        $(#[$m])*
        pub(crate) fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: AVX2 is available on this CPU (detected at run time).
                    return unsafe { $avx($($arg),*) };
                }
            }
            $imp($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $avx($($arg: $ty),*) {
            $imp($($arg),*)
        }
    };
}

dispatch! {
    /// Analysis along lines. `input` holds `n` lines (`n` even) of `lanes` floats, line `i` at
    /// `input[i * in_stride ..]`; the `n / 2` approximation lines go to `lo` and the detail
    /// lines to `hi`, line `j` at `[j * out_stride ..]`.
    #[allow(clippy::too_many_arguments)] // a strided kernel: data, strides and counts, BLAS-style
    fn analysis_lines / analysis_lines_avx2 => analysis_lines_impl(
        fp: &FilterPair, input: &[f32], in_stride: usize, n: usize, lanes: usize,
        lo: &mut [f32], hi: &mut [f32], out_stride: usize,
    )
}

dispatch! {
    /// Synthesis along lines, the transpose of [`analysis_lines`]: `n / 2` lines of `lo` and
    /// of `hi` (stride `in_stride`) give `n` lines of `out` (stride `out_stride`).
    #[allow(clippy::too_many_arguments)] // as `analysis_lines`
    fn synthesis_lines / synthesis_lines_avx2 => synthesis_lines_impl(
        fp: &FilterPair, lo: &[f32], hi: &[f32], in_stride: usize, n: usize, lanes: usize,
        out: &mut [f32], out_stride: usize,
    )
}

dispatch! {
    /// Analysis of one contiguous row `x` of even length `n` into `lo` and `hi` (`n / 2` each).
    fn analysis_row / analysis_row_avx2 => analysis_row_impl(
        fp: &FilterPair, x: &[Complex], lo: &mut [Complex], hi: &mut [Complex], s: &mut RowScratch,
    )
}

dispatch! {
    /// Synthesis of one row, the transpose of [`analysis_row`]: `lo` and `hi` (`n / 2` each)
    /// give `out` (`n`).
    fn synthesis_row / synthesis_row_avx2 => synthesis_row_impl(
        fp: &FilterPair, lo: &[Complex], hi: &[Complex], out: &mut [Complex], s: &mut RowScratch,
    )
}

/// Multilevel analysis in place along lines: `buf` holds `n` lines of `lanes` floats
/// (contiguous, stride `lanes`); after `levels` levels it holds, in order, the approximation
/// (`n >> levels` lines) and the details of levels `levels, …, 1` (Mallat's layout).
/// `scratch` is resized as needed.
pub(crate) fn analysis_lines_multilevel(
    fp: &FilterPair,
    buf: &mut [f32],
    n: usize,
    lanes: usize,
    levels: usize,
    scratch: &mut Vec<f32>,
) {
    scratch.resize(n * lanes, 0.0);
    for l in 0..levels {
        let m = n >> l;
        let (lo, hi) = scratch[..m * lanes].split_at_mut(m / 2 * lanes);
        analysis_lines(fp, &buf[..m * lanes], lanes, m, lanes, lo, hi, lanes);
        buf[..m * lanes].copy_from_slice(&scratch[..m * lanes]);
    }
}

/// The inverse of [`analysis_lines_multilevel`], in place.
pub(crate) fn synthesis_lines_multilevel(
    fp: &FilterPair,
    buf: &mut [f32],
    n: usize,
    lanes: usize,
    levels: usize,
    scratch: &mut Vec<f32>,
) {
    scratch.resize(n * lanes, 0.0);
    for l in (0..levels).rev() {
        let m = n >> l;
        let (lo, hi) = buf[..m * lanes].split_at(m / 2 * lanes);
        synthesis_lines(fp, lo, hi, lanes, m, lanes, &mut scratch[..m * lanes], lanes);
        buf[..m * lanes].copy_from_slice(&scratch[..m * lanes]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::filters::Wavelet;
    use super::*;

    /// The definition, term by term, in f64.
    fn naive_analysis(w: Wavelet, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (h, g) = (w.scaling_filter(), w.wavelet_filter());
        let n = x.len();
        let shift = 1 - (h.len() / 2) as isize;
        let mut a = vec![0.0; n / 2];
        let mut d = vec![0.0; n / 2];
        for j in 0..n / 2 {
            for k in 0..h.len() {
                let s = (2 * j as isize + k as isize + shift).rem_euclid(n as isize) as usize;
                a[j] += h[k] * x[s];
                d[j] += g[k] * x[s];
            }
        }
        (a, d)
    }

    fn signal(n: usize, seed: u32) -> Vec<Complex> {
        // A fixed pseudo-random signal (a small LCG keeps the test free of dependencies).
        let mut s = seed.wrapping_mul(2654435761).wrapping_add(1);
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1664525).wrapping_add(1013904223);
                let a = (s >> 8) as f32 / (1 << 24) as f32 - 0.5;
                s = s.wrapping_mul(1664525).wrapping_add(1013904223);
                let b = (s >> 8) as f32 / (1 << 24) as f32 - 0.5;
                Complex::new(a, b)
            })
            .collect()
    }

    /// Rows and lines kernels agree with the definition for every wavelet, for lengths
    /// shorter than, equal to and longer than the filter. f32 against f64 over at most 12
    /// taps of values below 1: 1e-5 absolute leaves a wide margin over rounding (~1e-6).
    #[test]
    fn kernels_match_the_definition_and_invert() {
        for w in Wavelet::ALL {
            let fp = FilterPair::new(w);
            for n in [2usize, 4, 6, 12, 14, 40] {
                let x = signal(n, n as u32);
                let re: Vec<f64> = x.iter().map(|z| f64::from(z.re)).collect();
                let (a_want, d_want) = naive_analysis(w, &re);
                let mut lo = vec![Complex::default(); n / 2];
                let mut hi = vec![Complex::default(); n / 2];
                let mut s = RowScratch::default();
                analysis_row(&fp, &x, &mut lo, &mut hi, &mut s);
                for j in 0..n / 2 {
                    assert!((f64::from(lo[j].re) - a_want[j]).abs() < 1e-5, "{w} n={n} row a[{j}]");
                    assert!((f64::from(hi[j].re) - d_want[j]).abs() < 1e-5, "{w} n={n} row d[{j}]");
                }
                // Lines: the same signal as one lane (its real parts) beside a second lane.
                let lanes = 2;
                let input: Vec<f32> = x.iter().flat_map(|z| [z.re, z.im]).collect();
                let mut llo = vec![0f32; n / 2 * lanes];
                let mut lhi = vec![0f32; n / 2 * lanes];
                analysis_lines(&fp, &input, lanes, n, lanes, &mut llo, &mut lhi, lanes);
                for j in 0..n / 2 {
                    assert!(
                        (f64::from(llo[j * 2]) - a_want[j]).abs() < 1e-5,
                        "{w} n={n} lines a[{j}]"
                    );
                    assert!(
                        (f64::from(lhi[j * 2]) - d_want[j]).abs() < 1e-5,
                        "{w} n={n} lines d[{j}]"
                    );
                    // The two kernels sum the same terms in another order: a few ulps apart.
                    assert!(
                        (llo[j * 2 + 1] - lo[j].im).abs() < 1e-6,
                        "{w} n={n}: lines and rows differ"
                    );
                }
                // Synthesis inverts (orthonormal bank): PR to f32 rounding.
                let mut back = vec![Complex::default(); n];
                synthesis_row(&fp, &lo, &hi, &mut back, &mut s);
                let mut lback = vec![0f32; n * lanes];
                synthesis_lines(&fp, &llo, &lhi, lanes, n, lanes, &mut lback, lanes);
                for i in 0..n {
                    assert!((back[i] - x[i]).norm() < 1e-5, "{w} n={n}: row PR at {i}");
                    assert!((lback[2 * i] - x[i].re).abs() < 1e-5, "{w} n={n}: lines PR at {i}");
                }
            }
        }
    }
}
