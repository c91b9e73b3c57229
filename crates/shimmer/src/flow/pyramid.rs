//! The coarse-to-fine driver shared by the flow solvers, as in the IPOL TV-L1 and
//! Horn–Schunck codes (Sánchez, Meinhardt-Llopis, Facciolo, IPOL 2013, doi
//! 10.5201/ipol.2013.26, `Dual_TVL1_optic_flow_multiscale` and `zoom.c`; Meinhardt-Llopis,
//! Sánchez, Kondermann, IPOL 2013, doi 10.5201/ipol.2013.20, `horn_schunck_pyramidal`):
//!
//! 1. both frames are stretched together to `[0, 255]` (`image_normalization`) and smoothed
//!    by a Gaussian of σ = 0.8 px (`PRESMOOTHING_SIGMA`);
//! 2. each coarser level is the finer one smoothed by a Gaussian of
//!    `σ = 0.6 · √(1/η² − 1)` (`ZOOM_SIGMA_ZERO`, η the zoom factor) and resampled bicubically
//!    at `(x / η, y / η)`, with sizes `⌊η·n + 0.5⌋` (`zoom_out`, `zoom_size`);
//! 3. the number of levels is `min(requested, ⌊1 + log(diag / 16) / log(1/η)⌋)`, so the
//!    coarsest level keeps a diagonal of about 16 px (IPOL's `main`);
//! 4. the solver runs on the coarsest level from zero flow; its flow is resampled bicubically
//!    onto the next finer grid and multiplied by `1/η` (`zoom_in`), down to the input's grid.

use ndarray::Array2;
use rayon::prelude::*;

use super::gaussian::smooth;
use super::interpolate::resample;
use super::{Exec, FlowReport, LevelReport};
use crate::core::{Flow, Image};

/// IPOL's `PRESMOOTHING_SIGMA` / `INPUT_PRESMOOTHING_SIGMA`, in pixels.
pub(crate) const PRESMOOTHING_SIGMA: f64 = 0.8;
/// IPOL's `ZOOM_SIGMA_ZERO`: the anti-aliasing blur is `0.6 · √(1/η² − 1)` px.
pub(crate) const ZOOM_SIGMA_ZERO: f64 = 0.6;
/// The coarsest level keeps a diagonal of about this many pixels.
pub(crate) const COARSEST_DIAGONAL: f32 = 16.0;

/// A solver of one pyramid level: refines the flow `(u, v)` of `i0 → i1` on a `w`-wide grid
/// in place, reporting its iterations.
pub(crate) trait LevelSolver {
    /// Refines `(u, v)` (row-major, `w` wide) for the level images `i0`, `i1`.
    fn solve_level(&self, i0: &[f32], i1: &[f32], w: usize, u: &mut [f32], v: &mut [f32], exec: Exec) -> LevelReport;
}

/// IPOL's `zoom_size`: `⌊η·n + 0.5⌋` along each axis (at least 1).
pub(crate) fn zoom_size(w: usize, h: usize, zoom: f32) -> (usize, usize) {
    let z = |n: usize| ((n as f32 * zoom + 0.5) as usize).max(1);
    (z(w), z(h))
}

/// Number of pyramid levels for a `w × h` image: the requested count, capped so that the
/// coarsest level's diagonal stays near 16 px (at least 1).
pub fn scale_count(w: usize, h: usize, requested: usize, zoom: f32) -> usize {
    let diag = (w as f32).hypot(h as f32);
    let n = 1.0 + (diag / COARSEST_DIAGONAL).ln() / (1.0 / zoom).ln();
    let n = if n.is_finite() && n >= 1.0 { n as usize } else { 1 };
    n.min(requested).max(1)
}

/// Both frames stretched together to `[0, 255]`, as IPOL's `image_normalization`; frames of
/// one constant grey level are left as they are.
pub(crate) fn normalise_pair(i0: &Image, i1: &Image) -> (Vec<f32>, Vec<f32>) {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &x in i0.iter().chain(i1.iter()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    let den = f64::from(hi) - f64::from(lo);
    let a: Vec<f32> = i0.iter().copied().collect();
    let b: Vec<f32> = i1.iter().copied().collect();
    if den <= 0.0 {
        return (a, b);
    }
    let k = 255.0 / den;
    let stretch = |x: f32| ((f64::from(x) - f64::from(lo)) * k) as f32;
    (
        a.into_iter().map(stretch).collect(),
        b.into_iter().map(stretch).collect(),
    )
}

/// IPOL's `zoom_out`: smooth a copy, then resample at `(x / η, y / η)`.
fn zoom_out(img: &[f32], w: usize, h: usize, zoom: f32, exec: Exec) -> (Vec<f32>, usize, usize) {
    let (nw, nh) = zoom_size(w, h, zoom);
    let mut blurred = img.to_vec();
    let sigma = ZOOM_SIGMA_ZERO * (1.0 / (f64::from(zoom) * f64::from(zoom)) - 1.0).sqrt();
    smooth(&mut blurred, w, sigma, exec);
    (resample(&blurred, w, h, nw, nh, zoom, zoom, exec), nw, nh)
}

/// IPOL's `zoom_in` followed by the scaling by `1/η`: a flow component of a `w × h` level
/// resampled onto the finer `nw × nh` grid.
fn zoom_in_flow(c: &[f32], (w, h): (usize, usize), (nw, nh): (usize, usize), zoom: f32, exec: Exec) -> Vec<f32> {
    let fx = nw as f32 / w as f32;
    let fy = nh as f32 / h as f32;
    let mut out = resample(c, w, h, nw, nh, fx, fy, exec);
    let k = 1.0 / zoom;
    out.par_chunks_mut(nw)
        .with_min_len(exec.min_rows())
        .for_each(|row| row.iter_mut().for_each(|x| *x *= k));
    out
}

/// One level of the image pyramid.
struct Level {
    i0: Vec<f32>,
    i1: Vec<f32>,
    w: usize,
    h: usize,
}

/// Runs `solver` coarse to fine on the frames `i0 → i1` (same shape, finite, checked by the
/// caller) with `scales` requested levels and zoom factor `zoom` in `(0, 1)`.
pub(crate) fn coarse_to_fine(
    i0: &Image,
    i1: &Image,
    scales: usize,
    zoom: f32,
    exec: Exec,
    solver: &impl LevelSolver,
) -> (Flow, FlowReport) {
    let (h, w) = i0.dim();
    let (mut a, mut b) = normalise_pair(i0, i1);
    smooth(&mut a, w, PRESMOOTHING_SIGMA, exec);
    smooth(&mut b, w, PRESMOOTHING_SIGMA, exec);
    let n = scale_count(w, h, scales, zoom);
    let mut levels = vec![Level { i0: a, i1: b, w, h }];
    for _ in 1..n {
        let f = levels.last().expect("finest level");
        let (i0, nw, nh) = zoom_out(&f.i0, f.w, f.h, zoom, exec);
        let (i1, _, _) = zoom_out(&f.i1, f.w, f.h, zoom, exec);
        levels.push(Level { i0, i1, w: nw, h: nh });
    }
    let coarsest = levels.last().expect("at least one level");
    let mut u = vec![0.0; coarsest.w * coarsest.h];
    let mut v = vec![0.0; coarsest.w * coarsest.h];
    let mut report = FlowReport {
        levels: Vec::with_capacity(n),
    };
    for s in (0..n).rev() {
        let l = &levels[s];
        report
            .levels
            .push(solver.solve_level(&l.i0, &l.i1, l.w, &mut u, &mut v, exec));
        if s > 0 {
            let f = &levels[s - 1];
            u = zoom_in_flow(&u, (l.w, l.h), (f.w, f.h), zoom, exec);
            v = zoom_in_flow(&v, (l.w, l.h), (f.w, f.h), zoom, exec);
        }
    }
    let u = Array2::from_shape_vec((h, w), u).expect("finest level is h × w");
    let v = Array2::from_shape_vec((h, w), v).expect("finest level is h × w");
    (Flow::new(u, v), report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_count_follows_ipol() {
        // Middlebury sizes: diagonals 800 and 701 px give 1 + log2(50) = 6.6 and 6.5 → 6.
        assert_eq!(scale_count(640, 480, 100, 0.5), 6);
        assert_eq!(scale_count(584, 388, 100, 0.5), 6);
        assert_eq!(scale_count(640, 480, 4, 0.5), 4);
        // Yosemite 316 × 252: diagonal 404 → 1 + log2(25.3) = 5.66 → 5.
        assert_eq!(scale_count(316, 252, 100, 0.5), 5);
        // 16 × 16: diagonal 22.6 → 1.5 → 1 level.
        assert_eq!(scale_count(16, 16, 100, 0.5), 1);
        assert_eq!(
            scale_count(640, 480, 100, 0.8),
            1 + (50f32.ln() / 1.25f32.ln()) as usize
        );
    }

    #[test]
    fn zoom_sizes_round_half_up() {
        assert_eq!(zoom_size(640, 480, 0.5), (320, 240));
        assert_eq!(zoom_size(97, 73, 0.5), (49, 37));
        assert_eq!(zoom_size(1, 1, 0.3), (1, 1));
    }

    #[test]
    fn normalisation_stretches_both_frames_together() {
        let a = Image::from_elem((2, 2), 10.0);
        let mut b = Image::from_elem((2, 2), 20.0);
        b[[0, 0]] = 30.0;
        let (na, nb) = normalise_pair(&a, &b);
        assert_eq!(na, vec![0.0; 4]);
        assert_eq!(nb, vec![255.0, 127.5, 127.5, 127.5]);
        let (ca, _) = normalise_pair(&a, &a);
        assert_eq!(ca, vec![10.0; 4]);
    }

    #[test]
    fn zoom_in_of_a_constant_flow_scales_it_by_the_inverse_zoom() {
        let c = vec![0.75f32; 5 * 4];
        let up = zoom_in_flow(&c, (5, 4), (10, 8), 0.5, Exec::Parallel);
        assert_eq!(up.len(), 80);
        // Keys weights sum to 1 within a few ulps: 0.75 · 2 = 1.5 to f32 rounding.
        assert!(up.iter().all(|x| (x - 1.5).abs() < 1e-6));
    }
}
