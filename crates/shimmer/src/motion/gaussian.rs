//! The empirical camera-motion model (the paper's Section 2.2): each flow component of each
//! frame low-passed by a wide Gaussian, `σ = (round(rows/7), round(cols/7))` pixels,
//! truncated at `ceil(2σ)` and normalised, borders replicated, as MATLAB's
//! `imgaussfilt(V, [σ_rows σ_cols])` does with its defaults (which the authors used).
//!
//! At 1920 × 1080, σ ≈ 154 × 274 px: a direct separable kernel needs ~1,700 taps per pixel.
//! Here each 1-D pass is an exact linear convolution computed with the FFT (rustfft) on the
//! replicate-padded line, so its cost is `O(n log n)` per line whatever σ, and the result is
//! the truncated kernel's up to f32 rounding (tested against the direct sum). The two flow
//! components go through one complex FFT together, `u + i·v` (the kernel is real).

use std::sync::Arc;

use ndarray::Array2;
use rayon::prelude::*;
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};

use super::error::{Error, Result};
use crate::core::{Complex, Flow};

/// Parameters of the Gaussian low-pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaussianParams {
    /// The standard deviation as a fraction of the frame's side: `σ_rows = round(rows ·
    /// fraction)`, `σ_cols = round(cols · fraction)` pixels. `(0, 1]`. Default 1/7 (the paper,
    /// Sections 2.1 and 2.2).
    pub sigma_fraction: f64,
    /// Kernel radius in standard deviations: the kernel covers `|k| ≤ ceil(truncate · σ)`.
    /// `> 0`. Default 2 (MATLAB `imgaussfilt`'s `FilterSize = 2·ceil(2σ) + 1`).
    pub truncate: f64,
}

impl Default for GaussianParams {
    fn default() -> Self {
        GaussianParams {
            sigma_fraction: 1.0 / 7.0,
            truncate: 2.0,
        }
    }
}

impl GaussianParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::BadParameter`] for a value out of range.
    pub fn validate(&self) -> Result<()> {
        if !(self.sigma_fraction.is_finite() && self.sigma_fraction > 0.0 && self.sigma_fraction <= 1.0) {
            return Err(Error::BadParameter {
                name: "sigma_fraction",
                value: self.sigma_fraction.to_string(),
                reason: "must lie in (0, 1]",
            });
        }
        if !(self.truncate.is_finite() && self.truncate > 0.0) {
            return Err(Error::BadParameter {
                name: "truncate",
                value: self.truncate.to_string(),
                reason: "must be a finite number > 0",
            });
        }
        Ok(())
    }

    /// `(σ_rows, σ_cols)` in pixels for an `h × w` frame.
    pub fn sigmas(&self, h: usize, w: usize) -> (usize, usize) {
        (
            (h as f64 * self.sigma_fraction).round() as usize,
            (w as f64 * self.sigma_fraction).round() as usize,
        )
    }
}

/// The normalised truncated kernel `g[k]`, `k = −r..=r`, for standard deviation `sigma` px
/// (`[1.0]` when `sigma` is 0).
pub fn gaussian_kernel(sigma: usize, truncate: f64) -> Vec<f64> {
    if sigma == 0 {
        return vec![1.0];
    }
    let s = sigma as f64;
    let r = (truncate * s).ceil() as i64;
    let g: Vec<f64> = (-r..=r).map(|k| (-(k * k) as f64 / (2.0 * s * s)).exp()).collect();
    let sum: f64 = g.iter().sum();
    g.into_iter().map(|x| x / sum).collect()
}

/// One 1-D pass: linear convolution of replicate-padded lines of `n` samples via an FFT of
/// length `m ≥ n + 2r`.
struct Pass {
    n: usize,
    r: usize,
    m: usize,
    fwd: Arc<dyn Fft<f32>>,
    inv: Arc<dyn Fft<f32>>,
    /// The kernel's spectrum divided by `m` (rustfft does not normalise). The kernel is real
    /// and even, so its spectrum is real: only the real part is kept.
    spectrum: Vec<f32>,
}

/// The smallest `2^a 3^b 5^c ≥ n` (sizes rustfft handles with its fastest butterflies).
pub(crate) fn fast_len(n: usize) -> usize {
    let mut best = n.next_power_of_two();
    let mut p5 = 1;
    while p5 < 2 * n {
        let mut p35 = p5;
        while p35 < 2 * n {
            let mut v = p35;
            while v < n {
                v *= 2;
            }
            best = best.min(v);
            p35 *= 3;
        }
        p5 *= 5;
    }
    best
}

impl Pass {
    fn new(n: usize, kernel: &[f64], planner: &mut FftPlanner<f32>) -> Self {
        let r = kernel.len() / 2;
        let m = fast_len(n + 2 * r);
        let fwd = planner.plan_fft_forward(m);
        let inv = planner.plan_fft_inverse(m);
        let mut spectrum = vec![Complex::default(); m];
        for (i, &g) in kernel.iter().enumerate() {
            let k = i as i64 - r as i64;
            spectrum[k.rem_euclid(m as i64) as usize] = Complex::new((g / m as f64) as f32, 0.0);
        }
        let mut scratch = vec![Complex::default(); fwd.get_inplace_scratch_len()];
        fwd.process_with_scratch(&mut spectrum, &mut scratch);
        let spectrum = spectrum.iter().map(|z| z.re).collect();
        Pass {
            n,
            r,
            m,
            fwd,
            inv,
            spectrum,
        }
    }

    fn scratch_len(&self) -> usize {
        self.fwd
            .get_inplace_scratch_len()
            .max(self.inv.get_inplace_scratch_len())
    }

    /// Convolves every line (`n` samples each, contiguous) of `lines` in place.
    fn run(&self, lines: &mut [Complex], buf: &mut Vec<Complex>, scratch: &mut Vec<Complex>) {
        let (n, r, m) = (self.n, self.r, self.m);
        buf.resize(m, Complex::default());
        scratch.resize(self.scratch_len(), Complex::default());
        for line in lines.chunks_exact_mut(n) {
            // Replicate padding: r copies of each end sample, then zeros up to m.
            buf[..r].fill(line[0]);
            buf[r..r + n].copy_from_slice(line);
            buf[r + n..r + n + r].fill(line[n - 1]);
            buf[n + 2 * r..].fill(Complex::default());
            self.fwd.process_with_scratch(buf, scratch);
            buf.iter_mut().zip(&self.spectrum).for_each(|(b, &k)| *b *= k);
            self.inv.process_with_scratch(buf, scratch);
            line.copy_from_slice(&buf[r..r + n]);
        }
    }
}

/// The Gaussian low-pass planned for one frame size (FFT plans and kernel spectra made once).
pub struct GaussianSmoother {
    h: usize,
    w: usize,
    sigmas: (usize, usize),
    kernels: (Vec<f64>, Vec<f64>),
    /// Along x (rows of the frame), then along y (rows of the transposed frame).
    along_x: Option<Pass>,
    along_y: Option<Pass>,
}

impl std::fmt::Debug for GaussianSmoother {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GaussianSmoother")
            .field("h", &self.h)
            .field("w", &self.w)
            .field("sigmas", &self.sigmas)
            .finish_non_exhaustive()
    }
}

/// Lines per parallel task.
const LINES_PER_TASK: usize = 8;

impl GaussianSmoother {
    /// Plans the low-pass of `h × w` frames.
    ///
    /// # Errors
    /// [`Error::BadParameter`] for parameters out of range, [`Error::EmptyFrame`] for a
    /// frame without pixels.
    pub fn new(h: usize, w: usize, params: &GaussianParams) -> Result<Self> {
        params.validate()?;
        if h == 0 || w == 0 {
            return Err(Error::EmptyFrame { h, w });
        }
        let (sy, sx) = params.sigmas(h, w);
        let (ky, kx) = (
            gaussian_kernel(sy, params.truncate),
            gaussian_kernel(sx, params.truncate),
        );
        let mut planner = FftPlanner::new();
        let along_x = (sx > 0).then(|| Pass::new(w, &kx, &mut planner));
        let along_y = (sy > 0).then(|| Pass::new(h, &ky, &mut planner));
        Ok(GaussianSmoother {
            h,
            w,
            sigmas: (sy, sx),
            kernels: (ky, kx),
            along_x,
            along_y,
        })
    }

    /// `(σ_rows, σ_cols)` in pixels.
    pub fn sigmas(&self) -> (usize, usize) {
        self.sigmas
    }

    /// Kernel radii `(r_rows, r_cols)` in pixels.
    pub fn radii(&self) -> (usize, usize) {
        (self.kernels.0.len() / 2, self.kernels.1.len() / 2)
    }

    /// The kernels' variances `(Σ g k², rows then cols)` in px² (the amount by which the
    /// low-pass raises the mean of `x²`).
    pub fn variances(&self) -> (f64, f64) {
        let var = |g: &[f64]| {
            let r = (g.len() / 2) as f64;
            g.iter().enumerate().map(|(i, &v)| v * (i as f64 - r).powi(2)).sum()
        };
        (var(&self.kernels.0), var(&self.kernels.1))
    }

    /// Low-passes a row-major `h × w` complex plane in place (both components at once).
    ///
    /// # Panics
    /// If `plane.len() != h · w`.
    pub fn smooth_plane(&self, plane: &mut [Complex]) {
        let (h, w) = (self.h, self.w);
        assert_eq!(plane.len(), h * w, "plane size differs from the plan");
        let run = |pass: &Pass, data: &mut [Complex], n: usize| {
            data.par_chunks_mut(n * LINES_PER_TASK).for_each_init(
                || (Vec::new(), Vec::new()),
                |(buf, scratch), lines| pass.run(lines, buf, scratch),
            );
        };
        if let Some(p) = &self.along_x {
            run(p, plane, w);
        }
        if let Some(p) = &self.along_y {
            let mut t = vec![Complex::default(); h * w];
            transpose(plane, &mut t, h, w);
            run(p, &mut t, h);
            transpose(&t, plane, w, h);
        }
    }

    /// The low-passed flow.
    ///
    /// # Panics
    /// If the flow is not `h × w`.
    pub fn smooth_flow(&self, flow: &Flow) -> Flow {
        let mut plane = to_plane(flow);
        self.smooth_plane(&mut plane);
        from_plane(&plane, self.h, self.w)
    }
}

/// `u + i·v`, row-major.
pub(crate) fn to_plane(flow: &Flow) -> Vec<Complex> {
    flow.u()
        .iter()
        .zip(flow.v().iter())
        .map(|(&u, &v)| Complex::new(u, v))
        .collect()
}

/// The flow of a row-major `h × w` complex plane.
pub(crate) fn from_plane(plane: &[Complex], h: usize, w: usize) -> Flow {
    let u = Array2::from_shape_vec((h, w), plane.iter().map(|z| z.re).collect()).expect("h × w");
    let v = Array2::from_shape_vec((h, w), plane.iter().map(|z| z.im).collect()).expect("h × w");
    Flow::new(u, v)
}

/// `dst (w × h) = srcᵀ` for row-major `src (h × w)`, in 32 × 32 tiles, rows of tiles in
/// parallel.
fn transpose(src: &[Complex], dst: &mut [Complex], h: usize, w: usize) {
    const T: usize = 32;
    dst.par_chunks_mut(T * h).enumerate().for_each(|(tc, out)| {
        // `out` holds dst rows c in [tc·T, tc·T + T): columns c of src.
        let c0 = tc * T;
        let c1 = (c0 + T).min(w);
        for r0 in (0..h).step_by(T) {
            let r1 = (r0 + T).min(h);
            for c in c0..c1 {
                let row = &mut out[(c - c0) * h..(c - c0 + 1) * h];
                for r in r0..r1 {
                    row[r] = src[r * w + c];
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition: a separable truncated convolution with clamped (replicated) indices,
    /// in f64.
    fn naive(x: &Array2<f32>, ky: &[f64], kx: &[f64]) -> Array2<f64> {
        let (h, w) = x.dim();
        let (ry, rx) = ((ky.len() / 2) as i64, (kx.len() / 2) as i64);
        let clamp = |i: i64, n: usize| i.clamp(0, n as i64 - 1) as usize;
        let mut a = Array2::<f64>::zeros((h, w));
        for r in 0..h {
            for c in 0..w {
                a[[r, c]] = (-rx..=rx)
                    .map(|k| kx[(k + rx) as usize] * f64::from(x[[r, clamp(c as i64 - k, w)]]))
                    .sum();
            }
        }
        let mut b = Array2::<f64>::zeros((h, w));
        for r in 0..h {
            for c in 0..w {
                b[[r, c]] = (-ry..=ry)
                    .map(|k| ky[(k + ry) as usize] * a[[clamp(r as i64 - k, h), c]])
                    .sum();
            }
        }
        b
    }

    fn field(h: usize, w: usize, seed: u32) -> Array2<f32> {
        let mut s = seed;
        Array2::from_shape_simple_fn((h, w), || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1 << 24) as f32 * 10.0 - 5.0
        })
    }

    /// The FFT path equals the direct truncated convolution to 1e-3 × max|flow| (the issue's
    /// contract; f32 FFT rounding is ~1e-6 of it), on small frames whose kernels reach past
    /// the borders, including σ = 0 along one axis and lines shorter than the radius.
    #[test]
    fn fft_smoothing_matches_the_truncated_convolution() {
        for (h, w, fraction) in [
            (21, 35, 1.0 / 7.0),
            (40, 17, 1.0 / 7.0),
            (3, 50, 1.0 / 7.0),
            (12, 9, 0.6),
        ] {
            let params = GaussianParams {
                sigma_fraction: fraction,
                ..Default::default()
            };
            let s = GaussianSmoother::new(h, w, &params).unwrap();
            let (u, v) = (field(h, w, 1), field(h, w, 2));
            let flow = Flow::new(u.clone(), v.clone());
            let out = s.smooth_flow(&flow);
            let (sy, sx) = params.sigmas(h, w);
            let (ky, kx) = (gaussian_kernel(sy, 2.0), gaussian_kernel(sx, 2.0));
            let max = flow.max_magnitude();
            for (got, x) in [(out.u(), &u), (out.v(), &v)] {
                let want = naive(x, &ky, &kx);
                let err = got
                    .iter()
                    .zip(want.iter())
                    .map(|(&g, &w)| (f64::from(g) - w).abs())
                    .fold(0.0, f64::max);
                assert!(err < 1e-3 * f64::from(max), "{h}×{w}: error {err} (max |flow| {max})");
            }
        }
    }

    #[test]
    fn kernel_follows_matlab_defaults() {
        // σ = round(1080/7) = 154 and round(1920/7) = 274; radius ceil(2σ).
        let p = GaussianParams::default();
        assert_eq!(p.sigmas(1080, 1920), (154, 274));
        let g = gaussian_kernel(154, 2.0);
        assert_eq!(g.len(), 2 * 308 + 1);
        assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((g[0] / g[308] - (-2.0f64).exp()).abs() < 1e-12);
        assert_eq!(gaussian_kernel(0, 2.0), vec![1.0]);
        // Constants are kept exactly (normalised kernel, replicated borders): 1e-5 of 3.
        let s = GaussianSmoother::new(30, 44, &p).unwrap();
        let c = s.smooth_flow(&Flow::new(
            Array2::from_elem((30, 44), 3.0),
            Array2::from_elem((30, 44), -1.0),
        ));
        assert!(c.u().iter().all(|&x| (x - 3.0).abs() < 1e-5) && c.v().iter().all(|&x| (x + 1.0).abs() < 1e-5));
        assert!(GaussianSmoother::new(0, 4, &p).is_err());
        assert!(GaussianSmoother::new(
            4,
            4,
            &GaussianParams {
                sigma_fraction: 0.0,
                ..p
            }
        )
        .is_err());
    }

    #[test]
    fn fast_lengths_are_smooth_numbers() {
        assert_eq!(fast_len(1), 1);
        assert_eq!(fast_len(7), 8);
        assert_eq!(fast_len(3016), 3072);
        assert_eq!(fast_len(1001), 1024);
        assert_eq!(fast_len(1697), 1728);
        assert_eq!(fast_len(97), 100);
        assert_eq!(fast_len(121), 125);
    }
}
