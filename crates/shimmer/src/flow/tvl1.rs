//! TV-L1 optical flow: Zach, Pock, Bischof, "A duality based approach for realtime TV-L1
//! optical flow", DAGM 2007, as described and implemented by Sánchez, Meinhardt-Llopis,
//! Facciolo, "TV-L1 Optical Flow Estimation", IPOL 2013, <https://doi.org/10.5201/ipol.2013.26>
//! (its C code is `tvl1flow_lib.c`). The steps of each iteration are called here TH (the
//! thresholding step, so named there), (P) the primal step and (D) the dual step.
//!
//! The energy `∫ |∇u₁| + |∇u₂| + λ |ρ(u)|` is relaxed with an auxiliary flow `v` coupled by
//! `1/(2θ)·|u − v|²`. Per warp the data term is linearised at `u₀`,
//! `ρ(u) = I₁(x + u₀) + ∇I₁(x + u₀)·(u − u₀) − I₀(x)`, and iterations alternate:
//! - the thresholding step TH: `v = u + λθ∇I₁` where `ρ < −λθ|∇I₁|²`,
//!   `v = u − λθ∇I₁` where `ρ > λθ|∇I₁|²`, `v = u − ρ∇I₁/|∇I₁|²` otherwise;
//! - the primal step (P) `u = v + θ div p`;
//! - the dual (Chambolle) projection step (D) `p ← (p + τ/θ ∇u) / (1 + τ/θ |∇u|)`,
//!
//! until the mean squared change of `u` falls below `ε²` or `max_iterations` are done.
//!
//! Symbols: `u1, u2` the flow (fields `u`, `v` of [`Flow`]), `p11, p12, p21, p22` the dual
//! variables (`p1 = (p11, p12)` for `u1`), `rho_c` the constant part of `ρ`, `l_t = λθ`,
//! `taut = τ/θ`.
//!
//! Speed: one iteration is one sweep over the rows. Row `r` gets TH and (P) (which need
//! `p` of rows `r` and `r − 1`), then row `r − 1` gets (D) (which needs the new `u` of rows
//! `r − 1` and `r`), so every array is read once per iteration while its rows are in cache.
//! Row bands run in parallel; the last row of each band gets (D) after all bands are done.
//! Each pixel's update is the same whatever the band split, and the convergence sum is taken
//! row by row in a fixed order, so results do not depend on the number of threads.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::gradient::centered;
use super::interpolate::warp3;
use super::pyramid::{coarse_to_fine, LevelSolver};
use super::{check_frames, check_param, lane_sum, Exec, FlowReport, LevelReport, Result};
use crate::core::{Flow, Image};

/// IPOL's `GRAD_IS_ZERO`: below this `|∇I₁|²` the TH step leaves `v = u`.
const GRAD_IS_ZERO: f32 = 1e-10;

/// Levels with fewer pixels than this run on one thread: a parallel split costs more there
/// than it saves.
const PARALLEL_MIN_PIXELS: usize = 16_384;

/// Parameters of [`TvL1`]. Defaults are the IPOL authors' settings (Sánchez et al. 2013, their
/// `main.c`), for grey levels in `[0, 255]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvL1Params {
    /// τ, time step of the dual projection ((D)); `(0, 0.25]` (convergence is proved for
    /// τ < 1/8 and observed up to 1/4). Default 0.25.
    pub tau: f32,
    /// λ, weight of the data term (attachment): smaller gives smoother flow; `> 0`.
    /// Default 0.15.
    pub lambda: f32,
    /// θ, tightness of the coupling between `u` and `v`: smaller keeps them closer; `> 0`.
    /// Default 0.3.
    pub theta: f32,
    /// Requested number of pyramid levels, `≥ 1`; capped by [`super::scale_count`] so the
    /// coarsest level keeps a diagonal of about 16 px. Default 100 (IPOL: as many as fit).
    pub scales: usize,
    /// η, zoom factor between pyramid levels, `(0, 1)`. Default 0.5.
    pub zoom: f32,
    /// Warps (re-linearisations of the data term) per level, `≥ 1`. Default 5.
    pub warps: usize,
    /// ε, stopping threshold on the root mean squared change of `u` per iteration, in pixels,
    /// `> 0`. Default 0.01.
    pub epsilon: f32,
    /// Most iterations per warp, `≥ 1`. Default 300 (IPOL's `MAX_ITERATIONS`).
    pub max_iterations: usize,
}

impl Default for TvL1Params {
    fn default() -> Self {
        TvL1Params {
            tau: 0.25,
            lambda: 0.15,
            theta: 0.3,
            scales: 100,
            zoom: 0.5,
            warps: 5,
            epsilon: 0.01,
            max_iterations: 300,
        }
    }
}

impl TvL1Params {
    fn validate(&self) -> Result<()> {
        let p = self;
        check_param(
            "tau",
            p.tau.into(),
            p.tau > 0.0 && p.tau <= 0.25,
            "must lie in (0, 0.25]",
        )?;
        check_param("lambda", p.lambda.into(), p.lambda > 0.0, "must be positive")?;
        check_param("theta", p.theta.into(), p.theta > 0.0, "must be positive")?;
        check_param("scales", p.scales as f64, p.scales >= 1, "must be at least 1")?;
        check_param(
            "zoom",
            p.zoom.into(),
            p.zoom > 0.0 && p.zoom < 1.0,
            "must lie in (0, 1)",
        )?;
        check_param("warps", p.warps as f64, p.warps >= 1, "must be at least 1")?;
        check_param("epsilon", p.epsilon.into(), p.epsilon > 0.0, "must be positive")?;
        check_param(
            "max_iterations",
            p.max_iterations as f64,
            p.max_iterations >= 1,
            "must be at least 1",
        )
    }
}

/// The TV-L1 solver with validated parameters.
#[derive(Debug, Clone)]
pub struct TvL1 {
    params: TvL1Params,
}

impl TvL1 {
    /// Validates `params`.
    pub fn new(params: TvL1Params) -> Result<Self> {
        params.validate()?;
        Ok(TvL1 { params })
    }

    /// The parameters.
    pub fn params(&self) -> &TvL1Params {
        &self.params
    }

    /// The flow `i0 → i1` (frames of one size, at least 16 × 16, finite), parallel across
    /// rows.
    pub fn compute(&self, i0: &Image, i1: &Image) -> Result<Flow> {
        Ok(self.compute_with_report(i0, i1)?.0)
    }

    /// The flow and the iterations run on each level.
    pub fn compute_with_report(&self, i0: &Image, i1: &Image) -> Result<(Flow, FlowReport)> {
        check_frames(&[i0, i1])?;
        Ok(super::in_pool(|exec| self.run(i0, i1, exec)))
    }

    pub(crate) fn run(&self, i0: &Image, i1: &Image, exec: Exec) -> (Flow, FlowReport) {
        coarse_to_fine(i0, i1, self.params.scales, self.params.zoom, exec, self)
    }
}

/// Constants of the iteration.
#[derive(Debug, Clone, Copy)]
struct Consts {
    l_t: f32,
    theta: f32,
    taut: f32,
}

/// The data term of one warp and the dual variables, row-major, one level's size.
struct Work {
    w: usize,
    h: usize,
    i1x: Vec<f32>,
    i1y: Vec<f32>,
    i1w: Vec<f32>,
    i1wx: Vec<f32>,
    i1wy: Vec<f32>,
    rho_c: Vec<f32>,
    p11: Vec<f32>,
    p12: Vec<f32>,
    p21: Vec<f32>,
    p22: Vec<f32>,
    /// Squared change of `u` per pixel of the row being swept, one row per band.
    sq: Vec<f32>,
    /// Sum of squared changes per row.
    row_err: Vec<f64>,
    /// A row of zeros: `p12`, `p22` above the first row.
    zeros: Vec<f32>,
}

impl Work {
    fn new(w: usize, h: usize, bands: usize) -> Self {
        let z = || vec![0.0f32; w * h];
        Work {
            w,
            h,
            i1x: z(),
            i1y: z(),
            i1w: z(),
            i1wx: z(),
            i1wy: z(),
            rho_c: z(),
            p11: z(),
            p12: z(),
            p21: z(),
            p22: z(),
            sq: vec![0.0; w * bands],
            row_err: vec![0.0; h],
            zeros: vec![0.0; w],
        }
    }
}

impl LevelSolver for TvL1 {
    fn solve_level(&self, i0: &[f32], i1: &[f32], w: usize, u1: &mut [f32], u2: &mut [f32], exec: Exec) -> LevelReport {
        let h = i0.len() / w;
        let p = &self.params;
        let exec = if w * h < PARALLEL_MIN_PIXELS {
            Exec::Sequential
        } else {
            exec
        };
        let bands = match exec {
            Exec::Sequential => 1,
            Exec::Parallel => (2 * rayon::current_num_threads()).clamp(1, h.div_ceil(8).max(1)),
        };
        let band_rows = h.div_ceil(bands);
        let bands = h.div_ceil(band_rows);
        let mut wk = Work::new(w, h, bands);
        let k = Consts {
            l_t: p.lambda * p.theta,
            theta: p.theta,
            taut: p.tau / p.theta,
        };
        let eps2 = f64::from(p.epsilon) * f64::from(p.epsilon);
        let size = (w * h) as f64;
        centered(i1, w, &mut wk.i1x, &mut wk.i1y, exec);
        let mut iterations = Vec::with_capacity(p.warps);
        for _ in 0..p.warps {
            // Warp I1 and its gradient by the current flow u0 (bicubic, 0 outside).
            warp3(
                [i1, &wk.i1x, &wk.i1y],
                u1,
                u2,
                w,
                [&mut wk.i1w, &mut wk.i1wx, &mut wk.i1wy],
                exec,
            );
            // Constant part of ρ: I1(x + u0) − ∇I1(x + u0)·u0 − I0(x).
            wk.rho_c
                .par_iter_mut()
                .with_min_len(exec.min_rows().saturating_mul(w))
                .enumerate()
                .for_each(|(i, rc)| {
                    *rc = wk.i1w[i] - wk.i1wx[i] * u1[i] - wk.i1wy[i] * u2[i] - i0[i];
                });
            let mut n = 0;
            let mut error = f64::INFINITY;
            while error > eps2 && n < p.max_iterations {
                n += 1;
                error = sweep(&k, &mut wk, u1, u2, band_rows, exec) / size;
            }
            iterations.push(n);
        }
        LevelReport {
            width: w,
            height: h,
            iterations,
        }
    }
}

/// One iteration over the whole level (TH, (P), (D)); returns the sum of squared changes
/// of `u`.
fn sweep(k: &Consts, wk: &mut Work, u1: &mut [f32], u2: &mut [f32], band_rows: usize, exec: Exec) -> f64 {
    let (w, h) = (wk.w, wk.h);
    let chunk = band_rows * w;
    // Phase 1: each band sweeps its rows; the last row of p of every band stays read-only, as
    // the band below reads it (p12, p22 of the row above) and updates it in phase 2.
    fn split(p: &mut [f32], chunk: usize, w: usize) -> (Vec<&mut [f32]>, Vec<&[f32]>) {
        p.chunks_mut(chunk)
            .map(|c| {
                let n = c.len();
                let (body, last) = c.split_at_mut(n - w);
                (body, &*last)
            })
            .unzip()
    }
    {
        let (b11, l11) = split(&mut wk.p11, chunk, w);
        let (b12, l12) = split(&mut wk.p12, chunk, w);
        let (b21, l21) = split(&mut wk.p21, chunk, w);
        let (b22, l22) = split(&mut wk.p22, chunk, w);
        let data = Data {
            ix: &wk.i1wx,
            iy: &wk.i1wy,
            rho_c: &wk.rho_c,
            zeros: &wk.zeros,
        };
        let tasks: Vec<Band> = u1
            .chunks_mut(chunk)
            .zip(u2.chunks_mut(chunk))
            .zip(b11.into_iter().zip(b12).zip(b21.into_iter().zip(b22)))
            .zip(wk.row_err.chunks_mut(band_rows).zip(wk.sq.chunks_mut(w)))
            .enumerate()
            .map(|(b, (((u1, u2), ((p11, p12), (p21, p22))), (err, sq)))| Band {
                r0: b * band_rows,
                u1,
                u2,
                p: [p11, p12, p21, p22],
                last: [l11[b], l12[b], l21[b], l22[b]],
                above: if b > 0 { Some([l12[b - 1], l22[b - 1]]) } else { None },
                err,
                sq,
            })
            .collect();
        tasks
            .into_par_iter()
            .with_min_len(exec.min_tasks())
            .for_each(|t| t.run(k, &data, w));
    }
    // Phase 2: (D) on the last row of each band, now that the row below has its new u.
    let nb = h.div_ceil(band_rows);
    for b in 0..nb {
        let r = ((b + 1) * band_rows).min(h) - 1;
        let rn = (r + 1).min(h - 1);
        let row = r * w..(r + 1) * w;
        let next = rn * w..(rn + 1) * w;
        p_row(
            k.taut,
            [&u1[row.clone()], &u1[next.clone()], &u2[row.clone()], &u2[next]],
            [
                &mut wk.p11[row.clone()],
                &mut wk.p12[row.clone()],
                &mut wk.p21[row.clone()],
                &mut wk.p22[row],
            ],
        );
    }
    wk.row_err.iter().sum()
}

/// The warped data term of the level.
struct Data<'a> {
    ix: &'a [f32],
    iy: &'a [f32],
    rho_c: &'a [f32],
    zeros: &'a [f32],
}

/// One band of rows `r0 .. r0 + u1.len() / w` for phase 1.
struct Band<'a> {
    r0: usize,
    u1: &'a mut [f32],
    u2: &'a mut [f32],
    /// `p11, p12, p21, p22` of the band's rows but its last.
    p: [&'a mut [f32]; 4],
    /// The band's last row of `p11, p12, p21, p22` (read-only in phase 1).
    last: [&'a [f32]; 4],
    /// `p12, p22` of the row above the band (the band above's last row), if any.
    above: Option<[&'a [f32]; 2]>,
    /// Sum of squared changes of `u` for each row of the band.
    err: &'a mut [f64],
    /// Scratch row of squared changes.
    sq: &'a mut [f32],
}

impl Band<'_> {
    fn run(self, k: &Consts, d: &Data, w: usize) {
        let Band {
            r0,
            u1,
            u2,
            p,
            last,
            above,
            err,
            sq,
        } = self;
        let [p11, p12, p21, p22] = p;
        let rows = u1.len() / w;
        let body = rows - 1;
        #[allow(clippy::needless_range_loop)] // `i` indexes six arrays by row
        for i in 0..rows {
            let r = r0 + i;
            let g = r * w..(r + 1) * w;
            {
                // p of this row: in the mutable body, or the read-only last row.
                let (p11r, p12r, p21r, p22r): (&[f32], &[f32], &[f32], &[f32]) = if i < body {
                    let s = i * w..(i + 1) * w;
                    (&p11[s.clone()], &p12[s.clone()], &p21[s.clone()], &p22[s])
                } else {
                    (last[0], last[1], last[2], last[3])
                };
                let (p12u, p22u): (&[f32], &[f32]) = if i > 0 {
                    let s = (i - 1) * w..i * w;
                    (&p12[s.clone()], &p22[s])
                } else {
                    match above {
                        Some([a, b]) => (a, b),
                        None => (d.zeros, d.zeros),
                    }
                };
                let s = i * w..(i + 1) * w;
                u_row(
                    k,
                    [&d.ix[g.clone()], &d.iy[g.clone()], &d.rho_c[g]],
                    [p11r, p12r, p21r, p22r, p12u, p22u],
                    &mut u1[s.clone()],
                    &mut u2[s],
                    sq,
                );
                err[i] = lane_sum(sq);
            }
            if i > 0 {
                // (D) on the row above, whose new u and the new u below are now known.
                let (ua, ub) = u1.split_at(i * w);
                let (va, vb) = u2.split_at(i * w);
                let s = (i - 1) * w..i * w;
                p_row(
                    k.taut,
                    [&ua[s.clone()], &ub[..w], &va[s.clone()], &vb[..w]],
                    [
                        &mut p11[s.clone()],
                        &mut p12[s.clone()],
                        &mut p21[s.clone()],
                        &mut p22[s],
                    ],
                );
            }
        }
    }
}

/// TH and (P) on one row: `d = [I1wx, I1wy, rho_c]`, `p = [p11, p12, p21, p22,
/// p12 above, p22 above]`; writes the new `u1`, `u2` and the squared changes into `sq`.
///
/// The divergence is IPOL's (backward differences, `p·[−1] = 0`); `p11` on the last column and
/// `p12`, `p22` on the last row need no special case because (D) keeps them 0 there (the
/// forward gradient is 0 there and `p` starts at 0).
#[inline(always)]
fn u_row(k: &Consts, d: [&[f32]; 3], p: [&[f32]; 6], u1: &mut [f32], u2: &mut [f32], sq: &mut [f32]) {
    let w = u1.len();
    let u2 = &mut u2[..w];
    let sq = &mut sq[..w];
    let [ix, iy, rc] = d.map(|s| &s[..w]);
    let [p11, p12, p21, p22, p12u, p22u] = p.map(|s| &s[..w]);
    let (l_t, theta) = (k.l_t, k.theta);
    // Column 0: nothing to the left (p·[−1] = 0).
    let mut p11l = 0.0;
    let mut p21l = 0.0;
    for j in 0..w {
        let (gx, gy) = (ix[j], iy[j]);
        let (o1, o2) = (u1[j], u2[j]);
        let grad = gx * gx + gy * gy;
        let rho = rc[j] + gx * o1 + gy * o2;
        // Thresholding operator TH, written with selects so that it vectorises.
        let lg = l_t * grad;
        let mid = if grad < GRAD_IS_ZERO {
            0.0
        } else {
            -rho / grad.max(GRAD_IS_ZERO)
        };
        let fi = if rho < -lg {
            l_t
        } else if rho > lg {
            -l_t
        } else {
            mid
        };
        let v1 = o1 + fi * gx;
        let v2 = o2 + fi * gy;
        // (P): u = v + θ div p.
        let div1 = (p11[j] - p11l) + (p12[j] - p12u[j]);
        let div2 = (p21[j] - p21l) + (p22[j] - p22u[j]);
        p11l = p11[j];
        p21l = p21[j];
        let a = v1 + theta * div1;
        let b = v2 + theta * div2;
        sq[j] = (a - o1) * (a - o1) + (b - o2) * (b - o2);
        u1[j] = a;
        u2[j] = b;
    }
}

/// (D) on one row: `u = [u1, u1 of the row below, u2, u2 of the row below]` (the row
/// itself on the last row, which makes the vertical difference 0), `p = [p11, p12, p21, p22]`.
#[inline(always)]
fn p_row(taut: f32, u: [&[f32]; 4], p: [&mut [f32]; 4]) {
    let w = u[0].len();
    let [u1, u1n, u2, u2n] = u.map(|s| &s[..w]);
    let [p11, p12, p21, p22] = p;
    let (p11, p12, p21, p22) = (&mut p11[..w], &mut p12[..w], &mut p21[..w], &mut p22[..w]);
    let last = w - 1;
    // Forward differences; `u·[j + 1]` comes from the row shifted by one.
    let (u1r, u2r) = (&u1[1..], &u2[1..]);
    for j in 0..last {
        let u1x = u1r[j] - u1[j];
        let u2x = u2r[j] - u2[j];
        let u1y = u1n[j] - u1[j];
        let u2y = u2n[j] - u2[j];
        let ng1 = 1.0 + taut * (u1x * u1x + u1y * u1y).sqrt();
        let ng2 = 1.0 + taut * (u2x * u2x + u2y * u2y).sqrt();
        p11[j] = (p11[j] + taut * u1x) / ng1;
        p12[j] = (p12[j] + taut * u1y) / ng1;
        p21[j] = (p21[j] + taut * u2x) / ng2;
        p22[j] = (p22[j] + taut * u2y) / ng2;
    }
    // Last column: the horizontal difference is 0 (Neumann), so p11, p21 stay 0 there.
    let u1y = u1n[last] - u1[last];
    let u2y = u2n[last] - u2[last];
    let ng1 = 1.0 + taut * u1y.abs();
    let ng2 = 1.0 + taut * u2y.abs();
    p11[last] /= ng1;
    p12[last] = (p12[last] + taut * u1y) / ng1;
    p21[last] /= ng2;
    p22[last] = (p22[last] + taut * u2y) / ng2;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::gradient::{divergence, forward};
    use crate::flow::testutil::{interior_epe, translated};
    use crate::flow::Error;
    use proptest::prelude::*;

    /// One iteration as IPOL's C code writes it: TH over the whole level, both divergences,
    /// (P) with the error sum, both forward gradients, (D). (IPOL takes `hypot` in
    /// (D); `√(x² + y²)` is used here as in the fast version.)
    #[allow(clippy::too_many_arguments)]
    fn naive_iteration(
        k: &Consts,
        d: [&[f32]; 3],
        w: usize,
        u1: &mut [f32],
        u2: &mut [f32],
        p: [&mut [f32]; 4],
    ) -> f64 {
        let [ix, iy, rc] = d;
        let [p11, p12, p21, p22] = p;
        let n = u1.len();
        let (mut v1, mut v2) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let grad = ix[i] * ix[i] + iy[i] * iy[i];
            let rho = rc[i] + ix[i] * u1[i] + iy[i] * u2[i];
            let (d1, d2) = if rho < -k.l_t * grad {
                (k.l_t * ix[i], k.l_t * iy[i])
            } else if rho > k.l_t * grad {
                (-k.l_t * ix[i], -k.l_t * iy[i])
            } else if grad < GRAD_IS_ZERO {
                (0.0, 0.0)
            } else {
                let fi = -rho / grad;
                (fi * ix[i], fi * iy[i])
            };
            v1[i] = u1[i] + d1;
            v2[i] = u2[i] + d2;
        }
        let (mut div1, mut div2) = (vec![0.0; n], vec![0.0; n]);
        divergence(p11, p12, w, &mut div1);
        divergence(p21, p22, w, &mut div2);
        let mut error = 0.0f64;
        for i in 0..n {
            let (a, b) = (v1[i] + k.theta * div1[i], v2[i] + k.theta * div2[i]);
            error += f64::from((a - u1[i]) * (a - u1[i]) + (b - u2[i]) * (b - u2[i]));
            u1[i] = a;
            u2[i] = b;
        }
        let (mut u1x, mut u1y, mut u2x, mut u2y) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        forward(u1, w, &mut u1x, &mut u1y);
        forward(u2, w, &mut u2x, &mut u2y);
        for i in 0..n {
            let ng1 = 1.0 + k.taut * (u1x[i] * u1x[i] + u1y[i] * u1y[i]).sqrt();
            let ng2 = 1.0 + k.taut * (u2x[i] * u2x[i] + u2y[i] * u2y[i]).sqrt();
            p11[i] = (p11[i] + k.taut * u1x[i]) / ng1;
            p12[i] = (p12[i] + k.taut * u1y[i]) / ng1;
            p21[i] = (p21[i] + k.taut * u2x[i]) / ng2;
            p22[i] = (p22[i] + k.taut * u2y[i]) / ng2;
        }
        error
    }

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// The fused, banded sweep computes exactly IPOL's iteration, whatever the band split.
        #[test]
        fn fused_sweep_matches_ipol_iteration(w in 1usize..19, h in 1usize..15, band in 1usize..16, seed in any::<u64>(), par in any::<bool>()) {
            let band_rows = band.min(h);
            let n = w * h;
            let mut s = seed;
            let k = Consts { l_t: 0.15 * 0.3, theta: 0.3, taut: 0.25 / 0.3 };
            let mut wk = Work::new(w, h, h.div_ceil(band_rows));
            for i in 0..n {
                wk.i1wx[i] = 20.0 * lcg(&mut s);
                wk.i1wy[i] = 20.0 * lcg(&mut s);
                wk.rho_c[i] = 50.0 * lcg(&mut s);
            }
            // A few exactly flat pixels exercise the |∇I1|² = 0 branch.
            wk.i1wx[n / 2] = 0.0;
            wk.i1wy[n / 2] = 0.0;
            let mut u1: Vec<f32> = (0..n).map(|_| 2.0 * lcg(&mut s)).collect();
            let mut u2: Vec<f32> = (0..n).map(|_| 2.0 * lcg(&mut s)).collect();
            let (mut r1, mut r2) = (u1.clone(), u2.clone());
            let mut rp = [vec![0.0f32; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]];
            let exec = if par { Exec::Parallel } else { Exec::Sequential };
            for _ in 0..5 {
                let e_fast = sweep(&k, &mut wk, &mut u1, &mut u2, band_rows, exec);
                let [a, b, c, d] = &mut rp;
                let e_ref = naive_iteration(&k, [&wk.i1wx, &wk.i1wy, &wk.rho_c], w, &mut r1, &mut r2, [a, b, c, d]);
                // Same f32 operations in the same order per pixel: bit-identical.
                prop_assert_eq!(&u1, &r1);
                prop_assert_eq!(&u2, &r2);
                prop_assert_eq!(&wk.p11, &rp[0]);
                prop_assert_eq!(&wk.p12, &rp[1]);
                prop_assert_eq!(&wk.p21, &rp[2]);
                prop_assert_eq!(&wk.p22, &rp[3]);
                // The sums differ only in grouping (rows, 16 lanes): relative 1e-5 of a sum of
                // at most 270 squares.
                prop_assert!((e_fast - e_ref).abs() <= 1e-5 * e_ref.max(1e-6), "{} vs {}", e_fast, e_ref);
            }
        }
    }

    #[test]
    fn identical_frames_give_exactly_zero_flow() {
        let (i0, _) = translated(48, 40, (0.0, 0.0));
        let s = TvL1::new(TvL1Params::default()).unwrap();
        let (f, report) = s.compute_with_report(&i0, &i0).unwrap();
        assert!(f.u().iter().chain(f.v().iter()).all(|&x| x == 0.0));
        // u never changes, so every warp stops after its first iteration.
        assert!(report.levels.iter().all(|l| l.iterations.iter().all(|&n| n == 1)));
    }

    #[test]
    fn recovers_a_subpixel_translation() {
        let d = (1.5, -0.75);
        let (i0, i1) = translated(64, 64, d);
        let f = TvL1::new(TvL1Params::default()).unwrap().compute(&i0, &i1).unwrap();
        let epe = interior_epe(&f, d, 8);
        // The bound: 0.05 px away from the borders (measured about 0.01).
        eprintln!("tvl1 translation EPE {epe}");
        assert!(epe < 0.05, "EPE {epe}");
    }

    #[test]
    fn result_does_not_depend_on_the_thread_count() {
        // 160 × 120 ≥ PARALLEL_MIN_PIXELS: split execution cuts the finest level into 2 bands
        // on one thread and 6 on three; `compute` on a one-thread pool runs it as 1 band
        // (`flow::in_pool`), so the split on one thread is run explicitly.
        let (i0, i1) = translated(160, 120, (0.8, 0.4));
        let s = TvL1::new(TvL1Params {
            warps: 2,
            max_iterations: 15,
            ..TvL1Params::default()
        })
        .unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| s.compute(&i0, &i1).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one, s.run(&i0, &i1, Exec::Sequential).0);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        assert_eq!(one, pool.install(|| s.run(&i0, &i1, Exec::Parallel).0));
    }

    #[test]
    fn bad_parameters_are_named() {
        let cases = [
            (
                TvL1Params {
                    tau: f32::NAN,
                    ..Default::default()
                },
                "tau",
            ),
            (
                TvL1Params {
                    tau: 0.3,
                    ..Default::default()
                },
                "tau",
            ),
            (
                TvL1Params {
                    lambda: 0.0,
                    ..Default::default()
                },
                "lambda",
            ),
            (
                TvL1Params {
                    theta: -1.0,
                    ..Default::default()
                },
                "theta",
            ),
            (
                TvL1Params {
                    zoom: 1.0,
                    ..Default::default()
                },
                "zoom",
            ),
            (
                TvL1Params {
                    warps: 0,
                    ..Default::default()
                },
                "warps",
            ),
            (
                TvL1Params {
                    scales: 0,
                    ..Default::default()
                },
                "scales",
            ),
            (
                TvL1Params {
                    epsilon: f32::INFINITY,
                    ..Default::default()
                },
                "epsilon",
            ),
            (
                TvL1Params {
                    max_iterations: 0,
                    ..Default::default()
                },
                "max_iterations",
            ),
        ];
        for (p, name) in cases {
            match TvL1::new(p) {
                Err(e @ Error::BadParameter { .. }) => assert!(e.to_string().contains(name), "{e}"),
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn bad_frames_are_clear_errors() {
        let s = TvL1::new(TvL1Params::default()).unwrap();
        let a = Image::zeros((20, 20));
        let msg = s.compute(&a, &Image::zeros((20, 21))).unwrap_err().to_string();
        assert!(msg.contains("21×20") && msg.contains("20×20"), "{msg}");
        let msg = s
            .compute(&Image::zeros((15, 40)), &Image::zeros((15, 40)))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("40×15") && msg.contains("16×16"), "{msg}");
        let mut b = a.clone();
        b[[3, 7]] = f32::NAN;
        let msg = s.compute(&a, &b).unwrap_err().to_string();
        assert!(msg.contains("frame 1") && msg.contains("column 7, row 3"), "{msg}");
    }
}
