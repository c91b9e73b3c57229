//! Orthonormal wavelet filters: Haar, Daubechies `db2`, `db4`, `db6` and Symlet `sym4`.
//!
//! The scaling (low-pass reconstruction) coefficients `h` are Daubechies' (I. Daubechies,
//! "Ten Lectures on Wavelets", SIAM 1992, Table 6.1 for `dbN`, Section 8.1 for the least
//! asymmetric `symN`), normalised so that `Σ h = √2`, with the values and ordering PyWavelets
//! 1.8 uses for its `rec_lo` filters. The wavelet (high-pass) filter is the quadrature
//! mirror `g[k] = (−1)^k · h[L − 1 − k]` (PyWavelets' `rec_hi`).

use serde::{Deserialize, Serialize};

/// An orthonormal wavelet family member.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wavelet {
    /// Haar (`db1`), 2 taps.
    Haar,
    /// Daubechies with 2 vanishing moments, 4 taps.
    Db2,
    /// Daubechies with 4 vanishing moments, 8 taps.
    Db4,
    /// Daubechies with 6 vanishing moments, 12 taps: the authors' choice (the default).
    #[default]
    Db6,
    /// Symlet (least asymmetric Daubechies) with 4 vanishing moments, 8 taps.
    Sym4,
}

const HAAR: [f64; 2] = [std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2];

const DB2: [f64; 4] = [
    0.48296291314453416,
    0.8365163037378079,
    0.2241438680420134,
    -0.12940952255126037,
];

const DB4: [f64; 8] = [
    0.2303778133088965,
    0.7148465705529157,
    0.6308807679298589,
    -0.027983769416859854,
    -0.18703481171909309,
    0.030841381835560764,
    0.0328830116668852,
    -0.010597401785069032,
];

const DB6: [f64; 12] = [
    0.11154074335010947,
    0.49462389039845306,
    0.7511339080210954,
    0.31525035170919763,
    -0.22626469396543983,
    -0.12976686756726194,
    0.09750160558732304,
    0.027522865530305727,
    -0.03158203931748603,
    0.0005538422011614961,
    0.004777257510945511,
    -0.0010773010853084796,
];

const SYM4: [f64; 8] = [
    0.0322231006040427,
    -0.012603967262037833,
    -0.09921954357684722,
    0.29785779560527736,
    0.8037387518059161,
    0.49761866763201545,
    -0.02963552764599851,
    -0.07576571478927333,
];

impl Wavelet {
    /// Every supported wavelet.
    pub const ALL: [Wavelet; 5] = [Wavelet::Haar, Wavelet::Db2, Wavelet::Db4, Wavelet::Db6, Wavelet::Sym4];

    /// The scaling filter `h` (PyWavelets' `rec_lo`), `Σ h = √2`, `Σ h² = 1`.
    pub fn scaling_filter(self) -> &'static [f64] {
        match self {
            Wavelet::Haar => &HAAR,
            Wavelet::Db2 => &DB2,
            Wavelet::Db4 => &DB4,
            Wavelet::Db6 => &DB6,
            Wavelet::Sym4 => &SYM4,
        }
    }

    /// The wavelet filter `g[k] = (−1)^k · h[L − 1 − k]` (PyWavelets' `rec_hi`).
    pub fn wavelet_filter(self) -> Vec<f64> {
        let h = self.scaling_filter();
        let l = h.len();
        (0..l)
            .map(|k| if k % 2 == 0 { h[l - 1 - k] } else { -h[l - 1 - k] })
            .collect()
    }

    /// Number of taps `L`.
    pub fn taps(self) -> usize {
        self.scaling_filter().len()
    }

    /// The short name (`"db6"`, `"haar"`, …), as PyWavelets and the command line spell it.
    pub fn name(self) -> &'static str {
        match self {
            Wavelet::Haar => "haar",
            Wavelet::Db2 => "db2",
            Wavelet::Db4 => "db4",
            Wavelet::Db6 => "db6",
            Wavelet::Sym4 => "sym4",
        }
    }

    /// The deepest level a signal of `n` samples supports with this filter, PyWavelets'
    /// `dwt_max_level`: `⌊log2(n / (L − 1))⌋` (0 when `n < L − 1`; Haar: `⌊log2 n⌋`).
    pub fn max_level(self, n: usize) -> usize {
        let l = self.taps();
        if n < l - 1 || n == 0 {
            return 0;
        }
        let ratio = n / (l - 1);
        // ⌊log2(n/(L−1))⌋ for real division equals ⌊log2(⌊n/(L−1)⌋)⌋.
        (usize::BITS - 1 - ratio.leading_zeros()) as usize
    }
}

impl Wavelet {
    /// `levels` capped at the deepest level every axis supports ([`Wavelet::max_level`]), for
    /// the plan of `transform`; `axes` are `(name, samples)`.
    ///
    /// # Errors
    /// [`Error::TooShort`](crate::decompose::Error::TooShort) naming the first axis that
    /// cannot take one level, with `hint` for the user.
    pub(crate) fn capped_levels(
        self,
        levels: usize,
        axes: &[(&'static str, usize)],
        transform: &'static str,
        hint: &'static str,
    ) -> crate::decompose::Result<usize> {
        let mut levels = levels;
        for &(axis, n) in axes {
            let max = self.max_level(n);
            if max == 0 {
                return Err(crate::decompose::Error::TooShort {
                    transform,
                    axis,
                    len: n,
                    wavelet: self.name(),
                    needed: 2 * (self.taps() - 1),
                    hint,
                });
            }
            levels = levels.min(max);
        }
        Ok(levels)
    }
}

impl std::fmt::Display for Wavelet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A wavelet's analysis pair in `f32`, with PyWavelets' periodisation alignment.
///
/// Analysis of an even-length periodic signal `x` of `n` samples:
/// `a[j] = Σ_k h[k] · x[(2j + k + shift) mod n]`, `d[j] = Σ_k g[k] · x[(2j + k + shift) mod n]`,
/// `shift = 1 − L/2`. This is PyWavelets' `mode="periodization"` (its `dec_lo` is `h`
/// reversed and it reads `x[F/2 + 2j − i]`). Synthesis is the transpose.
#[derive(Debug, Clone)]
pub(crate) struct FilterPair {
    pub h: Vec<f32>,
    pub g: Vec<f32>,
    pub shift: isize,
}

impl FilterPair {
    pub fn new(w: Wavelet) -> Self {
        let h: Vec<f32> = w.scaling_filter().iter().map(|&x| x as f32).collect();
        let g: Vec<f32> = w.wavelet_filter().iter().map(|&x| x as f32).collect();
        let shift = 1 - (h.len() / 2) as isize;
        FilterPair { h, g, shift }
    }

    pub fn len(&self) -> usize {
        self.h.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The orthonormality conditions of a compactly supported orthonormal wavelet
    /// (Daubechies 1992, eq. 6.1.x): `Σ h[k] h[k + 2m] = δ_m`, `Σ h = √2`, and `p` vanishing
    /// moments `Σ (−1)^k k^q h[k] = 0` for `q < p`. Typing errors in the tables would break
    /// them far above 1e-12; the stored values have 16–17 significant digits.
    #[test]
    fn filters_are_orthonormal_with_their_vanishing_moments() {
        for w in Wavelet::ALL {
            let h = w.scaling_filter();
            let l = h.len();
            let sum: f64 = h.iter().sum();
            assert!((sum - 2f64.sqrt()).abs() < 1e-12, "{w}: Σh = {sum}");
            for m in 0..l / 2 {
                let c: f64 = (0..l - 2 * m).map(|k| h[k] * h[k + 2 * m]).sum();
                let want = if m == 0 { 1.0 } else { 0.0 };
                assert!((c - want).abs() < 1e-12, "{w}: shift {m}: {c}");
            }
            let moments = l / 2;
            for q in 0..moments {
                let g = w.wavelet_filter();
                let mom: f64 = g
                    .iter()
                    .enumerate()
                    .map(|(k, &gk)| gk * (k as f64).powi(q as i32))
                    .sum();
                // k^q grows to 11^5 ≈ 1.6e5 for db6: relative tolerance on that scale.
                let scale = ((l - 1) as f64).powi(q as i32);
                assert!(mom.abs() < 1e-10 * scale.max(1.0), "{w}: moment {q} = {mom}");
            }
        }
    }

    #[test]
    fn max_level_matches_pywavelets() {
        // pywt.dwt_max_level(n, filter_len) for a few cases.
        assert_eq!(Wavelet::Db6.max_level(512), 5);
        assert_eq!(Wavelet::Db6.max_level(128), 3);
        assert_eq!(Wavelet::Db6.max_level(21), 0);
        assert_eq!(Wavelet::Db6.max_level(22), 1);
        assert_eq!(Wavelet::Haar.max_level(8), 3);
        assert_eq!(Wavelet::Db2.max_level(5), 0);
        assert_eq!(Wavelet::Db2.max_level(6), 1);
    }
}
