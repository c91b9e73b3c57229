//! Interpolation for the simulator: Keys' cubic convolution (a = −1/2; R. Keys, "Cubic
//! convolution interpolation for digital image processing", IEEE TASSP 29(6), 1981,
//! doi:10.1109/TASSP.1981.1163711) for images, and bilinear interpolation with linear
//! extrapolation for the smooth coordinate maps of the camera.
//!
//! Coordinates are `(x, y)` = (column, row) with pixel centres at whole numbers.

/// What an image holds outside its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Boundary {
    /// The nearest edge pixel.
    Clamp,
    /// The image mirrored about its edges (half-sample symmetric: `-1 → 0`, `n → n - 1`).
    Reflect,
}

impl Boundary {
    #[inline]
    fn index(self, i: i64, n: usize) -> usize {
        let n = n as i64;
        match self {
            Boundary::Clamp => i.clamp(0, n - 1) as usize,
            Boundary::Reflect => {
                let m = i.rem_euclid(2 * n);
                (if m < n { m } else { 2 * n - 1 - m }) as usize
            }
        }
    }
}

/// Keys' cubic weights for the taps at offsets −1, 0, 1, 2 of a fraction `t` in `[0, 1)`.
#[inline]
pub(crate) fn keys_weights(t: f32) -> [f32; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// A borrowed row-major `rows × cols` image of `f32` samples.
#[derive(Clone, Copy)]
pub(crate) struct Plane<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
}

impl<'a> Plane<'a> {
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        assert_eq!(data.len(), rows * cols, "plane size");
        Plane { data, rows, cols }
    }

    /// The bicubic value at `(x, y)`.
    #[inline]
    pub fn bicubic(&self, x: f64, y: f64, boundary: Boundary) -> f32 {
        let (ix, iy) = (floor_i64(x), floor_i64(y));
        let wx = keys_weights((x - ix as f64) as f32);
        let wy = keys_weights((y - iy as f64) as f32);
        let inside = ix >= 1 && iy >= 1 && ix + 2 < self.cols as i64 && iy + 2 < self.rows as i64;
        let mut acc = 0.0f32;
        if inside {
            let base = (iy - 1) as usize * self.cols + (ix - 1) as usize;
            for (j, wyj) in wy.iter().enumerate() {
                let row = &self.data[base + j * self.cols..base + j * self.cols + 4];
                let s = row[0] * wx[0] + row[1] * wx[1] + row[2] * wx[2] + row[3] * wx[3];
                acc += wyj * s;
            }
        } else {
            for (j, wyj) in wy.iter().enumerate() {
                let r = boundary.index(iy - 1 + j as i64, self.rows);
                let row = &self.data[r * self.cols..(r + 1) * self.cols];
                let mut s = 0.0f32;
                for (i, wxi) in wx.iter().enumerate() {
                    s += wxi * row[boundary.index(ix - 1 + i as i64, self.cols)];
                }
                acc += wyj * s;
            }
        }
        acc
    }
}

/// `floor(x)` as an integer, without a libm call (x86-64's baseline has no rounding
/// instruction); exact for `|x| < 2⁶³`.
#[inline]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x {
        i - 1
    } else {
        i
    }
}

/// Bilinear interpolation of two row-major `rows × cols` grids of `f64` at `(x, y)`,
/// extended linearly beyond the grid (the edge cell's bilinear function continued), which is
/// exact for affine data and close for the nearly affine coordinate maps it serves.
///
/// # Panics
/// If the grids are smaller than 2 × 2 or of another size.
#[inline]
pub(crate) fn bilinear_extrapolated2(a: &[f64], b: &[f64], rows: usize, cols: usize, x: f64, y: f64) -> (f64, f64) {
    assert!(
        rows >= 2 && cols >= 2 && a.len() == rows * cols && b.len() == rows * cols,
        "grid size"
    );
    let ix = floor_i64(x).clamp(0, cols as i64 - 2) as usize;
    let iy = floor_i64(y).clamp(0, rows as i64 - 2) as usize;
    let tx = x - ix as f64;
    let ty = y - iy as f64;
    let i = iy * cols + ix;
    let lerp = |d: &[f64]| {
        let top = d[i] + tx * (d[i + 1] - d[i]);
        let bottom = d[i + cols] + tx * (d[i + cols + 1] - d[i + cols]);
        top + ty * (bottom - top)
    };
    (lerp(a), lerp(b))
}

/// Two `rows × cols` row-major planes filled pixel by pixel, rows in parallel: `f(row, col)`
/// gives the pixel's value in each (a flow's `u` and `v`).
pub(crate) fn fill_pair(
    rows: usize,
    cols: usize,
    f: impl Fn(usize, usize) -> (f32, f32) + Sync,
) -> (Vec<f32>, Vec<f32>) {
    use rayon::prelude::*;
    let mut u = vec![0.0f32; rows * cols];
    let mut v = vec![0.0f32; rows * cols];
    u.par_chunks_mut(cols)
        .zip(v.par_chunks_mut(cols))
        .enumerate()
        .for_each(|(r, (lu, lv))| {
            for c in 0..cols {
                (lu[c], lv[c]) = f(r, c);
            }
        });
    (u, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bicubic_reproduces_samples_and_quadratics() {
        let (rows, cols) = (6, 7);
        // Keys' kernel (a = -1/2) reproduces polynomials up to degree 2 exactly.
        let f = |x: f64, y: f64| (0.5 * x * x - 1.5 * x * y + 2.0 * y + 3.0) as f32;
        let data: Vec<f32> = (0..rows * cols)
            .map(|i| f((i % cols) as f64, (i / cols) as f64))
            .collect();
        let p = Plane::new(&data, rows, cols);
        for &(x, y) in &[(2.0, 3.0), (2.25, 2.5), (3.7, 1.1), (1.0, 2.999)] {
            // f32 sums of 16 terms of size ≤ ~40: a few ulps of 40.
            assert!((p.bicubic(x, y, Boundary::Clamp) - f(x, y)).abs() < 1e-4, "{x} {y}");
        }
        // Whole-number positions return the samples, also at the border.
        assert_eq!(p.bicubic(0.0, 0.0, Boundary::Reflect), data[0]);
        assert_eq!(p.bicubic(6.0, 5.0, Boundary::Clamp), data[rows * cols - 1]);
    }

    #[test]
    fn reflect_and_clamp_indices() {
        let b = Boundary::Reflect;
        let got: Vec<usize> = (-3..7).map(|i| b.index(i, 3)).collect();
        assert_eq!(got, vec![2, 1, 0, 0, 1, 2, 2, 1, 0, 0]);
        assert_eq!(Boundary::Clamp.index(-5, 3), 0);
        assert_eq!(Boundary::Clamp.index(9, 3), 2);
    }

    #[test]
    fn bilinear_extrapolates_affine_data_exactly() {
        let (rows, cols) = (4, 5);
        let f = |x: f64, y: f64| 2.0 * x - 0.5 * y + 1.0;
        let data: Vec<f64> = (0..rows * cols)
            .map(|i| f((i % cols) as f64, (i / cols) as f64))
            .collect();
        let twice: Vec<f64> = data.iter().map(|v| 2.0 * v).collect();
        for &(x, y) in &[(1.5, 1.5), (-2.0, 0.5), (7.25, -3.0), (4.0, 3.0)] {
            // Affine data: exact up to f64 rounding of values ≤ 20.
            let (a, b) = bilinear_extrapolated2(&data, &twice, rows, cols, x, y);
            assert!((a - f(x, y)).abs() < 1e-12 && (b - 2.0 * f(x, y)).abs() < 1e-12);
        }
        for x in [-2.5, -2.0, -0.1, 0.0, 0.7, 3.0] {
            assert_eq!(floor_i64(x), x.floor() as i64);
        }
    }
}
