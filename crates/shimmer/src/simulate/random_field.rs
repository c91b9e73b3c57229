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

/// An unbounded stationary field with a given spectrum, made in tiles (long sequences,
/// issue 15): tile `(a, b)` is a field of the spectrum on a `2T × 2T` box from its own stream
/// item, laid over the plane's square `[aT, aT + 2T) × [bT, bT + 2T)`, and the field at an
/// integer point `(x, y)` is the sum over the four tiles that cover it of
/// `w(x − aT) w(y − bT) f_ab(x − aT, y − bT)`, with `w(u) = sin(π (u + ½) / 2T)`. Since
/// `w(u)² + w(u + T)² = 1`, the sum of independent unit-variance tiles has unit variance
/// everywhere; it is continuous (the windows vanish at the tiles' edges) and its correlation
/// is the spectrum's up to the tiles' extent (structures larger than `2T` are missing). Any
/// window of the plane gives the same values where windows overlap.
pub(crate) struct TiledField {
    tile: usize,
    gen: FieldGenerator,
    window: Vec<f32>,
}

impl TiledField {
    /// Tiles of stride `tile` (`T`) for the power spectrum `spectrum(fy, fx)`.
    pub fn new(tile: usize, spectrum: impl Fn(f64, f64) -> f64) -> Self {
        let n = 2 * tile;
        let window = (0..n)
            .map(|u| (std::f64::consts::PI * (u as f64 + 0.5) / n as f64).sin() as f32)
            .collect();
        TiledField {
            tile,
            gen: FieldGenerator::new(n, n, spectrum),
            window,
        }
    }

    /// The tile stride `T`.
    pub fn tile(&self) -> usize {
        self.tile
    }

    /// The stream item of tile `(a, b)`: the two indices zigzag-coded into 32 bits each.
    fn item(a: i64, b: i64) -> u64 {
        let zz = |v: i64| ((v << 1) ^ (v >> 63)) as u64 & 0xFFFF_FFFF;
        (zz(a) << 32) | zz(b)
    }

    /// The field (both parts: two independent fields) at the integer points
    /// `[x0, x0 + w) × [y0, y0 + h)`, row-major, from the stream `(seed, stream)`.
    #[cfg(test)]
    pub fn window(&self, seed: u64, stream: Stream, origin: [i64; 2], w: usize, h: usize) -> Vec<Complex32> {
        let mut out = vec![Complex32::new(0.0, 0.0); w * h];
        self.accumulate(seed, stream, origin, w, &mut out, |o, z, k| *o += z * k);
        out
    }

    /// The real part alone of [`TiledField::window`] (half the memory).
    pub fn window_re(&self, seed: u64, stream: Stream, origin: [i64; 2], w: usize, h: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; w * h];
        self.accumulate(seed, stream, origin, w, &mut out, |o, z, k| *o += z.re * k);
        out
    }

    /// The imaginary part alone of [`TiledField::window`].
    pub fn window_im(&self, seed: u64, stream: Stream, origin: [i64; 2], w: usize, h: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; w * h];
        self.accumulate(seed, stream, origin, w, &mut out, |o, z, k| *o += z.im * k);
        out
    }

    /// Adds each tile's windowed field into `out` (`w` wide, `out.len() / w` high, first
    /// point `origin`), one tile at a time: `add(value, tile sample, weight)`.
    fn accumulate<T: Send>(
        &self,
        seed: u64,
        stream: Stream,
        origin: [i64; 2],
        w: usize,
        out: &mut [T],
        add: impl Fn(&mut T, Complex32, f32) + Sync,
    ) {
        let h = out.len() / w;
        let t = self.tile as i64;
        let n = 2 * self.tile;
        let [x0, y0] = origin;
        let mut tmp = Vec::new();
        // Tiles (a, b) with [aT, aT + 2T) meeting [x0, x0 + w): ⌊x0/T⌋ − 1 ≤ a ≤ ⌊(x0 + w − 1)/T⌋.
        let (a0, a1) = (x0.div_euclid(t) - 1, (x0 + w as i64 - 1).div_euclid(t));
        let (b0, b1) = (y0.div_euclid(t) - 1, (y0 + h as i64 - 1).div_euclid(t));
        for b in b0..=b1 {
            for a in a0..=a1 {
                let f = self.gen.sample(seed, stream, Self::item(a, b), &mut tmp);
                let (tx, ty) = (a * t, b * t);
                let (cx0, cx1) = (x0.max(tx), (x0 + w as i64).min(tx + n as i64));
                let (cy0, cy1) = (y0.max(ty), (y0 + h as i64).min(ty + n as i64));
                out.par_chunks_mut(w)
                    .enumerate()
                    .skip((cy0 - y0) as usize)
                    .take((cy1 - cy0).max(0) as usize)
                    .for_each(|(r, line)| {
                        let v = (y0 + r as i64 - ty) as usize;
                        let wy = self.window[v];
                        for x in cx0..cx1 {
                            let u = (x - tx) as usize;
                            add(&mut line[(x - x0) as usize], f[v * n + u], wy * self.window[u]);
                        }
                    });
            }
        }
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
    fn tiled_fields_have_unit_variance_and_agree_across_windows() {
        let t = TiledField::new(16, |fy, fx| (-(fx * fx + fy * fy) * 400.0).exp());
        // The windows' squares sum to one across the two tiles covering each point.
        for u in 0..16 {
            let s = t.window[u].powi(2) + t.window[u + 16].powi(2);
            assert!((s - 1.0).abs() < 1e-6, "{u}: {s}");
        }
        let a = t.window(3, Stream::TextureTiles, [-40, 7], 100, 60);
        let b = t.window(3, Stream::TextureTiles, [-10, 20], 30, 30);
        // The same points from two windows: the same sums of the same tiles, to f32 rounding
        // of a different summation order (a few ulps of values of order 1).
        for r in 0..30 {
            for c in 0..30 {
                let (x, y) = (c - 10 + 40, r + 20 - 7);
                let (p, q) = (a[y as usize * 100 + x as usize], b[r as usize * 30 + c as usize]);
                assert!((p - q).norm() < 1e-5, "{r},{c}: {p} {q}");
            }
        }
        let big = t.window(5, Stream::TextureTiles, [0, 0], 400, 400);
        let n = big.len() as f64;
        let v = big.iter().map(|z| f64::from(z.re).powi(2)).sum::<f64>() / n;
        // About 160000 / (π·6²) ≈ 1400 independent patches (ℓ ≈ 6 px for this spectrum): a
        // relative standard deviation of the variance estimate near sqrt(2/1400) ≈ 0.04;
        // 0.15 is about four of them.
        assert!((v - 1.0).abs() < 0.15, "{v}");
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
