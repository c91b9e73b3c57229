//! Horn–Schunck optical flow with warping in a pyramid: Horn, Schunck, "Determining optical
//! flow", Artificial Intelligence 17 (1981), as described and implemented by
//! Meinhardt-Llopis, Sánchez, Kondermann, "Horn–Schunck Optical Flow with a Multi-Scale
//! Strategy", IPOL 2013, <https://doi.org/10.5201/ipol.2013.20> (its C code is
//! `horn_schunck_pyramidal.c`, whose names the steps below keep).
//!
//! Per warp the brightness constancy is linearised at `u₀` and the Euler–Lagrange equations
//! are solved by successive over-relaxation (SOR, ω = 1.9, `sor_iteration`):
//!
//! `u ← (1 − ω) u + ω (Au − D v + α² ū) / Du`, `v ← (1 − ω) v + ω (Av − D u + α² v̄) / Dv`
//!
//! with `dif = I₀ − I₁w + I₁wx u₀ + I₁wy v₀`, `Au = dif·I₁wx`, `Av = dif·I₁wy`,
//! `Du = I₁wx² + α²`, `Dv = I₁wy² + α²`, `D = I₁wx·I₁wy`, and `ū` the 3 × 3 weighted mean of
//! the neighbours (1/6 for the four nearest, 1/12 for the diagonals), neighbours past
//! the border replaced by their mirror, until the root mean squared change falls below the
//! tolerance or `max_iterations` are done. Symbols keep the article's names (`u, v` the flow,
//! `alpha` α).
//!
//! Determinism: SOR is sequential by nature; the IPOL code runs rows in parallel without
//! ordering (its result depends on the threads). Here rows are cut into bands of
//! [`BAND_ROWS`]; within a band pixels are updated in reading order, even bands run in
//! parallel, then odd bands. That is SOR with a fixed ordering of the unknowns (convergent for
//! any 0 < ω < 2, the system being symmetric positive definite), independent of the threads.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::gradient::centered;
use super::interpolate::warp3;
use super::pyramid::{coarse_to_fine, LevelSolver};
use super::{check_frames, check_param, Exec, FlowReport, LevelReport, Result};
use crate::core::{Flow, Image};

/// IPOL's `SOR_EXTRAPOLATION_PARAMETER` ω.
const SOR_OMEGA: f32 = 1.9;

/// Rows per band of the SOR ordering (fixed: the result depends on it, not on the threads).
pub(crate) const BAND_ROWS: usize = 16;

/// Parameters of [`HornSchunck`]. Defaults are the IPOL authors' settings (Meinhardt-Llopis
/// et al. 2013), for grey levels in `[0, 255]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HornSchunckParams {
    /// α, weight of the smoothness term (larger gives smoother flow); `> 0`. Default 20.
    pub alpha: f32,
    /// Requested number of pyramid levels, `≥ 1`; capped by [`super::scale_count`] so the
    /// coarsest level keeps a diagonal of about 16 px. Default 10.
    pub scales: usize,
    /// η, zoom factor between pyramid levels, `(0, 1)`. Default 0.5.
    pub zoom: f32,
    /// Warps (re-linearisations of the data term) per level, `≥ 1`. Default 10.
    pub warps: usize,
    /// Stopping threshold on the root mean squared change of `(u, v)` per SOR iteration, in
    /// pixels, `> 0`. Default 1e-3.
    pub tolerance: f32,
    /// Most SOR iterations per warp, `≥ 1`. Default 150, the value of the IPOL reference runs
    /// (the authors' MATLAB wrapper passed the scale count here by mistake; not copied).
    pub max_iterations: usize,
}

impl Default for HornSchunckParams {
    fn default() -> Self {
        HornSchunckParams {
            alpha: 20.0,
            scales: 10,
            zoom: 0.5,
            warps: 10,
            tolerance: 1e-3,
            max_iterations: 150,
        }
    }
}

impl HornSchunckParams {
    fn validate(&self) -> Result<()> {
        let p = self;
        check_param("alpha", p.alpha.into(), p.alpha > 0.0, "must be positive")?;
        check_param("scales", p.scales as f64, p.scales >= 1, "must be at least 1")?;
        check_param(
            "zoom",
            p.zoom.into(),
            p.zoom > 0.0 && p.zoom < 1.0,
            "must lie in (0, 1)",
        )?;
        check_param("warps", p.warps as f64, p.warps >= 1, "must be at least 1")?;
        check_param("tolerance", p.tolerance.into(), p.tolerance > 0.0, "must be positive")?;
        check_param(
            "max_iterations",
            p.max_iterations as f64,
            p.max_iterations >= 1,
            "must be at least 1",
        )
    }
}

/// The Horn–Schunck solver with validated parameters.
#[derive(Debug, Clone)]
pub struct HornSchunck {
    params: HornSchunckParams,
}

impl HornSchunck {
    /// Validates `params`.
    pub fn new(params: HornSchunckParams) -> Result<Self> {
        params.validate()?;
        Ok(HornSchunck { params })
    }

    /// The parameters.
    pub fn params(&self) -> &HornSchunckParams {
        &self.params
    }

    /// The flow `i0 → i1` (frames of one size, at least 16 × 16, finite), parallel across
    /// row bands.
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

/// The SOR update of one warp, per pixel, with ω and the denominators folded in:
/// `u ← (1 − ω) u + bu − du·v + cu·ū` where `bu = ω Au / Du`, `du = ω D / Du`,
/// `cu = ω α² / Du` (and the same for `v`), so the step that depends on the pixel just updated
/// to the left is one multiply-add.
struct System {
    bu: Vec<f32>,
    du: Vec<f32>,
    cu: Vec<f32>,
    bv: Vec<f32>,
    dv: Vec<f32>,
    cv: Vec<f32>,
}

impl LevelSolver for HornSchunck {
    fn solve_level(&self, i0: &[f32], i1: &[f32], w: usize, u: &mut [f32], v: &mut [f32], exec: Exec) -> LevelReport {
        let h = i0.len() / w;
        let n = w * h;
        let p = &self.params;
        let alpha2 = p.alpha * p.alpha;
        let z = || vec![0.0f32; n];
        let (mut i1x, mut i1y, mut i1w, mut i1wx, mut i1wy) = (z(), z(), z(), z(), z());
        let mut sys = System {
            bu: z(),
            du: z(),
            cu: z(),
            bv: z(),
            dv: z(),
            cv: z(),
        };
        let mut row_err = vec![0.0f64; h];
        centered(i1, w, &mut i1x, &mut i1y, exec);
        let mut iterations = Vec::with_capacity(p.warps);
        for _ in 0..p.warps {
            warp3([i1, &i1x, &i1y], u, v, w, [&mut i1w, &mut i1wx, &mut i1wy], exec);
            // The constant parts of the system (Au, Av, Du, Dv, D of IPOL's code).
            let w_ = SOR_OMEGA;
            sys.bu
                .par_iter_mut()
                .zip(sys.du.par_iter_mut())
                .zip(sys.cu.par_iter_mut())
                .zip(
                    sys.bv
                        .par_iter_mut()
                        .zip(sys.dv.par_iter_mut())
                        .zip(sys.cv.par_iter_mut()),
                )
                .with_min_len(exec.min_rows().saturating_mul(w))
                .enumerate()
                .for_each(|(i, (((bu, du), cu), ((bv, dv), cv)))| {
                    let (gx, gy) = (i1wx[i], i1wy[i]);
                    let dif = i0[i] - i1w[i] + gx * u[i] + gy * v[i];
                    let (au, av, d) = (dif * gx, dif * gy, gx * gy);
                    let (su, sv) = (w_ / (gx * gx + alpha2), w_ / (gy * gy + alpha2));
                    *bu = su * au;
                    *du = su * d;
                    *cu = su * alpha2;
                    *bv = sv * av;
                    *dv = sv * d;
                    *cv = sv * alpha2;
                });
            let tol = f64::from(p.tolerance);
            let mut k = 0;
            let mut error = f64::INFINITY;
            while error > tol && k < p.max_iterations {
                k += 1;
                sor_phase(&sys, w, u, v, &mut row_err, 0, exec);
                sor_phase(&sys, w, u, v, &mut row_err, 1, exec);
                error = (row_err.iter().sum::<f64>() / n as f64).sqrt();
            }
            iterations.push(k);
        }
        LevelReport {
            width: w,
            height: h,
            iterations,
        }
    }
}

/// Bands of one parity, mutable, with their index.
type MineBands<'a> = Vec<(usize, &'a mut [f32])>;
/// Every band by index, shared where it has the other parity (`None` for the mutable ones).
type OtherBands<'a> = Vec<Option<&'a [f32]>>;

/// Splits `x` into bands of `chunk` values: the bands of parity `parity` mutable (with their
/// index), the others shared.
fn split_parity(x: &mut [f32], chunk: usize, parity: usize) -> (MineBands<'_>, OtherBands<'_>) {
    let mut mine = Vec::new();
    let mut other = Vec::new();
    for (b, c) in x.chunks_mut(chunk).enumerate() {
        if b % 2 == parity {
            mine.push((b, c));
            other.push(None);
        } else {
            other.push(Some(&*c));
        }
    }
    (mine, other)
}

/// One SOR pass over the bands of one parity; writes each of their rows' sum of squared
/// changes into `row_err`.
fn sor_phase(sys: &System, w: usize, u: &mut [f32], v: &mut [f32], row_err: &mut [f64], parity: usize, exec: Exec) {
    let chunk = BAND_ROWS * w;
    let (mu, ou) = split_parity(u, chunk, parity);
    let (mv, ov) = split_parity(v, chunk, parity);
    let mut errs: Vec<&mut [f64]> = row_err.chunks_mut(BAND_ROWS).skip(parity).step_by(2).collect();
    let nb = ou.len();
    fn edge<'a>(o: &[Option<&'a [f32]>], b: Option<usize>, last: bool, w: usize) -> Option<&'a [f32]> {
        let s: &'a [f32] = (*o.get(b?)?)?;
        Some(if last { &s[s.len() - w..] } else { &s[..w] })
    }
    let tasks: Vec<_> = mu
        .into_iter()
        .zip(mv)
        .zip(errs.drain(..))
        .map(|(((b, ub), (_, vb)), err)| {
            let above = b.checked_sub(1);
            let below = (b + 1 < nb).then_some(b + 1);
            (
                b,
                ub,
                vb,
                err,
                [edge(&ou, above, true, w), edge(&ov, above, true, w)],
                [edge(&ou, below, false, w), edge(&ov, below, false, w)],
            )
        })
        .collect();
    tasks
        .into_par_iter()
        .with_min_len(exec.min_tasks())
        .for_each(|(b, ub, vb, err, above, below)| {
            let rows = ub.len() / w;
            for i in 0..rows {
                let r = b * BAND_ROWS + i;
                let (uh, ut) = ub.split_at_mut(i * w);
                let (uc, urest) = ut.split_at_mut(w);
                let (vh, vt) = vb.split_at_mut(i * w);
                let (vc, vrest) = vt.split_at_mut(w);
                let up = if i > 0 {
                    [Some(&uh[(i - 1) * w..]), Some(&vh[(i - 1) * w..])]
                } else {
                    above
                };
                let down = if i + 1 < rows {
                    [Some(&urest[..w]), Some(&vrest[..w])]
                } else {
                    below
                };
                err[i] = sor_row(sys, r * w, [uc, vc], up, down);
            }
        });
}

/// SOR on one row (`sor_iteration` of IPOL's code), pixels in order, starting at flat index `at`. `up` / `down` are
/// the rows above and below (`None` on the image's first / last row, where the mirror of the
/// missing neighbour is the row itself). Returns the row's sum of squared changes.
fn sor_row(sys: &System, at: usize, cur: [&mut [f32]; 2], up: [Option<&[f32]>; 2], down: [Option<&[f32]>; 2]) -> f64 {
    let [u, v] = cur;
    const NONE: &[f32] = &[];
    match (up, down) {
        ([Some(a), Some(b)], [Some(c), Some(d)]) => sor_row_k::<false, false>(sys, at, u, v, [a, b], [c, d]),
        ([None, None], [Some(c), Some(d)]) => sor_row_k::<true, false>(sys, at, u, v, [NONE; 2], [c, d]),
        ([Some(a), Some(b)], [None, None]) => sor_row_k::<false, true>(sys, at, u, v, [a, b], [NONE; 2]),
        _ => sor_row_k::<true, true>(sys, at, u, v, [NONE; 2], [NONE; 2]),
    }
}

/// [`sor_row`] for a row with (`TOP = false`) or without (`TOP = true`) a row above, and the
/// same for below.
#[inline]
fn sor_row_k<const TOP: bool, const BOTTOM: bool>(
    sys: &System,
    at: usize,
    u: &mut [f32],
    v: &mut [f32],
    up: [&[f32]; 2],
    down: [&[f32]; 2],
) -> f64 {
    const TWELFTH: f32 = 1.0 / 12.0;
    const SIXTH: f32 = 1.0 / 6.0;
    let w = u.len();
    let v = &mut v[..w];
    let up = if TOP { up } else { [&up[0][..w], &up[1][..w]] };
    let down = if BOTTOM { down } else { [&down[0][..w], &down[1][..w]] };
    let s = at..at + w;
    let (bu, du, cu) = (&sys.bu[s.clone()], &sys.du[s.clone()], &sys.cu[s.clone()]);
    let (bv, dv, cv) = (&sys.bv[s.clone()], &sys.dv[s.clone()], &sys.cv[s]);
    let keep = 1.0 - SOR_OMEGA;
    // The new values of the pixel to the left (the pixel itself, unchanged, left of column 0).
    let (mut ul, mut vl) = (u[0], v[0]);
    // With rows above and below, the vertical pairs `up[j] + down[j]` slide along the row:
    // the sums of columns j − 1, j (and j + 1, computed each step).
    let pair = |j: usize| -> (f32, f32) {
        if TOP || BOTTOM {
            (0.0, 0.0) // unused: the edge rows mix in the row being updated
        } else {
            (up[0][j] + down[0][j], up[1][j] + down[1][j])
        }
    };
    let (mut cl, mut cc) = (pair(0), pair(0));
    let mut err = 0.0f64;
    for j in 0..w {
        let (l, r) = (j.saturating_sub(1), (j + 1).min(w - 1));
        let (uk, vk) = (u[j], v[j]);
        let (ur, vr) = (u[r], v[r]);
        // ū and v̄ (3 × 3 weighted means) without the left neighbour, which comes last so that
        // the dependency on the pixel just updated is one multiply-add.
        let (ku, kv) = if TOP || BOTTOM {
            // Past the image's edge the mirror of a missing neighbour is this row.
            let (uul, uuc, uur, vul, vuc, vur) = if TOP {
                (ul, uk, ur, vl, vk, vr)
            } else {
                (up[0][l], up[0][j], up[0][r], up[1][l], up[1][j], up[1][r])
            };
            let (udl, udc, udr, vdl, vdc, vdr) = if BOTTOM {
                (ul, uk, ur, vl, vk, vr)
            } else {
                (down[0][l], down[0][j], down[0][r], down[1][l], down[1][j], down[1][r])
            };
            (
                TWELFTH * (uul + uur + udl + udr) + SIXTH * (uuc + udc + ur),
                TWELFTH * (vul + vur + vdl + vdr) + SIXTH * (vuc + vdc + vr),
            )
        } else {
            let cr = pair(r);
            let k = (
                TWELFTH * (cl.0 + cr.0) + SIXTH * (cc.0 + ur),
                TWELFTH * (cl.1 + cr.1) + SIXTH * (cc.1 + vr),
            );
            (cl, cc) = (cc, cr);
            k
        };
        // The SOR update.
        let un = (keep * uk + bu[j] - du[j] * vk + cu[j] * ku) + (cu[j] * SIXTH) * ul;
        let vn = (keep * vk + bv[j] + cv[j] * kv - dv[j] * un) + (cv[j] * SIXTH) * vl;
        u[j] = un;
        v[j] = vn;
        ul = un;
        vl = vn;
        err += f64::from((un - uk) * (un - uk) + (vn - vk) * (vn - vk));
    }
    err
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::testutil::{interior_epe, translated};
    use crate::flow::Error;

    #[test]
    fn identical_frames_give_exactly_zero_flow() {
        let (i0, _) = translated(40, 36, (0.0, 0.0));
        let s = HornSchunck::new(HornSchunckParams::default()).unwrap();
        let (f, report) = s.compute_with_report(&i0, &i0).unwrap();
        assert!(f.u().iter().chain(f.v().iter()).all(|&x| x == 0.0));
        assert!(report.levels.iter().all(|l| l.iterations.iter().all(|&n| n == 1)));
    }

    #[test]
    fn recovers_a_subpixel_translation() {
        let d = (1.5, -0.75);
        let (i0, i1) = translated(64, 64, d);
        let f = HornSchunck::new(HornSchunckParams::default())
            .unwrap()
            .compute(&i0, &i1)
            .unwrap();
        let epe = interior_epe(&f, d, 8);
        eprintln!("hs translation EPE {epe}");
        // The bound: 0.05 px away from the borders.
        assert!(epe < 0.05, "EPE {epe}");
    }

    #[test]
    fn result_does_not_depend_on_the_thread_count() {
        // 100 rows: 7 bands of 16 rows, run 4 + 3 at a time however many threads there are.
        let (i0, i1) = translated(90, 100, (0.6, -0.9));
        let s = HornSchunck::new(HornSchunckParams {
            warps: 2,
            max_iterations: 20,
            ..HornSchunckParams::default()
        })
        .unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| s.compute(&i0, &i1).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(4));
        assert_eq!(one, s.run(&i0, &i1, Exec::Sequential).0);
        // `compute` on a one-thread pool runs sequentially (`flow::in_pool`): the split
        // execution on one thread, run explicitly.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        assert_eq!(one, pool.install(|| s.run(&i0, &i1, Exec::Parallel).0));
    }

    #[test]
    fn sor_converges_to_the_solution_of_the_linear_system() {
        // One level, one warp, zero initial flow on a 23 × 37 texture (three bands): run SOR
        // to a tight tolerance, then check the residual of the Euler–Lagrange equations at every pixel,
        // (Du·u + D·v − α²·ū − Au) relative to Du·|u| + |Au| (the scale of its terms).
        let (w, h) = (23, 37);
        let (i0, i1) = translated(w, h, (0.4, 0.3));
        let s = HornSchunck::new(HornSchunckParams {
            warps: 1,
            tolerance: 1e-7,
            max_iterations: 5000,
            ..HornSchunckParams::default()
        })
        .unwrap();
        let (a, b) = (i0.as_slice().unwrap(), i1.as_slice().unwrap());
        let (mut u, mut v) = (vec![0.0; w * h], vec![0.0; w * h]);
        s.solve_level(a, b, w, &mut u, &mut v, Exec::Parallel);
        let (mut gx, mut gy) = (vec![0.0; w * h], vec![0.0; w * h]);
        centered(b, w, &mut gx, &mut gy, Exec::Sequential);
        let alpha2 = 400.0f64;
        let at = |f: &[f32], r: isize, c: isize| {
            let r = r.clamp(0, h as isize - 1) as usize;
            let c = c.clamp(0, w as isize - 1) as usize;
            f64::from(f[r * w + c])
        };
        let mut worst = 0.0f64;
        for r in 1..h as isize - 2 {
            for c in 1..w as isize - 2 {
                let i = r as usize * w + c as usize;
                let mean = |f: &[f32]| {
                    (at(f, r - 1, c - 1) + at(f, r - 1, c + 1) + at(f, r + 1, c - 1) + at(f, r + 1, c + 1)) / 12.0
                        + (at(f, r - 1, c) + at(f, r + 1, c) + at(f, r, c - 1) + at(f, r, c + 1)) / 6.0
                };
                // Zero initial flow: the warp is the identity inside, dif = I0 − I1.
                let (ix, iy) = (f64::from(gx[i]), f64::from(gy[i]));
                let dif = f64::from(a[i]) - f64::from(b[i]);
                let (ui, vi) = (f64::from(u[i]), f64::from(v[i]));
                let res_u = (ix * ix + alpha2) * ui + ix * iy * vi - alpha2 * mean(&u) - dif * ix;
                let res_v = (iy * iy + alpha2) * vi + ix * iy * ui - alpha2 * mean(&v) - dif * iy;
                let scale = (ix * ix + alpha2) * ui.abs() + (dif * ix).abs() + 1.0;
                worst = worst.max(res_u.abs() / scale).max(res_v.abs() / scale);
            }
        }
        // Converged in f32 arithmetic: residuals are rounding-sized (terms ~1e2..1e3, f32
        // relative precision 6e-8, a few dozen operations): 1e-4 of the terms' scale.
        assert!(worst < 1e-4, "worst relative residual {worst}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let cases = [
            (
                HornSchunckParams {
                    alpha: f32::NAN,
                    ..Default::default()
                },
                "alpha",
            ),
            (
                HornSchunckParams {
                    alpha: 0.0,
                    ..Default::default()
                },
                "alpha",
            ),
            (
                HornSchunckParams {
                    zoom: 0.0,
                    ..Default::default()
                },
                "zoom",
            ),
            (
                HornSchunckParams {
                    warps: 0,
                    ..Default::default()
                },
                "warps",
            ),
            (
                HornSchunckParams {
                    scales: 0,
                    ..Default::default()
                },
                "scales",
            ),
            (
                HornSchunckParams {
                    tolerance: -1.0,
                    ..Default::default()
                },
                "tolerance",
            ),
            (
                HornSchunckParams {
                    max_iterations: 0,
                    ..Default::default()
                },
                "max_iterations",
            ),
        ];
        for (p, name) in cases {
            match HornSchunck::new(p) {
                Err(e @ Error::BadParameter { .. }) => assert!(e.to_string().contains(name), "{e}"),
                other => panic!("{name}: {other:?}"),
            }
        }
    }
}
