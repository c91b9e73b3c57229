//! The cartoon + texture decomposition of a flow volume: Algorithm 2 of Ferrante, Gilles,
//! Parameswaran ("Besov based decomposition numerical algorithm", after Gilles et al. 2018,
//! doi:10.1016/j.imavis.2018.01.004), for any Parseval frame `W` ([`Transform`]).
//!
//! With `P(r, t) = W*(CShrink(W r, t))` (coarsest band kept) and `f = Vc_x + i·Vc_y`:
//!
//! ```text
//! u⁰ = v⁰ = 0
//! repeat:  v ← (f − u) − P(f − u, 2μ)
//!          u ← P(f − v, 2λ)           (with the v just computed, as the authors' code does)
//! until max(‖Δu‖₂, ‖Δv‖₂) < tolerance or after max_iterations
//! ```
//!
//! `u` is the cartoon (coherent motion), `v` the texture (oscillations); what the last `u`
//! step shrank away, `f − u − v`, is neither. Norms are plain ℓ² norms over the whole volume
//! of the normalised data (the authors' MATLAB `norm(x(:))`).
//!
//! **Normalisation.** The authors map `f` to `[0, 1]` with one global minimum and maximum over
//! both components and all frames, `(f − min)/(max − min)`, and undo it at the end. Only the
//! scale `max − min` matters: a constant lies wholly in the coarsest band of a frame whose
//! detail atoms have zero mean (every unpadded wavelet plan, curvelets), which the shrinkage
//! keeps, so subtracting `min` changes nothing there; with zero padding it would instead
//! create a step at the padding's edge. So `f` is divided by `max − min` (1 when the volume
//! is constant) and the result multiplied back.
//!
//! **Two loops, one result.** [`decompose`] runs the loop above in the signal domain when
//! the frame is redundant (curvelets, padded wavelets): per iteration two forward and two
//! inverse transforms, the volumes `f, u, v`, one work volume and one set of coefficients.
//! When the frame is not redundant (as many coefficients as samples: an orthonormal basis,
//! so `W W* = I`), the loop runs on coefficients instead, where it is elementwise: one
//! forward transform, two inverses, three volume-sized buffers in all. Both give the same
//! iterates (tested); [`decompose_signal_domain`] forces the first. Wavelet plans are
//! redundant only through their zero padding; [`super::decompose_volume`] pads the volume
//! instead, so that wavelets always take the coefficient loop.

use ndarray::{Array3, ArrayView3, Zip};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::cshrink::{cshrink, cshrink_coefficients, cshrink_residual, Shrink};
use super::error::{Error, Result};
use super::{Coefficients, Transform};
use crate::core::{Complex, FlowVolume, Progress};

/// Elements per task of the reductions: fixed, so sums do not depend on the thread count.
const CHUNK: usize = 1 << 14;

/// Parameters of Algorithm 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecomposeParams {
    /// `λ`, the cartoon's weight: the `u` step thresholds at `2λ` (on data normalised to a
    /// unit range). `> 0`. Default 1 (the paper, Section 3.2, and Gilles et al. 2018).
    pub lambda: f32,
    /// `μ`, the texture's weight: the `v` step thresholds at `2μ`. `> 0`. Default 1 (same
    /// source).
    pub mu: f32,
    /// `N_max`, the largest number of iterations, ≥ 1. Default 5 (the paper, Section 3.2).
    pub max_iterations: usize,
    /// Stop when `max(‖Δu‖₂, ‖Δv‖₂)` falls below this (normalised units), ≥ 0. Default 1e-4
    /// (Algorithm 2).
    pub tolerance: f64,
}

impl Default for DecomposeParams {
    fn default() -> Self {
        DecomposeParams {
            lambda: 1.0,
            mu: 1.0,
            max_iterations: 5,
            tolerance: 1e-4,
        }
    }
}

impl DecomposeParams {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`Error::BadParameter`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value: String, reason| Err(Error::BadParameter { name, value, reason });
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return bad("lambda", self.lambda.to_string(), "must be a finite number > 0");
        }
        if !(self.mu.is_finite() && self.mu > 0.0) {
            return bad("mu", self.mu.to_string(), "must be a finite number > 0");
        }
        if self.max_iterations == 0 {
            return bad("iterations", "0".into(), "must be at least 1");
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("tolerance", self.tolerance.to_string(), "must be a finite number ≥ 0");
        }
        Ok(())
    }
}

/// The change of one iteration, in normalised units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IterationChange {
    /// `‖u^{n+1} − u^n‖₂`.
    pub du: f64,
    /// `‖v^{n+1} − v^n‖₂`.
    pub dv: f64,
}

/// The result of [`decompose`].
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    /// `u`, the cartoon (coherent, non-oscillating motion), in the input's units.
    pub cartoon: FlowVolume,
    /// `v`, the texture (oscillations), in the input's units.
    pub texture: FlowVolume,
    /// Iterations run.
    pub iterations: usize,
    /// The change of each iteration run.
    pub changes: Vec<IterationChange>,
    /// The normalisation scale `max − min` (1 for a constant volume): thresholds `2λ`, `2μ`
    /// are relative to it.
    pub scale: f32,
}

/// The shrinkage projection `P(x, t) = W*(CShrink(W x, t))` (coarsest band kept).
///
/// # Panics
/// If `x` is not of the transform's shape.
pub fn shrink_projection(transform: &dyn Transform, x: ArrayView3<'_, Complex>, t: f32) -> Array3<Complex> {
    let mut c = transform.new_coefficients();
    transform.forward(x, &mut c);
    cshrink_coefficients(&mut c, t);
    let mut out = Array3::zeros(transform.shape());
    transform.inverse(&c, out.view_mut());
    out
}

/// Runs Algorithm 2 on `f` (taken by value: its memory is reused for the cartoon), choosing
/// the coefficient-domain loop for non-redundant frames (see the module docs).
///
/// # Errors
/// [`Error::BadParameter`], [`Error::ShapeMismatch`] when `f` is not of the plan's shape,
/// [`Error::NonFinite`] for NaN or infinite samples.
pub fn decompose(
    f: FlowVolume,
    transform: &dyn Transform,
    params: &DecomposeParams,
    progress: &dyn Progress,
) -> Result<Decomposition> {
    run(f, transform, params, progress, Domain::Auto, None)
}

/// Runs Algorithm 2 in the signal domain whatever the frame (the reference loop).
///
/// # Errors
/// As [`decompose`].
pub fn decompose_signal_domain(
    f: FlowVolume,
    transform: &dyn Transform,
    params: &DecomposeParams,
    progress: &dyn Progress,
) -> Result<Decomposition> {
    run(f, transform, params, progress, Domain::Signal, None)
}

/// [`decompose`] with the normalisation scale given (for a volume padded by the caller, whose
/// padding must not change the range).
pub(crate) fn decompose_with_scale(
    f: FlowVolume,
    transform: &dyn Transform,
    params: &DecomposeParams,
    progress: &dyn Progress,
    scale: f32,
) -> Result<Decomposition> {
    run(f, transform, params, progress, Domain::Auto, Some(scale))
}

/// The normalisation scale of `f`: `max − min` over both components (1 when constant), or
/// the first non-finite sample.
pub(crate) fn normalisation_scale(f: &FlowVolume) -> Result<f32> {
    let (lo, hi) = range(f.as_complex())?;
    Ok(if hi > lo { hi - lo } else { 1.0 })
}

/// Which loop runs Algorithm 2.
#[derive(Clone, Copy, PartialEq)]
enum Domain {
    /// On coefficients when the frame is not redundant, else in the signal domain.
    Auto,
    /// In the signal domain.
    Signal,
}

/// A loop of Algorithm 2 on the normalised `f`, given the plan's zeroed coefficients.
type Loop = fn(Array3<Complex>, Coefficients, &dyn Transform, &DecomposeParams, &dyn Progress) -> LoopOut;

struct LoopOut {
    u: Array3<Complex>,
    v: Array3<Complex>,
    changes: Vec<IterationChange>,
}

fn run(
    f: FlowVolume,
    transform: &dyn Transform,
    params: &DecomposeParams,
    progress: &dyn Progress,
    domain: Domain,
    scale: Option<f32>,
) -> Result<Decomposition> {
    params.validate()?;
    if f.dim() != transform.shape() {
        return Err(Error::ShapeMismatch {
            expected: transform.shape(),
            found: f.dim(),
        });
    }
    let scale = match scale {
        Some(s) => s,
        None => normalisation_scale(&f)?,
    };
    let mut f = f.into_complex();
    if !f.is_standard_layout() {
        // The loops run over plain slices.
        f = f.as_standard_layout().into_owned();
    }
    let inv = 1.0 / scale;
    f.par_mapv_inplace(|z| z * inv);
    // The coefficient count tells whether the frame is redundant. The coefficient loop needs
    // a whole set; the signal loop none up front (`Transform::shrink_project` makes its own,
    // or, for curvelets, visits the bands a few at a time).
    // A frame that knows its count without allocating (the 3-D curvelets) gets a set only
    // for the coefficient loop; for the others one set is made and counted, and it is either
    // loop's own (as before `shrink_project`, so that their peak memory is unchanged).
    let (body, c): (Loop, Coefficients) = match transform.coefficient_len() {
        Some(n) if domain == Domain::Auto && n == f.len() => (coefficient_loop, transform.new_coefficients()),
        Some(_) => (signal_loop, Coefficients::default()),
        None => {
            let c = transform.new_coefficients();
            match domain == Domain::Auto && c.len() == f.len() {
                true => (coefficient_loop, c),
                false => (signal_loop, c),
            }
        }
    };
    progress.start(params.max_iterations as u64, "decompose");
    let LoopOut { mut u, mut v, changes } = body(f, c, transform, params, progress);
    progress.finish();
    u.par_mapv_inplace(|z| z * scale);
    v.par_mapv_inplace(|z| z * scale);
    Ok(Decomposition {
        cartoon: FlowVolume::from_complex(u),
        texture: FlowVolume::from_complex(v),
        iterations: changes.len(),
        changes,
        scale,
    })
}

/// The global minimum and maximum over both components, or the first non-finite sample.
fn range(f: &Array3<Complex>) -> Result<(f32, f32)> {
    let finite = |z: &Complex| z.re.is_finite() && z.im.is_finite();
    let (lo, hi, ok) = match f.as_slice() {
        Some(s) => s
            .par_chunks(CHUNK)
            .map(|ch| {
                ch.iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY, true), |(lo, hi, ok), z| {
                        (lo.min(z.re).min(z.im), hi.max(z.re).max(z.im), ok && finite(z))
                    })
            })
            .reduce(
                || (f32::INFINITY, f32::NEG_INFINITY, true),
                |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 && b.2),
            ),
        None => f
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY, true), |(lo, hi, ok), z| {
                (lo.min(z.re).min(z.im), hi.max(z.re).max(z.im), ok && finite(z))
            }),
    };
    if !ok {
        let ((frame, row, col), _) = f.indexed_iter().find(|(_, z)| !finite(z)).expect("a non-finite sample");
        return Err(Error::NonFinite { frame, row, col });
    }
    Ok(if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) })
}

/// `Σ |x − r|²` over the old contents of `r` (in f64, fixed chunks), then `r = f − x`.
fn sub_and_dist(r: &mut Array3<Complex>, f: &Array3<Complex>, x: &Array3<Complex>) -> f64 {
    let r = r.as_slice_mut().expect("contiguous");
    let (f, x) = (f.as_slice().expect("contiguous"), x.as_slice().expect("contiguous"));
    let parts: Vec<f64> = r
        .par_chunks_mut(CHUNK)
        .zip(f.par_chunks(CHUNK))
        .zip(x.par_chunks(CHUNK))
        .map(|((r, f), x)| {
            let mut s = 0f64;
            for ((ri, fi), xi) in r.iter_mut().zip(f).zip(x) {
                s += f64::from((xi - *ri).norm_sqr());
                *ri = fi - xi;
            }
            s
        })
        .collect();
    parts.iter().sum()
}

/// `out = a − b`.
fn sub_into(out: &mut Array3<Complex>, a: &Array3<Complex>, b: &Array3<Complex>) {
    Zip::from(out).and(a).and(b).par_for_each(|o, &x, &y| *o = x - y);
}

/// The reference loop: `f, u, v`, a work volume `r`, and what [`Transform::shrink_project`]
/// needs (one set of coefficients `c`, kept between steps; for curvelets one more volume and
/// a group of bands instead).
fn signal_loop(
    f: Array3<Complex>,
    mut c: Coefficients,
    transform: &dyn Transform,
    params: &DecomposeParams,
    progress: &dyn Progress,
) -> LoopOut {
    let (t_mu, t_lambda) = (2.0 * params.mu, 2.0 * params.lambda);
    let mut u = Array3::<Complex>::zeros(f.dim());
    let mut v = Array3::<Complex>::zeros(f.dim());
    let mut r = Array3::<Complex>::zeros(f.dim());
    let mut changes = Vec::new();
    // Each change is summed in the same pass that forms the next step's input.
    sub_into(&mut r, &f, &u);
    for _ in 0..params.max_iterations {
        // v-step: r = f − u; v_new = r − P(r, 2μ) = W*(c − CShrink(c, 2μ)), c = W r.
        transform.shrink_project(r.view_mut(), Shrink::Residual(t_mu), &mut c);
        std::mem::swap(&mut r, &mut v);
        // u-step: u_new = P(f − v, 2λ); r = f − v_new while ‖v_new − v_old‖ is summed.
        let dv = sub_and_dist(&mut r, &f, &v).sqrt();
        transform.shrink_project(r.view_mut(), Shrink::Soft(t_lambda), &mut c);
        std::mem::swap(&mut r, &mut u);
        // The next v-step's r = f − u_new, with ‖u_new − u_old‖.
        let du = sub_and_dist(&mut r, &f, &u).sqrt();
        changes.push(IterationChange { du, dv });
        progress.advance(1);
        if du.max(dv) < params.tolerance {
            break;
        }
    }
    LoopOut { u, v, changes }
}

/// One coefficient's iterations from `u = v = 0`: calls `each(n, du², dv²)` per iteration and
/// returns the final `(u, v)`.
#[inline]
pub(crate) fn iterate(
    z: Complex,
    coarsest: bool,
    n: usize,
    t_mu: f32,
    t_lambda: f32,
    mut each: impl FnMut(usize, f32, f32),
) -> (Complex, Complex) {
    let (mut u, mut v) = (Complex::default(), Complex::default());
    for k in 0..n {
        // In coefficients, P is CShrink (identity on the coarsest band).
        let v_new = if coarsest {
            Complex::default()
        } else {
            cshrink_residual(z - u, t_mu)
        };
        let u_new = if coarsest {
            z - v_new
        } else {
            cshrink(z - v_new, t_lambda)
        };
        if u_new == u && v_new == v {
            // A fixed point: every later iteration would change nothing (they are a
            // function of (u, v) alone), so their changes are exactly 0.
            break;
        }
        each(k, (u_new - u).norm_sqr(), (v_new - v).norm_sqr());
        u = u_new;
        v = v_new;
    }
    (u, v)
}

/// The loop on coefficients of an orthonormal plan: `c = W f` once; every coefficient then
/// iterates on its own (`W(P(x)) = CShrink(W x)` since `W W* = I`, and norms are kept), so
/// one pass finds the iteration count and a second writes `u` (over `c`) and `v`.
fn coefficient_loop(
    mut f: Array3<Complex>,
    mut c: Coefficients,
    transform: &dyn Transform,
    params: &DecomposeParams,
    progress: &dyn Progress,
) -> LoopOut {
    let (t_mu, t_lambda) = (2.0 * params.mu, 2.0 * params.lambda);
    let nmax = params.max_iterations;
    transform.forward(f.view(), &mut c);
    // Pass 1: the squared changes of every iteration, summed in fixed chunks.
    let mut du2 = vec![0f64; nmax];
    let mut dv2 = vec![0f64; nmax];
    for band in &c.bands {
        let parts: Vec<(Vec<f64>, Vec<f64>)> = band
            .data
            .par_chunks(CHUNK)
            .map(|ch| {
                let (mut a, mut b) = (vec![0f64; nmax], vec![0f64; nmax]);
                for &z in ch {
                    iterate(z, band.coarsest, nmax, t_mu, t_lambda, |k, du, dv| {
                        a[k] += f64::from(du);
                        b[k] += f64::from(dv);
                    });
                }
                (a, b)
            })
            .collect();
        for (a, b) in parts {
            du2.iter_mut().zip(a).for_each(|(s, x)| *s += x);
            dv2.iter_mut().zip(b).for_each(|(s, x)| *s += x);
        }
    }
    let mut changes = Vec::new();
    for k in 0..nmax {
        let (du, dv) = (du2[k].sqrt(), dv2[k].sqrt());
        changes.push(IterationChange { du, dv });
        progress.advance(1);
        if du.max(dv) < params.tolerance {
            break;
        }
    }
    let n = changes.len();
    // Pass 2: the state after n iterations; u over c, v into its own coefficients.
    let mut vc = transform.new_coefficients();
    for (band, vband) in c.bands.iter_mut().zip(vc.bands.iter_mut()) {
        let coarsest = band.coarsest;
        band.data
            .par_chunks_mut(CHUNK)
            .zip(vband.data.par_chunks_mut(CHUNK))
            .for_each(|(uc, vcs)| {
                for (zu, zv) in uc.iter_mut().zip(vcs.iter_mut()) {
                    let (u, v) = iterate(*zu, coarsest, n, t_mu, t_lambda, |_, _, _| {});
                    *zu = u;
                    *zv = v;
                }
            });
    }
    // f's memory takes u; v gets a new volume once u's coefficients are gone.
    transform.inverse(&c, f.view_mut());
    drop(c);
    let mut v = Array3::<Complex>::zeros(f.dim());
    transform.inverse(&vc, v.view_mut());
    LoopOut { u: f, v, changes }
}
