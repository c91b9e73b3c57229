//! A causal cartoon + texture decomposition for streams (issue 16): each new field costs one
//! 2-D wavelet transform, a temporal update over the last fields' coefficients and one
//! inverse, never a new 3-D transform of a window.
//!
//! The frame is the paper's future-work layout ([`super::Wavelet2d1d`]: a 2-D DWT in space ⊗
//! a 1-D DWT in time) restricted to a sliding window of the last `N = 2^L` fields
//! ([`CausalParams::history`]), with the Haar wavelet along time. Haar is the one orthonormal
//! wavelet whose atoms do not wrap around a window of `2^L` samples, so the newest field
//! depends on the `N` fields up to it and on nothing later: the decomposition adds no delay.
//!
//! Algorithm 2 runs on coefficients, where it is elementwise for an orthonormal frame
//! (`super::besov`, "Two loops, one result"). Only the `L + 1` temporal coefficients whose
//! Haar atoms cover the newest field matter for it (the approximation of the whole window
//! and one detail per level); with `s_l` the sum of the last `2^l` fields' spatial
//! coefficients,
//!
//! ```text
//! a   = s_L / 2^{L/2}                 (the window's temporal approximation)
//! d_l = (2 s_{l−1} − s_l) / 2^{l/2}   (level l's detail at the newest field), l = 1 … L
//! x   = a / 2^{L/2} + Σ_l d_l / 2^{l/2}
//! ```
//!
//! so each field's cartoon is: its 2-D DWT (kept for the next `N − 1` fields), these sums,
//! the iterations of Algorithm 2 on each of the `L + 1` coefficients (the coarsest band, kept,
//! is the spatial approximation's temporal approximation), the sum back to one plane and one
//! inverse 2-D DWT. The result is exactly the newest field of [`super::decompose_volume`] run
//! with `wavelet2d1d` (Haar in time) on those `N` fields (tested), except for two choices:
//!
//! - **Normalisation**: the scale `max − min` is that of the window's `N` fields, not of a
//!   whole clip (a stream has no whole clip).
//! - **Iterations**: always [`DecomposeParams::max_iterations`]: the stopping test of
//!   Algorithm 2 is a norm over the whole volume, which a field at a time does not have.
//!
//! Before `N` fields have arrived, the window's missing fields are taken as copies of the
//! first one (so a still start has no temporal detail). `N = 1` is the 2-D decomposition of
//! each field on its own.

use std::collections::VecDeque;

use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::besov::{iterate, DecomposeParams};
use super::error::{Error, Result};
use super::wavelet::filters::FilterPair;
use super::wavelet::frame::{analysis_multilevel, synthesis_multilevel, FrameScratch};
use super::wavelet::slots::padded_len;
use super::wavelet::Wavelet;
use crate::core::Complex;

/// Largest [`CausalParams::history`]: 64 fields (6 temporal levels).
pub const MAX_HISTORY: usize = 64;

/// Spatial coefficients per parallel task (fixed, so results never depend on the threads).
const CHUNK: usize = 1 << 13;

/// Parameters of [`CausalDecomposer`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CausalParams {
    /// The spatial wavelet. Default `db6` (the authors' choice, as for the other frames).
    pub wavelet: Wavelet,
    /// The largest number of spatial levels (≥ 1); the plan uses
    /// `min(levels, max level of min(H, W))`, as [`super::Wavelet2d1d`]. Default 3.
    pub spatial_levels: usize,
    /// `N`: fields in the temporal window, the newest included; a power of two from 1 (no
    /// temporal transform) to [`MAX_HISTORY`]. Default 8 (measured on the tune split:
    /// `docs/choices.md`, "A causal decomposition").
    pub history: usize,
}

impl Default for CausalParams {
    fn default() -> Self {
        CausalParams {
            wavelet: Wavelet::Db6,
            spatial_levels: 3,
            history: 8,
        }
    }
}

/// The decomposition of one field: its cartoon `u` and, when asked for, its texture `v`.
#[derive(Debug, Clone, PartialEq)]
pub struct CausalField {
    /// `u`, in the input's units.
    pub cartoon: Array2<Complex>,
    /// `v`, in the input's units (`None` unless asked for).
    pub texture: Option<Array2<Complex>>,
}

/// The causal decomposition of a stream of `H × W` fields (module docs).
#[derive(Debug, Clone)]
pub struct CausalDecomposer {
    params: CausalParams,
    decompose: DecomposeParams,
    shape: (usize, usize),
    /// The padded plane the 2-D DWT works on.
    padded: (usize, usize),
    levels: usize,
    temporal_levels: usize,
    fp: FilterPair,
    /// The last fields' spatial coefficients (padded Mallat layout) and their ranges
    /// `(min, max)` over both components, oldest first, at most `N`.
    history: VecDeque<(Vec<Complex>, (f32, f32))>,
    /// Fields pushed so far.
    pushed: usize,
}

impl CausalParams {
    /// Checks the levels and the history.
    ///
    /// # Errors
    /// [`Error::BadParameter`] naming the first parameter out of range.
    pub fn validate(&self) -> Result<()> {
        if self.spatial_levels == 0 {
            return Err(Error::BadParameter {
                name: "spatial_levels",
                value: "0".into(),
                reason: "the causal decomposition needs at least 1 spatial level",
            });
        }
        if !self.history.is_power_of_two() || self.history > MAX_HISTORY {
            return Err(Error::BadParameter {
                name: "history",
                value: self.history.to_string(),
                reason: "must be a power of two from 1 to 64 (fields)",
            });
        }
        Ok(())
    }
}

impl CausalDecomposer {
    /// Plans the decomposition of `H × W` fields.
    ///
    /// # Errors
    /// [`Error::BadParameter`] for parameters out of range (Algorithm 2's included),
    /// [`Error::EmptyVolume`], [`Error::TooShort`] when a frame axis cannot take one level.
    pub fn new(params: CausalParams, decompose: &DecomposeParams, (h, w): (usize, usize)) -> Result<Self> {
        decompose.validate()?;
        params.validate()?;
        if h == 0 || w == 0 {
            return Err(Error::EmptyVolume { t: 1, h, w });
        }
        let wv = params.wavelet;
        let levels = wv.capped_levels(
            params.spatial_levels,
            &[("row", h), ("column", w)],
            "causal",
            "; use a shorter wavelet ([decompose.causal] wavelet = \"haar\" or \"db2\")",
        )?;
        Ok(CausalDecomposer {
            params,
            decompose: *decompose,
            shape: (h, w),
            padded: (padded_len(h, levels), padded_len(w, levels)),
            levels,
            temporal_levels: params.history.trailing_zeros() as usize,
            fp: FilterPair::new(wv),
            history: VecDeque::new(),
            pushed: 0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &CausalParams {
        &self.params
    }

    /// The field shape `(H, W)` planned for.
    pub fn shape(&self) -> (usize, usize) {
        self.shape
    }

    /// The spatial levels in use.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// Fields pushed so far.
    pub fn pushed(&self) -> usize {
        self.pushed
    }

    /// Planes of `H × W` (padded) held between pushes: at most `N`.
    pub fn planes_held(&self) -> usize {
        self.history.len()
    }

    /// Decomposes the next fields, in order; each result depends on its field and the
    /// `N − 1` before it only. The 2-D transforms of a batch run in parallel.
    ///
    /// # Errors
    /// [`Error::ShapeMismatch`] for a field of another shape, [`Error::NonFinite`] (its
    /// `frame` is the field's index in the stream) for a NaN or infinite sample.
    pub fn push(&mut self, fields: &[ArrayView2<'_, Complex>], texture: bool) -> Result<Vec<CausalField>> {
        let (h, w) = self.shape;
        for f in fields {
            if f.dim() != (h, w) {
                return Err(Error::ShapeMismatch {
                    expected: (1, h, w),
                    found: (1, f.nrows(), f.ncols()),
                });
            }
        }
        let first = self.pushed;
        let forward: Vec<(Vec<Complex>, (f32, f32))> = fields
            .par_iter()
            .enumerate()
            .map(|(k, f)| self.forward(f, first + k))
            .collect::<Result<_>>()?;
        let mut planes = Vec::with_capacity(fields.len());
        for entry in forward {
            self.history.push_back(entry);
            if self.history.len() > self.params.history {
                self.history.pop_front();
            }
            self.pushed += 1;
            planes.push(self.newest(texture));
        }
        Ok(planes
            .into_par_iter()
            .map(|(u, v)| CausalField {
                cartoon: self.inverse(u),
                texture: v.map(|v| self.inverse(v)),
            })
            .collect())
    }

    /// One field's range (checking every sample is finite) and its 2-D DWT.
    fn forward(&self, f: &ArrayView2<'_, Complex>, index: usize) -> Result<(Vec<Complex>, (f32, f32))> {
        let (h, w) = self.shape;
        let (ph, pw) = self.padded;
        let mut s = FrameScratch::default();
        let frame = s.zeroed_frame(ph * pw);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for (r, row) in f.rows().into_iter().enumerate() {
            for (c, z) in row.iter().enumerate() {
                if !(z.re.is_finite() && z.im.is_finite()) {
                    return Err(Error::NonFinite {
                        frame: index,
                        row: r,
                        col: c,
                    });
                }
                lo = lo.min(z.re).min(z.im);
                hi = hi.max(z.re).max(z.im);
                frame[r * pw + c] = *z;
            }
        }
        debug_assert_eq!((f.nrows(), f.ncols()), (h, w));
        analysis_multilevel(&self.fp, &mut s, ph, pw, self.levels);
        Ok((s.frame, (lo, hi)))
    }

    /// The newest field's cartoon coefficients (and texture's).
    fn newest(&self, texture: bool) -> (Vec<Complex>, Option<Vec<Complex>>) {
        let n = self.params.history;
        let lt = self.temporal_levels;
        let held = self.history.len();
        // Slot j of the window (0 oldest, n − 1 the newest field); slots before the first
        // field pushed repeat it.
        let slot = |j: usize| &self.history[(j + held).saturating_sub(n)].0;
        let (lo, hi) = self
            .history
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (_, (a, b))| {
                (lo.min(*a), hi.max(*b))
            });
        let scale = if hi > lo { hi - lo } else { 1.0 };
        let (t_mu, t_lambda) = (2.0 * self.decompose.mu * scale, 2.0 * self.decompose.lambda * scale);
        let iterations = self.decompose.max_iterations;
        // The fields each level's sum adds: slots n − 2^l … n − 2^{l−1} − 1.
        let blocks: Vec<Vec<&Vec<Complex>>> = (1..=lt)
            .map(|l| (n - (1 << l)..n - (1 << (l - 1))).map(slot).collect())
            .collect();
        let newest = slot(n - 1);
        // Per level: 2^{−l/2}, the weight of its atoms at the newest field.
        let weight: Vec<f32> = (0..=lt).map(|l| 0.5f32.powf(l as f32 / 2.0)).collect();
        let (ph, pw) = self.padded;
        let (ah, aw) = (ph >> self.levels, pw >> self.levels);
        let len = ph * pw;
        let mut u = vec![Complex::default(); len];
        let mut v = texture.then(|| vec![Complex::default(); len]);
        let run = |start: usize, uc: &mut [Complex], mut vc: Option<&mut [Complex]>| {
            let mut coef = [Complex::default(); 1 + 6];
            for (k, out) in uc.iter_mut().enumerate() {
                let p = start + k;
                let spatial_approx = p / pw < ah && p % pw < aw;
                // s_0, then s_l: coef[l] holds d_l, coef[0] the approximation.
                let mut prev = newest[p];
                for l in 1..=lt {
                    let s = blocks[l - 1].iter().fold(prev, |acc, x| acc + x[p]);
                    coef[l] = (prev * 2.0 - s) * weight[l];
                    prev = s;
                }
                coef[0] = prev * weight[lt];
                let (mut xu, mut xv) = (Complex::default(), Complex::default());
                for (l, &z) in coef[..=lt].iter().enumerate() {
                    let coarsest = l == 0 && spatial_approx;
                    // Most coefficients fall below the texture's threshold: Algorithm 2 then
                    // puts them wholly in the texture at its first iteration and stays there
                    // (what `iterate` returns, without its loop).
                    let (cu, cv) = if !coarsest && z.norm_sqr() <= t_mu * t_mu {
                        (Complex::default(), z)
                    } else {
                        iterate(z, coarsest, iterations, t_mu, t_lambda, |_, _, _| {})
                    };
                    let wgt = if l == 0 { weight[lt] } else { weight[l] };
                    xu += cu * wgt;
                    xv += cv * wgt;
                }
                *out = xu;
                if let Some(vc) = vc.as_deref_mut() {
                    vc[k] = xv;
                }
            }
        };
        match v.as_mut() {
            Some(v) => u
                .par_chunks_mut(CHUNK)
                .zip(v.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(i, (uc, vc))| run(i * CHUNK, uc, Some(vc))),
            None => u
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(i, uc)| run(i * CHUNK, uc, None)),
        }
        (u, v)
    }

    /// The inverse 2-D DWT of a plane of coefficients, cropped to the field.
    fn inverse(&self, coefficients: Vec<Complex>) -> Array2<Complex> {
        let (h, w) = self.shape;
        let (ph, pw) = self.padded;
        let mut s = FrameScratch::default();
        s.frame = coefficients;
        synthesis_multilevel(&self.fp, &mut s, ph, pw, self.levels);
        Array2::from_shape_fn((h, w), |(r, c)| s.frame[r * pw + c])
    }
}

/// The causal decomposition of a whole volume, field by field in order (what a stream
/// computes, for `shimmer decompose` and tests): field `t` of the result depends on fields
/// `t − N + 1 … t` only. `scale` in the result is 1: each window has its own (module docs).
///
/// # Errors
/// As [`CausalDecomposer::new`] and [`CausalDecomposer::push`].
pub fn decompose_causal(
    f: &crate::core::FlowVolume,
    params: CausalParams,
    decompose: &DecomposeParams,
) -> Result<super::Decomposition> {
    let (t, h, w) = f.dim();
    if t == 0 {
        return Err(Error::EmptyVolume { t, h, w });
    }
    let mut d = CausalDecomposer::new(params, decompose, (h, w))?;
    let mut cartoon = ndarray::Array3::zeros((t, h, w));
    let mut texture = ndarray::Array3::zeros((t, h, w));
    let batch = 2 * rayon::current_num_threads().max(1);
    let planes: Vec<ArrayView2<'_, Complex>> = f.as_complex().outer_iter().collect();
    for (k, chunk) in planes.chunks(batch).enumerate() {
        for (j, field) in d.push(chunk, true)?.into_iter().enumerate() {
            let i = k * batch + j;
            cartoon.index_axis_mut(ndarray::Axis(0), i).assign(&field.cartoon);
            texture
                .index_axis_mut(ndarray::Axis(0), i)
                .assign(&field.texture.expect("asked for"));
        }
    }
    Ok(super::Decomposition {
        cartoon: crate::core::FlowVolume::from_complex(cartoon),
        texture: crate::core::FlowVolume::from_complex(texture),
        iterations: decompose.max_iterations,
        changes: Vec::new(),
        scale: 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::FlowVolume;
    use crate::decompose::{decompose_volume, TransformKind, Wavelet2d1dParams};
    use ndarray::{s, Array3};

    /// A deterministic volume: a blob moving over a rough background, with both components.
    fn volume(t: usize, h: usize, w: usize, seed: usize) -> Array3<Complex> {
        Array3::from_shape_fn((t, h, w), |(i, r, c)| {
            let noise = ((i * 131 + r * 31 + c * 17 + seed * 7) % 23) as f32 / 23.0 - 0.5;
            let (cx, cy) = (10.0 + 2.0 * i as f32, 14.0);
            let inside = (c as f32 - cx).hypot(r as f32 - cy) < 6.0;
            Complex::new(
                noise + if inside { 3.0 } else { 0.0 },
                0.3 * noise + if inside { 1.0 } else { 0.0 },
            )
        })
    }

    fn exact() -> DecomposeParams {
        // Tolerance 0: Algorithm 2 on the window then runs every iteration, as the causal
        // loop does.
        DecomposeParams {
            tolerance: 0.0,
            ..DecomposeParams::default()
        }
    }

    /// The largest difference between two planes over the largest modulus of `b`.
    fn relative(a: &Array2<Complex>, b: ArrayView2<'_, Complex>) -> f32 {
        let peak = b.iter().map(|z| z.norm()).fold(0.0, f32::max);
        ndarray::Zip::from(a).and(b).fold(0f32, |m, x, y| m.max((x - y).norm())) / peak
    }

    /// The causal result of every field of `vol`, pushed in batches of `batch`.
    fn causal(vol: &Array3<Complex>, params: CausalParams, batch: usize) -> Vec<CausalField> {
        let (_, h, w) = vol.dim();
        let mut d = CausalDecomposer::new(params, &exact(), (h, w)).unwrap();
        let planes: Vec<_> = vol.outer_iter().collect();
        planes.chunks(batch).flat_map(|c| d.push(c, true).unwrap()).collect()
    }

    #[test]
    fn the_newest_field_is_the_window_decomposition_of_wavelet2d1d_with_haar_in_time() {
        // 30 × 40 with 2 levels: 30 is not a multiple of 4, so the padding is cropped as
        // decompose_volume crops it.
        let (h, w) = (30, 40);
        let vol = volume(12, h, w, 1);
        let params = CausalParams {
            wavelet: Wavelet::Db2,
            spatial_levels: 2,
            history: 8,
        };
        let kind = TransformKind::Wavelet2d1d(Wavelet2d1dParams {
            wavelet: Wavelet::Haar,
            spatial_levels: 2,
            temporal_levels: 3,
        });
        // Wavelet2d1d uses one wavelet on every axis, so the reference needs Haar in space
        // too; another spatial wavelet is compared in the one-field test below.
        let haar = CausalParams {
            wavelet: Wavelet::Haar,
            ..params
        };
        let got_haar = causal(&vol, haar, 3);
        for t in [3usize, 7, 11] {
            // The window of field t: the 8 fields up to it, the first field repeated before
            // the stream's start.
            let window = Array3::from_shape_fn((8, h, w), |(j, r, c)| vol[((t + j + 1).saturating_sub(8), r, c)]);
            let d = decompose_volume(
                FlowVolume::from_complex(window),
                &kind,
                &exact(),
                &crate::core::NoProgress,
            )
            .unwrap();
            // The normalisation of the window is the same (its range); the sums run in
            // another order in f32, so the two agree to rounding: 1e-5 of the peak is about
            // a hundred ulps of it, far below the threshold steps (2λ of the range).
            let u = d.cartoon.as_complex().slice(s![7, .., ..]).to_owned();
            let v = d.texture.as_complex().slice(s![7, .., ..]).to_owned();
            assert!(relative(&got_haar[t].cartoon, u.view()) < 1e-5, "cartoon of field {t}");
            assert!(
                relative(got_haar[t].texture.as_ref().unwrap(), v.view()) < 1e-5,
                "texture of field {t}"
            );
        }
    }

    #[test]
    fn a_field_depends_on_its_window_only_and_batches_change_nothing() {
        let (h, w) = (24, 32);
        let vol = volume(20, h, w, 2);
        let params = CausalParams {
            wavelet: Wavelet::Db2,
            spatial_levels: 2,
            history: 4,
        };
        let one = causal(&vol, params, 1);
        let all = causal(&vol, params, 20);
        assert_eq!(one, all);
        // Changing field 9 changes fields 9 … 12 (the windows that hold it) and no other.
        let mut other = vol.clone();
        other
            .slice_mut(s![9, .., ..])
            .mapv_inplace(|z| z * 3.0 + Complex::new(1.0, 0.0));
        let changed = causal(&other, params, 5);
        for t in 0..20 {
            let same = changed[t] == one[t];
            assert_eq!(same, !(9..13).contains(&t), "field {t}");
        }
    }

    #[test]
    fn one_field_of_history_is_the_2d_decomposition_of_each_field() {
        // db2 in space (the spatial transform is not Haar here), 30 × 40 padded to 32 × 40.
        let (h, w) = (30, 40);
        let vol = volume(3, h, w, 3);
        let params = CausalParams {
            wavelet: Wavelet::Db2,
            spatial_levels: 2,
            history: 1,
        };
        let got = causal(&vol, params, 2);
        let kind = TransformKind::Wavelet2d1d(Wavelet2d1dParams {
            wavelet: Wavelet::Db2,
            spatial_levels: 2,
            temporal_levels: 0,
        });
        for (t, g) in got.iter().enumerate() {
            let one = vol.slice(s![t..t + 1, .., ..]).to_owned();
            let d = decompose_volume(FlowVolume::from_complex(one), &kind, &exact(), &crate::core::NoProgress).unwrap();
            // Rounding only, as above.
            assert!(relative(&g.cartoon, d.cartoon.as_complex().slice(s![0, .., ..])) < 1e-5);
        }
    }

    #[test]
    fn bad_parameters_and_fields_are_errors() {
        let p = DecomposeParams::default();
        for history in [0, 3, 128] {
            let params = CausalParams {
                history,
                ..CausalParams::default()
            };
            let e = CausalDecomposer::new(params, &p, (64, 64)).unwrap_err();
            assert!(e.to_string().contains("history"), "{e}");
        }
        let e = CausalDecomposer::new(CausalParams::default(), &p, (64, 8)).unwrap_err();
        assert!(matches!(e, Error::TooShort { axis: "column", .. }), "{e}");
        let mut d = CausalDecomposer::new(CausalParams::default(), &p, (64, 64)).unwrap();
        let mut f = Array2::from_elem((64, 64), Complex::new(0.5, 0.0));
        assert!(matches!(
            d.push(&[f.view(), Array2::zeros((64, 60)).view()], false),
            Err(Error::ShapeMismatch { .. })
        ));
        f[(5, 7)] = Complex::new(f32::NAN, 0.0);
        let e = d.push(&[Array2::zeros((64, 64)).view(), f.view()], false).unwrap_err();
        assert_eq!(
            e,
            Error::NonFinite {
                frame: 1,
                row: 5,
                col: 7
            }
        );
        // Nothing was pushed by a failed call.
        assert_eq!(d.pushed(), 0);
    }
}
