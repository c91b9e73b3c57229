//! The 2-D fast discrete curvelet transform via wrapping, applied to every frame of a volume
//! (Candès, Demanet, Donoho, Ying, "Fast discrete curvelet transforms", Multiscale Model.
//! Simul. 5(3), 2006, doi:10.1137/05064182X, sec. 3.3 and 6).

use ndarray::{ArrayView3, ArrayViewMut3, Axis};
use rayon::prelude::*;

use super::fft::Work;
use super::tiling::Tiling;
use super::wrapping::WrapPlan;
use super::{
    band_infos, band_lens, check_layout, check_scales, copy_row_major, plan_coefficients, BandInfo, Error, Finest,
};
use crate::core::Complex;
use crate::decompose::{Coefficients, Transform};

const NAME: &str = "curvelet2d";

/// Parameters of [`Curvelet2d`]; the defaults are CurveLab's `fdct_wrapping`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Curvelet2dParams {
    /// `nbscales`: number of scales, the coarsest included. `None` takes CurveLab's default
    /// `⌈log2(min(H, W)) − 3⌉`. Valid: at least 3 with wavelets at the finest scale (2 with
    /// curvelets), and `H` and `W` at least `3·2^(nbscales−1)`.
    pub nbscales: Option<usize>,
    /// `nbangles_coarse`: number of angles at the second-coarsest scale (over the four
    /// faces), doubling every other scale. Default 16 (CurveLab); valid: a multiple of 4, at
    /// least 8.
    pub nbangles_coarse: usize,
    /// What the finest scale holds. Default [`Finest::Wavelets`] (CurveLab).
    pub finest: Finest,
}

impl Default for Curvelet2dParams {
    fn default() -> Self {
        Self {
            nbscales: None,
            nbangles_coarse: 16,
            finest: Finest::Wavelets,
        }
    }
}

/// A planned 2-D curvelet transform applied to each of the `T` frames of complex
/// `T × H × W` volumes, a Parseval tight frame.
///
/// Bands span the frames: band `b` holds frame 0's box, then frame 1's, … (`T` boxes of
/// [`BandInfo::shape`] each, row-major). Order: coarsest, wedges scale by scale, then (with
/// [`Finest::Wavelets`]) the isotropic finest band.
#[derive(Debug)]
pub struct Curvelet2d {
    shape: (usize, usize, usize),
    params: Curvelet2dParams,
    plan: WrapPlan<2>,
}

impl Curvelet2d {
    /// Plans the transform of `(T, H, W)` volumes, frame by frame. Fails when the frames are
    /// too small for the scales, or the parameters are out of range.
    pub fn new(shape: (usize, usize, usize), params: &Curvelet2dParams) -> Result<Self, Error> {
        let (t, h, w) = shape;
        if t == 0 || h == 0 || w == 0 {
            return Err(Error::Empty {
                transform: NAME,
                t,
                h,
                w,
            });
        }
        if params.nbangles_coarse < 8 || !params.nbangles_coarse.is_multiple_of(4) {
            return Err(Error::BadDirections {
                transform: NAME,
                name: "nbangles_coarse",
                value: params.nbangles_coarse,
                reason: "must be a multiple of 4, at least 8",
            });
        }
        let min = h.min(w);
        let (nbscales, hint) = match params.nbscales {
            Some(n) => (n, String::new()),
            None => (
                ((min as f64).log2() - 3.0).ceil().max(0.0) as usize,
                format!(
                    "; that is the default for a shortest side of {min}: it needs {} pixels, or pass nbscales",
                    if params.finest == Finest::Wavelets { 33 } else { 17 }
                ),
            ),
        };
        check_scales(NAME, shape, &[h, w], &["y", "x"], nbscales, params.finest, hint)?;
        let tiling = Tiling::new([h, w], nbscales, params.finest, params.nbangles_coarse / 4);
        let plan = WrapPlan::new(&tiling, NAME)?;
        let params = Curvelet2dParams {
            nbscales: Some(nbscales),
            ..params.clone()
        };
        Ok(Self { shape, params, plan })
    }

    /// The parameters, with `nbscales` resolved.
    pub fn params(&self) -> &Curvelet2dParams {
        &self.params
    }

    /// The bands, in the order of [`Transform::new_coefficients`]; shapes are per frame.
    pub fn bands(&self) -> Vec<BandInfo> {
        band_infos(&self.plan)
    }

    /// Number of coefficients over the number of samples.
    pub fn redundancy(&self) -> f64 {
        self.plan.coefficient_len() as f64 / self.plan.len() as f64
    }

    /// Whether to spread frames over threads (each frame then on one thread) rather than
    /// the bands of one frame. Either way gives the same numbers.
    fn frames_in_parallel(&self) -> bool {
        self.shape.0 >= rayon::current_num_threads()
    }
}

impl Transform for Curvelet2d {
    fn shape(&self) -> (usize, usize, usize) {
        self.shape
    }

    fn new_coefficients(&self) -> Coefficients {
        plan_coefficients(&self.plan, self.shape.0)
    }

    fn forward(&self, x: ArrayView3<'_, Complex>, out: &mut Coefficients) {
        assert_eq!(x.dim(), self.shape, "{NAME}: volume of the wrong shape");
        check_layout(&self.plan, out, self.shape.0, NAME);
        let t = self.shape.0;
        let lens = band_lens(&self.plan);
        let mut frames: Vec<Vec<&mut [Complex]>> = (0..t).map(|_| Vec::with_capacity(lens.len())).collect();
        for (band, len) in out.bands.iter_mut().zip(&lens) {
            for (f, chunk) in frames.iter_mut().zip(band.data.chunks_mut(*len)) {
                f.push(chunk);
            }
        }
        let run = |(i, mut outs): (usize, Vec<&mut [Complex]>), parallel: bool, work: &mut Work| {
            let frame = x.index_axis(Axis(0), i);
            self.plan
                .forward_grid(|dst| copy_row_major(&frame, dst), &mut outs, parallel, work);
        };
        if self.frames_in_parallel() {
            frames
                .into_par_iter()
                .enumerate()
                .for_each_init(Work::default, |work, f| run(f, false, work));
        } else {
            let mut work = Work::default();
            frames.into_iter().enumerate().for_each(|f| run(f, true, &mut work));
        }
    }

    fn inverse(&self, c: &Coefficients, mut out: ArrayViewMut3<'_, Complex>) {
        assert_eq!(out.dim(), self.shape, "{NAME}: output of the wrong shape");
        check_layout(&self.plan, c, self.shape.0, NAME);
        let t = self.shape.0;
        let lens = band_lens(&self.plan);
        let mut frames: Vec<Vec<&[Complex]>> = (0..t).map(|_| Vec::with_capacity(lens.len())).collect();
        for (band, len) in c.bands.iter().zip(&lens) {
            for (f, chunk) in frames.iter_mut().zip(band.data.chunks(*len)) {
                f.push(chunk);
            }
        }
        let mut tmp = Vec::new();
        let dst: &mut [Complex] = match out.as_slice_mut() {
            Some(s) => s,
            None => {
                tmp = vec![Complex::default(); self.plan.len() * t];
                &mut tmp
            }
        };
        let n = self.plan.len();
        if self.frames_in_parallel() {
            dst.par_chunks_mut(n)
                .zip(frames.par_iter())
                .for_each_init(Work::default, |work, (d, ins)| {
                    self.plan.inverse_grid(ins, d, false, work)
                });
        } else {
            let mut work = Work::default();
            for (d, ins) in dst.chunks_mut(n).zip(&frames) {
                self.plan.inverse_grid(ins, d, true, &mut work);
            }
        }
        if !tmp.is_empty() {
            out.iter_mut().zip(&tmp).for_each(|(o, v)| *o = *v);
        }
    }

    fn name(&self) -> String {
        format!(
            "curvelet2d per frame, {} scales, {} angles at scale 1, {} at the finest",
            self.plan.nbscales, self.params.nbangles_coarse, self.plan.finest
        )
    }
}
