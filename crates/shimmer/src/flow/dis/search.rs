//! The inverse search of DIS (Kroeger et al., ECCV 2016, §2.1, eq. (3)) with OpenCV's spatial
//! propagation (`PatchInverseSearch_ParBody` in `dis_flow.cpp`): the grid of patches, their
//! structure tensors, the patch residual sums (portable, and for 8 × 8 patches with AVX2) and
//! the forward and backward sweeps of each stripe. See [`super`] for the algorithm.

use rayon::prelude::*;

use super::{DisParams, Level, BORDER, EPS, MAX_PATCH};
use crate::flow::Exec;

/// OpenCV's `INF`: the SSD before the first Gauss–Newton iteration.
const INF: f32 = 1e10;
/// OpenCV's fixed number of stripes of patch rows in the inverse search.
const STRIPES: usize = 8;

/// The grid of patches on a `w × h` level: `ws × hs` patches, corners at multiples of
/// `stride`, each `ps` wide (OpenCV's `ws = 1 + (w − θ_ps) / stride`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grid {
    pub(crate) ps: usize,
    pub(crate) stride: usize,
    pub(crate) ws: usize,
    pub(crate) hs: usize,
}

impl Grid {
    pub(crate) fn new(w: usize, h: usize, ps: usize, stride: usize) -> Self {
        Grid {
            ps,
            stride,
            ws: 1 + (w - ps) / stride,
            hs: 1 + (h - ps) / stride,
        }
    }

    /// The patches covering pixel coordinate `x` along an axis with `n` patches: the first
    /// and last index. Past the last patch, only the last one (OpenCV's densification).
    pub(crate) fn cover(&self, x: usize, n: usize) -> (usize, usize) {
        let last = (x / self.stride).min(n - 1);
        let first = if x >= self.ps {
            (x - self.ps) / self.stride + 1
        } else {
            0
        };
        (first.min(last), last)
    }
}

/// Per patch: `Σ gx², Σ gy², Σ gx·gy, Σ gx, Σ gy` over its pixels (OpenCV's
/// `precomputeStructureTensor`).
type Tensor = [f32; 5];

fn structure_tensor(l: &Level, g: &Grid, exec: Exec) -> Vec<Tensor> {
    let mut t = vec![[0.0f32; 5]; g.ws * g.hs];
    t.par_chunks_mut(g.ws)
        .with_min_len(exec.min_rows())
        .enumerate()
        .for_each(|(is, row)| {
            for (js, out) in row.iter_mut().enumerate() {
                let (i, j) = (is * g.stride, js * g.stride);
                let mut acc = [[0.0f32; MAX_PATCH]; 5];
                for r in 0..g.ps {
                    let o = (i + r) * l.w + j;
                    let (x, y) = (&l.gx[o..o + g.ps], &l.gy[o..o + g.ps]);
                    for c in 0..g.ps {
                        acc[0][c] += x[c] * x[c];
                        acc[1][c] += y[c] * y[c];
                        acc[2][c] += x[c] * y[c];
                        acc[3][c] += x[c];
                        acc[4][c] += y[c];
                    }
                }
                for (o, a) in out.iter_mut().zip(&acc) {
                    *o = a[..g.ps].iter().sum();
                }
            }
        });
    t
}

/// The position of a patch displaced by `(x, y)` in the padded I1: the index of its top-left
/// sample and the fractions `(tx, ty)` past it. At least one pixel of the patch overlaps the
/// frame (OpenCV's INIT_BILINEAR_WEIGHTS); NaN goes to the lower bound.
#[inline(always)]
fn position(l: &Level, ps: usize, i: usize, j: usize, x: f32, y: f32) -> (usize, f32, f32) {
    let we = l.w + 2 * BORDER;
    let lo = (BORDER + 1 - ps) as f32;
    let yf = (i as f32 + y + BORDER as f32).max(lo).min((BORDER + l.h - 1) as f32);
    let xf = (j as f32 + x + BORDER as f32).max(lo).min((BORDER + l.w - 1) as f32);
    let (yi, xi) = (yf as usize, xf as usize);
    (yi * we + xi, xf - xi as f32, yf - yi as f32)
}

/// Sums over a patch of the residual `d = I1(x + u) − I0(x)`: `[Σ d, Σ d², Σ d·gx, Σ d·gy]`
/// (the last two only when `grads`), one lane per column of the patch, the lanes added in a
/// fixed order at the end. `P` is the patch side when known at compile time, 0 to take `ps`;
/// `A` says the caller runs with AVX2, which then computes 8 × 8 patches with one register per
/// row ([`patch_sums8_avx2`], the same operations lane by lane).
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the patch, its offset in I1, and what to sum
fn patch_sums<const P: usize, const A: bool>(
    l: &Level,
    ps: usize,
    i: usize,
    j: usize,
    x: f32,
    y: f32,
    grads: bool,
) -> [f32; 4] {
    if P == 0 {
        return patch_sums_dyn(l, ps, i, j, x, y, grads);
    }
    let we = l.w + 2 * BORDER;
    let (base, tx, ty) = position(l, P, i, j, x, y);
    #[cfg(target_arch = "x86_64")]
    {
        if A && P == 8 {
            // SAFETY: `A` is true only inside `Search::stripe_avx2`, entered once AVX2 was
            // detected.
            return unsafe { patch_sums8_avx2(l, base, i * l.w + j, tx, ty, grads) };
        }
    }
    let mut acc = [[0.0f32; P]; 4];
    let mut top = hrow::<P>(&l.i1e[base..], tx);
    for r in 0..P {
        let bottom = hrow::<P>(&l.i1e[base + (r + 1) * we..], tx);
        let o = (i + r) * l.w + j;
        let i0: &[f32; P] = l.i0[o..o + P].try_into().expect("P samples");
        let mut d = [0.0f32; P];
        for c in 0..P {
            d[c] = top[c] + ty * (bottom[c] - top[c]) - i0[c];
            acc[0][c] += d[c];
            acc[1][c] += d[c] * d[c];
        }
        if grads {
            let gx: &[f32; P] = l.gx[o..o + P].try_into().expect("P samples");
            let gy: &[f32; P] = l.gy[o..o + P].try_into().expect("P samples");
            for c in 0..P {
                acc[2][c] += d[c] * gx[c];
                acc[3][c] += d[c] * gy[c];
            }
        }
        top = bottom;
    }
    let n = if grads { 4 } else { 2 };
    let mut out = [0.0f32; 4];
    for (o, a) in out.iter_mut().zip(&acc).take(n) {
        *o = lane_total(a);
    }
    out
}

/// [`patch_sums`] for an 8 × 8 patch with AVX2: one register per patch row, every lane the
/// same operations in the same order as the portable code, and the lanes added up as
/// [`lane_total`] does (halves, quarters, then the two), so the results are bit-identical.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn patch_sums8_avx2(l: &Level, base: usize, o0: usize, tx: f32, ty: f32, grads: bool) -> [f32; 4] {
    use std::arch::x86_64::*;
    let (w, we) = (l.w, l.w + 2 * BORDER);
    // Every load below reads inside these windows (checked once, so the loads need not be).
    let i1 = &l.i1e[base..base + 8 * we + 9];
    let (i0, gx, gy) = (
        &l.i0[o0..o0 + 7 * w + 8],
        &l.gx[o0..o0 + 7 * w + 8],
        &l.gy[o0..o0 + 7 * w + 8],
    );
    // SAFETY: AVX2 is available (the caller's contract); every pointer offset stays inside the
    // slices above (rows r ≤ 8 of I1 from `base`, 9 samples each; rows r ≤ 7 of I0 and its
    // gradient, 8 samples each).
    unsafe {
        let (t, vty) = (_mm256_set1_ps(tx), _mm256_set1_ps(ty));
        let hrow = |r: usize| {
            let a = _mm256_loadu_ps(i1.as_ptr().add(r * we));
            let b = _mm256_loadu_ps(i1.as_ptr().add(r * we + 1));
            _mm256_add_ps(a, _mm256_mul_ps(t, _mm256_sub_ps(b, a)))
        };
        let mut acc = [_mm256_setzero_ps(); 4];
        let mut top = hrow(0);
        for r in 0..8 {
            let bottom = hrow(r + 1);
            let d = _mm256_sub_ps(
                _mm256_add_ps(top, _mm256_mul_ps(vty, _mm256_sub_ps(bottom, top))),
                _mm256_loadu_ps(i0.as_ptr().add(r * w)),
            );
            acc[0] = _mm256_add_ps(acc[0], d);
            acc[1] = _mm256_add_ps(acc[1], _mm256_mul_ps(d, d));
            if grads {
                acc[2] = _mm256_add_ps(acc[2], _mm256_mul_ps(d, _mm256_loadu_ps(gx.as_ptr().add(r * w))));
                acc[3] = _mm256_add_ps(acc[3], _mm256_mul_ps(d, _mm256_loadu_ps(gy.as_ptr().add(r * w))));
            }
            top = bottom;
        }
        let total = |v: __m256| {
            // [a0 + a4, a1 + a5, a2 + a6, a3 + a7], then (q0 + q2, q1 + q3), then their sum.
            let q = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
            let h = _mm_add_ps(q, _mm_movehl_ps(q, q));
            _mm_cvtss_f32(_mm_add_ss(h, _mm_shuffle_ps::<1>(h, h)))
        };
        let n = if grads { 4 } else { 2 };
        let mut out = [0.0f32; 4];
        for (o, &a) in out.iter_mut().zip(&acc).take(n) {
            *o = total(a);
        }
        out
    }
}

/// The lanes of `a` added up: pairwise for 8 lanes (halves, quarters, then the two), in order
/// otherwise.
#[inline(always)]
fn lane_total<const P: usize>(a: &[f32; P]) -> f32 {
    if P == 8 {
        let q = [a[0] + a[4], a[1] + a[5], a[2] + a[6], a[3] + a[7]];
        (q[0] + q[2]) + (q[1] + q[3])
    } else {
        a.iter().sum()
    }
}

/// `s[c] + t·(s[c + 1] − s[c])` for `P` columns: a row of I1 interpolated at the patch's
/// horizontal offset.
#[inline(always)]
fn hrow<const P: usize>(s: &[f32], t: f32) -> [f32; P] {
    let a: &[f32; P] = s[..P].try_into().expect("P samples");
    let b: &[f32; P] = s[1..P + 1].try_into().expect("P samples");
    std::array::from_fn(|c| a[c] + t * (b[c] - a[c]))
}

/// [`patch_sums`] for a patch side known only at run time (`ps ≤ MAX_PATCH`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn patch_sums_dyn(l: &Level, ps: usize, i: usize, j: usize, x: f32, y: f32, grads: bool) -> [f32; 4] {
    let we = l.w + 2 * BORDER;
    let (base, tx, ty) = position(l, ps, i, j, x, y);
    let row = |k: usize| -> [f32; MAX_PATCH] {
        let s = &l.i1e[base + k * we..base + k * we + ps + 1];
        let mut out = [0.0f32; MAX_PATCH];
        for c in 0..ps {
            out[c] = s[c] + tx * (s[c + 1] - s[c]);
        }
        out
    };
    let mut acc = [[0.0f32; MAX_PATCH]; 4];
    let mut top = row(0);
    for r in 0..ps {
        let bottom = row(r + 1);
        let o = (i + r) * l.w + j;
        for c in 0..ps {
            let d = top[c] + ty * (bottom[c] - top[c]) - l.i0[o + c];
            acc[0][c] += d;
            acc[1][c] += d * d;
            if grads {
                acc[2][c] += d * l.gx[o + c];
                acc[3][c] += d * l.gy[o + c];
            }
        }
        top = bottom;
    }
    let n = if grads { 4 } else { 2 };
    let mut out = [0.0f32; 4];
    for (o, a) in out.iter_mut().zip(&acc).take(n) {
        // The order of `lane_total`, so that both paths agree bit for bit.
        *o = if ps == 8 {
            lane_total::<8>(a[..8].try_into().expect("8 lanes"))
        } else {
            a[..ps].iter().sum()
        };
    }
    out
}

/// What the inverse search of one stripe reads.
struct Search<'a> {
    l: &'a Level,
    g: Grid,
    t: &'a [Tensor],
    /// Dense flow of this level (from the coarser level), the patches' first estimate.
    u: &'a [f32],
    v: &'a [f32],
    mean: bool,
    spatial: bool,
    /// Sweeps (2 with spatial propagation, else 1) and Gauss–Newton iterations per sweep.
    sweeps: usize,
    inner: usize,
}

impl Search<'_> {
    /// The patch distance at flow `(x, y)`: mean-normalised or plain SSD.
    #[inline(always)]
    fn cost<const P: usize, const A: bool>(&self, ps: usize, i: usize, j: usize, x: f32, y: f32) -> f32 {
        let s = patch_sums::<P, A>(self.l, ps, i, j, x, y, false);
        if self.mean {
            s[1] - s[0] * s[0] / (ps * ps) as f32
        } else {
            s[1]
        }
    }

    /// [`Search::stripe`] compiled for the baseline target or, where the CPU has it (checked
    /// at run time), with AVX2. Vectorisation runs across the columns of a patch only, so both
    /// compute the same sums in the same order: results are bit-identical.
    fn stripe_any(&self, is0: usize, sx: &mut [f32], sy: &mut [f32]) -> [usize; 2] {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is available on this CPU (detected at run time).
                return unsafe { self.stripe_avx2(is0, sx, sy) };
            }
        }
        self.stripe_sized::<false>(is0, sx, sy)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn stripe_avx2(&self, is0: usize, sx: &mut [f32], sy: &mut [f32]) -> [usize; 2] {
        self.stripe_sized::<true>(is0, sx, sy)
    }

    /// [`Search::stripe`] specialised for the presets' patch side (and the paper's 12).
    #[inline(always)]
    fn stripe_sized<const A: bool>(&self, is0: usize, sx: &mut [f32], sy: &mut [f32]) -> [usize; 2] {
        match self.g.ps {
            8 => self.stripe::<8, A>(is0, sx, sy),
            12 => self.stripe::<12, A>(is0, sx, sy),
            _ => self.stripe::<0, A>(is0, sx, sy),
        }
    }

    /// Sweeps the stripe whose first patch row is `is0` (rows `sx.len() / ws`); returns the
    /// Gauss–Newton iterations run per sweep. `P` is the patch side when known at compile
    /// time (0: read it from the grid); `A` that the caller runs with AVX2.
    #[inline(always)]
    fn stripe<const P: usize, const A: bool>(&self, is0: usize, sx: &mut [f32], sy: &mut [f32]) -> [usize; 2] {
        let g = self.g;
        let ps = if P > 0 { P } else { g.ps };
        let (ws, rows) = (g.ws, sx.len() / g.ws);
        let n = (ps * ps) as f32;
        let half = ps / 2;
        let mut count = [0usize; 2];
        for (sweep, iterations) in count.iter_mut().enumerate().take(self.sweeps) {
            let fwd = sweep % 2 == 0;
            for rr in 0..rows {
                let r = if fwd { rr } else { rows - 1 - rr };
                for cc in 0..ws {
                    let js = if fwd { cc } else { ws - 1 - cc };
                    let k = r * ws + js;
                    let (i, j) = ((is0 + r) * g.stride, js * g.stride);
                    if sweep == 0 {
                        // The coarser level's flow at the patch centre.
                        let c = (i + half) * self.l.w + j + half;
                        sx[k] = self.u[c];
                        sy[k] = self.v[c];
                    }
                    if self.spatial {
                        // Spatial propagation: the best of this patch's estimate and its
                        // neighbours' swept before it in this sweep (same stripe only).
                        let mut best = self.cost::<P, A>(ps, i, j, sx[k], sy[k]);
                        let prev_col = if cc > 0 {
                            Some(if fwd { k - 1 } else { k + 1 })
                        } else {
                            None
                        };
                        let prev_row = if rr > 0 {
                            Some(if fwd { k - ws } else { k + ws })
                        } else {
                            None
                        };
                        for nb in [prev_col, prev_row].into_iter().flatten() {
                            let c = self.cost::<P, A>(ps, i, j, sx[nb], sy[nb]);
                            if c < best {
                                best = c;
                                sx[k] = sx[nb];
                                sy[k] = sy[nb];
                            }
                        }
                    }
                    // Inverse-compositional Gauss–Newton, eq. (3), with H⁻¹ of the patch.
                    let [xx, yy, xy, gxs, gys] = self.t[(is0 + r) * ws + js];
                    let mut det = xx * yy - xy * xy;
                    if det.abs() < EPS {
                        det = EPS;
                    }
                    let (h11, h12, h22) = (yy / det, -xy / det, xx / det);
                    let (mut x, mut y) = (sx[k], sy[k]);
                    let mut prev = INF;
                    for _ in 0..self.inner {
                        let [d, dd, dx, dy] = patch_sums::<P, A>(self.l, ps, i, j, x, y, true);
                        let (ssd, bx, by) = if self.mean {
                            (dd - d * d / n, dx - d * gxs / n, dy - d * gys / n)
                        } else {
                            (dd, dx, dy)
                        };
                        x -= h11 * bx + h12 * by;
                        y -= h12 * bx + h22 * by;
                        *iterations += 1;
                        // Stop once the distance stops decreasing (OpenCV keeps that step).
                        if ssd >= prev {
                            break;
                        }
                        prev = ssd;
                    }
                    // A result farther than a patch side from the start is an outlier: keep
                    // the start (false for NaN too).
                    let (ex, ey) = (x - sx[k], y - sy[k]);
                    if (ex * ex + ey * ey).sqrt() <= ps as f32 {
                        sx[k] = x;
                        sy[k] = y;
                    }
                }
            }
        }
        count
    }
}

/// The sparse flow of every patch of level `l`, searched from the dense flow `(u, v)`, and
/// the Gauss–Newton iterations run per sweep.
pub(crate) fn inverse_search(
    p: &DisParams,
    l: &Level,
    g: &Grid,
    u: &[f32],
    v: &[f32],
    exec: Exec,
) -> (Vec<f32>, Vec<f32>, Vec<usize>) {
    let t = structure_tensor(l, g, exec);
    let sweeps = if p.use_spatial_propagation { 2 } else { 1 };
    let s = Search {
        l,
        g: *g,
        t: &t,
        u,
        v,
        mean: p.use_mean_normalization,
        spatial: p.use_spatial_propagation,
        sweeps,
        // OpenCV: ⌊θ_it / sweeps⌋ per sweep.
        inner: p.grad_descent_iterations / sweeps,
    };
    let (mut sx, mut sy) = (vec![0.0f32; g.ws * g.hs], vec![0.0f32; g.ws * g.hs]);
    let stripe_rows = g.hs.div_ceil(STRIPES);
    let counts: Vec<[usize; 2]> = sx
        .par_chunks_mut(stripe_rows * g.ws)
        .zip(sy.par_chunks_mut(stripe_rows * g.ws))
        .with_min_len(exec.min_tasks())
        .enumerate()
        .map(|(k, (a, b))| s.stripe_any(k * stripe_rows, a, b))
        .collect();
    let iterations = (0..sweeps).map(|k| counts.iter().map(|c| c[k]).sum()).collect();
    (sx, sy, iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::testutil::translated;

    #[test]
    fn cover_matches_opencvs_incremental_rule() {
        // Densification's UPDATE_SPARSE_I_COORDINATES, run as OpenCV writes it.
        for (n_px, ps, stride) in [(40, 8, 4), (41, 8, 3), (23, 8, 8), (30, 5, 1), (17, 12, 5)] {
            let g = Grid::new(n_px, n_px, ps, stride);
            let (mut first, mut last) = (0i64, -1i64);
            for x in 0..n_px {
                if x % stride == 0 && x + ps <= n_px {
                    last += 1;
                }
                if x >= ps && (x - ps) % stride == 0 && first < last {
                    first += 1;
                }
                assert_eq!(
                    g.cover(x, g.ws),
                    (first as usize, last as usize),
                    "x {x} ps {ps} stride {stride}"
                );
            }
        }
    }

    #[test]
    fn dis_specialised_patch_kernels_equal_the_generic_one() {
        let (i0, i1) = translated(96, 80, (1.3, 0.4));
        let (a, b) = crate::flow::pyramid::normalise_pair(&i0, &i1);
        let l = Level::new(a, b, 96, 80, Exec::Sequential);
        for ps in [8, 12] {
            let g = Grid::new(96, 80, ps, 3);
            let t = structure_tensor(&l, &g, Exec::Sequential);
            let (u, v) = (vec![0.5f32; 96 * 80], vec![-0.25f32; 96 * 80]);
            let s = Search {
                l: &l,
                g,
                t: &t,
                u: &u,
                v: &v,
                mean: true,
                spatial: true,
                sweeps: 2,
                inner: 8,
            };
            let n = g.ws * g.hs;
            let (mut x0, mut y0, mut x1, mut y1) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let c0 = s.stripe::<0, false>(0, &mut x0, &mut y0);
            let c1 = if ps == 8 {
                s.stripe::<8, false>(0, &mut x1, &mut y1)
            } else {
                s.stripe::<12, false>(0, &mut x1, &mut y1)
            };
            // The same f32 operations in the same order: bit-identical.
            assert_eq!((c0, &x0, &y0), (c1, &x1, &y1), "patch {ps}");
            // And with AVX2 where the CPU has it.
            let (mut x2, mut y2) = (vec![0.0; n], vec![0.0; n]);
            let c2 = s.stripe_any(0, &mut x2, &mut y2);
            assert_eq!((c0, &x0, &y0), (c2, &x2, &y2), "patch {ps}, dispatched");
        }
    }
}
