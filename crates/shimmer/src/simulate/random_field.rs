//! Stationary Gaussian random fields by spectral synthesis: complex white noise is shaped in
//! the Fourier domain by the square root of a power spectrum and brought back with one
//! inverse 2-D FFT. The real and imaginary parts of the result are two independent real
//! fields with the same correlation (circular complex noise), which is how one transform
//! gives both tilt components.
//!
//! The fields are periodic over the FFT box; callers crop a region at least three correlation
//! lengths smaller than the box, so the wrap-around correlation there is below `e^-9`.

use std::sync::Arc;

use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};

use super::seeds::{self, Stream};

/// A planned inverse 2-D FFT over a `rows × cols` row-major buffer (unnormalised, as
/// RustFFT computes it).
pub(crate) struct InverseFft2 {
    rows: usize,
    cols: usize,
    row_fft: Arc<dyn Fft<f32>>,
    col_fft: Arc<dyn Fft<f32>>,
}

impl InverseFft2 {
    pub fn new(rows: usize, cols: usize) -> Self {
        let mut planner = FftPlanner::new();
        InverseFft2 {
            rows,
            cols,
            row_fft: planner.plan_fft_inverse(cols),
            col_fft: planner.plan_fft_inverse(rows),
        }
    }

    /// Transforms `data` in place (`tmp` is a work buffer of the same length).
    pub fn process(&self, data: &mut [Complex32], tmp: &mut Vec<Complex32>) {
        let (rows, cols) = (self.rows, self.cols);
        assert_eq!(data.len(), rows * cols, "buffer size");
        // Rows, in blocks of lines so each task allocates its scratch once.
        let block = 16;
        data.par_chunks_mut(cols * block).for_each(|c| self.row_fft.process(c));
        // Columns: transpose, transform the lines, transpose back.
        tmp.resize(rows * cols, Complex32::new(0.0, 0.0));
        tmp.par_chunks_mut(rows).enumerate().for_each(|(c, line)| {
            for (r, z) in line.iter_mut().enumerate() {
                *z = data[r * cols + c];
            }
        });
        tmp.par_chunks_mut(rows * block).for_each(|c| self.col_fft.process(c));
        let t: &[Complex32] = tmp;
        data.par_chunks_mut(cols).enumerate().for_each(|(r, line)| {
            for (c, z) in line.iter_mut().enumerate() {
                *z = t[c * rows + r];
            }
        });
    }
}

/// Signed DFT frequency (cycles per sample) of bin `k` of an `n`-point transform.
pub(crate) fn frequency(k: usize, n: usize) -> f64 {
    let k = k as f64;
    let n_f = n as f64;
    if k < n_f / 2.0 {
        k / n_f
    } else {
        (k - n_f) / n_f
    }
}

/// A generator of unit-variance Gaussian fields with one power spectrum on a fixed box.
pub(crate) struct FieldGenerator {
    rows: usize,
    cols: usize,
    /// `sqrt(S(f) / ΣS)`: with standard complex noise (unit variance per part) each part of
    /// the synthesised field has unit variance.
    amplitude: Vec<f32>,
    fft: InverseFft2,
}

impl FieldGenerator {
    /// A generator on a `rows × cols` box for the power spectrum `spectrum(fy, fx)` (cycles
    /// per pixel; only its shape matters, the fields are normalised to unit variance).
    pub fn new(rows: usize, cols: usize, spectrum: impl Fn(f64, f64) -> f64) -> Self {
        let mut s: Vec<f64> = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            let fy = frequency(r, rows);
            for c in 0..cols {
                s.push(spectrum(fy, frequency(c, cols)).max(0.0));
            }
        }
        let total: f64 = s.iter().sum();
        let amplitude = s
            .iter()
            .map(|&p| if total > 0.0 { (p / total).sqrt() as f32 } else { 0.0 })
            .collect();
        FieldGenerator {
            rows,
            cols,
            amplitude,
            fft: InverseFft2::new(rows, cols),
        }
    }

    /// A Gaussian spectrum whose field has the correlation `exp(-r²/ℓ²)`: its power
    /// spectrum is `π ℓ² exp(-π² ℓ² |f|²)` (the 2-D Fourier transform of the correlation).
    pub fn gaussian(rows: usize, cols: usize, correlation_px: f64) -> Self {
        let a = std::f64::consts::PI * std::f64::consts::PI * correlation_px * correlation_px;
        FieldGenerator::new(rows, cols, move |fy, fx| (-a * (fx * fx + fy * fy)).exp())
    }

    /// Box size `(rows, cols)`.
    pub fn dim(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// One complex field (two independent real unit-variance fields, in the real and
    /// imaginary parts), drawn from the stream `(seed, stream, item)`; each box row of noise
    /// comes from its own sub-stream, so the result does not depend on the thread count.
    pub fn sample(&self, seed: u64, stream: Stream, item: u64, tmp: &mut Vec<Complex32>) -> Vec<Complex32> {
        let cols = self.cols;
        let mut data = vec![Complex32::new(0.0, 0.0); self.rows * cols];
        data.par_chunks_mut(cols)
            .zip(self.amplitude.par_chunks(cols))
            .enumerate()
            .for_each(|(r, (line, amp))| {
                let mut rng = seeds::rng(seed, stream, item, r as u64);
                for (z, &a) in line.iter_mut().zip(amp) {
                    let re: f32 = StandardNormal.sample(&mut rng);
                    let im: f32 = StandardNormal.sample(&mut rng);
                    *z = Complex32::new(re * a, im * a);
                }
            });
        self.fft.process(&mut data, tmp);
        data
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_fft_matches_naive_dft() {
        let (rows, cols) = (3, 4);
        let x: Vec<Complex32> = (0..12)
            .map(|i| Complex32::new(i as f32 * 0.5 - 2.0, (i * i % 5) as f32))
            .collect();
        let mut y = x.clone();
        InverseFft2::new(rows, cols).process(&mut y, &mut Vec::new());
        for r in 0..rows {
            for c in 0..cols {
                let mut acc = num_complex::Complex64::new(0.0, 0.0);
                for (i, z) in x.iter().enumerate() {
                    let (kr, kc) = ((i / cols) as f64, (i % cols) as f64);
                    let phase =
                        2.0 * std::f64::consts::PI * (kr * r as f64 / rows as f64 + kc * c as f64 / cols as f64);
                    acc += num_complex::Complex64::new(z.re as f64, z.im as f64)
                        * num_complex::Complex64::from_polar(1.0, phase);
                }
                let got = y[r * cols + c];
                // f32 FFT of 12 values of size ≤ 6: errors of a few ulps of ~50.
                assert!((got.re as f64 - acc.re).abs() < 1e-4 && (got.im as f64 - acc.im).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn fields_have_unit_variance() {
        let g = FieldGenerator::gaussian(64, 64, 3.0);
        let f = g.sample(11, Stream::Tilt, 0, &mut Vec::new());
        let n = f.len() as f64;
        let vr = f.iter().map(|z| (z.re as f64).powi(2)).sum::<f64>() / n;
        let vi = f.iter().map(|z| (z.im as f64).powi(2)).sum::<f64>() / n;
        // About 4096 / (π·9) ≈ 145 independent patches: the variance estimate has a relative
        // standard deviation near sqrt(2/145) ≈ 0.12; 0.35 is three of them.
        assert!((vr - 1.0).abs() < 0.35 && (vi - 1.0).abs() < 0.35, "{vr} {vi}");
    }
}
