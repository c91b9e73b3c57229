//! Variational refinement of a dense flow, the last step of each DIS level (Kroeger et al.,
//! ECCV 2016, §2.3, after Brox et al. 2004), as OpenCV implements it in
//! `cv::VariationalRefinement` (`modules/video/src/variational_refinement.cpp`).
//!
//! The increment `dW = (du, dv)` of the flow `W` minimises, linearised once at `W`,
//!
//! `Σ δ Ψ(I_z + I_x du + I_y dv)² / |∇I|² + γ Ψ(∇I_z + H_I dW)² + α Ψ(|∇(W + dW)|²)`
//!
//! (brightness constancy normalised by `|∇I|² + ζ²`, gradient constancy normalised likewise,
//! the inverses of the normalisations computed once per call,
//! Ψ(s²) = √(s² + ε²)), by fixed-point iterations that freeze Ψ′ (lagged diffusivity), each
//! followed by 5 red-black SOR sweeps (ω = 1.6) on the linear system; `ζ² = 0.01` is also
//! added on the diagonal. `I = (I0 + I1(x + W)) / 2` and `I_z = I1(x + W) − I0`, `I1` warped
//! bilinearly with edges replicated. The derivatives are OpenCV's: `[−1 0 1]` differences, not
//! halved, kept as OpenCV's weights were tuned with them.
//!
//! Layout: as OpenCV, the grid is split by colour (red: `i + j` even, black: odd) into two
//! buffers whose rows hold that colour's pixels contiguously (pixel `(i, j)` at slot
//! `⌊j / 2⌋`), padded by a zero row above and below and a zero slot each side. A red pixel's
//! four neighbours are black, in the black buffer at slots `k − 1 + o`, `k + o` (left, right,
//! `o = (i + colour) mod 2`) and `k` in the rows above and below; padding stands for the
//! missing neighbours, whose edge weights are 0. Each colour's update reads only the other
//! colour, so rows run in parallel and the result does not depend on the threads.

use rayon::prelude::*;

use super::{avx2_dispatch, Exec};

/// Levels with fewer pixels than this are refined on one thread: each fixed-point iteration
/// is 14 short passes over the level (10 of them SOR half-sweeps), too short to share out.
const PARALLEL_MIN_PIXELS: usize = 8_192;
/// OpenCV's SOR sweeps per fixed-point iteration.
const SOR_ITERATIONS: usize = 5;
/// OpenCV's SOR relaxation factor ω.
const OMEGA: f32 = 1.6;
/// OpenCV's ζ: regularises the normalisations and the diagonal.
const ZETA: f32 = 0.1;
/// OpenCV's ε of Ψ.
const EPSILON: f32 = 0.001;

/// The refinement's weights and iterations (validated by the caller).
#[derive(Debug, Clone)]
pub(crate) struct Variational {
    /// α, smoothness weight.
    pub(crate) alpha: f32,
    /// δ, brightness-constancy weight.
    pub(crate) delta: f32,
    /// γ, gradient-constancy weight.
    pub(crate) gamma: f32,
    /// Fixed-point iterations (each with 5 SOR sweeps).
    pub(crate) fixed_point_iterations: usize,
}

/// `N` planes of a `w × h` grid split by colour: for each colour a buffer of `h + 2` padded
/// rows, each holding the `N` planes' rows of `stride` slots one after another.
struct Board<const N: usize> {
    w: usize,
    h: usize,
    stride: usize,
    cells: [Vec<f32>; 2],
}

impl<const N: usize> Board<N> {
    fn zeros(w: usize, h: usize) -> Self {
        let stride = w.div_ceil(2) + 2;
        let n = (h + 2) * N * stride;
        Board {
            w,
            h,
            stride,
            cells: [vec![0.0; n], vec![0.0; n]],
        }
    }

    /// Full-grid planes split by colour, rows in parallel (`min_rows` per task).
    fn split(planes: [&[f32]; N], w: usize, h: usize, min_rows: usize) -> Self {
        let mut b = Self::zeros(w, h);
        let s = b.stride;
        for c in 0..2 {
            b.cells[c][N * s..(h + 1) * N * s]
                .par_chunks_mut(N * s)
                .with_min_len(min_rows)
                .enumerate()
                .for_each(|(i, row)| {
                    let off = (i + c) % 2;
                    for (p, plane) in planes.iter().enumerate() {
                        gather_colour(&plane[i * w..(i + 1) * w], off, &mut row[p * s + 1..(p + 1) * s]);
                    }
                });
        }
        b
    }

    /// Plane `p` added onto the full grid `out`, rows in parallel.
    fn add_to(&self, p: usize, out: &mut [f32], min_rows: usize) {
        let (w, s) = (self.w, self.stride);
        out.par_chunks_mut(w)
            .with_min_len(min_rows)
            .enumerate()
            .for_each(|(i, o)| {
                for c in 0..2 {
                    let row = &self.cells[c][((i + 1) * N + p) * s..][..s];
                    add_colour(&row[1..], (i + c) % 2, o);
                }
            });
    }

    /// The `N` planes of padded row `r` (`r = i + 1` for grid row `i`) of colour `c`.
    fn row(&self, c: usize, r: usize) -> [&[f32]; N] {
        let s = self.stride;
        let base = r * N * s;
        std::array::from_fn(|p| &self.cells[c][base + p * s..base + (p + 1) * s])
    }
}

avx2_dispatch! {
    /// `dst[k] = src[off + 2k]` for every such pixel of the row.
    fn gather_colour / gather_colour_avx2 => gather_colour_impl(src: &[f32], off: usize, dst: &mut [f32])
}

#[inline(always)]
fn gather_colour_impl(src: &[f32], off: usize, dst: &mut [f32]) {
    for (d, &x) in dst.iter_mut().zip(src[off..].iter().step_by(2)) {
        *d = x;
    }
}

avx2_dispatch! {
    /// `out[off + 2k] += src[k]` for every such pixel of the row.
    fn add_colour / add_colour_avx2 => add_colour_impl(src: &[f32], off: usize, out: &mut [f32])
}

#[inline(always)]
fn add_colour_impl(src: &[f32], off: usize, out: &mut [f32]) {
    for (o, &x) in out[off..].iter_mut().step_by(2).zip(src) {
        *o += x;
    }
}

/// The number of pixels of colour `c` in grid row `i` (width `w`), and their column offset.
#[inline(always)]
fn run(w: usize, i: usize, c: usize) -> (usize, usize) {
    let off = (i + c) % 2;
    ((w - off).div_ceil(2), off)
}

impl Variational {
    /// Refines the flow `(u, v)` of `i0 → i1` (row-major, `w` wide) in place.
    pub(crate) fn refine(&self, i0: &[f32], i1: &[f32], w: usize, u: &mut [f32], v: &mut [f32], exec: Exec) {
        let h = i0.len() / w;
        let exec = if w * h < PARALLEL_MIN_PIXELS {
            Exec::Sequential
        } else {
            exec
        };
        // Two row blocks per thread per pass: the passes are short, so few and even tasks.
        let min_rows = match exec {
            Exec::Sequential => usize::MAX,
            Exec::Parallel => h.div_ceil(2 * rayon::current_num_threads()).max(4),
        };
        // I1 warped by W, the mean image and the temporal difference (OpenCV's prepareBuffers).
        let mut warped = vec![0.0f32; w * h];
        warped
            .par_chunks_mut(w)
            .with_min_len(min_rows)
            .enumerate()
            .for_each(|(i, out)| warp_row(i1, w, h, i, &u[i * w..(i + 1) * w], &v[i * w..(i + 1) * w], out));
        let (mut avg, mut iz) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
        avg.par_chunks_mut(w)
            .zip(iz.par_chunks_mut(w))
            .with_min_len(min_rows)
            .enumerate()
            .for_each(|(i, (a, z))| mean_and_difference(&i0[i * w..(i + 1) * w], &warped[i * w..(i + 1) * w], a, z));
        let (ix, iy) = (diff_x(&avg, w, min_rows), diff_y(&avg, w, min_rows));
        let (ixz, iyz) = (diff_x(&iz, w, min_rows), diff_y(&iz, w, min_rows));
        let (ixx, ixy, iyy) = (
            diff_x(&ix, w, min_rows),
            diff_y(&ix, w, min_rows),
            diff_y(&iy, w, min_rows),
        );
        // The normalisations do not change between fixed-point iterations: their inverses once.
        let zeta2 = ZETA * ZETA;
        let inv = |a: &[f32], b: &[f32]| -> Vec<f32> {
            let mut out = vec![0.0f32; a.len()];
            out.par_chunks_mut(w)
                .with_min_len(min_rows)
                .enumerate()
                .for_each(|(i, o)| inverse_norm(&a[i * w..(i + 1) * w], &b[i * w..(i + 1) * w], zeta2, o));
            out
        };
        let (idn, idnx, idny) = (inv(&ix, &iy), inv(&ixx, &ixy), inv(&iyy, &ixy));
        let der = Board::<11>::split(
            [&ix, &iy, &iz, &ixx, &ixy, &iyy, &ixz, &iyz, &idn, &idnx, &idny],
            w,
            h,
            min_rows,
        );
        let flow = Board::<2>::split([&*u, &*v], w, h, min_rows);
        let mut d = Board::<2>::zeros(w, h);
        let mut coef = Board::<7>::zeros(w, h);
        for _ in 0..self.fixed_point_iterations {
            for c in 0..2 {
                self.data_and_weights(c, &der, &flow, &d, &mut coef, min_rows);
            }
            for c in 0..2 {
                smoothness(c, &flow, &mut coef, min_rows);
            }
            for _ in 0..SOR_ITERATIONS {
                for c in 0..2 {
                    sor(c, &coef, &mut d, min_rows);
                }
            }
        }
        // W + dW back onto the grid.
        d.add_to(0, u, min_rows);
        d.add_to(1, v, min_rows);
    }

    /// Colour `c`'s data terms of the system (planes `a11, a12, a22, b1, b2`) at the current
    /// `dW`, and its smoothness weights `α/2 / Ψ(|∇(W + dW)|²)` on the edges to the right and
    /// below (`wr`, `wd`; 0 where the grid ends): OpenCV's ComputeDataTerm and the weights of
    /// its ComputeSmoothnessTermHorPass (divisions by the normalisations replaced by products
    /// with their inverses).
    fn data_and_weights(
        &self,
        c: usize,
        der: &Board<11>,
        flow: &Board<2>,
        d: &Board<2>,
        coef: &mut Board<7>,
        min_rows: usize,
    ) {
        let (w, h, s) = (der.w, der.h, der.stride);
        let eps2 = EPSILON * EPSILON;
        let (delta2, gamma2, alpha2) = (self.delta / 2.0, self.gamma / 2.0, self.alpha / 2.0);
        coef.cells[c][7 * s..(h + 1) * 7 * s]
            .par_chunks_mut(7 * s)
            .with_min_len(min_rows)
            .enumerate()
            .for_each(|(i, out)| {
                let (len, off) = run(w, i, c);
                let [ix, iy, iz, ixx, ixy, iyy, ixz, iyz, idn, idnx, idny] = der.row(c, i + 1).map(|p| &p[1..1 + len]);
                let [wu, wv] = flow.row(c, i + 1).map(|p| &p[1..1 + len]);
                let [du, dv] = d.row(c, i + 1).map(|p| &p[1..1 + len]);
                // Right neighbours: the other colour, same row, slot k + 1 + off.
                let [wur, wvr] = flow.row(1 - c, i + 1).map(|p| &p[1 + off..1 + off + len]);
                let [dur, dvr] = d.row(1 - c, i + 1).map(|p| &p[1 + off..1 + off + len]);
                // Neighbours below: the other colour, next row, slot k (the pixel itself on the
                // last row, so the vertical difference is 0 there).
                let last_row = i + 1 == h;
                let (fb, db) = if last_row {
                    (flow.row(c, i + 1), d.row(c, i + 1))
                } else {
                    (flow.row(1 - c, i + 2), d.row(1 - c, i + 2))
                };
                let [wud, wvd] = fb.map(|p| &p[1..1 + len]);
                let [dud, dvd] = db.map(|p| &p[1..1 + len]);
                let mut planes = out.chunks_mut(s);
                let mut next = || &mut planes.next().expect("7 planes")[1..1 + len];
                let (a11, a12, a22, b1, b2) = (next(), next(), next(), next(), next());
                let (wr, wd) = (next(), next());
                let down = if last_row { 0.0 } else { 1.0 };
                data_kernel(
                    [delta2, gamma2, alpha2, down],
                    [ix, iy, iz, ixx, ixy, iyy, ixz, iyz, idn, idnx, idny],
                    [wu, wv, du, dv, wur, wvr, dur, dvr, wud, wvd, dud, dvd],
                    [a11, a12, a22, b1, b2, wr, wd],
                );
                // The last column has no right neighbour: its weight has no horizontal
                // difference, and there is no edge to the right.
                if len > 0 && 2 * (len - 1) + off == w - 1 {
                    let k = len - 1;
                    let (cu, cv) = (wu[k] + du[k], wv[k] + dv[k]);
                    let (uy, vy) = ((wud[k] + dud[k]) - cu, (wvd[k] + dvd[k]) - cv);
                    let sw = alpha2 / (uy * uy + vy * vy + eps2).sqrt();
                    wr[k] = 0.0;
                    wd[k] = sw * down;
                }
            });
    }
}

/// Adds colour `c`'s smoothness terms to its system, `Σ_edges w_e` on the diagonal and
/// `Σ_edges w_e (W_n − W)` to the right-hand side, and turns the diagonals into their
/// inverses. The weights of the edges to the left and above are the other colour's `wr` of
/// the left neighbour and `wd` of the one above (0 in the padding).
fn smoothness(c: usize, flow: &Board<2>, coef: &mut Board<7>, min_rows: usize) {
    let (w, h, s) = (flow.w, flow.h, flow.stride);
    let [red, black] = &mut coef.cells;
    let (own, other): (&mut Vec<f32>, &Vec<f32>) = if c == 0 { (red, black) } else { (black, red) };
    let other_row = |r: usize, p: usize| &other[(r * 7 + p) * s..(r * 7 + p + 1) * s];
    own[7 * s..(h + 1) * 7 * s]
        .par_chunks_mut(7 * s)
        .with_min_len(min_rows)
        .enumerate()
        .for_each(|(i, out)| {
            let (len, off) = run(w, i, c);
            let [wu0, wv0] = flow.row(c, i + 1).map(|p| &p[1..1 + len]);
            let [ul, vl] = flow.row(1 - c, i + 1).map(|p| &p[off..off + len]);
            let [ur, vr] = flow.row(1 - c, i + 1).map(|p| &p[1 + off..1 + off + len]);
            let [uu, vu] = flow.row(1 - c, i).map(|p| &p[1..1 + len]);
            let [ud, vd] = flow.row(1 - c, i + 2).map(|p| &p[1..1 + len]);
            let wl = &other_row(i + 1, 5)[off..off + len];
            let wu = &other_row(i, 6)[1..1 + len];
            let mut planes = out.chunks_mut(s);
            let mut next = || &mut planes.next().expect("7 planes")[1..1 + len];
            let (a11, _a12, a22, b1, b2) = (next(), next(), next(), next(), next());
            let (wr, wd) = (next(), next());
            smooth_kernel(
                [wl, wr, wu, wd, wu0, wv0, ul, vl, ur, vr, uu, vu, ud, vd],
                [a11, a22, b1, b2],
            );
        });
}

avx2_dispatch! {
    /// The data terms and smoothness weights of one colour's row ([`Variational::data_and_weights`]):
    /// `k = [δ/2, γ/2, α/2, 1 or 0 on the last row]`, `der` the derivatives and inverse
    /// normalisations, `f` the flow and increment here, to the right and below, `out` the planes
    /// `a11, a12, a22, b1, b2, wr, wd`.
    fn data_kernel / data_kernel_avx2 => data_kernel_impl(k: [f32; 4], der: [&[f32]; 11], f: [&[f32]; 12], out: [&mut [f32]; 7])
}

#[inline(always)]
fn data_kernel_impl(k: [f32; 4], der: [&[f32]; 11], f: [&[f32]; 12], out: [&mut [f32]; 7]) {
    let [ix, iy, iz, ixx, ixy, iyy, ixz, iyz, idn, idnx, idny] = der;
    let [wu, wv, du, dv, wur, wvr, dur, dvr, wud, wvd, dud, dvd] = f;
    let [a11, a12, a22, b1, b2, wr, wd] = out;
    data_lanes(
        k, ix, iy, iz, ixx, ixy, iyy, ixz, iyz, idn, idnx, idny, wu, wv, du, dv, wur, wvr, dur, dvr, wud, wvd, dud,
        dvd, a11, a12, a22, b1, b2, wr, wd,
    );
}

/// [`data_kernel`]'s loop, its slices as separate arguments so that the compiler knows they do
/// not overlap and vectorises it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn data_lanes(
    [delta2, gamma2, alpha2, down]: [f32; 4],
    ix: &[f32],
    iy: &[f32],
    iz: &[f32],
    ixx: &[f32],
    ixy: &[f32],
    iyy: &[f32],
    ixz: &[f32],
    iyz: &[f32],
    idn: &[f32],
    idnx: &[f32],
    idny: &[f32],
    wu: &[f32],
    wv: &[f32],
    du: &[f32],
    dv: &[f32],
    wur: &[f32],
    wvr: &[f32],
    dur: &[f32],
    dvr: &[f32],
    wud: &[f32],
    wvd: &[f32],
    dud: &[f32],
    dvd: &[f32],
    a11: &mut [f32],
    a12: &mut [f32],
    a22: &mut [f32],
    b1: &mut [f32],
    b2: &mut [f32],
    wr: &mut [f32],
    wd: &mut [f32],
) {
    let (zeta2, eps2) = (ZETA * ZETA, EPSILON * EPSILON);
    let n = a11.len();
    let (ix, iy, iz, ixx, ixy, iyy, ixz, iyz) = (
        &ix[..n],
        &iy[..n],
        &iz[..n],
        &ixx[..n],
        &ixy[..n],
        &iyy[..n],
        &ixz[..n],
        &iyz[..n],
    );
    let (idn, idnx, idny) = (&idn[..n], &idnx[..n], &idny[..n]);
    let (wu, wv, du, dv, wur, wvr, dur, dvr) = (
        &wu[..n],
        &wv[..n],
        &du[..n],
        &dv[..n],
        &wur[..n],
        &wvr[..n],
        &dur[..n],
        &dvr[..n],
    );
    let (wud, wvd, dud, dvd) = (&wud[..n], &wvd[..n], &dud[..n], &dvd[..n]);
    let (a12, a22, b1, b2, wr, wd) = (
        &mut a12[..n],
        &mut a22[..n],
        &mut b1[..n],
        &mut b2[..n],
        &mut wr[..n],
        &mut wd[..n],
    );
    for k in 0..n {
        // Brightness constancy, normalised by |∇I|² + ζ².
        let r = iz[k] + ix[k] * du[k] + iy[k] * dv[k];
        let wt = (delta2 / (r * r * idn[k] + eps2).sqrt()) * idn[k];
        let mut m11 = wt * (ix[k] * ix[k]) + zeta2;
        let mut m12 = wt * (ix[k] * iy[k]);
        let mut m22 = wt * (iy[k] * iy[k]) + zeta2;
        let mut r1 = -wt * (iz[k] * ix[k]);
        let mut r2 = -wt * (iz[k] * iy[k]);
        // Gradient constancy, each component normalised likewise.
        let (nx, ny) = (idnx[k], idny[k]);
        let rx = ixz[k] + ixx[k] * du[k] + ixy[k] * dv[k];
        let ry = iyz[k] + ixy[k] * du[k] + iyy[k] * dv[k];
        let wt = gamma2 / (rx * rx * nx + ry * ry * ny + eps2).sqrt();
        m11 += wt * (ixx[k] * ixx[k] * nx + ixy[k] * ixy[k] * ny);
        m12 += wt * (ixx[k] * ixy[k] * nx + ixy[k] * iyy[k] * ny);
        m22 += wt * (ixy[k] * ixy[k] * nx + iyy[k] * iyy[k] * ny);
        r1 -= wt * (ixx[k] * ixz[k] * nx + ixy[k] * iyz[k] * ny);
        r2 -= wt * (ixy[k] * ixz[k] * nx + iyy[k] * iyz[k] * ny);
        a11[k] = m11;
        a12[k] = m12;
        a22[k] = m22;
        b1[k] = r1;
        b2[k] = r2;
        // Smoothness weight from the forward differences of W + dW.
        let (cu, cv) = (wu[k] + du[k], wv[k] + dv[k]);
        let (ux, vx) = ((wur[k] + dur[k]) - cu, (wvr[k] + dvr[k]) - cv);
        let (uy, vy) = ((wud[k] + dud[k]) - cu, (wvd[k] + dvd[k]) - cv);
        let sw = alpha2 / (ux * ux + vx * vx + uy * uy + vy * vy + eps2).sqrt();
        wr[k] = sw;
        wd[k] = sw * down;
    }
}

avx2_dispatch! {
    /// The smoothness terms of one colour's row ([`smoothness`]): `e` the edge weights (left,
    /// right, above, below), the flow here and the neighbours' (`u, v` left, right, above,
    /// below); updates `a11, a22` (to their inverses), `b1, b2`.
    fn smooth_kernel / smooth_kernel_avx2 => smooth_kernel_impl(e: [&[f32]; 14], out: [&mut [f32]; 4])
}

#[inline(always)]
fn smooth_kernel_impl(e: [&[f32]; 14], out: [&mut [f32]; 4]) {
    let [wl, wr, wu, wd, wu0, wv0, ul, vl, ur, vr, uu, vu, ud, vd] = e;
    let [a11, a22, b1, b2] = out;
    smooth_lanes(
        wl, wr, wu, wd, wu0, wv0, ul, vl, ur, vr, uu, vu, ud, vd, a11, a22, b1, b2,
    );
}

/// [`smooth_kernel`]'s loop, its slices as separate arguments (see [`data_lanes`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn smooth_lanes(
    wl: &[f32],
    wr: &[f32],
    wu: &[f32],
    wd: &[f32],
    wu0: &[f32],
    wv0: &[f32],
    ul: &[f32],
    vl: &[f32],
    ur: &[f32],
    vr: &[f32],
    uu: &[f32],
    vu: &[f32],
    ud: &[f32],
    vd: &[f32],
    a11: &mut [f32],
    a22: &mut [f32],
    b1: &mut [f32],
    b2: &mut [f32],
) {
    let n = a11.len();
    let (wl, wr, wu, wd, wu0, wv0) = (&wl[..n], &wr[..n], &wu[..n], &wd[..n], &wu0[..n], &wv0[..n]);
    let (ul, vl, ur, vr, uu, vu, ud, vd) = (
        &ul[..n],
        &vl[..n],
        &ur[..n],
        &vr[..n],
        &uu[..n],
        &vu[..n],
        &ud[..n],
        &vd[..n],
    );
    let (a22, b1, b2) = (&mut a22[..n], &mut b1[..n], &mut b2[..n]);
    for k in 0..n {
        let (el, er, eu, ed) = (wl[k], wr[k], wu[k], wd[k]);
        let sum = ((el + er) + eu) + ed;
        a11[k] = 1.0 / (a11[k] + sum);
        a22[k] = 1.0 / (a22[k] + sum);
        b1[k] += el * (ul[k] - wu0[k]) + er * (ur[k] - wu0[k]) + eu * (uu[k] - wu0[k]) + ed * (ud[k] - wu0[k]);
        b2[k] += el * (vl[k] - wv0[k]) + er * (vr[k] - wv0[k]) + eu * (vu[k] - wv0[k]) + ed * (vd[k] - wv0[k]);
    }
}

/// One SOR half-sweep over colour `c`, from the other colour's current increments.
fn sor(c: usize, coef: &Board<7>, d: &mut Board<2>, min_rows: usize) {
    let (w, h, s) = (d.w, d.h, d.stride);
    let [red, black] = &mut d.cells;
    let (own, other): (&mut Vec<f32>, &Vec<f32>) = if c == 0 { (red, black) } else { (black, red) };
    let other_row = |r: usize, p: usize| &other[(r * 2 + p) * s..(r * 2 + p + 1) * s];
    let weights = &coef.cells[1 - c];
    let weight_row = |r: usize, p: usize| &weights[(r * 7 + p) * s..(r * 7 + p + 1) * s];
    own[2 * s..(h + 1) * 2 * s]
        .par_chunks_mut(2 * s)
        .with_min_len(min_rows)
        .enumerate()
        .for_each(|(i, out)| {
            let (len, off) = run(w, i, c);
            let [ia11, a12, ia22, b1, b2, wr, wd] = coef.row(c, i + 1).map(|p| &p[1..1 + len]);
            let (wl, wu) = (&weight_row(i + 1, 5)[off..off + len], &weight_row(i, 6)[1..1 + len]);
            let (ul, vl) = (
                &other_row(i + 1, 0)[off..off + len],
                &other_row(i + 1, 1)[off..off + len],
            );
            let (ur, vr) = (
                &other_row(i + 1, 0)[1 + off..1 + off + len],
                &other_row(i + 1, 1)[1 + off..1 + off + len],
            );
            let (uu, vu) = (&other_row(i, 0)[1..1 + len], &other_row(i, 1)[1..1 + len]);
            let (ud, vd) = (&other_row(i + 2, 0)[1..1 + len], &other_row(i + 2, 1)[1..1 + len]);
            let (du, dv) = out.split_at_mut(s);
            let (du, dv) = (&mut du[1..1 + len], &mut dv[1..1 + len]);
            sor_kernel(
                [ia11, a12, ia22, b1, b2, wr, wd, wl, wu],
                [ul, vl, ur, vr, uu, vu, ud, vd],
                du,
                dv,
            );
        });
}

avx2_dispatch! {
    /// The SOR update of one colour's row: `m` its system and edge weights
    /// (`1/a11, a12, 1/a22, b1, b2, wr, wd, wl, wu`), `n` the neighbours' increments (`u, v` left,
    /// right, above, below).
    fn sor_kernel / sor_kernel_avx2 => sor_kernel_impl(m: [&[f32]; 9], n: [&[f32]; 8], du: &mut [f32], dv: &mut [f32])
}

#[inline(always)]
fn sor_kernel_impl(m: [&[f32]; 9], n: [&[f32]; 8], du: &mut [f32], dv: &mut [f32]) {
    let [ia11, a12, ia22, b1, b2, wr, wd, wl, wu] = m;
    let [ul, vl, ur, vr, uu, vu, ud, vd] = n;
    sor_lanes(
        ia11, a12, ia22, b1, b2, wr, wd, wl, wu, ul, vl, ur, vr, uu, vu, ud, vd, du, dv,
    );
}

/// [`sor_kernel`]'s loop, its slices as separate arguments so that the compiler knows they do
/// not overlap and vectorises it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn sor_lanes(
    ia11: &[f32],
    a12: &[f32],
    ia22: &[f32],
    b1: &[f32],
    b2: &[f32],
    wr: &[f32],
    wd: &[f32],
    wl: &[f32],
    wu: &[f32],
    ul: &[f32],
    vl: &[f32],
    ur: &[f32],
    vr: &[f32],
    uu: &[f32],
    vu: &[f32],
    ud: &[f32],
    vd: &[f32],
    du: &mut [f32],
    dv: &mut [f32],
) {
    let len = du.len();
    let (dv, ia11, a12, ia22, b1, b2) = (
        &mut dv[..len],
        &ia11[..len],
        &a12[..len],
        &ia22[..len],
        &b1[..len],
        &b2[..len],
    );
    let (wr, wd, wl, wu) = (&wr[..len], &wd[..len], &wl[..len], &wu[..len]);
    let (ul, vl, ur, vr, uu, vu, ud, vd) = (
        &ul[..len],
        &vl[..len],
        &ur[..len],
        &vr[..len],
        &uu[..len],
        &vu[..len],
        &ud[..len],
        &vd[..len],
    );
    for k in 0..len {
        let su = wl[k] * ul[k] + wr[k] * ur[k] + wu[k] * uu[k] + wd[k] * ud[k];
        let sv = wl[k] * vl[k] + wr[k] * vr[k] + wu[k] * vu[k] + wd[k] * vd[k];
        let x = du[k] + OMEGA * ((su + b1[k] - dv[k] * a12[k]) * ia11[k] - du[k]);
        du[k] = x;
        dv[k] += OMEGA * ((sv + b2[k] - x * a12[k]) * ia22[k] - dv[k]);
    }
}

avx2_dispatch! {
    /// Row `i` of `I1` warped by `(u, v)` (that row's flow), bilinearly, into `out`.
    fn warp_row / warp_row_avx2 => warp_row_impl(i1: &[f32], w: usize, h: usize, i: usize, u: &[f32], v: &[f32], out: &mut [f32])
}

#[inline(always)]
fn warp_row_impl(i1: &[f32], w: usize, h: usize, i: usize, u: &[f32], v: &[f32], out: &mut [f32]) {
    for (j, ((o, &du), &dv)) in out.iter_mut().zip(u).zip(v).enumerate() {
        *o = bilinear(i1, w, h, j as f32 + du, i as f32 + dv);
    }
}

avx2_dispatch! {
    /// `avg = a/2 + b/2` and `iz = b − a`, lane by lane.
    fn mean_and_difference / mean_and_difference_avx2 => mean_and_difference_impl(a: &[f32], b: &[f32], avg: &mut [f32], iz: &mut [f32])
}

#[inline(always)]
fn mean_and_difference_impl(a: &[f32], b: &[f32], avg: &mut [f32], iz: &mut [f32]) {
    for (((m, z), &a), &b) in avg.iter_mut().zip(iz.iter_mut()).zip(a).zip(b) {
        *m = 0.5 * a + 0.5 * b;
        *z = b - a;
    }
}

avx2_dispatch! {
    /// `out = 1 / (a² + b² + ζ²)`, lane by lane.
    fn inverse_norm / inverse_norm_avx2 => inverse_norm_impl(a: &[f32], b: &[f32], zeta2: f32, out: &mut [f32])
}

#[inline(always)]
fn inverse_norm_impl(a: &[f32], b: &[f32], zeta2: f32, out: &mut [f32]) {
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = 1.0 / (x * x + y * y + zeta2);
    }
}

/// Bilinear value of `img` (`w × h`) at `(x, y)`, edges replicated (OpenCV's `remap` with
/// `INTER_LINEAR`, `BORDER_REPLICATE`).
#[inline(always)]
fn bilinear(img: &[f32], w: usize, h: usize, x: f32, y: f32) -> f32 {
    // Far outside every tap clamps to the edge; NaN goes to −1.
    let x = x.max(-1.0).min(w as f32);
    let y = y.max(-1.0).min(h as f32);
    let (fx, fy) = (x.floor(), y.floor());
    let (tx, ty) = (x - fx, y - fy);
    let cl = |k: f32, n: usize| (k.max(0.0) as usize).min(n - 1);
    let (x0, x1) = (cl(fx, w), cl(fx + 1.0, w));
    let (y0, y1) = (cl(fy, h), cl(fy + 1.0, h));
    let (a, b) = (&img[y0 * w..(y0 + 1) * w], &img[y1 * w..(y1 + 1) * w]);
    let top = a[x0] + tx * (a[x1] - a[x0]);
    let bottom = b[x0] + tx * (b[x1] - b[x0]);
    top + ty * (bottom - top)
}

/// `f[j + 1] − f[j − 1]` along rows, edges replicated (OpenCV's `Sobel` with `ksize = 1`).
fn diff_x(f: &[f32], w: usize, min_rows: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; f.len()];
    out.par_chunks_mut(w)
        .zip(f.par_chunks(w))
        .with_min_len(min_rows)
        .for_each(|(o, r)| diff_row(r, o));
    out
}

avx2_dispatch! {
    /// `o[j] = r[j + 1] − r[j − 1]`, edges replicated.
    fn diff_row / diff_row_avx2 => diff_row_impl(r: &[f32], o: &mut [f32])
}

#[inline(always)]
fn diff_row_impl(r: &[f32], o: &mut [f32]) {
    let w = r.len();
    o[0] = r[1.min(w - 1)] - r[0];
    for j in 1..w.saturating_sub(1) {
        o[j] = r[j + 1] - r[j - 1];
    }
    if w > 1 {
        o[w - 1] = r[w - 1] - r[w - 2];
    }
}

avx2_dispatch! {
    /// `o = a − b`, lane by lane.
    fn difference / difference_avx2 => difference_impl(a: &[f32], b: &[f32], o: &mut [f32])
}

#[inline(always)]
fn difference_impl(a: &[f32], b: &[f32], o: &mut [f32]) {
    for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
        *o = a - b;
    }
}

/// `f[i + 1] − f[i − 1]` along columns, edges replicated.
fn diff_y(f: &[f32], w: usize, min_rows: usize) -> Vec<f32> {
    let h = f.len() / w;
    let mut out = vec![0.0f32; f.len()];
    out.par_chunks_mut(w)
        .with_min_len(min_rows)
        .enumerate()
        .for_each(|(i, o)| {
            let (up, down) = (&f[i.saturating_sub(1) * w..][..w], &f[(i + 1).min(h - 1) * w..][..w]);
            difference(down, up, o);
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::testutil::translated;
    use proptest::prelude::*;

    /// The refinement written on the full grid, pixel by pixel, with explicit tests for the
    /// missing neighbours (value 0, weight 0) and the same f32 operations as the fast version.
    fn naive(p: &Variational, i0: &[f32], i1: &[f32], w: usize, u: &[f32], v: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let h = i0.len() / w;
        let n = w * h;
        let warped: Vec<f32> = (0..n)
            .map(|k| bilinear(i1, w, h, (k % w) as f32 + u[k], (k / w) as f32 + v[k]))
            .collect();
        let avg: Vec<f32> = (0..n).map(|k| 0.5 * i0[k] + 0.5 * warped[k]).collect();
        let iz: Vec<f32> = (0..n).map(|k| warped[k] - i0[k]).collect();
        let m = usize::MAX;
        let (ix, iy) = (diff_x(&avg, w, m), diff_y(&avg, w, m));
        let (ixz, iyz) = (diff_x(&iz, w, m), diff_y(&iz, w, m));
        let (ixx, ixy, iyy) = (diff_x(&ix, w, m), diff_y(&ix, w, m), diff_y(&iy, w, m));
        let (mut du, mut dv) = (vec![0.0f32; n], vec![0.0f32; n]);
        let (zeta2, eps2) = (ZETA * ZETA, EPSILON * EPSILON);
        let at = |f: &[f32], i: isize, j: isize| {
            if i < 0 || j < 0 || i >= h as isize || j >= w as isize {
                0.0
            } else {
                f[i as usize * w + j as usize]
            }
        };
        for _ in 0..p.fixed_point_iterations {
            let mut m = vec![[0.0f32; 5]; n];
            let (mut wr, mut wd) = (vec![0.0f32; n], vec![0.0f32; n]);
            for k in 0..n {
                let (i, j) = (k / w, k % w);
                let idn = 1.0 / (ix[k] * ix[k] + iy[k] * iy[k] + zeta2);
                let r = iz[k] + ix[k] * du[k] + iy[k] * dv[k];
                let wt = (p.delta / 2.0 / (r * r * idn + eps2).sqrt()) * idn;
                let mut e = [
                    wt * (ix[k] * ix[k]) + zeta2,
                    wt * (ix[k] * iy[k]),
                    wt * (iy[k] * iy[k]) + zeta2,
                    -wt * (iz[k] * ix[k]),
                    -wt * (iz[k] * iy[k]),
                ];
                let nx = 1.0 / (ixx[k] * ixx[k] + ixy[k] * ixy[k] + zeta2);
                let ny = 1.0 / (iyy[k] * iyy[k] + ixy[k] * ixy[k] + zeta2);
                let rx = ixz[k] + ixx[k] * du[k] + ixy[k] * dv[k];
                let ry = iyz[k] + ixy[k] * du[k] + iyy[k] * dv[k];
                let wt = p.gamma / 2.0 / (rx * rx * nx + ry * ry * ny + eps2).sqrt();
                e[0] += wt * (ixx[k] * ixx[k] * nx + ixy[k] * ixy[k] * ny);
                e[1] += wt * (ixx[k] * ixy[k] * nx + ixy[k] * iyy[k] * ny);
                e[2] += wt * (ixy[k] * ixy[k] * nx + iyy[k] * iyy[k] * ny);
                e[3] -= wt * (ixx[k] * ixz[k] * nx + ixy[k] * iyz[k] * ny);
                e[4] -= wt * (ixy[k] * ixz[k] * nx + iyy[k] * iyz[k] * ny);
                m[k] = e;
                let (cu, cv) = (u[k] + du[k], v[k] + dv[k]);
                let (ux, vx) = if j + 1 < w {
                    ((u[k + 1] + du[k + 1]) - cu, (v[k + 1] + dv[k + 1]) - cv)
                } else {
                    (0.0, 0.0)
                };
                let (uy, vy) = if i + 1 < h {
                    ((u[k + w] + du[k + w]) - cu, (v[k + w] + dv[k + w]) - cv)
                } else {
                    (0.0, 0.0)
                };
                let sw = p.alpha / 2.0 / (ux * ux + vx * vx + uy * uy + vy * vy + eps2).sqrt();
                wr[k] = if j + 1 < w { sw } else { 0.0 };
                wd[k] = if i + 1 < h { sw } else { 0.0 };
            }
            let mut sys = vec![[0.0f32; 9]; n];
            for k in 0..n {
                let (i, j) = ((k / w) as isize, (k % w) as isize);
                let (el, er, eu, ed) = (at(&wr, i, j - 1), wr[k], at(&wd, i - 1, j), wd[k]);
                let sum = ((el + er) + eu) + ed;
                let [a11, a12, a22, b1, b2] = m[k];
                let side = |f: &[f32]| {
                    let c = f[k];
                    el * (at(f, i, j - 1) - c)
                        + er * (at(f, i, j + 1) - c)
                        + eu * (at(f, i - 1, j) - c)
                        + ed * (at(f, i + 1, j) - c)
                };
                sys[k] = [
                    1.0 / (a11 + sum),
                    a12,
                    1.0 / (a22 + sum),
                    b1 + side(u),
                    b2 + side(v),
                    el,
                    er,
                    eu,
                    ed,
                ];
            }
            for _ in 0..SOR_ITERATIONS {
                for colour in 0..2 {
                    for k in (0..n).filter(|k| (k / w + k % w) % 2 == colour) {
                        let (i, j) = ((k / w) as isize, (k % w) as isize);
                        let [ia11, a12, ia22, b1, b2, el, er, eu, ed] = sys[k];
                        let su = el * at(&du, i, j - 1)
                            + er * at(&du, i, j + 1)
                            + eu * at(&du, i - 1, j)
                            + ed * at(&du, i + 1, j);
                        let sv = el * at(&dv, i, j - 1)
                            + er * at(&dv, i, j + 1)
                            + eu * at(&dv, i - 1, j)
                            + ed * at(&dv, i + 1, j);
                        let x = du[k] + OMEGA * ((su + b1 - dv[k] * a12) * ia11 - du[k]);
                        du[k] = x;
                        dv[k] += OMEGA * ((sv + b2 - x * a12) * ia22 - dv[k]);
                    }
                }
            }
        }
        (
            (0..n).map(|k| u[k] + du[k]).collect(),
            (0..n).map(|k| v[k] + dv[k]).collect(),
        )
    }

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 40) as f32 / (1u64 << 24) as f32
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]
        /// The colour-split, padded, row-parallel refinement computes exactly the naive one.
        #[test]
        fn checkerboard_refinement_matches_the_naive_one(w in 2usize..14, h in 2usize..12, seed in any::<u64>(), iters in 1usize..4, par in any::<bool>()) {
            let n = w * h;
            let mut s = seed;
            let i0: Vec<f32> = (0..n).map(|_| 255.0 * lcg(&mut s)).collect();
            let i1: Vec<f32> = (0..n).map(|_| 255.0 * lcg(&mut s)).collect();
            let u0: Vec<f32> = (0..n).map(|_| 3.0 * lcg(&mut s) - 1.5).collect();
            let v0: Vec<f32> = (0..n).map(|_| 3.0 * lcg(&mut s) - 1.5).collect();
            let p = Variational { alpha: 20.0, delta: 5.0, gamma: 10.0, fixed_point_iterations: iters };
            let (ru, rv) = naive(&p, &i0, &i1, w, &u0, &v0);
            let (mut u, mut v) = (u0.clone(), v0.clone());
            let exec = if par { Exec::Parallel } else { Exec::Sequential };
            p.refine(&i0, &i1, w, &mut u, &mut v, exec);
            // Same operations in the same order per pixel: bit-identical.
            prop_assert_eq!(u, ru);
            prop_assert_eq!(v, rv);
        }
    }

    #[test]
    fn refinement_moves_a_zero_flow_towards_a_translation() {
        let d = (0.6f32, -0.4f32);
        let (i0, i1) = translated(48, 40, d);
        let (w, n) = (48, 48 * 40);
        let (a, b) = (i0.as_slice().unwrap(), i1.as_slice().unwrap());
        let (mut u, mut v) = (vec![0.0f32; n], vec![0.0f32; n]);
        let p = Variational {
            alpha: 20.0,
            delta: 5.0,
            gamma: 10.0,
            fixed_point_iterations: 5,
        };
        p.refine(a, b, w, &mut u, &mut v, Exec::Parallel);
        let err = |k: usize| (u[k] - d.0).hypot(v[k] - d.1);
        let interior: Vec<usize> = (0..n)
            .filter(|k| (4..44).contains(&(k % w)) && (4..36).contains(&(k / w)))
            .collect();
        let epe = interior.iter().map(|&k| f64::from(err(k))).sum::<f64>() / interior.len() as f64;
        eprintln!("refinement from zero: interior EPE {epe} (start {})", d.0.hypot(d.1));
        // The refinement corrects a flow near the answer, it is no solver from zero: one
        // linearisation, OpenCV's unhalved differences and 25 SOR sweeps move it only a little
        // of the way (measured 0.675 from 0.721). Demand that it moves the right way, by at
        // least 0.02 px.
        assert!(epe < 0.70, "EPE {epe}");
    }
}
