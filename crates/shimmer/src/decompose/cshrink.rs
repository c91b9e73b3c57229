//! The complex soft threshold of the paper (Section 3.1, after Gilles et al. 2018,
//! doi:10.1016/j.imavis.2018.01.004): `CShrink(z, t) = max(0, |z| − t) · e^{iθ}` for
//! `z = |z| e^{iθ}`, the proximal operator of `t·|z|` on ℂ (Donoho–Johnstone soft
//! thresholding, applied to the modulus so the phase, i.e. the flow's direction, is kept).
//!
//! On coefficients it acts on every band except the coarsest, which is kept as it is.

use rayon::prelude::*;

use super::Coefficients;
use crate::core::Complex;

/// Elements per parallel task (a fixed size, so results never depend on the thread count).
const CHUNK: usize = 1 << 14;

/// `CShrink(z, t) = max(0, |z| − t) · z / |z|`, and 0 for `|z| ≤ t` (so 0 at `z = 0`).
#[inline]
pub fn cshrink(z: Complex, t: f32) -> Complex {
    // |z|² against t² first: most coefficients fall below the threshold and need no root
    // (and libm's overflow-safe `hypot` behind `norm` is several times slower than `sqrt`).
    let m2 = z.norm_sqr();
    if m2 <= t * t {
        Complex::default()
    } else {
        let m = m2.sqrt();
        z * ((m - t) / m)
    }
}

/// What [`cshrink`] removes: `z − CShrink(z, t)`, that is `z` when `|z| ≤ t` and
/// `t · z / |z|` otherwise.
#[inline]
pub fn cshrink_residual(z: Complex, t: f32) -> Complex {
    let m2 = z.norm_sqr();
    if m2 <= t * t {
        z
    } else {
        z * (t / m2.sqrt())
    }
}

/// Which shrinkage a projection `P(x, t) = W*(S(W x))` applies to each band of
/// coefficients (the two steps of Algorithm 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shrink {
    /// `S = CShrink(·, t)`, the coarsest band kept: [`cshrink_coefficients`].
    Soft(f32),
    /// `S = id − CShrink(·, t)`, the coarsest band zeroed: [`cshrink_residual_coefficients`].
    Residual(f32),
}

impl Shrink {
    /// Applies the shrinkage to one band's coefficients (`coarsest`: whether it is the
    /// coarsest band), element by element, exactly as [`cshrink_coefficients`] and
    /// [`cshrink_residual_coefficients`] do to every band.
    pub fn apply_band(self, data: &mut [Complex], coarsest: bool) {
        match (self, coarsest) {
            (Shrink::Soft(_), true) => {}
            (Shrink::Residual(_), true) => data.fill(Complex::default()),
            (Shrink::Soft(t), false) => data
                .par_chunks_mut(CHUNK)
                .for_each(|ch| ch.iter_mut().for_each(|z| *z = cshrink(*z, t))),
            (Shrink::Residual(t), false) => data
                .par_chunks_mut(CHUNK)
                .for_each(|ch| ch.iter_mut().for_each(|z| *z = cshrink_residual(*z, t))),
        }
    }
}

/// Applies [`cshrink`] with threshold `t` to every band of `c` but the coarsest.
pub fn cshrink_coefficients(c: &mut Coefficients, t: f32) {
    for band in c.bands.iter_mut().filter(|b| !b.coarsest) {
        band.data
            .par_chunks_mut(CHUNK)
            .for_each(|ch| ch.iter_mut().for_each(|z| *z = cshrink(*z, t)));
    }
}

/// Replaces every coefficient of `c` by what [`cshrink_coefficients`] would remove: the
/// coarsest band becomes 0, every other coefficient `z − CShrink(z, t)`.
pub fn cshrink_residual_coefficients(c: &mut Coefficients, t: f32) {
    for band in c.bands.iter_mut() {
        if band.coarsest {
            band.data.fill(Complex::default());
        } else {
            band.data
                .par_chunks_mut(CHUNK)
                .for_each(|ch| ch.iter_mut().for_each(|z| *z = cshrink_residual(*z, t)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decompose::Band;

    #[test]
    fn cshrink_keeps_phase_and_zeroes_small_values() {
        // Exact cases: 3-4-5 triangles and powers of two are exact in f32.
        let z = Complex::new(3.0, 4.0);
        // 4/5 is not exact in binary: 1e-6 is a few ulps of 3.2.
        assert!((cshrink(z, 1.0) - Complex::new(2.4, 3.2)).norm() < 1e-6);
        assert_eq!(cshrink(z, 5.0), Complex::default());
        assert_eq!(cshrink(z, 6.0), Complex::default());
        assert_eq!(cshrink(Complex::default(), 0.0), Complex::default());
        assert_eq!(cshrink(Complex::new(-2.0, 0.0), 0.5), Complex::new(-1.5, 0.0));
        // Phase kept and modulus reduced by t for a spread of angles; 1e-6 relative is a
        // few f32 ulps of |z| ≈ 10.
        for k in 0..64 {
            let th = k as f32 * 0.1;
            let z = Complex::from_polar(10.0, th);
            let s = cshrink(z, 2.5);
            assert!((s.norm() - 7.5).abs() < 1e-5, "modulus at θ={th}");
            assert!((s.arg() - z.arg()).abs() < 1e-6 || s.norm() == 0.0, "phase at θ={th}");
            assert!((s + cshrink_residual(z, 2.5) - z).norm() < 1e-5, "split at θ={th}");
        }
    }

    #[test]
    fn coefficients_keep_the_coarsest_band() {
        let mk = |coarsest| Band {
            coarsest,
            scale: 0,
            direction: 0,
            data: vec![Complex::new(0.5, 0.0), Complex::new(0.0, 3.0)],
        };
        let mut c = Coefficients {
            bands: vec![mk(true), mk(false)],
        };
        let mut r = c.clone();
        cshrink_coefficients(&mut c, 1.0);
        assert_eq!(c.bands[0].data, mk(true).data);
        assert_eq!(c.bands[1].data, vec![Complex::default(), Complex::new(0.0, 2.0)]);
        cshrink_residual_coefficients(&mut r, 1.0);
        assert_eq!(r.bands[0].data, vec![Complex::default(); 2]);
        assert_eq!(r.bands[1].data, vec![Complex::new(0.5, 0.0), Complex::new(0.0, 1.0)]);
    }
}
